"""hmas.control.nmpc."""
