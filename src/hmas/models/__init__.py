"""hmas.models."""
