"""Networked first-order kinematics of agents in R³×S³ driven through selection matrices.

Equations (2.3), (2.9)-(2.10) of the thesis:

* single agent (2.3): ``ṗ_i = R_i v_i``, ``q̇_i = ½ M(q_i) ω_i`` with ``v_i, ω_i`` in the body
  frame and ``M`` the 4×3 matrix of the errata of (2.4);
* actuation (2.7): ``v_i = S_p,i δ_p,i``, ``ω_i = S_o,i δ_o,i``;
* network (2.10): ``ẋ = D(q) S δ`` with the command vector ordered
  ``δ = [δ_p,1 .. δ_p,n, δ_o,1 .. δ_o,n]`` (as :func:`hmas.rigidity.command_offsets`).

Everything is vectorised over agents: positions ``(n, 3)``, quaternions ``(n, 4)`` (scalar
first), body velocities ``(n, 3)``. Heterogeneous selection matrices are stored *padded*
(:class:`Selection`): ``S_p`` of agent i is the first ``c_p,i`` columns of a 3×3 block whose
other columns are zero, so one ``einsum`` serves every agent. Commands are handled in the
same padded layout ``(n, 3)`` (unused entries zero) and packed into the flat ``δ`` only when
asked (:func:`pack_commands`).

Integration (:func:`step_poses`) is the exact zero-order-hold flow of (2.3) for body
velocities held constant over ``dt``: ``q(t+dt) = q ∘ exp(ω dt / 2)`` (unit norm kept by
:func:`hmas.geometry.quat_integrate`) and ``p(t+dt) = p + R(q) J(ω dt) v dt`` with ``J`` the
left Jacobian of SO(3). A UGV (``S_p = [e1 e2]``, ``S_o = e3``) started with a yaw-only
attitude keeps a yaw-only attitude and its height exactly (``planar`` agents are also
clamped to their initial height against rounding).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np

from hmas.errors import InvalidInputError
from hmas.geometry.quaternion import quat_integrate, quat_M, quat_to_rotation
from hmas.rigidity.framework import Actuation, actuation_of

__all__ = [
    "Selection",
    "selection_arrays",
    "commands_to_body",
    "commands_to_body_batch",
    "einsum_rows",
    "sum_rows",
    "dot3",
    "cross3",
    "matvec3",
    "matTvec3",
    "matTmat3",
    "rotations3",
    "sinc",
    "step_poses3",
    "body_to_commands",
    "project_body",
    "pack_commands",
    "unpack_commands",
    "pose_rates",
    "network_rates",
    "so3_left_jacobian",
    "rotations",
    "cross",
    "step_poses",
]


@dataclass(frozen=True)
class Selection:
    """Padded selection matrices of ``n`` agents (see module docstring).

    Attributes
    ----------
    S_p, S_o : ndarray, shape (n, 3, 3)
        ``S_p,i`` / ``S_o,i`` in the first ``c_p,i`` / ``c_o,i`` columns, zeros elsewhere.
    S_p_pinv, S_o_pinv : ndarray, shape (n, 3, 3)
        Padded Moore-Penrose pseudo-inverses (first ``c`` rows), used to turn a desired body
        velocity into the closest admissible command.
    mask_p, mask_o : ndarray of bool, shape (n, 3)
        Which padded command entries exist (``mask_p[i, :c_p,i]`` true).
    planar : ndarray of bool, shape (n,)
        Agents that can neither translate along nor rotate away from their body z axis
        (columns of ``S_p`` in span{e1, e2} and ``S_o`` in span{e3}): their height is kept.
    """

    S_p: np.ndarray
    S_o: np.ndarray
    S_p_pinv: np.ndarray
    S_o_pinv: np.ndarray
    mask_p: np.ndarray
    mask_o: np.ndarray
    planar: np.ndarray

    @property
    def n(self) -> int:
        """Number of agents."""
        return int(self.S_p.shape[0])

    @property
    def c(self) -> int:
        """Length of the packed command vector ``δ``."""
        return int(self.mask_p.sum() + self.mask_o.sum())


def selection_arrays(actuation: Sequence[Actuation | str]) -> Selection:
    """Padded selection arrays for a list of agent actuations (kinds or :class:`Actuation`)."""
    act = [actuation_of(a) for a in actuation]
    n = len(act)
    if n == 0:
        raise InvalidInputError("need at least one agent")
    Sp = np.zeros((n, 3, 3))
    So = np.zeros((n, 3, 3))
    Spi = np.zeros((n, 3, 3))
    Soi = np.zeros((n, 3, 3))
    mp = np.zeros((n, 3), dtype=bool)
    mo = np.zeros((n, 3), dtype=bool)
    planar = np.zeros(n, dtype=bool)
    for i, a in enumerate(act):
        Sp[i, :, : a.c_p] = a.S_p
        Spi[i, : a.c_p, :] = np.linalg.pinv(a.S_p)
        mp[i, : a.c_p] = True
        if a.c_o:
            So[i, :, : a.c_o] = a.S_o
            Soi[i, : a.c_o, :] = np.linalg.pinv(a.S_o)
            mo[i, : a.c_o] = True
        planar[i] = bool(np.allclose(a.S_p[2], 0.0) and (a.c_o == 0 or np.allclose(a.S_o[:2], 0)))
    for arr in (Sp, So, Spi, Soi, mp, mo, planar):
        arr.setflags(write=False)
    return Selection(Sp, So, Spi, Soi, mp, mo, planar)


def commands_to_body(sel: Selection, delta_p: np.ndarray, delta_o: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Body velocities ``v = S_p δ_p``, ``ω = S_o δ_o`` (2.7) from padded commands (n, 3)."""
    v = np.einsum("nij,nj->ni", sel.S_p, delta_p)
    w = np.einsum("nij,nj->ni", sel.S_o, delta_o)
    return v, w


def einsum_rows(spec: str, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """A one-world row-wise ``np.einsum(spec, a, b)`` (rows ``k`` first in both operands) on
    stacks ``(B, k, ...)`` of worlds (``b`` with the same leading ``(B, k)``): the worlds are
    flattened into rows, so every value comes from the same arithmetic as in the one-world
    call (bit for bit); result ``(B, k, ...)``."""
    B, k = a.shape[:2]
    out = np.einsum(spec, a.reshape((B * k,) + a.shape[2:]),
                    np.ascontiguousarray(b).reshape((B * k,) + b.shape[2:]))
    return out.reshape((B, k) + out.shape[1:])


def sum_rows(a: np.ndarray) -> np.ndarray:
    """``np.sum`` of each world's whole array, ``(B, ...) -> (B,)``, bit for bit.

    For up to 128 numbers per world numpy's flat sum is a sequential loop (fewer than 8) or 8
    interleaved partial sums combined pairwise, then the remainder; that order is replayed
    here on all worlds at once (checked against ``np.sum`` in the tests). Longer worlds are
    summed one by one.
    """
    B = a.shape[0]
    x = a.reshape(B, -1)
    n = x.shape[1]
    if B == 0 or n > 128:
        return np.array([np.sum(r) for r in x]) if B else np.zeros(0)
    if n < 8:
        res = np.zeros(B)
        for i in range(n):
            res = res + x[:, i]
        return res
    m = n - n % 8
    acc = x[:, :8] + x[:, 8:16] if m > 8 else x[:, :8].copy()
    for i in range(16, m, 8):
        acc += x[:, i:i + 8]
    acc = acc[:, 0::2] + acc[:, 1::2]  # (a0 + a1), (a2 + a3), (a4 + a5), (a6 + a7)
    acc = acc[:, 0::2] + acc[:, 1::2]
    res = acc[:, 0] + acc[:, 1]
    for i in range(m, n):
        res = res + x[:, i]
    return res


def commands_to_body_batch(sel: Selection, delta_p: np.ndarray, delta_o: np.ndarray
                           ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`commands_to_body` for ``B`` worlds of the same agents: commands (B, n, 3)
    (the same arithmetic per agent as the one-world call)."""
    B = delta_p.shape[0]
    Sp = np.broadcast_to(sel.S_p, (B,) + sel.S_p.shape)
    So = np.broadcast_to(sel.S_o, (B,) + sel.S_o.shape)
    return einsum_rows("nij,nj->ni", Sp, delta_p), einsum_rows("nij,nj->ni", So, delta_o)


def body_to_commands(sel: Selection, v: np.ndarray, w: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray]:
    """Closest admissible padded commands ``δ = S^+ u`` for desired body velocities (n, 3).

    For orthonormal selection columns (all the kinds of :data:`hmas.rigidity.AGENT_KINDS`)
    ``S^+ = S^T`` and ``S δ`` is the orthogonal projection of the desired velocity onto what
    the agent can do.
    """
    dp = np.einsum("nij,nj->ni", sel.S_p_pinv, v)
    do = np.einsum("nij,nj->ni", sel.S_o_pinv, w)
    return dp, do


def project_body(sel: Selection, v: np.ndarray, w: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The admissible part ``S S^+ u`` of desired body velocities (n, 3)."""
    return commands_to_body(sel, *body_to_commands(sel, v, w))


def pack_commands(sel: Selection, delta_p: np.ndarray, delta_o: np.ndarray) -> np.ndarray:
    """Flat ``δ = [δ_p,1 .. δ_p,n, δ_o,1 .. δ_o,n]`` (c,) from padded commands (n, 3)."""
    return np.concatenate([np.asarray(delta_p)[sel.mask_p], np.asarray(delta_o)[sel.mask_o]])


def unpack_commands(sel: Selection, delta: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of :func:`pack_commands`: padded ``(δ_p, δ_o)``, each (n, 3)."""
    delta = np.asarray(delta, dtype=float)
    if delta.shape != (sel.c,):
        raise InvalidInputError(f"command vector must have shape ({sel.c},), got {delta.shape}")
    cp = int(sel.mask_p.sum())
    dp = np.zeros((sel.n, 3))
    do = np.zeros((sel.n, 3))
    dp[sel.mask_p] = delta[:cp]
    do[sel.mask_o] = delta[cp:]
    return dp, do


def pose_rates(quaternions: np.ndarray, v: np.ndarray, w: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray]:
    """(2.3) for every agent: ``ṗ = R(q) v`` (n, 3) and ``q̇ = ½ M(q) ω`` (n, 4)."""
    R = quat_to_rotation(quaternions)
    pdot = np.einsum("nij,nj->ni", R, v)
    qdot = 0.5 * np.einsum("nij,nj->ni", quat_M(quaternions), w)
    return pdot, qdot


def network_rates(sel: Selection, quaternions: np.ndarray, delta: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """(2.10): ``ẋ = D(q) S δ`` for a packed command ``δ`` (c,); returns ``(ṗ, q̇)``."""
    v, w = commands_to_body(sel, *unpack_commands(sel, delta))
    return pose_rates(quaternions, v, w)


def _jacobian_coefficients(th2: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(1 - cos θ)/θ²`` and ``(θ - sin θ)/θ³`` of the left Jacobian for ``θ² = th2``
    (series for small ``θ``)."""
    th = np.sqrt(th2)
    small = th2 < 1e-8
    ths = np.where(small, 1.0, th)
    a = np.where(small, 0.5 - th2 / 24.0, (1.0 - np.cos(ths)) / ths**2)
    b = np.where(small, 1.0 / 6.0 - th2 / 120.0, (ths - np.sin(ths)) / ths**3)
    return a, b


def so3_left_jacobian(phi: np.ndarray) -> np.ndarray:
    """Left Jacobian ``J(φ) = I + (1-cos θ)/θ² [φ]x + (θ - sin θ)/θ³ [φ]x²`` (..., 3, 3).

    ``∫_0^1 exp(s [φ]x) ds = J(φ)``: the displacement, in the initial body frame, of a body
    moving with constant body velocity ``v`` and rotation vector ``φ = ω dt`` is
    ``J(φ) v dt``. Series expansions are used for small ``θ``.
    """
    phi = np.asarray(phi, dtype=float)
    th2 = np.sum(phi * phi, axis=-1)
    a, b = _jacobian_coefficients(th2)
    K = np.zeros(phi.shape[:-1] + (3, 3))
    K[..., 0, 1] = -phi[..., 2]
    K[..., 0, 2] = phi[..., 1]
    K[..., 1, 0] = phi[..., 2]
    K[..., 1, 2] = -phi[..., 0]
    K[..., 2, 0] = -phi[..., 1]
    K[..., 2, 1] = phi[..., 0]
    return np.eye(3) + a[..., None, None] * K + b[..., None, None] * (K @ K)


def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise cross product of two (k, 3) arrays (``np.cross`` without its axis handling)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    out[..., 0] = a[..., 1] * b[..., 2] - a[..., 2] * b[..., 1]
    out[..., 1] = a[..., 2] * b[..., 0] - a[..., 0] * b[..., 2]
    out[..., 2] = a[..., 0] * b[..., 1] - a[..., 1] * b[..., 0]
    return out


def rotations(quaternions: np.ndarray) -> np.ndarray:
    """Rotation matrices (n, 3, 3) of *unit* quaternions (n, 4) — the hot-path twin of
    :func:`hmas.geometry.quat_to_rotation` (no validation, no renormalisation)."""
    q = quaternions
    w, x, y, z = q[:, 0], q[:, 1], q[:, 2], q[:, 3]
    R = np.empty((q.shape[0], 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - w * z)
    R[:, 0, 2] = 2 * (x * z + w * y)
    R[:, 1, 0] = 2 * (x * y + w * z)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - w * x)
    R[:, 2, 0] = 2 * (x * z - w * y)
    R[:, 2, 1] = 2 * (y * z + w * x)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def step_poses(positions: np.ndarray, quaternions: np.ndarray, v: np.ndarray, w: np.ndarray,
               dt: float, planar: np.ndarray | None = None, R: np.ndarray | None = None
               ) -> tuple[np.ndarray, np.ndarray]:
    """Advance (2.3) by ``dt`` [s] with body velocities held constant (exact ZOH flow).

    Parameters
    ----------
    positions : ndarray, shape (n, 3)
        World positions [m].
    quaternions : ndarray, shape (n, 4)
        Unit quaternions ``[w, x, y, z]`` (body to world).
    v, w : ndarray, shape (n, 3)
        Body linear [m/s] and angular [rad/s] velocities.
    dt : float
        Step [s], > 0.
    planar : ndarray of bool, shape (n,), optional
        Agents whose height is kept exactly (UGVs, :attr:`Selection.planar`).
    R : ndarray, shape (n, 3, 3), optional
        ``R(q)`` if already computed.

    Returns
    -------
    positions, quaternions : ndarray, shapes (n, 3) and (n, 4)
        New poses (new arrays; quaternions of unit norm, as
        :func:`hmas.geometry.quat_integrate` computes them).
    """
    if not dt > 0:
        raise InvalidInputError(f"time step dt must be > 0, got {dt}")
    if R is None:
        R = rotations(quaternions)
    phi = w * dt
    th2 = np.einsum("ki,ki->k", phi, phi)
    a, b = _jacobian_coefficients(th2)
    pv = cross(phi, v)
    Jv = v + a[:, None] * pv + b[:, None] * cross(phi, pv)  # J(φ) v
    p_new = positions + dt * np.einsum("nij,nj->ni", R, Jv)
    if planar is not None and np.any(planar):
        p_new[planar, 2] = positions[planar, 2]
    q_new = quat_integrate(quaternions, w, dt)  # q ∘ exp(ω dt / 2), unit norm
    return p_new, q_new


# ------------------------------------------------------- component-first arrays (batched loops)
# The batched closed loops keep vectors component-first, ``(3, ...)`` (and 3 x 3 matrices as
# ``(3, 3, ...)``), so that every operation runs over all agents or edges of all worlds in one
# long loop. Each function below evaluates, element by element, the same IEEE operations in
# the same order as its one-world (row-major) twin, so both give the same bits.

def dot3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Dot products of component-first vectors ``(3, ...) -> (...)``, summed
    ``(a0 b0 + a2 b2) + a1 b1`` onto +0: the order in which numpy's ``einsum("ki,ki->k")``
    adds the three products of a contiguous row (two SIMD lanes), so the result equals that
    einsum's (checked bit for bit in the tests)."""
    p = a * b
    out = (p[0] + p[2]) + p[1]
    out += 0.0  # einsum accumulates onto +0: a sum of three -0 is +0 there
    return out


def cross3(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Cross products ``a x b`` of component-first vectors (3, ...) (the arithmetic of
    :func:`cross`)."""
    out = np.empty(np.broadcast_shapes(a.shape, b.shape))
    np.subtract(a[1] * b[2], a[2] * b[1], out=out[0])
    np.subtract(a[2] * b[0], a[0] * b[2], out=out[1])
    np.subtract(a[0] * b[1], a[1] * b[0], out=out[2])
    return out


def matvec3(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``M v`` for component-first matrices (3, 3, ...) and vectors (3, ...), each entry
    summed ``(M_i0 v0 + M_i2 v2) + M_i1 v1`` (numpy's ``einsum("nij,nj->ni")`` order)."""
    out = (M[:, 0] * v[0] + M[:, 2] * v[2]) + M[:, 1] * v[1]
    out += 0.0  # as einsum, which accumulates onto +0
    return out


def matTvec3(M: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``M^T v`` for component-first matrices (3, 3, ...) and vectors (3, ...), summed in
    order ``j = 0, 1, 2`` (numpy's ``einsum("nji,nj->ni")`` order)."""
    out = (M[0] * v[0] + M[1] * v[1]) + M[2] * v[2]
    out += 0.0  # as einsum, which accumulates onto +0
    return out


def matTmat3(A: np.ndarray, B: np.ndarray) -> np.ndarray:
    """``A^T B`` for component-first matrices (3, 3, ...), summed in order ``j = 0, 1, 2``
    (numpy's ``einsum("kji,kjl->kil")`` order)."""
    out = (A[0][:, None] * B[0][None] + A[1][:, None] * B[1][None]) + \
        A[2][:, None] * B[2][None]
    out += 0.0  # as einsum, which accumulates onto +0
    return out


# rotations3: R_ab = c_ab (q_u q_v + s_ab q_u' q_v') (+ 1 on the diagonal), components w x y z
_ROT_IA = np.array([2, 1, 1, 1, 1, 2, 1, 2, 1])
_ROT_JA = np.array([2, 2, 3, 2, 1, 3, 3, 3, 1])
_ROT_IB = np.array([3, 0, 0, 0, 3, 0, 0, 0, 2])
_ROT_JB = np.array([3, 3, 2, 3, 3, 1, 2, 1, 2])
_ROT_S = np.array([1.0, -1.0, 1.0, 1.0, 1.0, -1.0, -1.0, 1.0, 1.0])
_ROT_C = np.array([-2.0, 2.0, 2.0, 2.0, -2.0, 2.0, 2.0, 2.0, -2.0])
_ROT_DIAG = np.array([0, 4, 8])


def rotations3(q: np.ndarray) -> np.ndarray:
    """Rotation matrices (3, 3, ...) of component-first unit quaternions (4, ...): the
    arithmetic of :func:`rotations` (``a - b`` as ``a + (-1) b`` and ``1 - 2 s`` as
    ``1 + (-2) s``, the same IEEE results) on all nine entries at once."""
    tail = (1,) * (q.ndim - 1)
    R = q[_ROT_IA] * q[_ROT_JA]
    R += q[_ROT_IB] * q[_ROT_JB] * _ROT_S.reshape((9,) + tail)
    R *= _ROT_C.reshape((9,) + tail)
    R[_ROT_DIAG] += 1.0
    return R.reshape((3, 3) + q.shape[1:])


def sinc(x: np.ndarray) -> np.ndarray:
    """``numpy.sinc`` (``sin(π x) / (π x)``) with numpy's own arithmetic, without its
    generic-input handling."""
    y = np.pi * x
    y = np.where(y, y, np.finfo(float).eps)
    return np.sin(y) / y


_QM_SIGN = np.array([1.0, -1.0, -1.0, -1.0, 1.0, 1.0, 1.0, -1.0, 1.0, -1.0, 1.0, 1.0,
                     1.0, 1.0, -1.0, 1.0])
# quat_multiply: component c = ((t0 + t1) + t2) + t3 with t = ± p_u q_v (u, v below)
_QM_P = np.array([[0, 1, 2, 3], [0, 1, 2, 3], [0, 1, 2, 3], [0, 1, 2, 3]])
_QM_Q = np.array([[0, 1, 2, 3], [1, 0, 3, 2], [2, 3, 0, 1], [3, 2, 1, 0]])


def step_poses3(positions: np.ndarray, quaternions: np.ndarray, v: np.ndarray, w: np.ndarray,
                dt: float, planar: np.ndarray | None, R: np.ndarray
                ) -> tuple[np.ndarray, np.ndarray]:
    """:func:`step_poses` on component-first arrays: positions, ``v``, ``w`` (3, ...),
    quaternions (4, ...), ``R`` (3, 3, ...), ``planar`` a bool mask broadcast against the
    trailing axes; the same arithmetic element by element (the flow of
    :func:`hmas.geometry.quat_integrate` included). Returns new ``(positions, quaternions)``.

    Raises
    ------
    InvalidInputError
        A non-finite ``dt`` or body rate (as :func:`hmas.geometry.quat_integrate`).
    """
    if not dt > 0:
        raise InvalidInputError(f"time step dt must be > 0, got {dt}")
    if not (np.isfinite(dt) and np.isfinite(w).all()):
        raise InvalidInputError(
            f"quat_integrate needs a finite dt [s] and body rate [rad/s]; got dt={dt!r}")
    phi = w * dt
    th2 = dot3(phi, phi)
    a, b = _jacobian_coefficients(th2)
    pv = cross3(phi, v)
    Jv = v + a * pv + b * cross3(phi, pv)
    p_new = positions + dt * matvec3(R, Jv)
    if planar is not None:
        p_new[2] = np.where(planar, positions[2], p_new[2])
    # quat_integrate: q ∘ [cos(θ/2), (dt/2) sinc(θ/2π) ω], renormalised
    ww = w * w
    theta = np.sqrt((ww[0] + ww[1]) + ww[2]) * dt
    half = 0.5 * theta
    k = 0.5 * dt * sinc(half / np.pi)
    dq = np.concatenate([np.cos(half)[None], k * w])
    t = quaternions[_QM_P] * dq[_QM_Q]
    t *= _QM_SIGN.reshape((4, 4) + (1,) * (w.ndim - 1))
    out = ((t[:, 0] + t[:, 1]) + t[:, 2]) + t[:, 3]
    o2 = out * out
    return p_new, out / np.sqrt(((o2[0] + o2[1]) + o2[2]) + o2[3])
