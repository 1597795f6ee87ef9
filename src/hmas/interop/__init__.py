"""hmas.interop."""
