"""hmas.sensing."""
