"""Accurate multibody model of the tilting quadrotor, thesis (4.1)-(4.21).

State ``x`` (25,) and input ``u`` (8,)::

    x = [p (3), q (4), v (3), ω_B (3), α (4), α̇ (4), w (4)]
    u = [τ_x (4), τ_z (4)]

``p`` CoM position in the world frame [m] (z up), ``q`` body-to-world unit quaternion
(scalar first), ``v = ṗ`` [m/s] in the world frame, ``ω_B`` body angular rate in the body
frame [rad/s], ``α`` tilt angles [rad] about the motor ``x_i`` axes (along the arms),
``w`` signed spin rates [rad/s] (``w > 0`` counter-clockwise), ``τ_x`` servo (tilting)
torques and ``τ_z`` spin-motor torques [N m], both in the motor frames ``F_i``.

Motor frame ``F_i``: ``^B R_i = R_Z(β_i) R_X(α_i)`` (4.1); it tilts with ``α_i`` but does not
spin. The rotor's angular rate in ``F_i`` is ``ω_i = ^B R_i^T ω_B + [α̇_i, 0, w_i]`` (4.2).
Each rotor obeys Euler's equation in ``F_i`` with joint torque ``τ_i = [τ_x, τ_y, τ_z]``
(``τ_y`` the reaction of the revolute joint), drag ``τ_ext = [0, 0, -k_m w|w|]`` (4.6) and
thrust ``T_i = [0, 0, σ_i k_t w|w|]`` (4.9); the body obeys (4.7) with the thrust moment
(4.8). The four reaction torques solve the 4x4 system ``A τ_y = b`` of (4.17)-(4.21) that
enforces the joint constraint (4.12) (zero relative angular acceleration about ``y_i``).

Variants (docs/errata.md#rotor-model-conservation, on (4.13)-(4.16)):

``"physical"`` (default)
    frame-rate term ``^B Ṙ_i^T ω_B = -[α̇_i e1]_x ^B R_i^T ω_B`` and gyroscopic term
    ``ω_Fi × (J_i ω_i)`` with ``ω_Fi = ^B R_i^T ω_B + [α̇_i, 0, 0]`` (the frame in which
    ``J_i`` is constant). A torque-free, drag-free vehicle conserves angular momentum and
    kinetic energy.
``"thesis"``
    the terms as printed in §4.3.2 and coded by the authors: ``^B R_i [α̇_i e1]_x ω_B`` and
    ``ω_i × J_i ω_i``. Used to compare with the published Tables 4.4-4.5.

The symbolic right-hand side is built in CasADi SX (:func:`accurate_rhs_sx`);
:func:`accurate_dynamics` evaluates a cached compiled-graph Function on numpy arrays, and
:func:`accurate_dynamics_reference` is an independent numpy implementation that solves the
whole 15x15 linear system (ω̇_B, α̈, ẇ, τ_y) at once (used by the tests).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.geometry import quat_to_rotation
from hmas.models.tilting._sym import (
    cross_sx,
    quat_M_sx,
    quat_to_rot_sx,
    require_casadi,
    rot_x_sx,
    rot_z,
)
from hmas.models.tilting.params import TiltingParams

__all__ = [
    "NX_ACCURATE",
    "NU_ACCURATE",
    "VARIANTS",
    "STATE_LABELS",
    "accurate_rhs_sx",
    "accurate_function",
    "accurate_dynamics",
    "accurate_internals",
    "accurate_dynamics_reference",
    "angular_momentum",
    "kinetic_energy",
]

NX_ACCURATE = 25
"""State size of the accurate multibody model."""
NU_ACCURATE = 8
"""Input size of the accurate model: four rotor-speed and four tilt-angle references."""
VARIANTS = ("physical", "thesis")
"""Accurate-model variants: ``physical`` (energy-consistent rotor terms, the default)
and ``thesis`` (the rotor terms as printed)."""
STATE_LABELS = (
    [f"p_{c}" for c in "xyz"] + [f"q_{c}" for c in "wxyz"] + [f"v_{c}" for c in "xyz"]
    + [f"omega_{c}" for c in "xyz"] + [f"alpha_{i}" for i in range(1, 5)]
    + [f"alpha_dot_{i}" for i in range(1, 5)] + [f"w_{i}" for i in range(1, 5)]
)
"""Names of the NX_ACCURATE accurate-model states, in order."""

_E1 = np.array([1.0, 0.0, 0.0])
_E2 = np.array([0.0, 1.0, 0.0])
_E3 = np.array([0.0, 0.0, 1.0])


def _check_variant(variant: str) -> None:
    if variant not in VARIANTS:
        raise InvalidConfigError(
            f"unknown accurate-model variant {variant!r}; accepted: {', '.join(VARIANTS)}"
        )


def accurate_rhs_sx(x, u, params: TiltingParams, variant: str = "physical"):
    """Symbolic ``ẋ = f_a(x, u)`` and internals.

    Parameters
    ----------
    x : casadi.SX, shape (25,)
    u : casadi.SX, shape (8,)
    params : TiltingParams
    variant : {"physical", "thesis"}

    Returns
    -------
    xdot : casadi.SX (25,)
    internals : dict of casadi.SX
        ``tau_y`` (4,) reaction torques, ``omega_B_dot`` (3,), ``omega_rotor_dot`` (3, 4)
        rotor angular accelerations in ``F_i`` from the rotor equations,
        ``constraint_rate`` (4,) the y-rate terms ``e2^T(^B R_i^T ω̇_B + frame term)``.
    """
    ca = require_casadi()
    _check_variant(variant)
    q = x[3:7]
    v = x[7:10]
    wB = x[10:13]
    al = x[13:17]
    ald = x[17:21]
    w = x[21:25]
    tau_x = u[0:4]
    tau_z = u[4:8]
    JB = params.J_B_mat
    JBinv = np.diag(1.0 / np.asarray(params.J_B))
    Jx, Jy, Jz = params.J_r
    Jr = params.J_r_mat
    P = params.P

    Rs, rs, gs, tk, text = [], [], [], [], []
    f_B = ca.SX.zeros(3)
    tau_B = ca.SX.zeros(3)
    for i in range(4):
        Ri = ca.mtimes(ca.DM(rot_z(params.beta[i])), rot_x_sx(al[i]))
        Rs.append(Ri)
        wrel = ca.mtimes(Ri.T, wB)
        omega_F = wrel + ca.vertcat(ald[i], 0, 0)
        omega_i = omega_F + ca.vertcat(0, 0, w[i])
        ww = w[i] * ca.fabs(w[i])
        if variant == "physical":
            r_i = -cross_sx(ca.vertcat(ald[i], 0, 0), wrel)
            g_i = cross_sx(omega_F, ca.mtimes(ca.DM(Jr), omega_i))
        else:
            r_i = ca.mtimes(Ri, cross_sx(ca.vertcat(ald[i], 0, 0), wB))
            g_i = cross_sx(omega_i, ca.mtimes(ca.DM(Jr), omega_i))
        rs.append(r_i)
        gs.append(g_i)
        T_i = ca.vertcat(0, 0, params.sigma[i] * params.k_t * ww)
        f_i = ca.mtimes(Ri, T_i)
        f_B += f_i
        tau_B += cross_sx(ca.DM(P[i]), f_i)
        tk.append(ca.vertcat(tau_x[i], 0, tau_z[i]))
        text.append(ca.vertcat(0, 0, -params.k_m * ww))

    gyro_B = cross_sx(wB, ca.mtimes(ca.DM(JB), wB))
    known = tau_B - gyro_B
    for i in range(4):
        known -= ca.mtimes(Rs[i], tk[i])
    a0 = ca.mtimes(ca.DM(JBinv), known)
    ny = [ca.mtimes(Rs[i], ca.DM(_E2)) for i in range(4)]  # y_i axes in the body frame
    A = ca.SX.eye(4)
    rhs = ca.SX.zeros(4)
    for i in range(4):
        for j in range(4):
            A[i, j] += Jy * ca.dot(ny[i], ca.mtimes(ca.DM(JBinv), ny[j]))
        rhs[i] = Jy * ca.dot(ny[i], a0) + Jy * rs[i][1] + gs[i][1]
    tau_y = ca.solve(A, rhs)
    wBdot = a0
    for j in range(4):
        wBdot -= ca.mtimes(ca.DM(JBinv), ny[j]) * tau_y[j]

    ald_dot, w_dot, rot_acc, cons = [], [], [], []
    for i in range(4):
        base = ca.mtimes(Rs[i].T, wBdot) + rs[i]  # ^B R_i^T ω̇_B + frame term
        tau_full = tk[i] + ca.vertcat(0, tau_y[i], 0)
        omega_i_dot = (tau_full + text[i] - gs[i]) / ca.DM([Jx, Jy, Jz])
        rot_acc.append(omega_i_dot)
        cons.append(base[1])
        ald_dot.append(omega_i_dot[0] - base[0])
        w_dot.append(omega_i_dot[2] - base[2])

    R = quat_to_rot_sx(q)
    vdot = ca.mtimes(R, f_B) / params.m_b - ca.DM([0, 0, params.g])
    qdot = 0.5 * ca.mtimes(quat_M_sx(q), wB)
    xdot = ca.vertcat(v, qdot, vdot, wBdot, ald, ca.vertcat(*ald_dot), ca.vertcat(*w_dot))
    internals = {
        "tau_y": tau_y,
        "omega_B_dot": wBdot,
        "omega_rotor_dot": ca.horzcat(*rot_acc),
        "constraint_rate": ca.vertcat(*cons),
    }
    return xdot, internals


@lru_cache(maxsize=64)
def accurate_function(params: TiltingParams, variant: str = "physical"):
    """Cached ``casadi.Function('f_a', [x, u], [xdot, tau_y, ω̇_B, ω̇_rotors, cons])``."""
    ca = require_casadi()
    x = ca.SX.sym("x", NX_ACCURATE)
    u = ca.SX.sym("u", NU_ACCURATE)
    xdot, it = accurate_rhs_sx(x, u, params, variant)
    return ca.Function(
        "f_accurate", [x, u],
        [xdot, it["tau_y"], it["omega_B_dot"], it["omega_rotor_dot"], it["constraint_rate"]],
        ["x", "u"], ["xdot", "tau_y", "omega_B_dot", "omega_rotor_dot", "constraint_rate"],
    )


def _as_xu(x, u) -> tuple[np.ndarray, np.ndarray]:
    x = np.asarray(x, dtype=float).reshape(-1)
    u = np.asarray(u, dtype=float).reshape(-1)
    if x.shape != (NX_ACCURATE,) or u.shape != (NU_ACCURATE,):
        raise InvalidInputError(
            f"accurate model needs x of length 25 and u of length 8, got {x.shape}, {u.shape}"
        )
    return x, u


def accurate_dynamics(x, u, params: TiltingParams, variant: str = "physical") -> np.ndarray:
    """``ẋ = f_a(x, u, params)`` of the accurate model, shape (25,) (see module docstring)."""
    x, u = _as_xu(x, u)
    return np.asarray(accurate_function(params, variant)(x, u)[0]).reshape(-1)


def accurate_internals(x, u, params: TiltingParams, variant: str = "physical") -> dict:
    """Reaction torques ``tau_y`` (4,), ``omega_B_dot`` (3,), ``omega_rotor_dot`` (3, 4) and
    ``constraint_rate`` (4,) at ``(x, u)`` (numpy)."""
    x, u = _as_xu(x, u)
    out = accurate_function(params, variant)(x, u)
    return {
        "xdot": np.asarray(out[0]).reshape(-1),
        "tau_y": np.asarray(out[1]).reshape(-1),
        "omega_B_dot": np.asarray(out[2]).reshape(-1),
        "omega_rotor_dot": np.asarray(out[3]),
        "constraint_rate": np.asarray(out[4]).reshape(-1),
    }


def _skew(a: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])


def _rot_x(a: float) -> np.ndarray:
    c, s = np.cos(a), np.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def accurate_dynamics_reference(x, u, params: TiltingParams,
                                variant: str = "physical") -> tuple[np.ndarray, np.ndarray]:
    """Independent numpy implementation: one 15x15 solve for ``[ω̇_B, α̈, ẇ, τ_y]``.

    Returns
    -------
    xdot : ndarray (25,)
    tau_y : ndarray (4,)
    """
    _check_variant(variant)
    x, u = _as_xu(x, u)
    q, v, wB = x[3:7], x[7:10], x[10:13]
    al, ald, w = x[13:17], x[17:21], x[21:25]
    JB = params.J_B_mat
    Jr = params.J_r_mat
    M = np.zeros((15, 15))
    rhs = np.zeros(15)
    M[0:3, 0:3] = JB
    rhs[0:3] = -np.cross(wB, JB @ wB)
    f_B = np.zeros(3)
    for i in range(4):
        Ri = rot_z(params.beta[i]) @ _rot_x(al[i])
        wrel = Ri.T @ wB
        omega_F = wrel + np.array([ald[i], 0.0, 0.0])
        omega_i = omega_F + np.array([0.0, 0.0, w[i]])
        if variant == "physical":
            r_i = -np.cross(np.array([ald[i], 0.0, 0.0]), wrel)
            g_i = np.cross(omega_F, Jr @ omega_i)
        else:
            r_i = Ri @ np.cross(np.array([ald[i], 0.0, 0.0]), wB)
            g_i = np.cross(omega_i, Jr @ omega_i)
        ww = w[i] * abs(w[i])
        T_i = np.array([0.0, 0.0, params.sigma[i] * params.k_t * ww])
        f_B += Ri @ T_i
        tk = np.array([u[i], 0.0, u[4 + i]])
        text = np.array([0.0, 0.0, -params.k_m * ww])
        # body: J_B ω̇ + Σ R_i e2 τ_y,i = τ_B - ω×Jω - Σ R_i τk_i
        rhs[0:3] += np.cross(params.P[i], Ri @ T_i) - Ri @ tk
        M[0:3, 11 + i] = Ri @ _E2
        # rotor i: J_r (R_i^T ω̇_B + [α̈, 0, ẇ]) - e2 τ_y = τk + τext - J_r r_i - g_i
        rows = slice(3 + 3 * i, 6 + 3 * i)
        M[rows, 0:3] = Jr @ Ri.T
        M[3 + 3 * i, 3 + i] = Jr[0, 0]
        M[5 + 3 * i, 7 + i] = Jr[2, 2]
        M[4 + 3 * i, 11 + i] = -1.0
        rhs[rows] = tk + text - Jr @ r_i - g_i
    z = np.linalg.solve(M, rhs)
    R = quat_to_rotation(q)
    xdot = np.concatenate([
        v, 0.5 * np.array([[-q[1], -q[2], -q[3]], [q[0], -q[3], q[2]],
                           [q[3], q[0], -q[1]], [-q[2], q[1], q[0]]]) @ wB,
        R @ f_B / params.m_b - np.array([0.0, 0.0, params.g]), z[0:3], ald, z[3:7], z[7:11],
    ])
    return xdot, z[11:15]


def angular_momentum(x, params: TiltingParams) -> np.ndarray:
    """Total angular momentum about the CoM in the world frame [N m s], shape (3,):
    ``R(q) (J_B ω_B + Σ ^B R_i J_i ω_i)`` (rotor translational inertia is in ``J_B``)."""
    x = np.asarray(x, dtype=float)
    q, wB, al, ald, w = x[3:7], x[10:13], x[13:17], x[17:21], x[21:25]
    H = params.J_B_mat @ wB
    for i in range(4):
        Ri = rot_z(params.beta[i]) @ _rot_x(al[i])
        omega_i = Ri.T @ wB + np.array([ald[i], 0.0, w[i]])
        H = H + Ri @ (params.J_r_mat @ omega_i)
    return quat_to_rotation(q / np.linalg.norm(q)) @ H


def kinetic_energy(x, params: TiltingParams, translational: bool = True) -> float:
    """Rotational kinetic energy of body and rotors, plus ``½ m |v|²`` when
    ``translational`` [J]."""
    x = np.asarray(x, dtype=float)
    v, wB, al, ald, w = x[7:10], x[10:13], x[13:17], x[17:21], x[21:25]
    E = 0.5 * wB @ params.J_B_mat @ wB
    if translational:
        E += 0.5 * params.m_b * v @ v
    for i in range(4):
        Ri = rot_z(params.beta[i]) @ _rot_x(al[i])
        omega_i = Ri.T @ wB + np.array([ald[i], 0.0, w[i]])
        E += 0.5 * omega_i @ params.J_r_mat @ omega_i
    return float(E)
