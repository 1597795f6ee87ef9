"""Skew matrices, projectors and small SO(3) helpers (vectorised over leading axes)."""

from __future__ import annotations

import numpy as np

from hmas.errors import DegenerateGeometryError
from hmas.geometry._checks import as_array, trailing

__all__ = ["skew", "vee", "projector", "rotation_angle"]


def skew(x) -> np.ndarray:
    """Skew-symmetric matrix ``[x]_x`` of (2.21): ``skew(x) @ y == cross(x, y)``.

    Parameters
    ----------
    x : array_like, shape (..., 3)

    Returns
    -------
    ndarray, shape (..., 3, 3)

    Raises
    ------
    InvalidInputError
        ``x`` is not shaped (..., 3).
    """
    x = trailing(x, 3, "skew: x")
    S = np.zeros(x.shape[:-1] + (3, 3))
    S[..., 0, 1] = -x[..., 2]
    S[..., 0, 2] = x[..., 1]
    S[..., 1, 0] = x[..., 2]
    S[..., 1, 2] = -x[..., 0]
    S[..., 2, 0] = -x[..., 1]
    S[..., 2, 1] = x[..., 0]
    return S


def vee(S) -> np.ndarray:
    """Inverse of :func:`skew`: the vector of a skew-symmetric matrix (..., 3, 3), shape
    ``(..., 3)``; :class:`~hmas.errors.InvalidInputError` if ``S`` is not (..., 3, 3)."""
    S = trailing(S, (3, 3), "vee: S")
    return np.stack([S[..., 2, 1], S[..., 0, 2], S[..., 1, 0]], axis=-1)


def projector(x) -> np.ndarray:
    """Orthogonal projector ``P(x) = I - x x^T / (x^T x)`` onto the plane normal to ``x``.

    This is (2.20) as corrected in docs/errata.md#projector-formula. ``P(x) x = 0``, ``P`` is
    symmetric and idempotent.

    Parameters
    ----------
    x : array_like, shape (..., 3)
        Non-zero vectors.

    Raises
    ------
    DegenerateGeometryError
        If any ``x`` has zero length (its normal plane is undefined).
    """
    x = as_array(x, 3, "x")
    n2 = np.sum(x * x, axis=-1)
    if np.any(n2 < 1e-300):
        raise DegenerateGeometryError(
            "projector P(x) needs a non-zero vector x; got a zero-length vector"
        )
    return np.eye(3) - x[..., :, None] * x[..., None, :] / n2[..., None, None]


def rotation_angle(R) -> np.ndarray:
    """Angle in ``[0, π]`` of rotation matrices ``(..., 3, 3)``.

    ``atan2(|vee(R - R^T)| / 2, (tr R - 1) / 2)``: accurate to rounding at every angle (the
    ``arccos`` of the trace alone loses half the digits near 0 and π).
    """
    R = np.asarray(R, dtype=float)
    c = (np.trace(R, axis1=-2, axis2=-1) - 1.0) / 2.0
    s = 0.5 * np.linalg.norm(vee(R - np.swapaxes(R, -1, -2)), axis=-1)
    return np.arctan2(s, c)
