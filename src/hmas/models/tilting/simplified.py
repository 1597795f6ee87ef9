"""Simplified tilting-quadrotor models: (4.23) and the NMPC model (4.29)-(4.30).

Simplified model (4.23), state ``x_s`` (17,) and input ``u_s`` (8,)::

    x_s = [p (3), q (4), v (3), ω_B (3), α (4)]      u_s = [α̇ (4), w (4)]

Rotor and servo dynamics are replaced by their references (perfect, instantaneous low-level
tracking) and the rotor inertia is dropped. The thesis also drops ``ω_B × J_B ω_B``
("neglecting the second order term", as in the authors' code); ``gyro=True`` keeps it (the
accurate model's limit of vanishing rotor inertia, used by the tests).

NMPC model (4.29)-(4.30), state (21,) and input (8,)::

    x_mpc = [p (3), q (4), v (3), ω_B (3), α (4), w̄ (4)]   u_mpc = [w̄̇ (4), α̇ (4)]

with the normalised squared spin rates ``w̄_i = w_i² / w_max²`` of the authors' code (the
text divides by ``w_max`` only; docs/errata.md#nmpc-rotor-state-and-input-order), so the
thrust is ``k_t w_max² w̄_i`` along
``z_i`` and the drag torque on the body ``-σ_i k_m w_max² w̄_i`` along ``z_i``. The input
order ``(w̄̇, α̇)`` follows the authors' code and the weight order of §4.4.2 (the text lists
``(α̇_r, w̄̇_r)``; either order works, docs/errata.md#nmpc-rotor-state-and-input-order).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from hmas.errors import InvalidInputError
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
    "NX_SIMPLIFIED",
    "NX_MPC",
    "NU_MPC",
    "MPC_STATE_LABELS",
    "MPC_INPUT_LABELS",
    "wrench_sx",
    "simplified_rhs_sx",
    "simplified_dynamics",
    "nmpc_rhs_sx",
    "nmpc_dynamics",
]

NX_SIMPLIFIED = 17
"""State size of the simplified model (4.23): p, q, v, ω_B, α."""
NX_MPC = 21
"""State size of the NMPC model (4.29): the simplified state plus the four w̄."""
NU_MPC = 8
"""Input size of the NMPC model: the rates of the four w̄ and of the four tilt angles."""
MPC_STATE_LABELS = (
    [f"p_{c}" for c in "xyz"] + [f"q_{c}" for c in "wxyz"] + [f"v_{c}" for c in "xyz"]
    + [f"omega_{c}" for c in "xyz"] + [f"alpha_{i}" for i in range(1, 5)]
    + [f"wbar_{i}" for i in range(1, 5)]
)
"""Names of the NX_MPC states in order (units: m, -, m/s, rad/s, rad, - for w̄)."""
MPC_INPUT_LABELS = [f"wbar_dot_{i}" for i in range(1, 5)] + [f"alpha_dot_{i}" for i in
                                                              range(1, 5)]
"""Names of the NU_MPC NMPC inputs, in order."""


def wrench_sx(alpha, u_sq, params: TiltingParams):
    """Body-frame force ``Σ ^B R_i T_i`` [N] and torque ``τ_B + Σ ^B R_i τ_ext,i`` [N m] for
    tilt angles ``alpha`` (4,) and squared spin rates ``u_sq = w²`` (4,) [rad²/s²]."""
    ca = require_casadi()
    f = ca.SX.zeros(3) if isinstance(alpha, ca.SX) or isinstance(u_sq, ca.SX) else ca.MX.zeros(3)
    t = f * 0
    for i in range(4):
        Ri = ca.mtimes(ca.DM(rot_z(params.beta[i])), rot_x_sx(alpha[i]))
        zi = Ri[:, 2]
        fi = params.k_t * u_sq[i] * zi
        f = f + fi
        t = t + cross_sx(ca.DM(params.P[i]), fi) - params.sigma[i] * params.k_m * u_sq[i] * zi
    return f, t


def _rigid_body_rates(q, v, wB, f_B, tau, params: TiltingParams, gyro: bool):
    ca = require_casadi()
    R = quat_to_rot_sx(q)
    vdot = ca.mtimes(R, f_B) / params.m_b - ca.DM([0, 0, params.g])
    qdot = 0.5 * ca.mtimes(quat_M_sx(q), wB)
    JB = np.asarray(params.J_B)
    if gyro:
        tau = tau - cross_sx(wB, ca.DM(JB) * wB)
    wdot = tau / ca.DM(JB)
    return v, qdot, vdot, wdot


def simplified_rhs_sx(x, u, params: TiltingParams, gyro: bool = False):
    """Symbolic (4.23): ``x_s`` (17,), ``u_s = [α̇, w]`` (8,) -> ``ẋ_s`` (17,)."""
    ca = require_casadi()
    q, v, wB, al = x[3:7], x[7:10], x[10:13], x[13:17]
    ald, w = u[0:4], u[4:8]
    f_B, tau = wrench_sx(al, w * w, params)
    pd, qd, vd, wd = _rigid_body_rates(q, v, wB, f_B, tau, params, gyro)
    return ca.vertcat(pd, qd, vd, wd, ald)


def nmpc_rhs_sx(x, u, params: TiltingParams, gyro: bool = False):
    """Symbolic NMPC model (4.29)-(4.30): ``x_mpc`` (21,), ``u = [w̄̇, α̇]`` (8,)."""
    ca = require_casadi()
    q, v, wB, al, wbar = x[3:7], x[7:10], x[10:13], x[13:17], x[17:21]
    wbd, ald = u[0:4], u[4:8]
    f_B, tau = wrench_sx(al, wbar * params.w_max**2, params)
    pd, qd, vd, wd = _rigid_body_rates(q, v, wB, f_B, tau, params, gyro)
    return ca.vertcat(pd, qd, vd, wd, ald, wbd)


@lru_cache(maxsize=32)
def _fun(kind: str, params: TiltingParams, gyro: bool):
    ca = require_casadi()
    nx = NX_SIMPLIFIED if kind == "simplified" else NX_MPC
    x = ca.SX.sym("x", nx)
    u = ca.SX.sym("u", 8)
    rhs = simplified_rhs_sx if kind == "simplified" else nmpc_rhs_sx
    return ca.Function(f"f_{kind}", [x, u], [rhs(x, u, params, gyro)])


def simplified_dynamics(x, u, params: TiltingParams, gyro: bool = False) -> np.ndarray:
    """Numeric (4.23), ``x`` (17,), ``u = [α̇, w]`` (8,) -> (17,)."""
    x = np.asarray(x, dtype=float).reshape(-1)
    u = np.asarray(u, dtype=float).reshape(-1)
    if x.shape != (NX_SIMPLIFIED,) or u.shape != (8,):
        raise InvalidInputError(f"simplified model needs x (17,) and u (8,), got {x.shape}, "
                                f"{u.shape}")
    return np.asarray(_fun("simplified", params, gyro)(x, u)).reshape(-1)


def nmpc_dynamics(x, u, params: TiltingParams, gyro: bool = False) -> np.ndarray:
    """Numeric NMPC model, ``x`` (21,), ``u = [w̄̇, α̇]`` (8,) -> (21,)."""
    x = np.asarray(x, dtype=float).reshape(-1)
    u = np.asarray(u, dtype=float).reshape(-1)
    if x.shape != (NX_MPC,) or u.shape != (8,):
        raise InvalidInputError(f"NMPC model needs x (21,) and u (8,), got {x.shape}, {u.shape}")
    return np.asarray(_fun("nmpc", params, gyro)(x, u)).reshape(-1)
