"""Distributed localization and active sensing on a communication graph, on the engine.

The closed loop of :mod:`hmas.sim.systems.active_sensing` with the centralized parts replaced:

* plant: single-integrator seekers ``ṗ_i = u_i`` (3.1), state (n, 3) [m], Euler step (exact for a
  held command);
* stages, every ``T``: ``"positions"``, ``"bearings"`` (:class:`RangeBearingSensor`: noisy
  bearings, NaN for a seeker farther than ``sensing_range`` from the target: it does not see
  it), ``"estimate"`` (:class:`DistributedIWLSStage`: :func:`distributed_localize`, each seeker
  warm-started at its own previous estimate; the graph is rebuilt from the positions every
  sample for the position-dependent kinds);
* controller ``"velocity"`` (:class:`DistributedActiveSensingController`): each seeker's own part
  of ``∇ det(FIM)`` from its own estimate and consensus information;
* a probe recording :class:`DistributedSensingResult`'s series, one final sample at ``K T``.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hmas.control.distributed_active_sensing import distributed_active_sensing_control
from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.estimation.distributed import (
    GRAPH_KINDS,
    CommGraph,
    DistributedLocalizationResult,
    distributed_localize,
    make_graph,
)
from hmas.estimation.localization import (
    condition_number,
    information_matrix,
    noise_covariances,
)
from hmas.sim.engine import OdePlant, Probe, Simulation
from hmas.sim.systems.active_sensing import (
    BearingSensor,
    SeekerPositions,
    _frozen,
    check_loop_settings,
    single_integrator,
)

__all__ = ["DistributedSensingParams", "DistributedSensingResult",
           "RangeBearingSensor", "DistributedIWLSStage", "DistributedActiveSensingController",
           "build_distributed_sensing", "run_distributed_sensing"]


@dataclass(frozen=True)
class DistributedSensingParams:
    """Closed-loop settings.

    Attributes
    ----------
    gain : float           k of (3.21) [-]
    period : float         T [s] (sensing, estimation, control, plant step)
    duration : float       simulated time [s]
    graph : str            one of GRAPH_KINDS
    radius : float | None  random_geometric range [m]
    k : int | None         knn neighbours
    rounds : int | None    consensus rounds per sum (None: from consensus_tol)
    consensus_tol : float  relative consensus error bound when rounds is None
    sensing_range : float | None  [m]; farther seekers do not see the target
    eps : float, max_iter : int   Algorithm 1 settings
    """

    gain: float = 0.002
    period: float = 0.1
    duration: float = 10.0
    graph: str = "ring"
    radius: float | None = None
    k: int | None = None
    rounds: int | None = None
    consensus_tol: float = 1e-12
    sensing_range: float | None = None
    eps: float = 1e-4
    max_iter: int = 50

    def __post_init__(self) -> None:
        if self.graph not in GRAPH_KINDS:
            raise InvalidConfigError(f"unknown graph {self.graph!r}; accepted: "
                                     f"{', '.join(GRAPH_KINDS)}")
        check_loop_settings(self, ("gain", "period", "duration", "eps", "consensus_tol"))

    @property
    def steps(self) -> int:
        """``K = round(duration / period)``."""
        return int(round(self.duration / self.period))


@dataclass(frozen=True)
class DistributedSensingResult:
    """Series of a distributed closed loop (K + 1 samples).

    Attributes
    ----------
    t : (K+1,) [s]
    seekers : (K+1, n, 3) [m]
    estimates : (K+1, n, 3) [m]        every seeker's own estimate
    J_true, cond_true : (K+1,)        det / c_Σ of (3.19) at the true target
    J_estimate : (K+1,)               mean over seekers of det of their consensus information
    messages : (K+1,) int             messages of the sample's distributed IWLS
    rounds : (K+1,) int
    disagreement_m : (K+1,) [m]       largest distance between two seekers' estimates
    visible : (K+1, n) bool
    seed : int or None
    stop_reason : str
    """

    t: np.ndarray
    seekers: np.ndarray
    estimates: np.ndarray
    J_true: np.ndarray
    cond_true: np.ndarray
    J_estimate: np.ndarray
    messages: np.ndarray
    rounds: np.ndarray
    disagreement_m: np.ndarray
    visible: np.ndarray
    seed: int | None = None
    stop_reason: str = "timeout"


@dataclass
class RangeBearingSensor(BearingSensor):
    """Stage ``"bearings"``: noisy bearings (n, 3) to a static target
    (:class:`~hmas.sim.systems.active_sensing.BearingSensor`, model "exp"); NaN rows for
    seekers farther than ``sensing_range`` [m] (None: every seeker sees it; give it by
    keyword)."""

    sensing_range: float | None = None

    def measure(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray:
        b = super().measure(t, x, signals)
        if self.sensing_range is not None:
            far = np.linalg.norm(x - self.target, axis=1) > self.sensing_range
            b[far] = np.nan
        return b


@dataclass
class DistributedIWLSStage:
    """Stage ``"estimate"``: :func:`distributed_localize` on ``positions`` and ``bearings``,
    each seeker warm-started at its own previous estimate (where it has one)."""

    period: float
    params: DistributedSensingParams
    cov: np.ndarray
    graph: CommGraph | None = None
    name: str = "estimate"
    last: np.ndarray | None = field(default=None, repr=False)

    def measure(self, t: float, x: np.ndarray, signals: dict) -> DistributedLocalizationResult:
        pr = self.params
        g = self.graph
        if g is None or pr.graph in ("random_geometric", "knn"):
            g = make_graph(pr.graph, signals["positions"], radius=pr.radius, k=pr.k)
        init = None
        if self.last is not None and np.all(np.isfinite(self.last)):
            init = self.last
        res = distributed_localize(signals["positions"], signals["bearings"], g, cov=self.cov,
                                   rounds=pr.rounds, consensus_tol=pr.consensus_tol,
                                   initial=init, eps=pr.eps, max_iter=pr.max_iter)
        self.last = res.estimates
        return res


@dataclass
class DistributedActiveSensingController:
    """Controller ``"velocity"``: each seeker's ``k P(b̂_i) ∂J/∂p_i`` from its own estimate."""

    period: float
    gain: float
    cov: np.ndarray
    name: str = "velocity"

    def step(self, t: float, signals: dict) -> np.ndarray:
        res: DistributedLocalizationResult = signals["estimate"]
        return distributed_active_sensing_control(res.estimates, signals["positions"],
                                                  res.information, self.gain, cov=self.cov)


def build_distributed_sensing(seekers0: Any, target: Any, rng: np.random.Generator,
                              sigma: Any = None, cov: Any = None,
                              params: DistributedSensingParams | None = None) -> Simulation:
    """The distributed closed loop as a :class:`~hmas.sim.engine.Simulation` (not yet run).

    Parameters
    ----------
    seekers0 : array_like (n, 3) [m]
    target : array_like (3,) [m]   true static target (draws the bearings, ``*_true`` series)
    rng : numpy.random.Generator    bearing noise
    sigma, cov                      bearing noise ``Σ_v̄`` (also the estimator's weight)
    params : DistributedSensingParams
    """
    params = params or DistributedSensingParams()
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError("rng must be a numpy.random.Generator")
    p = np.array(seekers0, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2 or not np.all(np.isfinite(p)):
        raise InvalidInputError(f"seekers0 must be finite and shaped (n, 3), n >= 2, got "
                                f"{p.shape}")
    pt = np.asarray(target, dtype=float)
    if pt.shape != (3,) or not np.all(np.isfinite(pt)):
        raise InvalidInputError(f"target must be a finite (3,) position, got {pt!r}")
    C = _frozen(noise_covariances(p.shape[0], sigma, cov))  # checked once
    T = params.period
    graph = None if params.graph in ("random_geometric", "knn") else make_graph(
        params.graph, p, radius=params.radius, k=params.k)

    def probe(t: float, x: np.ndarray, sig: dict) -> dict:
        res: DistributedLocalizationResult = sig["estimate"]
        Ht = information_matrix(pt, x, cov=C)
        Je = np.linalg.det(res.information[res.ok]) if res.ok.any() else np.array([np.nan])
        return {"t": t, "seekers": x, "estimates": res.estimates, "J_true": np.linalg.det(Ht),
                "cond_true": condition_number(Ht), "J_estimate": float(np.mean(Je)),
                "messages": res.messages, "rounds": res.rounds,
                "disagreement_m": res.disagreement_m,
                "visible": np.all(np.isfinite(sig["bearings"]), axis=1)}

    return Simulation(
        OdePlant(single_integrator, None, T, method="euler"), p,
        stages=[SeekerPositions(T),
                RangeBearingSensor(T, pt, C, rng, sensing_range=params.sensing_range),
                DistributedIWLSStage(T, params, C, graph)],
        controllers=[DistributedActiveSensingController(T, params.gain, C)],
        probes=[Probe(probe, T)])


def run_distributed_sensing(seekers0: Any, target: Any, rng: np.random.Generator,
                            sigma: Any = None, cov: Any = None,
                            params: DistributedSensingParams | None = None,
                            seed: int | None = None) -> DistributedSensingResult:
    """Run the distributed closed loop (see :func:`build_distributed_sensing`); ``seed`` is
    recorded (the seed ``rng`` was made from)."""
    params = params or DistributedSensingParams()
    sim = build_distributed_sensing(seekers0, target, rng, sigma, cov, params)
    out = sim.run(params.steps * params.period, final_sample=True)
    r = out.records
    return DistributedSensingResult(
        t=r["t"], seekers=r["seekers"], estimates=r["estimates"], J_true=r["J_true"],
        cond_true=r["cond_true"], J_estimate=r["J_estimate"],
        messages=r["messages"].astype(np.int64), rounds=r["rounds"].astype(np.int64),
        disagreement_m=r["disagreement_m"], visible=r["visible"].astype(bool), seed=seed,
        stop_reason=out.stop_reason)
