"""Input checks shared by the geometry functions (internal)."""

from __future__ import annotations

import numpy as np

from hmas.errors import InvalidInputError

__all__ = ["as_array", "trailing"]


def as_array(x, last: int | tuple[int, ...], name: str) -> np.ndarray:
    """Return ``x`` as a float array whose trailing shape is ``last``; finite values only."""
    a = trailing(x, last, name)
    if not np.all(np.isfinite(a)):
        raise InvalidInputError(f"{name} contains NaN or inf; only finite values are accepted")
    return a


def trailing(x, last: int | tuple[int, ...], name: str) -> np.ndarray:
    """Return ``x`` as a float array whose trailing shape is ``last`` (values not checked:
    for the small algebraic helpers, where NaN propagates as in NumPy)."""
    try:
        a = np.asarray(x, dtype=float)
    except (TypeError, ValueError) as err:
        raise InvalidInputError(f"{name} must be numbers, got {x!r}") from err
    tail = (last,) if isinstance(last, int) else tuple(last)
    if a.ndim < len(tail) or a.shape[a.ndim - len(tail):] != tail:
        raise InvalidInputError(
            f"{name} must have trailing shape {tail}, got array of shape {a.shape}")
    return a
