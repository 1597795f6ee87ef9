"""Actuation analysis of §4.2.1: the tilting quadrotor against fixed-tilt hexarotors.

Tilting quadrotor: ``[v̇; ω̇] = F(α) ū`` with ``ū = w²`` and (4.24)::

    F(α)[:, i] = [ (k_t/m) ^B R_i e3 ;  J_B^-1 (k_t p_i × ^B R_i e3 - σ_i k_m ^B R_i e3) ]

(``v̇`` here is the body-frame specific force: gravity is added by the caller through the
demanded ``a_t``). ``rank F(α) = 4`` for every ``α``; but the image moves with ``α``: the
8-column matrix ``[F(α), ∂(F(α)ū)/∂α]`` has rank 6 away from singular points.

Minimum-effort tilt problem (4.26): ``min ‖w̄‖²`` over ``α ∈ [-α_max, α_max]⁴`` and
``w̄ = w²/w_max² ∈ [w̄_min, 1]⁴`` subject to ``F(α) w_max² w̄ = [a_t; a_r]``, solved with SLSQP
from several starting tilts.

Fixed-tilt hexarotor (the "tilted multicopter" of the text): six rotors at 60° spacing on
arms of the same length as the quadrotor's, alternately tilted by ``±γ`` about their arms,
alternating spin directions, same ``k_t``, ``k_m``, mass and inertia. Its ``F`` is 6x6.

Indices compared (all from the same physical constants):

``sigma_min``
    smallest singular value of ``F w_max²`` (agility: 0 means under-actuated),
``hover_thrust_ratio``
    total thrust / weight needed to hover level (1 is perfect efficiency),
``tilted_hover_thrust_ratio``
    the same for hovering with the body rolled by ``φ`` (20° by default),
``max_lateral_accel``
    the largest horizontal acceleration [m/s²] at level attitude and constant altitude.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy.optimize import linprog, minimize

from hmas.errors import InvalidInputError
from hmas.models.tilting.params import TiltingParams

__all__ = [
    "allocation_matrix",
    "allocation_rank",
    "extended_rank",
    "min_effort_tilt",
    "MinEffortResult",
    "hexarotor_allocation",
    "actuation_indices",
    "compare_platforms",
]


def _rz(b: float) -> np.ndarray:
    c, s = math.cos(b), math.sin(b)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _columns(z: np.ndarray, P: np.ndarray, sigma, params: TiltingParams) -> np.ndarray:
    JBinv = 1.0 / np.asarray(params.J_B)
    F = np.zeros((6, z.shape[0]))
    for i in range(z.shape[0]):
        F[0:3, i] = params.k_t / params.m_b * z[i]
        F[3:6, i] = JBinv * (params.k_t * np.cross(P[i], z[i]) - sigma[i] * params.k_m * z[i])
    return F


def allocation_matrix(alpha, params: TiltingParams) -> np.ndarray:
    """``F(α)`` of (4.24), shape (6, 4): maps ``w²`` [rad²/s²] to ``[v̇; ω̇]``."""
    alpha = np.asarray(alpha, dtype=float).reshape(-1)
    if alpha.shape != (4,):
        raise InvalidInputError(f"alpha must have 4 entries, got {alpha.shape}")
    z = np.stack([_rz(params.beta[i]) @ _rx(alpha[i]) @ np.array([0.0, 0.0, 1.0])
                  for i in range(4)])
    return _columns(z, params.P, params.sigma, params)


def allocation_rank(alpha, params: TiltingParams, tol: float = 1e-9) -> int:
    """Rank of ``F(α)`` (relative tolerance on the singular values)."""
    s = np.linalg.svd(allocation_matrix(alpha, params) * params.w_max**2, compute_uv=False)
    return int(np.sum(s > tol * s[0]))


def extended_rank(alpha, u_sq, params: TiltingParams, tol: float = 1e-9) -> int:
    """Rank of ``[F(α), ∂(F(α) ū)/∂α]`` (6x8): what tilting *and* spinning can change."""
    alpha = np.asarray(alpha, dtype=float)
    u_sq = np.asarray(u_sq, dtype=float)
    F = allocation_matrix(alpha, params)
    h = 1e-6
    D = np.zeros((6, 4))
    for i in range(4):
        e = np.zeros(4)
        e[i] = h
        D[:, i] = (allocation_matrix(alpha + e, params) - allocation_matrix(alpha - e, params)) \
            @ u_sq / (2 * h)
    M = np.hstack([F * params.w_max**2, D])
    s = np.linalg.svd(M, compute_uv=False)
    return int(np.sum(s > tol * s[0]))


@dataclass
class MinEffortResult:
    """Solution of (4.26): tilt angles [rad], normalised squared rates, effort, feasibility."""

    alpha: np.ndarray
    wbar: np.ndarray
    effort: float  # ‖w̄‖²
    thrust_ratio: float  # Σ thrust / (m g)
    feasible: bool
    residual: float


def min_effort_tilt(a_t, a_r, params: TiltingParams, starts: int = 6,
                    seed: int = 0) -> MinEffortResult:
    """Solve (4.26) numerically (SLSQP, ``starts`` initial tilts, the first at ``α = 0``).

    Parameters
    ----------
    a_t : array (3,)
        Demanded body-frame specific force [m/s²] (hover: ``[0, 0, g]``).
    a_r : array (3,)
        Demanded body angular acceleration [rad/s²].
    """
    target = np.concatenate([np.asarray(a_t, float), np.asarray(a_r, float)])
    wm2 = params.w_max**2
    scale = np.array([1.0, 1.0, 1.0, 0.1, 0.1, 0.1])
    rng = np.random.default_rng(seed)

    def cons(z):
        return scale * (allocation_matrix(z[:4], params) @ (wm2 * z[4:]) - target)

    bounds = [(-params.alpha_max, params.alpha_max)] * 4 + [(params.wbar_min, 1.0)] * 4
    best = None
    for k in range(starts):
        a0 = np.zeros(4) if k == 0 else rng.uniform(-0.5, 0.5, 4) * params.alpha_max
        z0 = np.concatenate([a0, np.full(4, params.wbar_hover)])
        r = minimize(lambda z: float(z[4:] @ z[4:]), z0, jac=lambda z: np.r_[np.zeros(4),
                     2 * z[4:]], bounds=bounds, constraints=[{"type": "eq", "fun": cons}],
                     method="SLSQP", options={"maxiter": 300, "ftol": 1e-12})
        res = float(np.linalg.norm(cons(r.x)))
        ok = res < 1e-5
        if best is None or (ok and (not best[1] or r.fun < best[0].fun)):
            best = (r, ok, res)
    r, ok, res = best
    wbar = r.x[4:]
    return MinEffortResult(alpha=r.x[:4], wbar=wbar, effort=float(wbar @ wbar),
                           thrust_ratio=float(params.k_t * wm2 * wbar.sum()
                                              / (params.m_b * params.g)),
                           feasible=bool(ok), residual=res)


def hexarotor_allocation(gamma: float, params: TiltingParams) -> np.ndarray:
    """``F`` (6x6) of a hexarotor with fixed tilts ``±γ`` [rad] about its arms (see module
    docstring), arm length ``|p_1|`` of ``params``, alternating spin directions."""
    L = float(np.linalg.norm(params.P[0]))
    z, P, sig = [], [], []
    for k in range(6):
        b = k * math.pi / 3
        P.append(L * np.array([math.cos(b), math.sin(b), 0.0]))
        z.append(_rz(b) @ _rx(gamma * (-1) ** k) @ np.array([0.0, 0.0, 1.0]))
        sig.append((-1) ** k)
    return _columns(np.stack(z), np.stack(P), sig, params)


def _fixed_indices(F: np.ndarray, params: TiltingParams, phi: float) -> dict:
    wm2 = params.w_max**2
    g = params.g
    n = F.shape[1]
    lb, ub = params.wbar_min, 1.0
    s = np.linalg.svd(F * wm2, compute_uv=False)

    def effort(a_t):
        target = np.r_[a_t, np.zeros(3)]
        # min Σ w̄ (total thrust) s.t. F w̄ = target, bounds (LP); square F -> unique anyway
        r = linprog(np.ones(n), A_eq=F * wm2, b_eq=target, bounds=[(lb, ub)] * n,
                    method="highs")
        if not r.success:
            return None
        return float(params.k_t * wm2 * r.x.sum() / (params.m_b * g))

    hov = effort(np.array([0.0, 0.0, g]))
    tilt = effort(g * np.array([0.0, math.sin(phi), math.cos(phi)]))
    # max lateral accel: variables [w̄ (n), a]; maximise a
    A = np.hstack([F * wm2, -np.array([[1.0], [0.0], [0.0], [0.0], [0.0], [0.0]])])
    r = linprog(np.r_[np.zeros(n), -1.0], A_eq=A, b_eq=np.r_[0.0, 0.0, g, 0.0, 0.0, 0.0],
                bounds=[(lb, ub)] * n + [(0, None)], method="highs")
    lat = float(r.x[-1]) if r.success else 0.0
    return {"sigma_min": float(s[-1]) if F.shape[1] >= 6 else 0.0, "rank": int(
        np.sum(s > 1e-9 * s[0])), "hover_thrust_ratio": hov,
        "tilted_hover_thrust_ratio": tilt, "max_lateral_accel": lat}


def actuation_indices(params: TiltingParams, phi: float = math.pi / 9) -> dict:
    """Indices of the tilting quadrotor (optimal tilts from (4.26) where relevant).

    ``sigma_min`` is 0 (rank 4 < 6 at every fixed tilt); ``sigma_4`` is the smallest non-zero
    singular value of ``F(0) w_max²``."""
    g = params.g
    hov = min_effort_tilt([0.0, 0.0, g], [0.0, 0.0, 0.0], params)
    tilt = min_effort_tilt(g * np.array([0.0, math.sin(phi), math.cos(phi)]), np.zeros(3),
                           params)
    # max lateral acceleration at level attitude by bisection on feasibility of (4.26)
    lo, hi = 0.0, 3.0 * g
    for _ in range(12):
        mid = 0.5 * (lo + hi)
        if min_effort_tilt([mid, 0.0, g], np.zeros(3), params, starts=3).feasible:
            lo = mid
        else:
            hi = mid
    F0 = allocation_matrix(np.zeros(4), params)
    s = np.linalg.svd(F0 * params.w_max**2, compute_uv=False)
    return {
        "rank": allocation_rank(np.zeros(4), params),
        "rank_tilted": allocation_rank(np.array([0.3, -0.2, 0.5, 0.1]), params),
        "extended_rank": extended_rank(np.zeros(4), np.full(4, params.w_hover**2), params),
        "sigma_min": 0.0, "sigma_4": float(s[3]),
        "hover_thrust_ratio": hov.thrust_ratio if hov.feasible else None,
        "hover_effort": hov.effort, "hover_alpha": hov.alpha.tolist(),
        "tilted_hover_thrust_ratio": tilt.thrust_ratio if tilt.feasible else None,
        "tilted_hover_effort": tilt.effort, "tilted_hover_alpha": tilt.alpha.tolist(),
        "max_lateral_accel": lo,
    }


def compare_platforms(params: TiltingParams, gammas_deg=(0.0, 10.0, 20.0, 30.0, 40.0),
                      phi: float = math.pi / 9) -> dict:
    """Indices of the tilting quadrotor and of fixed-tilt hexarotors with tilts ``γ``."""
    out = {"tilting_quad": actuation_indices(params, phi), "phi_deg": math.degrees(phi),
           "hexarotor": {}}
    for gd in gammas_deg:
        out["hexarotor"][f"{gd:g}"] = _fixed_indices(
            hexarotor_allocation(math.radians(gd), params), params, phi)
    return out
