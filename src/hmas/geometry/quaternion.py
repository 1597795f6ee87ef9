"""Unit quaternions, scalar first: ``q = [w, x, y, z] = [eta, eps]``.

All functions are vectorised over leading axes: a quaternion array has shape ``(..., 4)``,
a vector array ``(..., 3)`` and a rotation-matrix array ``(..., 3, 3)``. The rotation matrix
``R(q)`` maps body-frame coordinates to world-frame coordinates (``v_W = R v_B``), as in
thesis (2.3) and (2.8).
"""

from __future__ import annotations

import numpy as np

from hmas.errors import InvalidInputError
from hmas.geometry._checks import as_array, trailing
from hmas.geometry.so3 import skew

__all__ = [
    "quat_identity",
    "quat_multiply",
    "quat_product",
    "quat_conjugate",
    "quat_inverse",
    "quat_normalize",
    "quat_to_rotation",
    "rotation_to_quat",
    "quat_from_axis_angle",
    "quat_to_axis_angle",
    "quat_M",
    "quat_derivative",
    "quat_integrate",
    "quat_error",
    "quat_error_vector",
    "quat_rotate",
    "is_unit_quaternion",
]


def quat_identity(shape: tuple[int, ...] = ()) -> np.ndarray:
    """Identity quaternion(s) ``[1, 0, 0, 0]`` of shape ``shape + (4,)``."""
    q = np.zeros(tuple(shape) + (4,))
    q[..., 0] = 1.0
    return q


def quat_multiply(p, q) -> np.ndarray:
    """Hamilton product ``p ∘ q``, shapes ``(..., 4)`` broadcast together.

    With the convention of this module ``R(p ∘ q) = R(p) R(q)``;
    :class:`~hmas.errors.InvalidInputError` if ``p`` or ``q`` is not shaped (..., 4).
    """
    p = trailing(p, 4, "quat_multiply: p")
    q = trailing(q, 4, "quat_multiply: q")
    return np.stack(quat_product(np.moveaxis(p, -1, 0), np.moveaxis(q, -1, 0)), axis=-1)


def quat_product(p, q) -> tuple:
    """Hamilton product ``p ∘ q`` on the four components of each, with no conversion.

    Parameters
    ----------
    p, q : sequence of 4
        ``[w, x, y, z]`` components: Python floats, arrays of one shape (a batch, the
        components first) or CasADi scalars. :func:`quat_multiply` is this product on the
        last axis of two arrays, so the results are the same bits.

    Returns
    -------
    tuple of 4
        The components of ``p ∘ q``, of the inputs' type.
    """
    pw, px, py, pz = p
    qw, qx, qy, qz = q
    return (pw * qw - px * qx - py * qy - pz * qz,
            pw * qx + px * qw + py * qz - pz * qy,
            pw * qy - px * qz + py * qw + pz * qx,
            pw * qz + px * qy - py * qx + pz * qw)


def quat_conjugate(q) -> np.ndarray:
    """Conjugate ``[w, -x, -y, -z]``."""
    q = np.asarray(q, dtype=float)
    return q * np.array([1.0, -1.0, -1.0, -1.0])


def quat_inverse(q) -> np.ndarray:
    """Inverse ``q* / |q|^2`` (equals the conjugate for unit quaternions)."""
    q = as_array(q, 4, "q")
    n2 = np.sum(q * q, axis=-1, keepdims=True)
    if np.any(n2 < 1e-300):
        raise InvalidInputError("cannot invert a zero quaternion; pass a non-zero [w, x, y, z]")
    return quat_conjugate(q) / n2


def quat_normalize(q) -> np.ndarray:
    """Scale ``q`` to unit norm. Raises :class:`InvalidInputError` on a zero quaternion."""
    q = as_array(q, 4, "q")
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise InvalidInputError(
            "cannot normalise a zero quaternion; pass a non-zero [w, x, y, z]"
        )
    return q / n


def is_unit_quaternion(q, tol: float = 1e-6) -> np.ndarray:
    """Boolean array: ``| |q| - 1 | <= tol`` for each quaternion."""
    q = np.asarray(q, dtype=float)
    return np.abs(np.linalg.norm(q, axis=-1) - 1.0) <= tol


def quat_to_rotation(q) -> np.ndarray:
    """Rotation matrix ``R(q)`` (body to world), shape ``(..., 3, 3)``; ``q`` normalised first.

    Raises :class:`InvalidInputError` for a zero, NaN or infinite quaternion.
    """
    q = np.asarray(q, dtype=float)
    if q.shape[-1:] != (4,):
        raise InvalidInputError(f"q must have trailing shape (4,), got array of shape {q.shape}")
    n = np.linalg.norm(q, axis=-1, keepdims=True)
    # (a Python comparison for the common single quaternion: this is on hot simulation paths)
    if not ((1e-12 < n.item() < np.inf) if n.size == 1 else np.all((n > 1e-12) & (n < np.inf))):
        raise InvalidInputError(
            "quaternion is zero, NaN or inf; pass finite non-zero [w, x, y, z] (normalised here)"
        )
    q = q / n
    w, x, y, z = np.moveaxis(q, -1, 0)
    R = np.empty(q.shape[:-1] + (3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - w * z)
    R[..., 0, 2] = 2 * (x * z + w * y)
    R[..., 1, 0] = 2 * (x * y + w * z)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - w * x)
    R[..., 2, 0] = 2 * (x * z - w * y)
    R[..., 2, 1] = 2 * (y * z + w * x)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def rotation_to_quat(R) -> np.ndarray:
    """Unit quaternion of a rotation matrix (Shepperd's method), with ``w >= 0``.

    Vectorised: the four candidate formulas are evaluated for every matrix and, per matrix,
    the one dividing by the largest of ``|w|, |x|, |y|, |z|`` is kept (numerically stable
    for every rotation, including angles near π).

    Parameters
    ----------
    R : array_like, shape (..., 3, 3)
        Proper rotation matrices (not checked for orthogonality; a slightly non-orthogonal
        matrix gives the quaternion of a nearby rotation).

    Returns
    -------
    ndarray, shape (..., 4)
        ``[w, x, y, z]`` with ``w >= 0`` (``-q`` and ``q`` are the same rotation).
    """
    R = as_array(R, (3, 3), "R")
    m = R.reshape(-1, 3, 3)
    m00, m01, m02 = m[:, 0, 0], m[:, 0, 1], m[:, 0, 2]
    m10, m11, m12 = m[:, 1, 0], m[:, 1, 1], m[:, 1, 2]
    m20, m21, m22 = m[:, 2, 0], m[:, 2, 1], m[:, 2, 2]
    tr = m00 + m11 + m22
    # 4 w^2 = 1 + tr, 4 x^2 = 1 + 2 m00 - tr, ...: the largest diagonal candidate wins
    k = np.argmax(np.stack([tr, m00, m11, m22], axis=1), axis=1)
    s = 2.0 * np.sqrt(np.maximum(np.stack([
        1.0 + tr, 1.0 + m00 - m11 - m22, 1.0 - m00 + m11 - m22, 1.0 - m00 - m11 + m22,
    ], axis=1), 1e-300))
    a, b, c = m21 - m12, m02 - m20, m10 - m01  # 4 w (x, y, z)
    d, e, f = m01 + m10, m02 + m20, m12 + m21  # 4 (xy, xz, yz)
    cand = np.stack([
        np.stack([0.25 * s[:, 0], a / s[:, 0], b / s[:, 0], c / s[:, 0]], axis=1),
        np.stack([a / s[:, 1], 0.25 * s[:, 1], d / s[:, 1], e / s[:, 1]], axis=1),
        np.stack([b / s[:, 2], d / s[:, 2], 0.25 * s[:, 2], f / s[:, 2]], axis=1),
        np.stack([c / s[:, 3], e / s[:, 3], f / s[:, 3], 0.25 * s[:, 3]], axis=1),
    ], axis=1)
    out = cand[np.arange(len(k)), k]
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    out[out[:, 0] < 0] *= -1.0
    return out.reshape(R.shape[:-2] + (4,))


def quat_from_axis_angle(axis, angle) -> np.ndarray:
    """Quaternion of a rotation by ``angle`` [rad] about ``axis`` (normalised here).

    Parameters
    ----------
    axis : array_like, shape (..., 3)
        Non-zero rotation axes.
    angle : array_like, shape (...)
        Angles [rad]; broadcast against the leading axes of ``axis``.

    Returns
    -------
    ndarray, shape (broadcast(...), 4)
    """
    axis = as_array(axis, 3, "axis")
    n = np.linalg.norm(axis, axis=-1, keepdims=True)
    if np.any(n < 1e-12):
        raise InvalidInputError("rotation axis must be non-zero")
    angle = np.asarray(angle, dtype=float)
    if not np.all(np.isfinite(angle)):
        raise InvalidInputError("rotation angle contains NaN or inf")
    shape = np.broadcast_shapes(axis.shape[:-1], angle.shape)
    u = np.broadcast_to(axis / n, shape + (3,))
    half = np.broadcast_to(0.5 * angle, shape)[..., None]
    return np.concatenate([np.cos(half), np.sin(half) * u], axis=-1)


def quat_to_axis_angle(q) -> tuple[np.ndarray, np.ndarray]:
    """Axis (unit, ``(..., 3)``) and angle in ``[0, π]`` of a unit quaternion.

    The axis of the identity is returned as ``e1`` by convention.
    """
    q = quat_normalize(q)
    q = np.where(q[..., :1] < 0, -q, q)
    s = np.linalg.norm(q[..., 1:], axis=-1)
    angle = 2.0 * np.arctan2(s, q[..., 0])
    safe = s > 1e-15
    axis = np.where(safe[..., None], q[..., 1:] / np.where(safe, s, 1.0)[..., None],
                    np.array([1.0, 0.0, 0.0]))
    return axis, angle


def quat_M(q) -> np.ndarray:
    """The 4x3 matrix ``M(q) = [-eps^T; eta I + [eps]_x]`` of (2.4).

    The thesis prints a 4x4 matrix; see docs/errata.md#quaternion-kinematics-matrix.

    ``q̇ = ½ M(q) ω`` for ``ω`` the angular velocity in the body frame; ``M(q) ω`` equals the
    quaternion product ``q ∘ [0, ω]``.
    """
    q = np.asarray(q, dtype=float)
    eta = q[..., 0]
    eps = q[..., 1:]
    M = np.empty(q.shape[:-1] + (4, 3))
    M[..., 0, :] = -eps
    M[..., 1:, :] = eta[..., None, None] * np.eye(3) + skew(eps)
    return M


def quat_derivative(q, omega_body) -> np.ndarray:
    """``q̇ = ½ M(q) ω`` with ``ω`` in the body frame [rad/s], shape ``(..., 4)``."""
    q = np.asarray(q, dtype=float)
    omega_body = np.asarray(omega_body, dtype=float)
    return 0.5 * np.einsum("...ij,...j->...i", quat_M(q), omega_body)


def quat_integrate(q, omega_body, dt: float) -> np.ndarray:
    """Integrate ``q̇ = ½ M(q) ω`` over ``dt`` with ``ω`` constant in the body frame.

    Uses the exact exponential ``q(t+dt) = q ∘ exp(ω dt / 2)``, so the result stays on S³
    (it is renormalised against rounding).
    """
    q = np.asarray(q, dtype=float)
    w = np.asarray(omega_body, dtype=float)
    if not (np.isfinite(dt) and np.all(np.isfinite(w))):
        raise InvalidInputError(
            f"quat_integrate needs a finite dt [s] and body rate [rad/s]; got dt={dt!r}, "
            f"omega={w.tolist()}"
        )
    theta = np.linalg.norm(w, axis=-1, keepdims=True) * dt
    half = 0.5 * theta
    # sin(half)/|w| written stably: dt * sinc(half) / 2
    k = 0.5 * dt * np.sinc(half / np.pi)
    dq = np.concatenate([np.cos(half), k * w], axis=-1)
    out = quat_multiply(q, dq)
    return out / np.linalg.norm(out, axis=-1, keepdims=True)


def quat_error(q, q_ref) -> np.ndarray:
    """Error quaternion ``q ∘ q_ref^{-1}`` with non-negative scalar part (shortest rotation)."""
    e = quat_multiply(q, quat_conjugate(q_ref))
    return np.where(e[..., :1] < 0, -e, e)


def quat_error_vector(q, q_ref) -> np.ndarray:
    """Vector part of :func:`quat_error`, shape ``(..., 3)`` (zero iff ``q = ±q_ref``)."""
    return quat_error(q, q_ref)[..., 1:]


def quat_rotate(q, v) -> np.ndarray:
    """Rotate body-frame vectors ``v`` into the world frame: ``R(q) v``."""
    return np.einsum("...ij,...j->...i", quat_to_rotation(q), np.asarray(v, dtype=float))
