"""Bearing-only localization and active sensing on the engine (thesis §3.3-3.5).

Use it for your own seekers: a :class:`SeekerTeam` holds the seeker positions and their bearing
noise; it draws noisy bearings of a target, localizes the target from bearings (Algorithm 1,
IWLS) and runs the active-sensing closed loop of §3.4 in a few lines::

    import numpy as np
    from hmas.sim.systems.active_sensing import ActiveSensingParams, SeekerTeam

    team = SeekerTeam([[-15.0, 0, 0], [-15.0, 3, 0], [-15.0, 0, -1]], sigma=np.deg2rad(1.0))
    rng = np.random.default_rng(0)
    fix = team.localize(team.measure([0.0, 0, 0], rng))     # LocalizationResult
    stats = team.monte_carlo([0.0, 0, 0], rng, runs=1000)   # bias, covariances, iterations
    run = team.active_sensing([0.0, 0, 0], rng, ActiveSensingParams(duration=10.0), seed=0)
    run.J_true[-1], run.seekers[-1]

The closed loop is assembled from the parts of :mod:`hmas.sim.engine` (no loop of its own):

* plant: single-integrator seekers ``ṗ_i = u_i`` (3.1), state ``(n, 3)`` [m], stepped by the
  engine's Euler step ``p_{k+1} = p_k + T u_k`` -- exact for a command held over ``T``;
* stages, every ``T``: ``"positions"`` (the seekers' own positions, known to them),
  ``"bearings"`` (:class:`BearingSensor`: true bearings to the target perturbed with the run's
  Generator, model ``"exp"`` (3.3)), ``"estimate"`` (:class:`IWLSEstimator`: Algorithm 1,
  warm-started at the previous estimate, the first sample from the line initialisation (3.16));
* controller ``"velocity"`` (:class:`ActiveSensingController`): the projected gradient
  (3.21)/(3.23) computed from the estimate only;
* a probe recording every series of :class:`ActiveSensingResult`, and one final sample at
  ``t = K T`` (``final_sample=True``): ``K + 1`` samples.

:func:`build_active_sensing` returns the :class:`~hmas.sim.engine.Simulation` (add your own
probes or events to it); :func:`run_active_sensing` runs it and returns the result.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hmas.control.active_sensing import (
    REWARDS,
    active_sensing_control,
    active_sensing_control_batch,
    reward_value,
)
from hmas.control.formation.common import NoiseBlocks
from hmas.errors import DegenerateGeometryError, InvalidConfigError, InvalidInputError
from hmas.estimation.localization import (
    BatchLocalizationResult,
    LocalizationResult,
    bearing_function,
    condition_number,
    information_matrix,
    localize,
    localize_batch,
    noise_covariances,
    reward_J_closed_form,
    theta_M,
)
from hmas.geometry import (
    NOISE_MODELS,
    apply_bearing_noise,
    isotropic_cov,
    noise_factor,
    perturb_bearings,
)
from hmas.sim.engine import BatchSimulation, Event, OdePlant, Probe, Simulation

__all__ = [
    "ActiveSensingParams",
    "check_loop_settings",
    "ActiveSensingResult",
    "SeekerTeam",
    "SeekerPositions",
    "BearingSensor",
    "IWLSEstimator",
    "ActiveSensingController",
    "single_integrator",
    "build_active_sensing",
    "run_active_sensing",
    "BatchBearingSensor",
    "BatchIWLSEstimator",
    "BatchActiveSensingController",
    "build_active_sensing_batch",
    "run_active_sensing_batch",
]


def check_loop_settings(params: Any, positive: tuple[str, ...]) -> None:
    """Check the settings of a sampled closed loop.

    Parameters
    ----------
    params : object
        Has the attributes named in ``positive``, ``duration`` and ``period`` [s] and a
        ``steps`` property (control steps, ``round(duration / period)``).
    positive : tuple of str
        Attributes that must be finite numbers > 0 (booleans are not numbers here).

    Raises
    ------
    InvalidConfigError
        A ``positive`` field is not a finite number > 0, or ``steps < 1`` (the duration is
        shorter than one period).
    """
    for name in positive:
        v = getattr(params, name)
        if isinstance(v, bool) or not (np.isfinite(v) and v > 0):
            raise InvalidConfigError(f"{name} must be finite and > 0, got {v!r}")
    if params.steps < 1:
        raise InvalidConfigError(f"duration {params.duration} s is shorter than one period "
                                 f"{params.period} s; accepted: duration >= period")


@dataclass(frozen=True)
class ActiveSensingParams:
    """Closed-loop settings (thesis §3.5.3: T = 0.1 s, k = 0.002, 30 s, reward det).

    Attributes
    ----------
    gain : float      # k of (3.21) [-]
    period : float    # sampling period T [s] (sensing, estimation, control and plant step)
    duration : float  # simulated time [s]
    reward : str      # one of hmas.control.active_sensing.REWARDS
    noise_model : str # bearing perturbation model, "exp" = (3.3)
    eps : float       # Algorithm 1 stopping threshold [m]
    max_iter : int    # Algorithm 1 iteration cap
    """

    gain: float = 0.002
    period: float = 0.1
    duration: float = 30.0
    reward: str = "det"
    noise_model: str = "exp"
    eps: float = 1e-4
    max_iter: int = 50

    def __post_init__(self) -> None:
        if self.reward not in REWARDS:
            raise InvalidConfigError(f"unknown reward {self.reward!r}; accepted: "
                                     f"{', '.join(REWARDS)}")
        if self.noise_model not in NOISE_MODELS:
            raise InvalidConfigError(
                f"unknown noise model {self.noise_model!r}; accepted: {', '.join(NOISE_MODELS)}"
            )
        if isinstance(self.max_iter, bool) or not isinstance(self.max_iter, int) \
                or self.max_iter < 1:
            raise InvalidConfigError(f"max_iter must be an integer >= 1, got {self.max_iter!r}")
        check_loop_settings(self, ("gain", "period", "duration", "eps"))

    @property
    def steps(self) -> int:
        """Number of control steps ``K = round(duration / period)``."""
        return int(round(self.duration / self.period))


@dataclass(frozen=True)
class ActiveSensingResult:
    """Time series of a closed loop (K = steps; sample k at ``t = k T``).

    Attributes
    ----------
    t : (K+1,) [s]
    seekers : (K+1, n, 3) [m]            positions at each sample
    estimates : (K+1, 3) [m]             Algorithm 1 estimate at each sample
    bearings : (K+1, n, 3)               measured bearings
    J_estimate, cond_estimate : (K+1,)   reward / c_Σ at the estimate (what the controller uses)
    J_true, cond_true : (K+1,)           the same at the true target (geometry only)
    reward : (K+1,)                      the selected reward at the estimate
    iterations : (K+1,) int, converged : (K+1,) bool
    distance_to_estimate : (K+1, n) [m]  |p̂_k - p_i(k)|
    distance_to_target : (K+1, n) [m]    |p_t - p_i(k)|
    motion_distance_change : (K, n) [m]  |p_i(k+1) - p̂_k| - |p_i(k) - p̂_k| (>= 0 by design)
    seed : int or None
    stop_reason : str                    the engine's stop reason (``"timeout"``: ran to the end)
    noise_cov : (n, 3, 3) [rad²] or None the bearing noise Σ_v̄ the loop used
    """

    t: np.ndarray
    seekers: np.ndarray
    estimates: np.ndarray
    bearings: np.ndarray
    J_estimate: np.ndarray
    cond_estimate: np.ndarray
    J_true: np.ndarray
    cond_true: np.ndarray
    reward: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    distance_to_estimate: np.ndarray
    distance_to_target: np.ndarray
    motion_distance_change: np.ndarray
    seed: int | None = None
    stop_reason: str = "timeout"
    noise_cov: np.ndarray | None = None

    def time_to_fraction(self, frac: float = 0.95, series: str = "J_true") -> float:
        """First time [s] at which ``series`` reaches ``frac`` times its final value."""
        y = getattr(self, series)
        hit = np.flatnonzero(y >= frac * y[-1])
        return float(self.t[hit[0]]) if hit.size else float("nan")

    def traces(self, max_samples: int = 200) -> dict:
        """At most ``max_samples`` evenly spread samples (first and last kept), for animations.

        Returns
        -------
        dict
            ``index`` (kept sample numbers), ``t`` [s], ``seekers`` (T, n, 3) [m],
            ``estimates`` (T, 3) [m], ``bearings`` (T, n, 3), ``J_true``/``J_estimate``
            [1/m⁶], ``cond_true``/``cond_estimate`` and ``covariance``: a list of (3.19) at
            each kept estimate (3, 3) [m²] (None where singular or without ``noise_cov``).
        """
        K = len(self.t)
        idx = np.unique(np.round(np.linspace(0, K - 1, min(K, max_samples))).astype(int))
        cov: list = []
        for k in idx:
            try:
                cov.append(None if self.noise_cov is None else np.linalg.inv(
                    information_matrix(self.estimates[k], self.seekers[k], cov=self.noise_cov)))
            except np.linalg.LinAlgError:
                cov.append(None)
        out = {"t": self.t[idx], "index": idx, "seekers": self.seekers[idx],
               "estimates": self.estimates[idx], "bearings": self.bearings[idx]}
        out.update({k: getattr(self, k)[idx] for k in ("J_true", "J_estimate", "cond_true",
                                                        "cond_estimate")})
        return {**out, "covariance": cov}

    def summary(self, target: Any, tail: float = 5.0) -> dict:
        """Scalar outcomes of the run (floats, lists and (n,)/(n, 3) arrays).

        Parameters
        ----------
        target : array_like (3,)
            The true target [m] (for the final bearings).
        tail : float
            Window [s] at the end over which the estimate-based J and c_Σ are averaged.

        Returns
        -------
        dict
            ``J_initial``/``J_final`` and ``cond_initial``/``cond_final`` at the true target,
            ``J_estimate_final_mean_5s``/``cond_estimate_final_mean_5s`` (mean over the last
            ``tail`` s at the estimate), ``time_to_95pct_J``/``time_to_99pct_J`` [s],
            ``min_distance_change`` [m] (the controller's guarantee, >= 0 by design),
            ``min_distance_change_to_new_estimate`` [m] (includes the next sample's estimation
            noise), ``distance_to_target_initial``/``_final`` (n,) [m], ``theta_M_final``
            [rad], ``final_bearings`` (n, 3), ``final_bearing_pairwise_deg``,
            ``max_iterations``, ``all_converged``.
        """
        dt = float(self.t[1] - self.t[0]) if self.t.size > 1 else 1.0
        n_tail = max(1, int(round(tail / dt)))
        fb = (np.asarray(target, dtype=float) - self.seekers[-1]) \
            / self.distance_to_target[-1][:, None]
        n = fb.shape[0]
        return {
            "J_initial": float(self.J_true[0]), "J_final": float(self.J_true[-1]),
            "J_estimate_final_mean_5s": float(self.J_estimate[-n_tail:].mean()),
            "cond_initial": float(self.cond_true[0]), "cond_final": float(self.cond_true[-1]),
            "cond_estimate_final_mean_5s": float(self.cond_estimate[-n_tail:].mean()),
            "time_to_95pct_J": self.time_to_fraction(0.95, "J_true"),
            "time_to_99pct_J": self.time_to_fraction(0.99, "J_true"),
            "min_distance_change": float(self.motion_distance_change.min()),
            "min_distance_change_to_new_estimate": float(np.diff(self.distance_to_estimate,
                                                                 axis=0).min()),
            "distance_to_target_initial": self.distance_to_target[0],
            "distance_to_target_final": self.distance_to_target[-1],
            "theta_M_final": float(theta_M(fb)),
            "final_bearings": fb,
            "final_bearing_pairwise_deg": [
                float(np.degrees(np.arccos(np.clip(fb[i] @ fb[j], -1, 1))))
                for i in range(n) for j in range(i + 1, n)],
            "max_iterations": int(self.iterations.max()),
            "all_converged": bool(self.converged.all()),
        }


def single_integrator(x: np.ndarray, u: np.ndarray, params: Any = None) -> np.ndarray:
    """``ṗ = u`` (3.1): velocity commands (n, 3) [m/s] are the state derivative."""
    return u


@dataclass
class SeekerPositions:
    """Stage ``"positions"``: the seekers' own positions (n, 3) [m], known without error."""

    period: float
    name: str = "positions"

    def measure(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray:
        return np.array(x, dtype=float)


@dataclass
class BearingSensor:
    """Stage ``"bearings"``: noisy unit bearings (n, 3) from each seeker to a static target.

    Attributes
    ----------
    period : float
        [s].
    target : ndarray (3,)
        True target position [m] (the only place the truth enters the loop).
    cov : ndarray (n, 3, 3)
        ``Σ_v̄`` per seeker [rad²].
    rng : numpy.random.Generator
        Draws the noise; one draw of (n, 3) per sample.
    model : str
        Perturbation model of :data:`hmas.geometry.NOISE_MODELS`.
    """

    period: float
    target: np.ndarray
    cov: np.ndarray
    rng: np.random.Generator
    model: str = "exp"
    name: str = "bearings"

    def __post_init__(self) -> None:
        # Σ_v̄ = L Lᵀ once (perturb_bearings factors it at every call; same numbers)
        c = np.asarray(self.cov, dtype=float)
        self._L = noise_factor(c) if c.ndim == 3 and c.shape[1:] == (3, 3) else None

    def measure(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray:
        b = bearing_function(self.target, x)
        if self._L is None or self._L.shape[0] != b.shape[0] or self.model not in NOISE_MODELS:
            return perturb_bearings(b, self.cov, self.rng, self.model)
        return _perturb_drawn(b, self._L, self.rng.standard_normal(b.shape), self.model)


@dataclass
class IWLSEstimator:
    """Stage ``"estimate"``: Algorithm 1 on the signals ``positions`` and ``bearings``.

    Warm-started at its previous estimate (the first call uses the line initialisation).
    Returns the :class:`~hmas.estimation.localization.LocalizationResult`.
    """

    period: float
    cov: np.ndarray
    eps: float = 1e-4
    max_iter: int = 50
    name: str = "estimate"
    last: np.ndarray | None = field(default=None, repr=False)

    def measure(self, t: float, x: np.ndarray, signals: dict) -> LocalizationResult:
        res = localize(signals["positions"], signals["bearings"], cov=self.cov,
                       initial=self.last, eps=self.eps, max_iter=self.max_iter)
        self.last = res.estimate
        return res


@dataclass
class ActiveSensingController:
    """Controller ``"velocity"``: ``u_i = k P(b̂_i) ∂R/∂p_i`` (3.21)/(3.23), (n, 3) [m/s],
    from the signals ``estimate`` and ``positions`` only."""

    period: float
    gain: float
    cov: np.ndarray
    reward: str = "det"
    name: str = "velocity"

    def step(self, t: float, signals: dict) -> np.ndarray:
        return active_sensing_control(signals["estimate"].estimate, signals["positions"],
                                      self.gain, cov=self.cov, reward=self.reward)


def _frozen(C: np.ndarray) -> np.ndarray:
    """A read-only checked copy of ``C``: the estimator, controller and probes of every sample
    then skip re-checking it (:func:`hmas.estimation.localization.noise_covariances`)."""
    C = np.array(C, dtype=float)
    C.setflags(write=False)
    return noise_covariances(C.shape[0], cov=C)


def _check_inputs(seekers0: Any, target: Any, rng: Any) -> tuple[np.ndarray, np.ndarray]:
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError("rng must be a numpy.random.Generator "
                                "(np.random.default_rng(seed))")
    p = np.array(seekers0, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2:
        raise InvalidInputError(f"seekers0 must be shaped (n, 3) with n >= 2, got {p.shape}")
    if not np.all(np.isfinite(p)):
        raise InvalidInputError("seekers0 must be finite positions [m]")
    pt = np.asarray(target, dtype=float)
    if pt.shape != (3,) or not np.all(np.isfinite(pt)):
        raise InvalidInputError(f"target must be a finite (3,) position, got {pt!r}")
    return p, pt


def build_active_sensing(seekers0: Any, target: Any, rng: np.random.Generator, sigma: Any = None,
                         cov: Any = None, params: ActiveSensingParams | None = None, *,
                         probes: Sequence[Probe] = (), events: Sequence[Event] = ()
                         ) -> Simulation:
    """The §3.5.3 closed loop as a :class:`~hmas.sim.engine.Simulation` (not yet run).

    Parameters
    ----------
    seekers0 : array_like (n, 3)
        Initial seeker positions [m], ``n >= 2``.
    target : array_like (3,)
        True static target [m]: draws the measurements and the ``*_true`` diagnostics.
    rng : numpy.random.Generator
        Bearing noise.
    sigma, cov
        Bearing noise ``Σ_v̄`` (see :func:`hmas.estimation.localization.noise_covariances`),
        used both to draw the noise and as the estimator's weight.
    params : ActiveSensingParams
    probes, events : sequence of Probe / Event, optional
        Your own, added after the built-in probe (they see the signals ``positions``,
        ``bearings``, ``estimate`` and ``velocity``).

    Returns
    -------
    Simulation
        Run it with ``sim.run(params.steps * params.period, final_sample=True)``; the probe
        channels are those of :class:`ActiveSensingResult` (``t``, ``seekers``, ``estimate``,
        ``bearings``, ``J_estimate``, ``cond_estimate``, ``reward``, ``iterations``,
        ``converged``, ``J_true``, ``cond_true``).
    """
    params = params or ActiveSensingParams()
    p, pt = _check_inputs(seekers0, target, rng)
    C = _frozen(noise_covariances(p.shape[0], sigma, cov))
    T = params.period

    def probe(t: float, x: np.ndarray, sig: dict) -> dict:
        res = sig["estimate"]
        Ht = information_matrix(pt, x, cov=C)
        return {"t": t, "seekers": x, "estimate": res.estimate, "bearings": sig["bearings"],
                "J_estimate": res.J, "cond_estimate": res.cond,
                "reward": reward_value(res.information, params.reward),
                "iterations": res.iterations, "converged": res.converged,
                "J_true": np.linalg.det(Ht), "cond_true": condition_number(Ht)}

    return Simulation(
        OdePlant(single_integrator, None, T, method="euler"), p,
        stages=[SeekerPositions(T), BearingSensor(T, pt, C, rng, params.noise_model),
                IWLSEstimator(T, C, params.eps, params.max_iter)],
        controllers=[ActiveSensingController(T, params.gain, C, params.reward)],
        probes=[Probe(probe, T), *probes], events=list(events))


def run_active_sensing(seekers0: Any, target: Any, rng: np.random.Generator, sigma: Any = None,
                       cov: Any = None, params: ActiveSensingParams | None = None,
                       seed: int | None = None) -> ActiveSensingResult:
    """Closed loop of §3.5.3: measure, re-estimate (warm start), move (see the module docstring).

    Parameters are those of :func:`build_active_sensing`; ``seed`` is recorded in the result
    (the seed ``rng`` was made from).

    Returns
    -------
    ActiveSensingResult
        ``K + 1`` samples, ``K = params.steps``.
    """
    params = params or ActiveSensingParams()
    sim = build_active_sensing(seekers0, target, rng, sigma, cov, params)
    out = sim.run(params.steps * params.period, final_sample=True)
    return _result(out.records, target, seed, out.stop_reason, sigma, cov)


def _result(r: dict, target: Any, seed: int | None, stop_reason: str, sigma: Any,
            cov: Any) -> ActiveSensingResult:
    """:class:`ActiveSensingResult` from the probe channels of one world."""
    P, E = r["seekers"], r["estimate"]
    pt = np.asarray(target, dtype=float)
    return ActiveSensingResult(
        t=r["t"], seekers=P, estimates=E, bearings=r["bearings"],
        J_estimate=r["J_estimate"], cond_estimate=r["cond_estimate"], J_true=r["J_true"],
        cond_true=r["cond_true"], reward=r["reward"],
        iterations=r["iterations"].astype(np.int64), converged=r["converged"].astype(bool),
        distance_to_estimate=np.linalg.norm(P - E[:, None, :], axis=2),
        distance_to_target=np.linalg.norm(P - pt, axis=2),
        motion_distance_change=(np.linalg.norm(P[1:] - E[:-1, None, :], axis=2)
                                - np.linalg.norm(P[:-1] - E[:-1, None, :], axis=2)),
        seed=seed, stop_reason=stop_reason,
        noise_cov=noise_covariances(P.shape[1], sigma, cov),
    )


# ---------------------------------------------------------------------------- batched worlds


def _perturb_drawn(b: np.ndarray, L: np.ndarray, z: np.ndarray, model: str) -> np.ndarray:
    """The perturbation of :func:`hmas.geometry.perturb_bearings` with its standard normal
    draw ``z`` (..., n, 3) given (``L`` (n, 3, 3): ``Σ_v̄ = L Lᵀ`` from its eigh, as there)."""
    return apply_bearing_noise(b, np.einsum("...ij,...j->...i", L, z), model)


@dataclass
class BatchBearingSensor:
    """Stage ``"bearings"`` of ``B`` worlds, (B, n, 3): :class:`BearingSensor` world by world.

    Each running world (``signals["active"]``) draws from its own generator the values its
    one-world sensor would draw, in order (blocks of steps per generator call,
    :class:`~hmas.control.formation.common.NoiseBlocks`); stopped worlds get noise-free
    bearings (never recorded). Call :meth:`finish` after the run to leave every generator as
    the one-world run leaves it.
    """

    period: float
    target: np.ndarray
    cov: np.ndarray
    rngs: Sequence[np.random.Generator]
    model: str = "exp"
    name: str = "bearings"

    def __post_init__(self) -> None:
        if self.model not in NOISE_MODELS:
            raise InvalidConfigError(f"unknown noise model {self.model!r}; accepted: "
                                     f"{', '.join(NOISE_MODELS)}")
        self._blocks = NoiseBlocks(self.rngs, (self.cov.shape[0], 3))
        self._L = noise_factor(self.cov)

    def measure(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray:
        idx = np.flatnonzero(signals["active"])
        b = bearing_function(self.target, x)
        z = self._blocks.draw3(idx).transpose(1, 2, 0)  # (k, n, 3)
        b[idx] = _perturb_drawn(b[idx], self._L, z, self.model)
        return b

    def finish(self) -> None:
        """Generators back to the state of the draws consumed."""
        self._blocks.finish()


@dataclass
class BatchIWLSEstimator(IWLSEstimator):
    """Stage ``"estimate"`` of ``B`` worlds: Algorithm 1 on the running worlds in one
    :func:`~hmas.estimation.localization.localize_batch` call, each warm-started at its own
    previous estimate (the first sample: line initialisation). Returns a
    :class:`~hmas.estimation.localization.BatchLocalizationResult` over all ``B`` worlds
    (stopped worlds: NaN, status 0). A world whose localization fails has ``status >= 2``
    (the one-world loop raises there); :func:`build_active_sensing_batch` stops it. Fields
    as :class:`IWLSEstimator` (``last``: (B, 3))."""

    def measure(self, t: float, x: np.ndarray, signals: dict) -> BatchLocalizationResult:
        idx = np.flatnonzero(signals["active"])
        B = x.shape[0]
        init = None if self.last is None else self.last[idx]
        r = localize_batch(signals["positions"][idx], signals["bearings"][idx], cov=self.cov,
                           initial=init, eps=self.eps, max_iter=self.max_iter)
        est, info = np.full((B, 3), np.nan), np.full((B, 3, 3), np.nan)
        its, conv = np.zeros(B, np.int64), np.zeros(B, bool)
        status, p0 = np.zeros(B, np.int64), np.full((B, 3), np.nan)
        est[idx], info[idx], its[idx], conv[idx] = r.estimate, r.information, r.iterations, \
            r.converged
        status[idx], p0[idx] = r.status, r.initial
        if self.last is None:
            self.last = np.full((B, 3), np.nan)
        ok = idx[r.ok]
        self.last[ok] = est[ok]
        return BatchLocalizationResult(estimate=est, information=info, iterations=its,
                                       converged=conv, status=status, initial=p0)


@dataclass
class BatchActiveSensingController(ActiveSensingController):
    """Controller ``"velocity"`` of ``B`` worlds (B, n, 3) [m/s]:
    :func:`~hmas.control.active_sensing.active_sensing_control_batch` on the running worlds
    with an estimate; zero for the others. Fields as :class:`ActiveSensingController`."""

    def step(self, t: float, signals: dict) -> np.ndarray:
        est: BatchLocalizationResult = signals["estimate"]
        x = signals["positions"]
        u = np.zeros_like(x)
        idx = np.flatnonzero(signals["active"] & est.ok)
        if idx.size:
            u[idx] = active_sensing_control_batch(est.estimate[idx], x[idx], self.gain,
                                                  cov=self.cov, reward=self.reward)
        return u


def _check_batch_inputs(seekers0: Any, target: Any, rngs: Any) -> tuple[np.ndarray, np.ndarray]:
    rngs = list(rngs)
    if not rngs or not all(isinstance(g, np.random.Generator) for g in rngs):
        raise InvalidInputError("rngs must be a non-empty sequence of numpy.random.Generator, "
                                "one per world")
    p = np.array(seekers0, dtype=float)
    if p.ndim == 2:
        p = np.broadcast_to(p, (len(rngs),) + p.shape).copy()
    if p.ndim != 3 or p.shape[0] != len(rngs) or p.shape[2] != 3 or p.shape[1] < 2:
        raise InvalidInputError(f"seekers0 must be shaped (n, 3) or (B, n, 3) with n >= 2 and "
                                f"B = len(rngs) = {len(rngs)}, got {np.shape(seekers0)}")
    _check_inputs(p[0], target, rngs[0])
    if not np.all(np.isfinite(p)):
        raise InvalidInputError("seekers0 must be finite positions [m]")
    return p, np.asarray(target, dtype=float)


def build_active_sensing_batch(seekers0: Any, target: Any, rngs: Sequence[np.random.Generator],
                               sigma: Any = None, cov: Any = None,
                               params: ActiveSensingParams | None = None) -> BatchSimulation:
    """``B = len(rngs)`` independent active-sensing loops as one
    :class:`~hmas.sim.engine.BatchSimulation` (not yet run).

    World ``b`` is the loop of :func:`build_active_sensing` with ``rngs[b]`` and
    ``seekers0[b]`` (or the same ``seekers0`` (n, 3) for all): state (B, n, 3), one
    vectorised step of sensing, estimation and control for all running worlds. A world whose
    Algorithm 1 fails stops with the event ``"localization_failed"`` (the one-world loop raises
    there). Probe channels as :func:`build_active_sensing`, rows per world.
    """
    params = params or ActiveSensingParams()
    p, pt = _check_batch_inputs(seekers0, target, rngs)
    B, n = p.shape[:2]
    C = _frozen(noise_covariances(n, sigma, cov))
    T = params.period

    def probe(t: float, x: np.ndarray, sig: dict) -> dict:
        res: BatchLocalizationResult = sig["estimate"]
        ok = np.flatnonzero(sig["active"] & res.ok)
        H = res.information
        J, cond, rew = np.full(B, np.nan), np.full(B, np.nan), np.full(B, np.nan)
        if ok.size:
            J[ok] = np.linalg.det(H[ok])
            cond[ok] = condition_number(np.linalg.inv(H[ok]))
            rew[ok] = reward_value(H[ok], params.reward)
        Ht = information_matrix(pt, x, cov=C)
        with np.errstate(divide="ignore", invalid="ignore"):  # a failed world's singular Ht
            Jt, ct = np.linalg.det(Ht), condition_number(Ht)
        return {"t": np.full(B, t), "seekers": x, "estimate": res.estimate,
                "bearings": sig["bearings"], "J_estimate": J, "cond_estimate": cond,
                "reward": rew, "iterations": res.iterations, "converged": res.converged,
                "J_true": Jt, "cond_true": ct}

    return BatchSimulation(
        OdePlant(single_integrator, None, T, method="euler"), p,
        stages=[SeekerPositions(T), BatchBearingSensor(T, pt, C, list(rngs), params.noise_model),
                BatchIWLSEstimator(T, C, params.eps, params.max_iter)],
        controllers=[BatchActiveSensingController(T, params.gain, C, params.reward)],
        probes=[Probe(probe, T)],
        events=[Event("localization_failed", lambda t, x, sig: sig["estimate"].status >= 2)])


def run_active_sensing_batch(seekers0: Any, target: Any, rngs: Sequence[np.random.Generator],
                             sigma: Any = None, cov: Any = None,
                             params: ActiveSensingParams | None = None,
                             seeds: Sequence[int] | None = None) -> list[ActiveSensingResult]:
    """``B`` closed loops of :func:`run_active_sensing` in one batched run.

    Parameters are those of :func:`build_active_sensing_batch`; ``seeds`` (length B) are
    recorded in the results. World ``b`` gives the result of
    ``run_active_sensing(seekers0[b], target, rngs[b], ...)`` to rounding (Algorithm 1 sums
    its normal equations per seeker instead of the stacked 3n x 3n product; tested to 1e-12)
    and leaves ``rngs[b]`` in the same state. A failed world's result ends at its stop
    (``stop_reason`` ``"localization_failed"``).
    """
    params = params or ActiveSensingParams()
    if seeds is not None and len(seeds) != len(rngs):
        raise InvalidInputError(f"seeds must have one entry per world ({len(rngs)}), got "
                                f"{len(seeds)}")
    sim = build_active_sensing_batch(seekers0, target, rngs, sigma, cov, params)
    out = sim.run(params.steps * params.period, final_sample=True)
    sim.stages[1][0].finish()
    results = []
    for b in range(out.n_worlds):
        w = out.world(b)
        results.append(_result(w.records, target, None if seeds is None else int(seeds[b]),
                               w.stop_reason, sigma, cov))
    return results


@dataclass(frozen=True)
class SeekerTeam:
    """Seekers at known positions with their bearing noise: measure, localize, actively sense.

    Parameters
    ----------
    seekers : array_like (n, 3)
        Positions [m], ``n >= 2``.
    sigma : float or array_like (n,), optional
        Bearing noise standard deviation [rad] (``Σ_v̄_i = σ_i² I``).
    cov : array_like (3, 3) or (n, 3, 3), optional
        ``Σ_v̄`` [rad²] instead of ``sigma``.

    Raises
    ------
    InvalidInputError
        Bad shapes, non-finite positions, or invalid noise (from
        :func:`~hmas.estimation.localization.noise_covariances`).
    """

    seekers: Any
    sigma: Any = None
    cov: Any = None

    def __post_init__(self) -> None:
        p = np.array(self.seekers, dtype=float)
        if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2 or not np.all(np.isfinite(p)):
            raise InvalidInputError(f"seekers must be finite positions shaped (n, 3) with "
                                    f"n >= 2, got shape {p.shape}")
        p.setflags(write=False)
        object.__setattr__(self, "seekers", p)
        C = noise_covariances(p.shape[0], self.sigma, self.cov)
        C.setflags(write=False)
        object.__setattr__(self, "covariances", C)
        if self.sigma is not None and np.ndim(self.sigma) == 0:
            object.__setattr__(self, "sigma", float(self.sigma))

    covariances: np.ndarray = field(init=False, repr=False)

    @property
    def _noise(self) -> dict:
        return {"sigma": self.sigma} if self.sigma is not None else {"cov": self.cov}

    @property
    def n(self) -> int:
        """Number of seekers."""
        return int(self.seekers.shape[0])

    def bearings_to(self, target: Any) -> np.ndarray:
        """Noise-free unit bearings (n, 3) from each seeker to ``target`` (3,) [m].

        Raises
        ------
        InvalidInputError
            ``target`` is not 3 finite numbers (the finiteness: :func:`bearing_function`).
        """
        try:
            pt = np.asarray(target, dtype=float)
        except (TypeError, ValueError) as err:
            raise InvalidInputError(f"target must be a point (3,) [m], got {target!r}") from err
        if pt.shape != (3,):
            raise InvalidInputError(f"target must be a point (3,) [m], got shape {pt.shape}")
        return bearing_function(pt, self.seekers)

    def measure(self, target: Any, rng: np.random.Generator, model: str = "exp") -> np.ndarray:
        """Noisy bearings (n, 3) of ``target`` drawn with ``rng`` (model of (3.3)-(3.7))."""
        return perturb_bearings(self.bearings_to(target), self._draw_cov, rng, model)

    @property
    def _draw_cov(self) -> np.ndarray:
        # one (3, 3) covariance when the noise is one σ for all (same draws as isotropic_cov)
        return isotropic_cov(self.sigma) if isinstance(self.sigma, float) else self.covariances

    def monte_carlo(self, target: Any, rng: np.random.Generator, runs: int, *,
                    eps: float = 1e-4, max_iter: int = 50, model: str = "exp") -> dict:
        """``runs`` noisy localizations of a static ``target`` (the validation of §3.5.1-3.5.2).

        One batched Algorithm 1 call (:func:`~hmas.estimation.localization.localize_batch`) on
        ``runs`` bearing sets drawn with ``rng``; failed trials are excluded from the
        statistics and listed under ``failed``.

        Returns
        -------
        dict
            ``seekers`` (n, 3); at the true target: ``theta_M`` [rad], ``J`` [1/m⁶] (and
            ``J_closed_form`` (3.24) for one σ), ``cond``, ``theoretical_cov`` (3.19) [m²];
            over the trials: ``empirical_mean`` (3,) [m] and its ``empirical_mean_se``,
            ``empirical_cov`` (3.27), ``theoretical_cov_at_estimates`` (mean of (3.19) at each
            estimate), their traces (``trace_empirical`` with ``trace_empirical_se`` for
            Gaussian data, ``trace_theoretical``, ``trace_theoretical_at_estimates``), sorted
            eigenvalues (``eig_*``), ``cond_empirical``, ``max_iterations``,
            ``mean_iterations``, ``iterations_histogram``, ``converged`` (count), ``failed``
            (trial -> reason) and ``estimates`` (runs, 3) [m] (NaN for failed trials).
        """
        if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 2:
            raise InvalidInputError(f"runs must be an integer >= 2 (the empirical covariance "
                                    f"divides by N - 1), got {runs!r}")
        pt, P = np.asarray(target, dtype=float), self.seekers
        b = self.bearings_to(pt)
        B = perturb_bearings(np.broadcast_to(b, (runs,) + b.shape), self._draw_cov, rng, model)
        res = localize_batch(P, B, **self._noise, eps=eps, max_iter=max_iter)
        E = res.estimate[res.ok]
        if E.shape[0] < 2:
            raise DegenerateGeometryError(f"fewer than 2 of {runs} trials could be localized: "
                                          f"{list(res.errors().values())[:3]}")
        Ce = np.cov(E.T, ddof=1)  # (3.27)
        H = information_matrix(pt, P, **self._noise)
        Ct = np.linalg.inv(H)  # (3.19) at the true target
        Cm = res.covariance[res.ok].mean(axis=0)  # mean of (3.19) at each estimate
        its = res.iterations[res.ok]
        return {
            "seekers": np.array(P), "theta_M": float(theta_M(b)), "J": float(np.linalg.det(H)),
            "J_closed_form": float(reward_J_closed_form(pt, P, self.sigma))
            if isinstance(self.sigma, float) else None,
            "cond": float(condition_number(Ct)),
            "empirical_mean": E.mean(axis=0),
            "empirical_mean_se": np.sqrt(np.diag(Ce) / E.shape[0]),
            "empirical_cov": Ce, "theoretical_cov": Ct, "theoretical_cov_at_estimates": Cm,
            "trace_empirical": float(np.trace(Ce)),
            # standard error of tr(Ĉ) for Gaussian data: sqrt(2 tr(C²) / (N - 1))
            "trace_empirical_se": float(np.sqrt(2.0 * np.trace(Ce @ Ce) / (E.shape[0] - 1))),
            "trace_theoretical": float(np.trace(Ct)),
            "trace_theoretical_at_estimates": float(np.trace(Cm)),
            "eig_empirical": np.linalg.eigvalsh(Ce), "eig_theoretical": np.linalg.eigvalsh(Ct),
            "eig_theoretical_at_estimates": np.linalg.eigvalsh(Cm),
            "cond_empirical": float(condition_number(Ce)),
            "max_iterations": int(its.max()) if its.size else None,
            "mean_iterations": float(its.mean()) if its.size else None,
            "iterations_histogram": np.bincount(its, minlength=1).tolist(),
            "converged": int(np.sum(res.converged)),
            "failed": {str(k): v for k, v in res.errors().items()},
            "estimates": res.estimate,
        }

    def localize(self, bearings: Any, *, initial: Any = None, eps: float = 1e-4,
                 max_iter: int = 50) -> LocalizationResult:
        """Algorithm 1 (IWLS) on measured ``bearings`` (n, 3) with this team's noise weight."""
        return localize(self.seekers, bearings, **self._noise, initial=initial, eps=eps,
                        max_iter=max_iter)

    def information(self, at: Any) -> np.ndarray:
        """Information matrix ``Σ^-1`` (3.18) (3, 3) [1/m²] at the point ``at`` (3,) [m]."""
        return information_matrix(np.asarray(at, dtype=float), self.seekers, **self._noise)

    def build(self, target: Any, rng: np.random.Generator,
              params: ActiveSensingParams | None = None, *, probes: Sequence[Probe] = (),
              events: Sequence[Event] = ()) -> Simulation:
        """The active-sensing :class:`~hmas.sim.engine.Simulation` from these positions (see
        :func:`build_active_sensing`)."""
        return build_active_sensing(self.seekers, target, rng, **self._noise, params=params,
                                    probes=probes, events=events)

    def active_sensing(self, target: Any, rng: np.random.Generator,
                       params: ActiveSensingParams | None = None,
                       seed: int | None = None) -> ActiveSensingResult:
        """Run active sensing from these positions (see :func:`run_active_sensing`)."""
        return run_active_sensing(self.seekers, target, rng, **self._noise, params=params,
                                  seed=seed)
