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
from functools import lru_cache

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


_E3 = np.array([0.0, 0.0, 1.0])


def _rz(b: float) -> np.ndarray:
    c, s = math.cos(b), math.sin(b)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rx(a: float) -> np.ndarray:
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _thrust_direction(b: float, cb: float, sb: float, a: float) -> tuple[float, float, float]:
    """``z = Rz(β) Rx(α) e3`` [-], with ``cb, sb = cos β, sin β``.

    Closed form ``(sin β sin α, cos β (-sin α), cos α)``: each entry of the matrix product
    is one of these products plus exact zeros, so it has the same bits whenever it is not
    zero. A zero entry (``α = ±0``, ``β`` a multiple of π, an underflow) or a NaN takes the
    matrix product, whose signed zeros depend on how the sums are taken.
    """
    sa, ca = math.sin(a), math.cos(a)
    zx, zy = sb * sa, cb * -sa
    if zx != 0.0 and zy != 0.0 and zx == zx and ca != 0.0:
        return zx, zy, ca
    zx, zy, zz = (_rz(b) @ _rx(a) @ _E3).tolist()
    return zx, zy, zz


def _columns(z, P, sigma, params: TiltingParams) -> np.ndarray:
    """Columns ``[(k_t/m) z_i; J_B^-1 (k_t p_i × z_i - σ_i k_m z_i)]``, shape (6, n).

    ``z`` and ``P`` are n thrust directions [-] and positions [m] (arrays (n, 3) or lists of
    3-sequences); element by element the operations of ``np.cross`` and of the vector
    expression, in the same order (same bits), on Python floats.
    """
    return _columns_of(z, P, [s * params.k_m for s in sigma], _scalars(params))


def _columns_of(z, P, sig_km, consts: tuple) -> np.ndarray:
    kt, kt_m, j0, j1, j2 = consts
    r0, r1, r2, r3, r4, r5 = [], [], [], [], [], []
    for (zx, zy, zz), (px, py, pz), ks in zip(z, P, sig_km):
        r0.append(kt_m * zx)
        r1.append(kt_m * zy)
        r2.append(kt_m * zz)
        r3.append(j0 * (kt * (py * zz - pz * zy) - ks * zx))
        r4.append(j1 * (kt * (pz * zx - px * zz) - ks * zy))
        r5.append(j2 * (kt * (px * zy - py * zx) - ks * zz))
    return np.array([r0, r1, r2, r3, r4, r5])


def _scalars(params: TiltingParams) -> tuple[float, float, float, float, float]:
    """``(k_t, k_t/m_b, 1/J_x, 1/J_y, 1/J_z)`` as Python floats."""
    jx, jy, jz = (float(j) for j in params.J_B)
    return (params.k_t, params.k_t / params.m_b, 1.0 / jx, 1.0 / jy, 1.0 / jz)


@lru_cache(maxsize=16)
def _quad_constants(params: TiltingParams) -> tuple:
    """What ``F(α)`` needs of ``params`` apart from ``α``: ``(β, cos β, sin β)`` per rotor,
    the positions [m] and ``σ_i k_m`` as Python floats, and :func:`_scalars`."""
    rot = tuple((float(b), math.cos(b), math.sin(b)) for b in params.beta)
    P = tuple(tuple(row) for row in params.P.tolist())
    sig_km = tuple(s * params.k_m for s in params.sigma)
    return rot, P, sig_km, _scalars(params)


def _quad_matrix(alpha, consts: tuple) -> np.ndarray:
    """``F(α)`` (6, 4) from four tilts [rad] (any sequence) and :func:`_quad_constants`."""
    rot, P, sig_km, scal = consts
    z = [_thrust_direction(b, cb, sb, a) for (b, cb, sb), a in zip(rot, alpha)]
    return _columns_of(z, P, sig_km, scal)


def allocation_matrix(alpha, params: TiltingParams) -> np.ndarray:
    """``F(α)`` of (4.24), shape (6, 4): maps ``w²`` [rad²/s²] to ``[v̇; ω̇]``.

    Parameters
    ----------
    alpha : array_like (4,)
        Tilt angles [rad], finite.
    params : TiltingParams
        The airframe (positions, ``β``, ``σ``, ``k_t``, ``k_m``, ``m_b``, ``J_B``).

    Returns
    -------
    numpy.ndarray (6, 4)
        C-contiguous float64.
    """
    alpha = np.asarray(alpha, dtype=float).reshape(-1)
    if alpha.shape != (4,):
        raise InvalidInputError(f"alpha must have 4 entries, got {alpha.shape}")
    if not np.all(np.isfinite(alpha)):
        raise InvalidInputError(f"alpha must be finite tilt angles [rad], got {alpha}")
    return _quad_matrix(alpha.tolist(), _quad_constants(params))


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
    consts = _quad_constants(params)
    last: list = [b"", None]  # F at the last tilts (keyed by their bytes: ±0 differ)

    def cons(z):
        key = z[:4].tobytes()
        if key != last[0]:  # half of a finite-difference Jacobian moves only w̄
            last[0], last[1] = key, _quad_matrix(z[:4].tolist(), consts)
        return scale * (last[1] @ (wm2 * z[4:]) - target)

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
        z.append(_rz(b) @ _rx(gamma * (-1) ** k) @ _E3)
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
