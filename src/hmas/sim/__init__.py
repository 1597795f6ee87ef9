"""hmas.sim."""
