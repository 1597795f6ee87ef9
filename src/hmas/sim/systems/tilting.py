"""The tilting-quadrotor closed loop of thesis ch. 4 on the engine of :mod:`hmas.sim.engine`.

Fly trajectory ``k`` of Table 4.4 with the NMPC or the feedback linearisation in a few lines::

    from hmas.sim.systems.tilting import fly
    res = fly(2, "NMPC")                      # authors_code parameters, 20 s, physical plant
    res.metrics["e_p_cm"], res.metrics["e_theta_mrad"]
    res = fly(2, "FL", plant=with_mismatch(get_params("authors_code"), k_m=0.2))

Parts (all engine parts, no loop of their own):

* **plant** :class:`TiltingPlantStep`: the accurate multibody model (one RK4 step of 1 ms,
  :func:`hmas.models.integrators.rk4_step`) with the eight low-level PIDs (4.33) in the loop,
  advanced one *controller interval* per engine step by one call of
  :func:`hmas.control.tilting.plant.plant_interval` (the CasADi step compiled to C when a
  compiler is available, the same bits). Its state is the accurate-model state
  (25,) followed by the PID state (16,);
* **stages** ``"state"`` (full-state feedback, as in the thesis: the accurate-model state) and
  ``"reference"`` (:class:`TrajectoryReference`: the smoothed trajectory (4.34)-(4.35) and its
  derivatives over the controller's horizon);
* **controllers**, outer to inner: ``"nmpc"`` (:class:`NmpcCommand`, one RTI step per 10 ms
  sample) or ``"fl"`` (:class:`FlCommand`, at ``fl_period``), then ``"actuators"``
  (:class:`ActuatorLimiter`, :func:`hmas.control.tilting.limits.actuator_limits`), whose output
  ``[α̇_r (4), w_r (4)]`` the plant holds over the interval;
* **probe** logging ``t``, ``x`` (25,) and ``p_ref`` (3,) every ``log_every`` samples (NMPC) or
  every ``Ts`` (FL);
* **event** ``"diverged"`` (the '-' of Tables 4.4-4.5), checked after each plant step: the
  position error exceeds ``diverge_pos_m`` (2 m) or the attitude error angle exceeds
  ``diverge_att_rad`` (1 rad); a non-finite state stops the run as the engine's
  ``"divergence"``.

The vehicle starts in coplanar hover at the origin, where the smoothed reference also starts.
Metrics over the window ``[t_start, duration]``: ``e_p_cm`` mean position error norm [cm] and
``e_theta_mrad`` mean attitude error angle ``2 acos|q_w|`` [mrad] (the reference attitude is
the identity).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field, fields, replace

import numpy as np

from hmas.control.tilting.fl import BatchFeedbackLinearization, FeedbackLinearization
from hmas.control.tilting.limits import ActuatorLimitsBatch, actuator_limits, attitude_error_angle
from hmas.control.tilting.nmpc import TiltingNmpc, nmpc_references
from hmas.control.tilting.plant import initial_pid_state, plant_interval
from hmas.control.tilting.trajectory import InfinityTrajectory, trajectory
from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.models.tilting.params import WEIGHT_SETS, TiltingParams, get_params
from hmas.sim.engine import BatchSimulation, Event, Probe, Simulation, ticks_per_period

__all__ = ["SimConfig", "SimResult", "TiltingPlantStep", "TrajectoryReference", "FullState",
           "NmpcCommand", "FlCommand", "ActuatorLimiter", "build_loop", "simulate", "fly",
           "trace", "TiltingPlantBatch", "build_fl_batch", "simulate_many"]

CONTROLLERS = ("NMPC", "FL")


@dataclass(frozen=True)
class SimConfig:
    """Settings of one closed-loop run (times in seconds).

    Attributes
    ----------
    controller : {"NMPC", "FL"}
    duration : float
        Simulated time [s].
    t_start : float
        Start of the error window [s] (``0 <= t_start < duration``).
    dt : float
        Plant and PID step [s] (1 ms in the thesis).
    Ts : float
        NMPC sample time [s] (10 ms).
    fl_period : float
        FL period [s] (1 ms as in the authors' FL set-up; a multiple of ``dt``).
    N : int
        NMPC horizon (30; 50 / 60 for NMPCe).
    backend : str
        NMPC backend (``"casadi"``, ``"acados"``, ``"ipopt"``, ``"auto"``).
    variant : {"physical", "thesis"}
        Accurate-model variant of the plant (errata: rotor-model conservation).
    rotor_feedback : str
        What the NMPC reads as its rotor state (see :class:`TiltingNmpc`).
    weights : str
        NMPC weight set (``"table_4_3"`` or ``"authors_repo"``).
    terminal_weights : str
        Weight set of the terminal cost ("" = ``weights``, as in the authors' code).
    diverge_pos_m, diverge_att_rad : float
        Divergence thresholds [m], [rad].
    fault_at_step : int
        Inject ``fault_count`` solver faults at this NMPC step (-1: none).
    log_every : int
        Controller samples between logged states (NMPC; FL logs every ``Ts``).
    codegen : bool
        CasADi NMPC (``backend="casadi"``, or ``"auto"`` without acados): QP data compiled to
        C (:class:`hmas.control.tilting.nmpc.TiltingNmpc` ``casadi_codegen``; same bits).
    nmpc_options : dict, optional
        Extra options of the NMPC backend (:func:`hmas.control.nmpc.build_solver`), e.g.
        ``{"qp_mu0_clear": None}``; ``None``: the backend's defaults.
    """

    controller: str = "NMPC"
    duration: float = 20.0
    t_start: float = 5.0
    dt: float = 1e-3
    Ts: float = 0.01
    fl_period: float = 1e-3
    N: int = 30
    backend: str = "casadi"
    variant: str = "physical"
    rotor_feedback: str = "command"
    weights: str = "table_4_3"
    terminal_weights: str = ""
    diverge_pos_m: float = 2.0
    diverge_att_rad: float = 1.0
    fault_at_step: int = -1
    fault_count: int = 1
    log_every: int = 1
    codegen: bool = False
    nmpc_options: dict | None = None

    def __post_init__(self) -> None:
        if self.controller not in CONTROLLERS:
            raise InvalidConfigError(f"controller must be 'NMPC' or 'FL', got {self.controller!r}")
        for w in (self.weights, self.terminal_weights or self.weights):
            if w not in WEIGHT_SETS:
                raise InvalidConfigError(
                    f"unknown NMPC weight set {w!r}; accepted: {', '.join(WEIGHT_SETS)}")
        if self.nmpc_options is not None and not isinstance(self.nmpc_options, dict):
            raise InvalidConfigError(f"nmpc_options must be a dict of backend options or "
                                     f"None, got {type(self.nmpc_options).__name__}")
        if not 0 <= self.t_start < self.duration:
            raise InvalidConfigError(f"need 0 <= t_start < duration, got t_start = "
                                     f"{self.t_start}, duration = {self.duration}")

    @property
    def period(self) -> float:
        """Controller period [s]: ``Ts`` for the NMPC, ``fl_period`` for the FL."""
        return self.Ts if self.controller == "NMPC" else self.fl_period


@dataclass
class SimResult:
    """Outcome of one closed-loop run.

    Attributes
    ----------
    metrics : dict
        ``e_p_cm``, ``e_theta_mrad``, ``e_p_max_cm`` (None when diverged), ``diverged``,
        ``diverged_reason``, ``diverged_at_s``, solver statistics, wall time, ...
    t : ndarray, shape (K,)
        Logged times [s].
    x : ndarray, shape (K, 25)
        Logged accurate-model states.
    p_ref : ndarray, shape (K, 3)
        Reference positions [m] at ``t``.
    solve_s : ndarray
        NMPC solve time of every sample [s] (empty for the FL).
    """

    metrics: dict
    t: np.ndarray
    x: np.ndarray
    p_ref: np.ndarray
    solve_s: np.ndarray = field(default_factory=lambda: np.zeros(0))


class TiltingPlantStep:
    """Engine plant: accurate model + PIDs advanced one controller interval per step.

    The state is ``[x (25), s (16)]``: accurate-model state and PID state; the command is
    ``[α̇_r (4) rad/s, w_r (4) rad/s]``, held over the interval.

    Parameters
    ----------
    params : TiltingParams
        Plant parameters (may differ from the controller's: mismatch studies).
    variant : {"physical", "thesis"}
    dt : float
        Plant/PID step [s].
    interval : float
        Engine step = controller interval [s]; a whole multiple of ``dt``.
    """

    def __init__(self, params: TiltingParams, variant: str = "physical", dt: float = 1e-3,
                 interval: float = 0.01) -> None:
        self.params = params
        self.variant = variant
        self.dt = float(interval)
        self.substeps = ticks_per_period(interval, dt, "controller period")
        self._f = plant_interval(params, variant, float(dt), self.substeps)

    def initial_state(self, x0: np.ndarray | None = None) -> np.ndarray:
        """``[x0, PIDs in equilibrium with x0]`` (41,); hover at the origin by default."""
        x0 = self.params.hover_state() if x0 is None else np.asarray(x0, dtype=float)
        x0 = x0.reshape(-1)
        if x0.shape != (25,):
            raise InvalidInputError(f"plant state must have length 25, got {x0.shape}")
        return np.concatenate([x0, initial_pid_state(self.params, x0)])

    def step(self, xs: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """Advance ``[x, s]`` by one interval with the references ``u`` (8,) held."""
        return self._f(xs, u)


class FullState:
    """Stage ``"state"``: the accurate-model state (25,) (full-state feedback, thesis §4.4)."""

    name = "state"

    def __init__(self, period: float) -> None:
        self.period = period

    def measure(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray:
        return x[:25].copy()


class TrajectoryReference:
    """Stage ``"reference"``: derivatives of the reference over the controller's horizon.

    ``measure`` returns an array (order + 1, horizon + 1, 3): derivative, node, axis. The
    whole grid is evaluated once, at construction.

    Parameters
    ----------
    traj : InfinityTrajectory
    period : float
        Controller period [s] (spacing of the horizon nodes).
    duration : float
        Last sample time [s].
    horizon : int
        Nodes after the current one (N for the NMPC, 0 for the FL).
    order : int
        Highest derivative (1 for the NMPC: position and velocity; 3 for the FL).
    """

    name = "reference"

    def __init__(self, traj: InfinityTrajectory, period: float, duration: float,
                 horizon: int = 0, order: int = 3) -> None:
        self.period = period
        self.horizon = int(horizon)
        steps = int(round(duration / period))
        self._D = traj.derivatives(np.arange(steps + self.horizon + 1) * period, order)

    def index(self, t: float) -> int:
        return int(round(t / self.period))

    def position(self, t: float) -> np.ndarray:
        """Reference position [m] (3,) at sample time ``t``."""
        return self._D[0, self.index(t)]

    def measure(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray:
        k = self.index(t)
        return self._D[:, k:k + self.horizon + 1]


class NmpcCommand:
    """Controller ``"nmpc"``: one RTI step of :class:`TiltingNmpc` per sample.

    Returns ``(α̇_r (4), w_r (4))`` before the actuator limits. ``fault_at_step`` injects
    ``fault_count`` solver faults at that sample (robustness tests).
    """

    name = "nmpc"

    def __init__(self, nmpc: TiltingNmpc, period: float, fault_at_step: int = -1,
                 fault_count: int = 1) -> None:
        self.nmpc, self.period = nmpc, period
        self.fault_at_step, self.fault_count = int(fault_at_step), int(fault_count)
        self._k = 0

    def step(self, t: float, signals: dict):
        D = signals["reference"]
        Y, YN, P = nmpc_references(D[0], D[1])
        if self._k == self.fault_at_step:
            self.nmpc.solver.inject_fault(self.fault_count)
        self._k += 1
        return self.nmpc.control(signals["state"], Y, YN, P)


class FlCommand:
    """Controller ``"fl"``: :class:`FeedbackLinearization` on the current reference node."""

    name = "fl"

    def __init__(self, fl: FeedbackLinearization, period: float) -> None:
        self.fl, self.period = fl, period

    def step(self, t: float, signals: dict):
        return self.fl.control(signals["state"], signals["reference"][:, 0, :])


class ActuatorLimiter:
    """Controller ``"actuators"``: limits of :func:`actuator_limits` on the upstream command;
    returns the plant command ``[α̇_r (4), w_r (4)]``."""

    name = "actuators"

    def __init__(self, upstream: str, params: TiltingParams, period: float) -> None:
        self.upstream, self.params, self.period = upstream, params, period

    def step(self, t: float, signals: dict) -> np.ndarray:
        ad, wr = signals[self.upstream]
        ad, wr = actuator_limits(ad, wr, signals["state"], self.params)
        return np.concatenate([np.asarray(ad, float).reshape(4), np.asarray(wr, float).reshape(4)])


def _divergence_check(ref: TrajectoryReference, cfg: SimConfig):
    """``check(t, xs, signals) -> reason or None`` of the ``"diverged"`` event (one world)."""
    # attitude: |q_w| / |q| above cos(limit / 2) (with a margin far above rounding) means
    # the angle is below the limit; only near it is the exact angle computed
    c_safe = math.cos(0.5 * cfg.diverge_att_rad) + 1e-9

    def check(t: float, xs: np.ndarray, signals: dict) -> str | None:
        d = xs[0:3] - ref.position(t)
        ep = math.sqrt(d.dot(d))  # np.linalg.norm of a vector: sqrt(x.dot(x)), same bits
        if ep > cfg.diverge_pos_m:
            return f"position error {ep:.4g} m > limit {cfg.diverge_pos_m:g} m"
        qw, qx, qy, qz = xs[3:7].tolist()
        n2 = qw * qw + qx * qx + qy * qy + qz * qz
        if n2 > 0 and abs(qw) > c_safe * math.sqrt(n2):
            return None
        ea = float(attitude_error_angle(xs[3:7]))
        if ea > cfg.diverge_att_rad:
            return f"attitude error {ea:.4g} rad > limit {cfg.diverge_att_rad:g} rad"
        return None

    return check


def _divergence(ref: TrajectoryReference, cfg: SimConfig) -> Event:
    return Event("diverged", _divergence_check(ref, cfg), when="step")


def build_loop(traj: InfinityTrajectory, ctrl_params: TiltingParams,
               plant_params: TiltingParams | None = None,
               cfg: SimConfig = SimConfig(), *,
               plant_step=None) -> tuple[Simulation, dict]:
    """Assemble the closed loop (module docstring) without running it.

    Parameters
    ----------
    traj : InfinityTrajectory
        Reference (e.g. :func:`hmas.control.tilting.trajectory.trajectory` ``(k)``).
    ctrl_params : TiltingParams
        Parameters the controller believes.
    plant_params : TiltingParams, optional
        Parameters of the plant (default: ``ctrl_params``).
    cfg : SimConfig
    plant_step : engine plant, optional
        Another plant with the state layout and command of :class:`TiltingPlantStep`, its
        ``dt`` the controller period and an ``initial_state()`` (e.g.
        :class:`hmas.interop.mujoco_tilting.MujocoTiltingPlant`); default
        ``TiltingPlantStep(plant_params, cfg.variant, cfg.dt, cfg.period)``.

    Returns
    -------
    (Simulation, dict)
        The engine simulation, and its parts by name (``plant``, ``reference``,
        ``controller``: the :class:`TiltingNmpc` or :class:`FeedbackLinearization`).
    """
    plant_params = ctrl_params if plant_params is None else plant_params
    period = cfg.period
    if plant_step is None:
        plant = TiltingPlantStep(plant_params, cfg.variant, cfg.dt, period)
    elif abs(float(plant_step.dt) - period) > 1e-12:
        raise InvalidConfigError(f"plant_step.dt = {plant_step.dt} s must be the controller "
                                 f"period {period} s")
    else:
        plant = plant_step
    xs0 = plant.initial_state()
    x0 = xs0[:25]
    if cfg.controller == "NMPC":
        ctrl = TiltingNmpc(ctrl_params, N=cfg.N, Ts=cfg.Ts, backend=cfg.backend,
                           rotor_feedback=cfg.rotor_feedback, weights=WEIGHT_SETS[cfg.weights],
                           terminal_weights=WEIGHT_SETS[cfg.terminal_weights or cfg.weights],
                           casadi_codegen=cfg.codegen, options=cfg.nmpc_options)
        ctrl.reset(x0)
        ref = TrajectoryReference(traj, period, cfg.duration, horizon=cfg.N, order=1)
        command = NmpcCommand(ctrl, period, cfg.fault_at_step, cfg.fault_count)
        log_every = max(1, int(cfg.log_every))
    else:
        ctrl = FeedbackLinearization(ctrl_params, dt=period)
        ctrl.reset(x0)
        ref = TrajectoryReference(traj, period, cfg.duration, horizon=0, order=3)
        command = FlCommand(ctrl, period)
        log_every = max(1, int(round(cfg.Ts / period)))

    def log(t: float, xs: np.ndarray, signals: dict) -> dict:
        return {"t": t, "x": xs[:25].copy(), "p_ref": signals["reference"][0, 0]}

    sim = Simulation(plant, xs0, stages=[FullState(period), ref],
                     controllers=[command, ActuatorLimiter(command.name, plant_params, period)],
                     probes=[Probe(log, log_every * period)],
                     events=[_divergence(ref, cfg)])
    return sim, {"plant": plant, "reference": ref, "controller": ctrl}


def simulate(traj: InfinityTrajectory, ctrl_params: TiltingParams,
             plant_params: TiltingParams | None = None,
             cfg: SimConfig = SimConfig()) -> SimResult:
    """Run one closed loop (:func:`build_loop`) and compute its metrics.

    Never raises on controller failure or divergence: both are counted in the metrics.
    """
    plant_params = ctrl_params if plant_params is None else plant_params
    sim, parts = build_loop(traj, ctrl_params, plant_params, cfg)
    wall0 = time.perf_counter()
    res = sim.run(cfg.duration, final_sample=True)
    wall = time.perf_counter() - wall0
    ctrl = parts["controller"]
    stats = ctrl.stats if cfg.controller == "NMPC" else {"fallbacks": ctrl.fallbacks}
    return _sim_result(res, parts["reference"], cfg, ctrl_params, plant_params, wall, stats,
                       ctrl.backend if cfg.controller == "NMPC" else None)


def _sim_result(res, ref: TrajectoryReference, cfg: SimConfig, ctrl_params: TiltingParams,
                plant_params: TiltingParams, wall: float, stats: dict,
                backend: str | None) -> SimResult:
    """:class:`SimResult` of a finished engine run ``res`` (one world): the log, the state
    that crossed a divergence threshold, the window metrics and the controller's ``stats``
    (NMPC: :attr:`TiltingNmpc.stats`; FL: ``{"fallbacks": n}``)."""
    rec = res.records
    t_arr, x_arr, pr_arr = rec["t"], rec["x"], rec["p_ref"]
    diverged = res.stop_reason in ("diverged", "divergence")
    reason, t_div = "", None
    if diverged:  # the state that crossed the threshold is logged too (figures mark it)
        t_div, _, reason = res.events[-1]
        t_arr = np.append(t_arr, res.t)
        x_arr = np.vstack([x_arr, res.x[None, :25]])
        pr_arr = np.vstack([pr_arr, ref.position(res.t)[None]])
    is_nmpc = cfg.controller == "NMPC"
    metrics: dict = {"controller": cfg.controller, "diverged": diverged,
                     "diverged_reason": reason, "diverged_at_s": t_div,
                     "duration_s": cfg.duration, "window_s": [cfg.t_start, cfg.duration],
                     "wall_time_s": wall, "plant_params": plant_params.name,
                     "ctrl_params": ctrl_params.name, "variant": cfg.variant,
                     "weights": cfg.weights if is_nmpc else None,
                     "terminal_weights": (cfg.terminal_weights or cfg.weights) if is_nmpc
                     else None}
    finite = np.all(np.isfinite(x_arr), axis=1)
    win = (t_arr >= cfg.t_start) & finite
    if diverged or not np.any(win):
        metrics["e_p_cm"] = None
        metrics["e_theta_mrad"] = None
    else:
        ep = np.linalg.norm(x_arr[win, 0:3] - pr_arr[win], axis=1)
        metrics["e_p_cm"] = float(100.0 * ep.mean())
        metrics["e_theta_mrad"] = float(1000.0 * attitude_error_angle(x_arr[win, 3:7]).mean())
        metrics["e_p_max_cm"] = float(100.0 * ep.max())
    solve = np.zeros(0)
    if is_nmpc:
        solve = np.asarray(stats["solve_times_s"], dtype=float)
        metrics.update({
            "N": cfg.N, "backend": backend,
            "solve_ms_median": float(1e3 * np.median(solve)) if solve.size else None,
            "solve_ms_p99": float(1e3 * np.percentile(solve, 99)) if solve.size else None,
            "solve_ms_max": float(1e3 * solve.max()) if solve.size else None,
            "fallbacks": int(stats["fallbacks"]), "nmpc_steps": int(stats["steps"]),
        })
    else:
        metrics["fallbacks"] = int(stats["fallbacks"])
    sim_time = float(t_arr[-1])
    metrics["simulated_s"] = sim_time
    metrics["real_time_factor"] = sim_time / wall if wall > 0 else None
    return SimResult(metrics=metrics, t=t_arr, x=x_arr, p_ref=pr_arr, solve_s=solve)


# ---------------------------------------------------------------------------- batched FL worlds
class TiltingPlantBatch:
    """Engine plant of ``B`` worlds: :class:`TiltingPlantStep` of each world in one step.

    The state is ``(B, 41)``: each row ``[x (25), s (16)]`` as in :class:`TiltingPlantStep`;
    the command ``(B, 8)``. One call steps every world through its compiled plant step
    (:func:`hmas.control.nmpc.native.native_batch_function`: the libraries of the one-world
    plant, so each world gets its one-world bits); without a compiler, one
    :func:`hmas.control.tilting.plant.plant_interval` call per world.

    Parameters
    ----------
    plants : sequence of (TiltingParams, str)
        Plant parameters and accurate-model variant of each world.
    dt : float
        Plant/PID step [s].
    interval : float
        Engine step = controller interval [s]; a whole multiple of ``dt``.
    """

    def __init__(self, plants, dt: float = 1e-3, interval: float = 0.01) -> None:
        from hmas.control.nmpc.casadi_backend import default_cache_dir
        from hmas.control.nmpc.native import native_batch_function
        from hmas.control.tilting.plant import _single_step

        self.plants = [(p, str(v)) for p, v in plants]
        if not self.plants:
            raise InvalidInputError("a plant batch needs at least one world")
        self.B = len(self.plants)
        self.dt = float(interval)
        self.substeps = ticks_per_period(interval, dt, "controller period")
        self._nb = native_batch_function([_single_step(p, v, float(dt)) for p, v in self.plants],
                                         default_cache_dir())
        self._ones = None if self._nb is not None else [
            plant_interval(p, v, float(dt), self.substeps) for p, v in self.plants]
        self._u = np.zeros((self.B, 8))  # mean-torque output of the step, not used

    def initial_state(self) -> np.ndarray:
        """``(B, 41)``: each world's :meth:`TiltingPlantStep.initial_state` (hover)."""
        return np.stack([np.concatenate([p.hover_state(), initial_pid_state(p, p.hover_state())])
                         for p, _ in self.plants])

    def step(self, xs: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """Advance every world by one interval with its command row ``u`` held; a new
        array."""
        u = np.ascontiguousarray(u, dtype=float)
        if self._nb is None:
            return np.stack([one(xs[b], u[b]) for b, one in enumerate(self._ones)])
        cur = xs
        for _ in range(self.substeps):  # the one-world loop's copies are pure copies
            nxt = np.empty_like(xs)
            self._nb(None, [cur[:, :25], cur[:, 25:], u], [nxt[:, :25], nxt[:, 25:], self._u])
            cur = nxt
        return cur


class _BatchState:
    """Stage ``"state"`` of a batch: the accurate-model states ``(B, 25)`` (a view)."""

    name = "state"

    def __init__(self, period: float) -> None:
        self.period = period

    def measure(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray:
        return x[:, :25]


class _BatchReference:
    """Stage ``"reference"`` of a batch: node ``k`` of each world's
    :class:`TrajectoryReference` (horizon 0), ``(B, order + 1, 3)``."""

    name = "reference"

    def __init__(self, refs: list[TrajectoryReference], period: float) -> None:
        self.period = period
        self.refs = refs
        self._D = np.ascontiguousarray(np.stack([r._D for r in refs]).transpose(2, 0, 1, 3))

    def measure(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray:
        return self._D[int(round(t / self.period))]


class _BatchFlCommand:
    """Controller ``"fl"`` of a batch: :class:`BatchFeedbackLinearization` on the running
    worlds."""

    name = "fl"

    def __init__(self, fl: BatchFeedbackLinearization, period: float) -> None:
        self.fl, self.period = fl, period
        self._act = None
        self._rows = None

    def step(self, t: float, signals: dict):
        act = signals["active"]
        if act is not self._act:  # one array object until a world stops
            self._act = act
            self._rows = None if act.all() else np.flatnonzero(act).astype(np.int64)
        return self.fl.control(signals["state"], signals["reference"], self._rows)


class _BatchActuatorLimiter:
    """Controller ``"actuators"`` of a batch: :class:`ActuatorLimitsBatch` on ``"fl"``."""

    name = "actuators"

    def __init__(self, limits: ActuatorLimitsBatch, period: float) -> None:
        self.limits, self.period = limits, period

    def step(self, t: float, signals: dict) -> np.ndarray:
        ad, wr = signals["fl"]
        ad, wr = self.limits(ad, wr, signals["state"])
        return np.concatenate([ad, wr], axis=1)


def _batch_divergence(refs: list[TrajectoryReference], cfg: SimConfig) -> Event:
    """The ``"diverged"`` event of a batch: worlds clearly inside both limits (a margin of
    1e-6 relative, far above the rounding of the vectorised sums) are skipped; every other
    world gets the one-world check, so reasons and stop times are the one-world ones."""
    checks = [_divergence_check(r, cfg) for r in refs]
    P = np.stack([r._D[0] for r in refs], axis=1)  # (K, B, 3) reference positions
    period = refs[0].period
    pos2 = (cfg.diverge_pos_m * (1.0 - 1e-6)) ** 2
    c2 = min(1.0, math.cos(0.5 * cfg.diverge_att_rad) + 1e-6) ** 2

    def check(t: float, xs: np.ndarray, signals: dict):
        d = xs[:, 0:3] - P[int(round(t / period))]
        q = xs[:, 3:7]
        n2 = (q * q).sum(axis=1)
        near = ((d * d).sum(axis=1) >= pos2) | ~(q[:, 0] * q[:, 0] > c2 * n2)
        near &= signals["active"]
        if not near.any():
            return None
        out: list = [None] * len(checks)
        for b in np.flatnonzero(near):
            out[b] = checks[b](t, xs[b], signals)
        return out

    return Event("diverged", check, when="step")


def build_fl_batch(worlds, ctrl_params: TiltingParams, cfg: SimConfig) -> tuple[
        BatchSimulation, dict]:
    """Assemble ``B`` FL closed loops of :func:`build_loop` as one batched engine run.

    Parameters
    ----------
    worlds : sequence of (InfinityTrajectory, TiltingParams, str)
        Per world: trajectory, plant parameters and accurate-model variant.
    ctrl_params : TiltingParams
        Parameters every world's FL believes.
    cfg : SimConfig
        Settings shared by the worlds (``controller`` must be ``"FL"``; ``variant`` is
        taken from ``worlds``).

    Returns
    -------
    (BatchSimulation, dict)
        The engine run and its parts (``plant``, ``references`` one per world,
        ``controller``: the :class:`BatchFeedbackLinearization`).
    """
    if cfg.controller != "FL":
        raise InvalidConfigError(f"a batched run is an FL run, got controller "
                                 f"{cfg.controller!r}")
    worlds = list(worlds)
    if not worlds:
        raise InvalidInputError("a batched run needs at least one world")
    period = cfg.period
    plant = TiltingPlantBatch([(p, v) for _, p, v in worlds], cfg.dt, period)
    xs0 = plant.initial_state()
    refs = [TrajectoryReference(tr, period, cfg.duration, horizon=0, order=3)
            for tr, _, _ in worlds]
    fl = BatchFeedbackLinearization(ctrl_params, len(worlds), dt=period)
    fl.reset(xs0[:, :25])
    limits = ActuatorLimitsBatch([p for _, p, _ in worlds])
    B = len(worlds)

    def log(t: float, xs: np.ndarray, signals: dict) -> dict:
        return {"t": np.full(B, t), "x": xs[:, :25].copy(),
                "p_ref": signals["reference"][:, 0]}

    log_every = max(1, int(round(cfg.Ts / period)))
    sim = BatchSimulation(plant, xs0, stages=[_BatchState(period), _BatchReference(refs, period)],
                          controllers=[_BatchFlCommand(fl, period),
                                       _BatchActuatorLimiter(limits, period)],
                          probes=[Probe(log, log_every * period)],
                          events=[_batch_divergence(refs, cfg)])
    return sim, {"plant": plant, "references": refs, "controller": fl}


def simulate_many(runs) -> list[SimResult]:
    """``[simulate(*run) for run in runs]``, the FL runs stepped together as batched worlds.

    Parameters
    ----------
    runs : sequence of (InfinityTrajectory, TiltingParams, TiltingParams or None, SimConfig)
        The arguments of :func:`simulate` per run.

    Returns
    -------
    list of SimResult
        In the order of ``runs``. FL runs with the same controller parameters and the same
        settings apart from ``variant`` and ``t_start`` run as one :class:`BatchSimulation`
        (:func:`build_fl_batch`): each world's log and metrics are those of its
        :func:`simulate` run, bit for bit (tested), except ``wall_time_s`` and
        ``real_time_factor``, which are the batch's wall time shared equally by its worlds.
        NMPC runs go through :func:`simulate` one by one.
    """
    runs = [(tr, cp, cp if pp is None else pp, cfg) for tr, cp, pp, cfg in runs]
    out: list = [None] * len(runs)
    groups: dict = {}
    for i, (_tr, cp, _pp, cfg) in enumerate(runs):
        if cfg.controller == "FL":
            key = (cp, replace(cfg, variant="physical", t_start=0.0))
            groups.setdefault(key, []).append(i)
        else:
            out[i] = simulate(*runs[i])
    for (cp, cfg), idx in groups.items():
        if len(idx) == 1:
            out[idx[0]] = simulate(*runs[idx[0]])
            continue
        sim, parts = build_fl_batch([(runs[i][0], runs[i][2], runs[i][3].variant)
                                     for i in idx], cp, cfg)
        wall0 = time.perf_counter()
        res = sim.run(cfg.duration, final_sample=True)
        wall = (time.perf_counter() - wall0) / len(idx)
        fl = parts["controller"]
        for b, i in enumerate(idx):
            out[i] = _sim_result(res.world(b), parts["references"][b], runs[i][3], cp,
                                 runs[i][2], wall, {"fallbacks": fl.fallbacks[b]}, None)
    return out


def trace(result: SimResult, period: float, log_period: float = 0.01) -> dict:
    """A run's log thinned to one sample every ``period`` [s], as plain rounded lists.

    Parameters
    ----------
    result : SimResult
        A run of :func:`simulate` (its log holds one state every ``log_period``).
    period : float
        Wanted spacing [s]; the stride is ``round(period / log_period)`` logged samples (at
        least 1), from the first sample (the last is kept only when it falls on the stride).
    log_period : float
        Spacing of the log [s]: ``SimConfig.Ts`` (NMPC with ``log_every = 1``, or FL).

    Returns
    -------
    dict
        ``t`` (K,) [s] and ``e_p_cm`` (K,) position error norm [cm] to 4 decimals, ``xy``
        (K, 2) [m] and ``alpha`` (K, 4) tilt angles [rad] to 4 decimals, ``w_rpm`` (K, 4)
        rotor speeds [rpm] to 1 decimal.
    """
    idx = np.arange(0, result.t.size, max(1, int(round(period / log_period))))
    x = result.x[idx]
    return {
        "t": np.round(result.t[idx], 4).tolist(),
        "e_p_cm": np.round(100 * np.linalg.norm(x[:, 0:3] - result.p_ref[idx], axis=1),
                           4).tolist(),
        "xy": np.round(x[:, 0:2], 4).tolist(),
        "alpha": np.round(x[:, 13:17], 4).tolist(),
        "w_rpm": np.round(x[:, 21:25] * 60 / (2 * math.pi), 1).tolist(),
    }


def fly(traj: int | InfinityTrajectory = 1, controller: str = "NMPC",
        params: str | TiltingParams = "authors_code", plant: str | TiltingParams | None = None,
        **settings) -> SimResult:
    """Fly a Table 4.4 trajectory with the NMPC or the FL: the public builder.

    Parameters
    ----------
    traj : int or InfinityTrajectory
        Trajectory id 1-6 of Table 4.4, or any :class:`InfinityTrajectory`.
    controller : {"NMPC", "FL"}
    params : str or TiltingParams
        Controller parameters: a set name (``"authors_code"``, ``"thesis_text"``) or a
        :class:`TiltingParams`.
    plant : str or TiltingParams, optional
        Plant parameters (default: the controller's); e.g. ``with_mismatch(p, k_m=0.2)``.
    **settings
        Any other :class:`SimConfig` field (``duration``, ``N``, ``variant``, ``backend``...).

    Returns
    -------
    SimResult
    """
    names = {f.name for f in fields(SimConfig)} - {"controller"}
    unknown = sorted(set(settings) - names)
    if unknown:
        raise InvalidConfigError(f"fly: unknown setting(s) {unknown}; accepted: "
                                 f"{', '.join(sorted(names))}")
    tr = trajectory(traj) if isinstance(traj, int) and not isinstance(traj, bool) else traj
    if not isinstance(tr, InfinityTrajectory):
        raise InvalidInputError(f"traj must be a trajectory id 1-6 or an InfinityTrajectory, "
                                f"got {traj!r}")
    cp = get_params(params) if isinstance(params, str) else params
    pp = cp if plant is None else (get_params(plant) if isinstance(plant, str) else plant)
    return simulate(tr, cp, pp, SimConfig(controller=controller, **settings))
