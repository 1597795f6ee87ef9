"""Small CasADi helpers shared by the tilting-quadrotor models (SX expressions)."""

from __future__ import annotations

import math

import numpy as np

__all__ = ["require_casadi", "quat_to_rot_sx", "quat_M_sx", "rot_x_sx", "rot_z", "cross_sx",
           "quat_mul_sx", "quat_conj_sx"]


def require_casadi():
    """Import CasADi or raise :class:`~hmas.errors.BackendUnavailableError` with the fix."""
    try:
        import casadi as ca
    except ImportError as err:  # pragma: no cover - casadi is a test dependency
        from hmas.errors import BackendUnavailableError

        raise BackendUnavailableError(
            "the tilting-quadrotor models need CasADi: pip install 'hmas[nmpc]' (PyPI casadi)"
        ) from err
    return ca


def quat_to_rot_sx(q):
    """Rotation matrix (body -> world) of a scalar-first quaternion, 3x3 SX."""
    ca = require_casadi()
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)),
        ca.horzcat(2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)),
        ca.horzcat(2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)),
    )


def quat_M_sx(q):
    """The 4x3 matrix ``M(q)`` of (2.4) (errata): ``q̇ = ½ M(q) ω_B``."""
    ca = require_casadi()
    w, x, y, z = q[0], q[1], q[2], q[3]
    return ca.vertcat(
        ca.horzcat(-x, -y, -z),
        ca.horzcat(w, -z, y),
        ca.horzcat(z, w, -x),
        ca.horzcat(-y, x, w),
    )


def quat_mul_sx(p, q):
    """Hamilton product ``p ∘ q`` (scalar first)."""
    ca = require_casadi()
    return ca.vertcat(
        p[0] * q[0] - p[1] * q[1] - p[2] * q[2] - p[3] * q[3],
        p[0] * q[1] + p[1] * q[0] + p[2] * q[3] - p[3] * q[2],
        p[0] * q[2] - p[1] * q[3] + p[2] * q[0] + p[3] * q[1],
        p[0] * q[3] + p[1] * q[2] - p[2] * q[1] + p[3] * q[0],
    )


def quat_conj_sx(q):
    ca = require_casadi()
    return ca.vertcat(q[0], -q[1], -q[2], -q[3])


def rot_x_sx(a):
    """``R_X(a)`` as 3x3 SX."""
    ca = require_casadi()
    c, s = ca.cos(a), ca.sin(a)
    return ca.vertcat(ca.horzcat(1, 0, 0), ca.horzcat(0, c, -s), ca.horzcat(0, s, c))


def rot_z(b: float) -> np.ndarray:
    """``R_Z(b)`` numeric 3x3."""
    c, s = math.cos(b), math.sin(b)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def cross_sx(a, b):
    ca = require_casadi()
    return ca.vertcat(a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2],
                      a[0] * b[1] - a[1] * b[0])
