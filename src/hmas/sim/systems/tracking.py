"""Bearing-only tracking of a moving target, with or without active sensing, on the engine.

The thesis' active sensing "relies on the static target"; here the target moves
(:class:`hmas.models.target.MovingTarget3D`: nearly constant velocity, or bounded manoeuvres)
and the seekers track it with :class:`hmas.estimation.tracking.BearingEKF`.

* plant (:class:`SeekersAndTarget`): state (n + 3, 3): rows ``0..n-1`` the seekers (single
  integrators, Euler step of the held command), rows ``n, n+1, n+2`` the target's position,
  velocity and acceleration, stepped by the target model with its own Generator (the truth);
* stages, every ``T``: ``"positions"``, ``"bearings"`` (noisy, "exp" model, NaN beyond
  ``sensing_range``), ``"track"`` (:class:`TrackerStage`: initialised from Algorithm 1 on the
  first sample, then predict + update);
* controller ``"velocity"`` (:class:`FollowController`): every seeker moves with the estimated
  target velocity ``v̂`` (keeping the geometry relative to the target) and, with
  ``active=True``, adds the §3.4 law ``k P(b̂_i) ∂J/∂p_i`` at the estimated position: the FIM
  is kept well conditioned while following. ``active=False`` is the baseline (formation
  carried along, no re-shaping);
* a probe recording :class:`TrackingResult`'s series, one final sample at ``K T``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hmas.control.active_sensing import active_sensing_control
from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.estimation.localization import (
    bearing_function,
    condition_number,
    information_matrix,
    noise_covariances,
)
from hmas.estimation.tracking import BearingEKF, nees
from hmas.geometry import isotropic_cov, noise_factor
from hmas.models.target import MovingTarget3D
from hmas.sim.engine import Probe, Simulation
from hmas.sim.systems.active_sensing import (
    _frozen,
    _perturb_drawn,
    check_loop_settings,
)

__all__ = ["TrackingParams", "TrackingResult", "SeekersAndTarget", "TrackerStage",
           "FollowController", "build_tracking", "run_tracking"]


@dataclass(frozen=True)
class TrackingParams:
    """Closed-loop settings.

    Attributes
    ----------
    period : float          T [s]
    duration : float        [s]
    active : bool           add the §3.4 law to the follow command
    gain : float            k of (3.21) [-]
    q_filter : float        the filter's acceleration noise intensity [m²/s³]
    v_sigma : float         prior velocity standard deviation of the filter [m/s]
    sensing_range : float | None  [m]
    """

    period: float = 0.1
    duration: float = 10.0
    active: bool = True
    gain: float = 0.002
    q_filter: float = 0.01
    v_sigma: float = 2.0
    sensing_range: float | None = None

    def __post_init__(self) -> None:
        check_loop_settings(self, ("period", "duration", "gain", "v_sigma"))
        if not (np.isfinite(self.q_filter) and self.q_filter >= 0):
            raise InvalidConfigError(f"q_filter must be finite and >= 0, got {self.q_filter!r}")

    @property
    def steps(self) -> int:
        return int(round(self.duration / self.period))


@dataclass(frozen=True)
class TrackingResult:
    """Series of one tracking run (K + 1 samples).

    Attributes
    ----------
    t : (K+1,) [s]
    seekers : (K+1, n, 3) [m]
    truth : (K+1, 6)            target [p, v]
    estimate : (K+1, 6)         filter state
    error_m : (K+1,)            |p̂ - p| [m]
    nees : (K+1,)               6-dof NEES of [p, v]
    J_true, cond_true : (K+1,)  det / c_Σ of (3.19) at the true target
    n_seen : (K+1,) int         seekers that saw the target
    seed : int or None
    stop_reason : str
    """

    t: np.ndarray
    seekers: np.ndarray
    truth: np.ndarray
    estimate: np.ndarray
    error_m: np.ndarray
    nees: np.ndarray
    J_true: np.ndarray
    cond_true: np.ndarray
    n_seen: np.ndarray
    seed: int | None = None
    stop_reason: str = "timeout"


@dataclass
class SeekersAndTarget:
    """Plant: seekers ``ṗ_i = u_i`` (Euler, exact for a held command) and the true target
    stepped by ``model`` with ``rng``; state (n + 3, 3) (see the module docstring)."""

    dt: float
    n: int
    model: MovingTarget3D
    rng: np.random.Generator

    def step(self, x: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        out = np.empty_like(x)
        out[:self.n] = x[:self.n] + self.dt * u
        out[self.n:] = self.model.step(x[self.n:].ravel(), t, self.dt, self.rng).reshape(3, 3)
        return out


@dataclass
class _Positions:
    period: float
    n: int
    name: str = "positions"

    def measure(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray:
        return np.array(x[:self.n], dtype=float)


@dataclass
class _Bearings:
    period: float
    n: int
    sigma: float
    rng: np.random.Generator
    sensing_range: float | None
    name: str = "bearings"

    def __post_init__(self) -> None:
        self._L = noise_factor(isotropic_cov(self.sigma))  # once, as perturb_bearings does

    def measure(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray:
        pt = x[self.n]
        b = bearing_function(pt, x[:self.n])
        b = _perturb_drawn(b, self._L, self.rng.standard_normal(b.shape), "exp")
        if self.sensing_range is not None:
            b[np.linalg.norm(x[:self.n] - pt, axis=1) > self.sensing_range] = np.nan
        return b


@dataclass
class TrackerStage:
    """Stage ``"track"``: the :class:`BearingEKF`, initialised on the first sample with two or
    more usable bearings, then predict over ``period`` and update; returns the filter."""

    period: float
    ekf: BearingEKF
    v_sigma: float
    name: str = "track"
    started: bool = field(default=False)

    def measure(self, t: float, x: Any, signals: dict) -> BearingEKF:
        if not self.started:
            b = signals["bearings"]
            if np.sum(np.all(np.isfinite(b), axis=1)) >= 2:
                self.ekf.initialize(signals["positions"], b, self.v_sigma)
                self.started = True
            return self.ekf
        self.ekf.predict(self.period)
        self.ekf.update(signals["positions"], signals["bearings"])
        return self.ekf


@dataclass
class FollowController:
    """Controller ``"velocity"``: ``u_i = v̂ (+ k P(b̂_i) ∂J/∂p_i at p̂ if active)`` (n, 3)."""

    period: float
    gain: float
    sigma: float
    active: bool
    n: int
    name: str = "velocity"
    _cov: np.ndarray | None = field(init=False, repr=False)  # Σ_v̄ (n, 3, 3), read-only

    def __post_init__(self) -> None:
        # checked once here, not at every step; only the active law reads it
        self._cov = _frozen(noise_covariances(self.n, sigma=self.sigma)) if self.active \
            else None

    def step(self, t: float, signals: dict) -> np.ndarray:
        ekf: BearingEKF = signals["track"]
        if ekf.x is None:
            return np.zeros((self.n, 3))
        u = np.broadcast_to(ekf.x[3:], (self.n, 3)).copy()
        if self.active:
            u += active_sensing_control(ekf.x[:3], signals["positions"], self.gain,
                                        cov=self._cov)
        return u


def build_tracking(seekers0: Any, target0: Any, velocity0: Any, model: MovingTarget3D,
                   sigma: float, rng_noise: np.random.Generator,
                   rng_target: np.random.Generator,
                   params: TrackingParams | None = None) -> Simulation:
    """The tracking loop as a :class:`~hmas.sim.engine.Simulation` (not yet run).

    Parameters
    ----------
    seekers0 : (n, 3) [m]; target0 : (3,) [m]; velocity0 : (3,) [m/s]
    model : MovingTarget3D          the true motion
    sigma : float                   bearing noise σ [rad] (sensor and filter)
    rng_noise, rng_target : numpy.random.Generator   bearing noise / target motion
    params : TrackingParams
    """
    params = params or TrackingParams()
    for g in (rng_noise, rng_target):
        if not isinstance(g, np.random.Generator):
            raise InvalidInputError("rng_noise and rng_target must be numpy.random.Generator")
    p = np.array(seekers0, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 1 or not np.all(np.isfinite(p)):
        raise InvalidInputError(f"seekers0 must be finite and shaped (n, 3), got {p.shape}")
    n = p.shape[0]
    x0 = np.vstack([p, model.initial_state(target0, velocity0).reshape(3, 3)])
    T = params.period
    ekf = BearingEKF(params.q_filter, sigma)
    C = _frozen(noise_covariances(n, sigma=sigma))  # checked once: the probe runs every T

    def probe(t: float, x: np.ndarray, sig: dict) -> dict:
        f: BearingEKF = sig["track"]
        truth = x[n:n + 2].ravel()
        est = np.full(6, np.nan) if f.x is None else f.x.copy()
        Ht = information_matrix(x[n], x[:n], cov=C) if n >= 2 else np.full((3, 3), np.nan)
        return {"t": t, "seekers": x[:n].copy(), "truth": truth, "estimate": est,
                "error_m": float(np.linalg.norm(est[:3] - truth[:3])),
                "nees": np.nan if f.x is None else nees(truth, f.x, f.P),
                "J_true": float(np.linalg.det(Ht)), "cond_true": float(condition_number(Ht)),
                "n_seen": int(np.sum(np.all(np.isfinite(sig["bearings"]), axis=1)))}

    return Simulation(
        SeekersAndTarget(T, n, model, rng_target), x0,
        stages=[_Positions(T, n), _Bearings(T, n, sigma, rng_noise, params.sensing_range),
                TrackerStage(T, ekf, params.v_sigma)],
        controllers=[FollowController(T, params.gain, sigma, params.active, n)],
        probes=[Probe(lambda t, x, s: probe(t, x, s), T)])


def run_tracking(seekers0: Any, target0: Any, velocity0: Any, model: MovingTarget3D,
                 sigma: float, seed: int, params: TrackingParams | None = None
                 ) -> TrackingResult:
    """Run the tracking loop from ``seed`` (bearing noise and target motion drawn from two
    independent streams of ``SeedSequence(seed)``); the seed is recorded."""
    params = params or TrackingParams()
    ss = np.random.SeedSequence(int(seed))
    g_noise, g_target = (np.random.default_rng(s) for s in ss.spawn(2))
    sim = build_tracking(seekers0, target0, velocity0, model, sigma, g_noise, g_target, params)
    out = sim.run(params.steps * params.period, final_sample=True)
    r = out.records
    return TrackingResult(t=r["t"], seekers=r["seekers"], truth=r["truth"],
                          estimate=r["estimate"], error_m=r["error_m"], nees=r["nees"],
                          J_true=r["J_true"], cond_true=r["cond_true"],
                          n_seen=r["n_seen"].astype(np.int64), seed=int(seed),
                          stop_reason=out.stop_reason)
