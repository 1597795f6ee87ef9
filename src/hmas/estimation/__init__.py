"""hmas.estimation."""
