"""The unit sphere S²: exponential and logarithm maps, geodesic angle, bearings.

Vectorised over leading axes (``(..., 3)``).
"""

from __future__ import annotations

import numpy as np

from hmas.errors import DegenerateGeometryError, InvalidInputError
from hmas.geometry._checks import as_array

__all__ = ["normalize", "bearing", "sphere_exp", "sphere_log", "geodesic_angle"]

_UNIT_TOL = 1e-6  # accepted deviation of |b| from 1 for points that must lie on S²


def _unit(a: np.ndarray, name: str) -> np.ndarray:
    n = np.linalg.norm(a, axis=-1)
    if np.any(np.abs(n - 1.0) > _UNIT_TOL):
        worst = float(n.reshape(-1)[np.argmax(np.abs(n - 1.0).reshape(-1))])
        raise InvalidInputError(
            f"{name} must be unit vectors (points of S²), found one of norm {worst:.6g}; "
            "normalise it first (hmas.geometry.normalize)"
        )
    return a


def normalize(v, name: str = "v", tol: float = 1e-12) -> np.ndarray:
    """Unit vectors ``v / |v|``; raises :class:`DegenerateGeometryError` for ``|v| <= tol``."""
    v = as_array(v, 3, name)
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n <= tol):
        raise DegenerateGeometryError(
            f"{name} has a zero-length vector (norm <= {tol:g}); a direction is undefined"
        )
    return v / n


def bearing(p_from, p_to) -> np.ndarray:
    """Unit bearing from ``p_from`` to ``p_to`` in the common frame, ``(p_to - p_from)/d``.

    Raises
    ------
    DegenerateGeometryError
        If two points coincide.
    """
    d = as_array(p_to, 3, "p_to") - as_array(p_from, 3, "p_from")
    n = np.linalg.norm(d, axis=-1, keepdims=True)
    if np.any(n <= 1e-12):
        raise DegenerateGeometryError(
            "bearing between coincident points is undefined; points must be distinct"
        )
    return d / n


def sphere_exp(b, v) -> np.ndarray:
    """Exponential map of S² at ``b``: ``cos|v| b + sin|v| v/|v|`` (3.3).

    Parameters
    ----------
    b : array_like, shape (..., 3)
        Unit base points.
    v : array_like, shape (..., 3)
        Tangent vectors at ``b`` (``b·v = 0``; the normal component is removed first).

    Returns
    -------
    ndarray, shape (..., 3)
        Points on S² at arc length ``|v|`` from ``b`` along ``v``.
    """
    b = _unit(as_array(b, 3, "b"), "b")
    v = as_array(v, 3, "v")
    v = v - np.sum(v * b, axis=-1, keepdims=True) * b
    t = np.linalg.norm(v, axis=-1, keepdims=True)
    # sin(t)/t stable near 0 through numpy's sinc
    out = np.cos(t) * b + np.sinc(t / np.pi) * v
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def sphere_log(b, c) -> np.ndarray:
    """Logarithm map of S² at ``b``: the tangent vector at ``b`` pointing to ``c``.

    ``|log_b(c)|`` is the geodesic angle between ``b`` and ``c`` and
    ``sphere_exp(b, sphere_log(b, c)) == c`` for ``c != -b``.

    Raises
    ------
    DegenerateGeometryError
        If ``c = -b`` (the direction of the geodesic is not unique).
    InvalidInputError
        If ``b`` or ``c`` is not a unit vector, or not finite.
    """
    b = _unit(as_array(b, 3, "b"), "b")
    c = _unit(as_array(c, 3, "c"), "c")
    cosang = np.clip(np.sum(b * c, axis=-1, keepdims=True), -1.0, 1.0)
    w = c - cosang * b
    s = np.linalg.norm(w, axis=-1, keepdims=True)
    theta = np.arctan2(s, cosang)
    if np.any((s < 1e-12) & (cosang < 0)):
        raise DegenerateGeometryError(
            "log map of antipodal points is undefined (c = -b); use points less than π apart"
        )
    scale = np.where(s > 1e-15, theta / np.where(s > 1e-15, s, 1.0), 1.0)
    return scale * w


def geodesic_angle(a, b) -> np.ndarray:
    """Angle in ``[0, π]`` between vectors (robust ``atan2`` form, so non-unit vectors give
    the angle between their directions), shape ``(...)``; finite input only."""
    a = as_array(a, 3, "a")
    b = as_array(b, 3, "b")
    cr = np.linalg.norm(np.cross(a, b), axis=-1)
    return np.arctan2(cr, np.sum(a * b, axis=-1))
