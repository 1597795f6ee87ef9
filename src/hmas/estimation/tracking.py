"""Bearing-only tracking of a moving target by seekers at known positions (beyond thesis §3.3).

The thesis localizes a *static* target. :class:`BearingEKF` tracks a target with the
nearly-constant-velocity model ``x = [p, v]`` (6,) of :func:`hmas.models.target.cv_transition`
/ :func:`hmas.models.target.cv_process_noise` (acceleration noise intensity ``q`` [m²/s³]).

Measurement model. Seeker ``i`` measures the unit bearing ``b̃_i`` (perturbation model "exp"
(3.7), ``Σ_v̄_i = σ_i² I``). With ``E_i`` (3, 2) an orthonormal basis of the tangent plane of the
*predicted* bearing ``f_i(p̂) = (p̂ - p_i)/|p̂ - p_i|``, the measurement used is
``z_i = E_iᵀ b̃_i`` (2,), predicted 0, with Jacobian ``[E_iᵀ / d_i, 0]`` (2, 6) (from (3.12):
``E_iᵀ P(f_i) = E_iᵀ``) and noise ``σ_i² I_2`` (the exp model's tangent noise). The update is
the EKF one written in information form (:meth:`BearingEKF.update`).

Observability. One bearing fixes two of the three position coordinates; a constant-velocity
target seen by a *single* seeker is observable only if the seeker manoeuvres (its own motion
must not be a constant-velocity one). With two or more seekers whose bearings are not parallel
the position is fixed at every sample and the velocity follows from successive fixes: no
manoeuvre is needed. :func:`observable_now` checks the instantaneous condition (at least two
non-parallel bearings).

Consistency. :func:`nees` is the normalised estimation error squared
``(x - x̂)ᵀ P^-1 (x - x̂)``; over ``M`` independent runs its average at one time is
``χ²(6M)/M`` for a consistent filter, inside :func:`nees_band` with probability ``1 - alpha``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hmas.errors import InvalidInputError, MeasurementError
from hmas.estimation.localization import localize
from hmas.models.target import cv_process_noise, cv_transition

__all__ = ["BearingEKF", "TrackUpdate", "nees", "nees_band", "observable_now",
           "matched_maneuver_q"]


def nees(x_true, x_est, P) -> float:
    """``(x - x̂)ᵀ P^-1 (x - x̂)`` for one state (d,) and covariance (d, d)."""
    e = np.asarray(x_true, float) - np.asarray(x_est, float)
    return float(e @ np.linalg.solve(np.asarray(P, float), e))


def nees_band(dof: int, runs: int, alpha: float = 0.05) -> tuple[float, float]:
    """Two-sided ``1 - alpha`` band of the average NEES over ``runs`` independent runs:
    ``[χ²_{α/2}(dof·runs), χ²_{1-α/2}(dof·runs)] / runs``."""
    if runs < 1 or dof < 1 or not 0 < alpha < 1:
        raise InvalidInputError(f"nees_band needs dof >= 1, runs >= 1, 0 < alpha < 1; got "
                                f"{dof}, {runs}, {alpha}")
    from scipy import stats  # imported here: scipy.stats costs ~0.5 s of every hmas start

    k = dof * runs
    return (float(stats.chi2.ppf(alpha / 2, k) / runs),
            float(stats.chi2.ppf(1 - alpha / 2, k) / runs))


def matched_maneuver_q(a_max: float, hold_s: float) -> float:
    """Acceleration noise intensity [m²/s³] of the constant-velocity filter for a target whose
    acceleration is redrawn every ``hold_s`` [s] uniformly in the ball of radius ``a_max``
    [m/s²] (:class:`hmas.models.target.MovingTarget3D` "maneuvering"): ``σ_a² hold_s / 2``
    with ``σ_a² = a_max² / 5`` the per-axis variance of that acceleration.

    ``σ_a² hold_s`` is the white-noise intensity with the same long-run velocity spread; the
    filter's memory (about a second with bearings of 1° from ~15 m) is shorter than a hold,
    over which the acceleration acts as a bias rather than as white noise, and the factor
    1/2 was chosen by NEES calibration (runs with seeds 0-19, 10 s, S_a, a_max = 0.5 m/s²,
    hold_s = 2 s; the run-averaged NEES sat below the band with the full ``σ_a² hold_s`` and
    above it with a fifth of it). The consistency test uses other seeds. For other geometries
    or noise levels check the NEES (the experiment reports it).
    """
    if not (math.isfinite(a_max) and a_max > 0 and math.isfinite(hold_s) and hold_s > 0):
        raise InvalidInputError(f"a_max [m/s²] and hold_s [s] must be finite and > 0, got "
                                f"{a_max!r}, {hold_s!r}")
    return a_max * a_max / 5.0 * hold_s / 2.0


def observable_now(seekers, bearings, used=None, tol: float = 1e-6) -> bool:
    """At least two usable bearings that are not parallel (``|b_i × b_j| > tol``)."""
    b = np.asarray(bearings, float)
    ok = np.all(np.isfinite(b), axis=1) if used is None else np.asarray(used, bool)
    b = b[ok]
    if b.shape[0] < 2:
        return False
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    c = np.linalg.norm(np.cross(b[:, None], b[None]), axis=2)
    return bool(np.max(c) > tol)


@dataclass(frozen=True)
class TrackUpdate:
    """What one :meth:`BearingEKF.update` did: ``used`` (n,) bool, ``nis`` (normalised
    innovation squared), ``dof`` (2 per used bearing)."""

    used: np.ndarray
    nis: float
    dof: int


@dataclass
class BearingEKF:
    """Extended Kalman filter for a nearly-constant-velocity target from bearings.

    Parameters
    ----------
    q : float
        Acceleration noise intensity [m²/s³] of the motion model.
    sigma : float or array_like (n,)
        Bearing noise standard deviation [rad] (``Σ_v̄_i = σ_i² I``).
    x, P : ndarray (6,), (6, 6), optional
        State and covariance; set by :meth:`initialize` (or give them).
    """

    q: float
    sigma: float | np.ndarray
    x: np.ndarray | None = None
    P: np.ndarray | None = None
    updates: int = field(default=0)
    _model: tuple | None = field(default=None, repr=False)
    _s2_cache: tuple | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.q) and self.q >= 0):
            raise InvalidInputError(f"q must be finite and >= 0 [m²/s³], got {self.q!r}")
        s = np.asarray(self.sigma, float)
        if not (np.all(np.isfinite(s)) and np.all(s > 0)):
            raise InvalidInputError(f"sigma must be finite and > 0 [rad], got {self.sigma!r}")

    def initialize(self, seekers, bearings, v_sigma: float, v0=None) -> None:
        """Start from one set of bearings: position from Algorithm 1 with its covariance
        (3.19), velocity ``v0`` (default 0) with covariance ``v_sigma² I`` [m/s].

        Raises
        ------
        MeasurementError
            Fewer than 2 usable bearings.
        """
        p_s = np.asarray(seekers, float)
        b = np.asarray(bearings, float)
        ok = np.all(np.isfinite(b), axis=1)
        if ok.sum() < 2:
            raise MeasurementError(f"tracker initialisation needs 2 usable bearings, got "
                                   f"{int(ok.sum())}")
        s = np.broadcast_to(np.asarray(self.sigma, float), (p_s.shape[0],))
        fix = localize(p_s[ok], b[ok], sigma=s[ok])
        self.x = np.concatenate([fix.estimate, np.zeros(3) if v0 is None
                                 else np.asarray(v0, float)])
        self.P = np.zeros((6, 6))
        self.P[:3, :3] = fix.covariance
        self.P[3:, 3:] = v_sigma**2 * np.eye(3)

    def predict(self, dt: float) -> None:
        """Propagate ``x``, ``P`` over ``dt`` [s] with the constant-velocity model
        (``F``, ``Fᵀ`` and ``Q`` kept for the last ``dt``)."""
        m = self._model
        if m is None or m[0] != dt:
            F = cv_transition(dt)
            m = self._model = (dt, F, cv_process_noise(dt, self.q), F.T.copy())
        self.x = m[1] @ self.x
        self.P = m[1] @ self.P @ m[3] + m[2]

    def _inv_s2(self, n: int) -> np.ndarray:
        """``1 / σ_i²`` (n,), cached while ``sigma`` is the same float object (a replaced
        ``sigma`` is seen; an array ``sigma`` is read at every update)."""
        c = self._s2_cache
        if c is not None and c[0] is self.sigma and c[1] == n:
            return c[2]
        s2 = np.asarray(self.sigma, float) ** 2
        inv = 1.0 / (s2 if s2.ndim else np.full(n, float(s2)))
        if isinstance(self.sigma, float):
            self._s2_cache = (self.sigma, n, inv)
        return inv

    def update(self, seekers, bearings) -> TrackUpdate:
        """EKF update with the bearings (n, 3) of seekers at ``seekers`` (n, 3) [m]; rows that
        are NaN/inf or zero (not seen), or whose seeker is NaN or sits on the estimate, are
        skipped.

        Information form of the update of the module docstring: with ``E_i E_iᵀ = P(f_i)``,
        ``Hᵀ R^-1 H`` adds ``Hinfo = Σ P(f_i) / (σ_i² d_i²)`` to the position block of ``P^-1``
        (the (3.24) sum) and ``h = Hᵀ R^-1 z = Σ P(f_i) b̃_i / (σ_i² d_i)``; no tangent basis
        is needed. The new covariance is the Woodbury identity: with ``U = [I3; 0]``,
        ``(P^-1 + U Hinfo Uᵀ)^-1 = P - P U G Uᵀ P``, ``G = Hinfo (I + P_pp Hinfo)^-1``
        (3, 3; ``I + P_pp Hinfo`` has eigenvalues >= 1, its inverse is taken in closed form).
        No inverse of ``P``.

        Speed (the update is the inner loop of every tracking run): up to
        :data:`SCALAR_ROWS` seekers the per-seeker sums are accumulated with Python floats
        (:func:`_sums_scalar`), above with arrays (:func:`_sums_vector`); both give the same
        numbers to rounding (tested), and neither re-validates the inputs.
        """
        x = self.x
        inv_s2 = self._inv_s2(len(seekers))
        if len(seekers) <= SCALAR_ROWS:
            sums = _sums_scalar(x, seekers, bearings, inv_s2)
        else:
            sums = _sums_vector(x, seekers, bearings, inv_s2)
        used, m, Hl, h, sn = sums
        if m == 0:
            return TrackUpdate(used, float("nan"), 0)
        P = self.P
        G = _gain3(Hl, P[:3, :3].ravel().tolist())
        Pn = P - (P[:, :3] @ G) @ P[:3, :]
        Pn += Pn.T
        Pn *= 0.5
        dx = Pn[:, :3] @ h
        self.x = x + dx
        self.P = Pn
        self.updates += 1
        return TrackUpdate(used, float(sn - h @ dx[:3]), 2 * m)


SCALAR_ROWS = 24
"""Up to this many seekers :meth:`BearingEKF.update` sums with Python floats (fewer array
calls, faster for a handful of seekers); above it uses arrays."""


def _sums_scalar(x: np.ndarray, seekers, bearings, inv_s2: np.ndarray) -> tuple:
    """Per-seeker sums of the update with Python floats.

    Returns ``(used (n,) bool, m, Hinfo as 9 floats row-major, h (3,), Σ_i |P(f_i) b̂_i|²/σ_i²)``
    with ``m`` the number of used rows.
    """
    ps = np.asarray(seekers, float).tolist()
    bs = np.asarray(bearings, float).tolist()
    inv = inv_s2.tolist()
    x0, x1, x2 = x[:3].tolist()
    used = [False] * len(ps)
    m = 0
    s0 = sn = hx = hy = hz = a00 = a01 = a02 = a11 = a12 = a22 = 0.0
    sqrt, inf = math.sqrt, math.inf
    for i, ((px, py, pz), (bx, by, bz)) in enumerate(zip(ps, bs)):
        rx, ry, rz = x0 - px, x1 - py, x2 - pz
        d2 = rx * rx + ry * ry + rz * rz
        bb = bx * bx + by * by + bz * bz
        if not (0.0 < bb < inf and d2 > 1e-18):  # False for NaN too
            continue
        used[i] = True
        m += 1
        iv = inv[i]
        d, nb = sqrt(d2), sqrt(bb)
        c = iv / d  # 1 / (σ² d)
        w = c / d  # 1 / (σ² d²)
        cos = (rx * bx + ry * by + rz * bz) / (d * nb)  # f·b̂
        cb, cr = c / nb, c * cos / d
        hx += cb * bx - cr * rx
        hy += cb * by - cr * ry
        hz += cb * bz - cr * rz
        s0 += w
        ux, uy, uz = ry * bz - rz * by, rz * bx - rx * bz, rx * by - ry * bx
        sn += iv * (ux * ux + uy * uy + uz * uz) / (d2 * bb)  # |P(f) b̂|² = |f × b̂|²
        a = w / d2
        arx, ary = a * rx, a * ry
        a00 += arx * rx
        a01 += arx * ry
        a02 += arx * rz
        a11 += ary * ry
        a12 += ary * rz
        a22 += a * rz * rz
    Hl = [s0 - a00, -a01, -a02, -a01, s0 - a11, -a12, -a02, -a12, s0 - a22]
    return np.array(used), m, Hl, np.array([hx, hy, hz]), sn


def _sums_vector(x: np.ndarray, seekers, bearings, inv_s2: np.ndarray) -> tuple:
    """The sums of :func:`_sums_scalar` with arrays (rows as columns: no broadcasting)."""
    rT = x[:3, None] - np.asarray(seekers, float).T
    bT = np.asarray(bearings, float).T
    d2 = (rT * rT).sum(axis=0)
    bb = (bT * bT).sum(axis=0)
    with np.errstate(invalid="ignore"):
        used = np.isfinite(bb) & (bb > 0.0) & (d2 > 1e-18)
    m = int(np.count_nonzero(used))
    if m == 0:
        return used, 0, None, None, 0.0
    if m < used.shape[0]:
        rT, bT, d2, bb, inv_s2 = rT[:, used], bT[:, used], d2[used], bb[used], inv_s2[used]
    d, nb = np.sqrt(d2), np.sqrt(bb)
    c = inv_s2 / d
    w = c / d
    cos = (rT * bT).sum(axis=0) / (d * nb)
    h = bT @ (c / nb) - rT @ (c * cos / d)
    Hl = (-((rT * (w / d2)) @ rT.T)).ravel().tolist()
    s0 = float(w.sum())
    Hl[0] += s0
    Hl[4] += s0
    Hl[8] += s0
    rx, ry, rz = rT
    bx, by, bz = bT
    u2 = (ry * bz - rz * by) ** 2 + (rz * bx - rx * bz) ** 2 + (rx * by - ry * bx) ** 2
    return used, m, Hl, h, float(inv_s2 @ (u2 / (d2 * bb)))


def _gain3(Hl: list, Al: list) -> np.ndarray:
    """``G = H (I + A H)^-1`` (3, 3) from the 9 floats (row-major) of ``H`` and ``A``, the
    inverse by the adjugate (``I + A H`` has eigenvalues >= 1 for ``A``, ``H`` PSD)."""
    h0, h1, h2, h3, h4, h5, h6, h7, h8 = Hl
    a0, a1, a2, a3, a4, a5, a6, a7, a8 = Al
    m0 = 1.0 + a0 * h0 + a1 * h3 + a2 * h6
    m1 = a0 * h1 + a1 * h4 + a2 * h7
    m2 = a0 * h2 + a1 * h5 + a2 * h8
    m3 = a3 * h0 + a4 * h3 + a5 * h6
    m4 = 1.0 + a3 * h1 + a4 * h4 + a5 * h7
    m5 = a3 * h2 + a4 * h5 + a5 * h8
    m6 = a6 * h0 + a7 * h3 + a8 * h6
    m7 = a6 * h1 + a7 * h4 + a8 * h7
    m8 = 1.0 + a6 * h2 + a7 * h5 + a8 * h8
    c0, c3, c6 = m4 * m8 - m5 * m7, m5 * m6 - m3 * m8, m3 * m7 - m4 * m6
    s = 1.0 / (m0 * c0 + m1 * c3 + m2 * c6)
    i0, i1, i2 = c0 * s, (m2 * m7 - m1 * m8) * s, (m1 * m5 - m2 * m4) * s
    i3, i4, i5 = c3 * s, (m0 * m8 - m2 * m6) * s, (m2 * m3 - m0 * m5) * s
    i6, i7, i8 = c6 * s, (m1 * m6 - m0 * m7) * s, (m0 * m4 - m1 * m3) * s
    return np.array([h0 * i0 + h1 * i3 + h2 * i6, h0 * i1 + h1 * i4 + h2 * i7,
                     h0 * i2 + h1 * i5 + h2 * i8, h3 * i0 + h4 * i3 + h5 * i6,
                     h3 * i1 + h4 * i4 + h5 * i7, h3 * i2 + h4 * i5 + h5 * i8,
                     h6 * i0 + h7 * i3 + h8 * i6, h6 * i1 + h7 * i4 + h8 * i7,
                     h6 * i2 + h7 * i5 + h8 * i8]).reshape(3, 3)
