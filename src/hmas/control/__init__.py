"""hmas.control."""
