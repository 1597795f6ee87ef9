"""The landing controller: decoder (5.8) + KF (5.9) + NMPC (5.10)-(5.12) + mission supervisor,
behind a simulator-independent step interface (thesis Fig. 5.2, high-level part).

Contract (kept stable for the interop bridges: PX4/MAVLink, RotorPy)::

    from hmas.control.landing import LandingController, LandingControllerConfig, LandingCommand
    ctrl = LandingController(config, vehicle, backend="auto")
    ctrl.reset(t0=0.0)
    cmd = ctrl.step(t, bearing_body, altitude, q_att)

* ``t`` [s]: monotonically increasing time; call once per ``config.Ts`` (30 ms). Other rates
  work (the KF uses the actual ``dt``) but the NMPC horizon assumes ``Ts``.
* ``bearing_body`` (3,) or None: unit vector from the UAV to the platform in the body frame
  (x forward, y left, z up), None when not measured at this sample.
* ``altitude`` float or None: height above the ground [m].
* ``q_att`` (4,): attitude estimate ``[w, x, y, z]`` body->world (world frame z up).
* returns :class:`LandingCommand`: ``thrust_n`` collective thrust [N], ``body_rates`` (3,)
  [rad/s] body frame, ``phase`` (one of ``takeoff, approach, tracking, landing, landed,
  hover_safe, aborted``), ``valid`` (False when the command is not based on a trusted
  estimate: before the first altitude sample, in ``hover_safe`` and ``aborted``; the command is
  still safe to send), and
  ``info`` (``solve_ms``, ``fallback``, ``status``, ``p_r``/``v_r`` estimate, ``p_ref``/``v_ref``,
  ``decode_valid``, ``decode_reason``, ``thrust_correction``, ``converged``).

The controller never raises on a bad measurement: NaN, wrongly shaped or ill-conditioned
samples are treated as missing (and counted in :attr:`LandingController.counters`), the KF
predicts through gaps, a failed NMPC step falls back to the shifted previous solution, and
after ``supervisor.estimate_timeout`` seconds without a valid relative measurement the
controller commands the safe hover (below). Only a malformed ``q_att`` raises
:class:`~hmas.errors.MeasurementError` (the attitude is the autopilot's own estimate), and a
time ``t`` that is not finite or goes backwards raises :class:`~hmas.errors.InvalidInputError`
(the controller's state is left as it was, so the next good step works).

Outliers: the KF's chi-square innovation gate
(:class:`~hmas.estimation.landing.RelativeKFParams` ``gate_prob``) rejects a decoded position
or an altitude far from the prediction; a rejected sample counts as not measured
(``counters["rejected_position"]``, ``counters["rejected_altitude"]``).

Safe hover (``hover_safe``, ``aborted``): level attitude (with
``LandingControllerConfig.hover_hold_xy``, the outdoor configuration: tilted to hold the
horizontal relative position of the entry against the estimated disturbance), thrust holding
the altitude the estimate had when the phase was entered (``hover_climb`` m above it), with
feedback on the KF estimate; while the altitude is not measured the KF's prediction uses the
commanded thrust (a dead-reckoned model), so an altitude dropout in the descent is braked
instead of flown open loop into the ground.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hmas.control.landing.ocp import (
    LandingWeights,
    landing_ocp,
    linear_drag,
    stage_weight,
    terminal_weight,
)
from hmas.control.landing.supervisor import MissionSupervisor, SupervisorConfig
from hmas.errors import (
    BackendUnavailableError,
    InvalidConfigError,
    InvalidInputError,
    MeasurementError,
)
from hmas.estimation.landing import (
    RelativeKF,
    RelativeKFParams,
    decoder_covariance,
    try_decode,
)
from hmas.geometry import quat_to_rotation
from hmas.models.quadrotor import G, QuadrotorParams

__all__ = [
    "GAP_TAU",
    "OUTDOOR_WEIGHTS",
    "Q_DIST_MIN",
    "Q_DIST_PER_DRAG2",
    "outdoor_config",
    "outdoor_q_dist",
    "LandingControllerConfig",
    "LandingCommand",
    "LandingController",
    "build_landing_solver",
]


@dataclass(frozen=True)
class LandingControllerConfig:
    """Configuration of :class:`LandingController`.

    Attributes
    ----------
    weights : LandingWeights
        Table 5.2 column (default: simulation).
    N, Ts : int, float
        Horizon and sample time [s] (Table 5.1: 50, 0.03).
    rate_max : float
        Body-rate bound [rad/s] (Table 5.1: 1.5).
    kf : RelativeKFParams
        Table 5.1 noise values.
    supervisor : SupervisorConfig
        Mission parameters.
    integral_action : bool
        Adapt the thrust-effectiveness parameter ``δ`` of the NMPC model from the altitude
        error (integral action; thesis future work). Off in the thesis.
    k_integral : float
        Integral gain [1/(m s)] of ``δ̇ = -k (z_ref - ẑ)``.
    integral_limit : float
        Clamp of ``|δ|``.
    min_vertical : float
        Decoder guard (see :func:`hmas.estimation.landing.decode_relative_position`).
    hover_gain : float
        Levelling gain of the safe hover [1/s].
    hover_climb : float
        Height above the last estimated altitude the safe hover holds [m] (ours: 0).
    hover_kp, hover_kd : float
        Altitude PD gains of the safe hover [1/s², 1/s] (ours: 2, 2, as before issue 14).
    hover_hold_xy : bool
        False (the thesis presets): the safe hover is level and drifts with the wind. True
        (:func:`outdoor_config`): it also holds the horizontal relative position estimated
        on entry, tilting against the estimated disturbance ``d`` (held at its slow value
        through the gap, :class:`~hmas.estimation.landing.RelativeKF` ``gap_tau``) with PD
        feedback on the dead-reckoned estimate, so that the platform is still under the
        vehicle when the measurement comes back. Needs ``disturbance_estimate``.
    hover_kp_xy, hover_kd_xy : float
        Horizontal PD gains of that hold [1/s², 1/s] (ours: 1, 2).
    hover_tilt_max : float
        Largest tilt of the safe hover [rad] (ours: 0.35, 20°).
    max_fallback_steps : int
        NMPC steps in a row that may fall back to the shifted previous solution before the
        controller gives up on it: the safe hover for ``fallback_hover_s`` (the supervisor's
        ``hover_safe``, :meth:`~hmas.control.landing.MissionSupervisor.solver_lost`), the
        solver's warm start cleared, then ``approach`` again; in ``takeoff``, which has no
        such hover, the warm start is cleared and one safe-hover command is sent (counted in
        ``solver_lost`` too). The give-up step's command is the safe hover, but its ``info``
        reports the failed solve (``fallback`` True, ``solver_lost`` True), so a bridge that
        counts fallbacks in a row (the MAVLink bridge's ``fallback_limit``, 10 by default)
        still reaches its own limit at that step; set that limit higher to let this recovery
        act first. 0 (the thesis presets): never.
        A shifted solution runs out after ``N`` steps and then repeats its last control: a
        diverged estimate (issue 14's study, before the gap holds) left the NMPC failing
        for 28-75 s with the thrust at its bound, and the vehicle climbed to 28 m and fell.
    fallback_hover_s : float
        Least time of that safe hover [s] (ours: 1).
    disturbance_estimate : bool
        Offset-free tracking (issue 14): the KF estimates an unmodelled relative
        acceleration ``d`` (drag, wind, platform acceleration) from the commanded
        acceleration, and the NMPC model adds it over the horizon
        (:func:`~hmas.control.landing.ocp.landing_ocp` ``disturbance=True``). Off in the
        thesis.
    disturbance_rate : bool
        With ``disturbance_estimate``: the KF also estimates the disturbance's rate ``ḋ``
        (:class:`~hmas.estimation.landing.RelativeKF` ``disturbance_rate``) and the NMPC's
        per-stage disturbance is extrapolated along the horizon, ``d_k = d + ḋ min(k Ts,
        feedforward_horizon)``: the feed-forward of a platform accelerating along a circle
        (its acceleration turns with it). Off in the thesis and by default.
    feedforward_horizon : float
        Longest extrapolation of ``d`` along the horizon [s] (ours: 0.6 s).
    drag : tuple (3,)
        Linear body-frame drag of the prediction models [1/s] (KF and NMPC,
        :func:`~hmas.control.landing.ocp.linear_drag`; zeros: the thesis, no drag). Used with
        ``disturbance_estimate``.
    fov_half_angle : float or None
        Half angle [rad] of the camera cone the NMPC keeps the platform in (a soft
        constraint, :func:`~hmas.control.landing.ocp.landing_ocp` ``fov_half_angle``; weight
        ``weights.e_fov``). None (the thesis): no view constraint.
    camera_axis : tuple (3,)
        The camera's optical axis in the body frame (default: straight down).
    fov_phases : tuple of str
        Phases in which the view constraint is weighted (elsewhere its weight is 0: on the
        ground and in the climb the platform is seen near the horizon whatever the
        controller does).
    backend_options : dict
        Passed to the NMPC backend.
    """

    weights: LandingWeights = field(default_factory=LandingWeights.simulation)
    N: int = 50
    Ts: float = 0.03
    rate_max: float = 1.5
    kf: RelativeKFParams = field(default_factory=RelativeKFParams)
    supervisor: SupervisorConfig = field(default_factory=SupervisorConfig)
    integral_action: bool = False
    k_integral: float = 0.15
    integral_limit: float = 0.3
    min_vertical: float = 0.05
    hover_gain: float = 2.0
    hover_climb: float = 0.0
    hover_kp: float = 2.0
    hover_kd: float = 2.0
    hover_hold_xy: bool = False
    hover_kp_xy: float = 1.0
    hover_kd_xy: float = 2.0
    hover_tilt_max: float = 0.35
    max_fallback_steps: int = 0
    fallback_hover_s: float = 1.0
    disturbance_estimate: bool = False
    disturbance_rate: bool = False
    feedforward_horizon: float = 0.6
    drag: tuple = (0.0, 0.0, 0.0)
    fov_half_angle: float | None = None
    camera_axis: tuple = (0.0, 0.0, -1.0)
    fov_phases: tuple = ("approach", "tracking", "landing")
    backend_options: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if not isinstance(self.weights, LandingWeights):
            raise InvalidConfigError("weights must be a LandingWeights")
        if not (isinstance(self.N, int) and self.N >= 1):
            raise InvalidConfigError(f"LandingControllerConfig.N must be an int >= 1, got "
                                     f"{self.N!r}")

        def num(k: str, lo: float, lo_open: bool, hi: float = math.inf) -> None:
            v = getattr(self, k)
            ok = (isinstance(v, (int, float)) and math.isfinite(v)
                  and (v > lo if lo_open else v >= lo) and v < hi)
            if not ok:
                rng = f"{'(' if lo_open else '['}{lo:g}, {hi:g})"
                raise InvalidConfigError(f"LandingControllerConfig.{k} must be a finite number "
                                         f"in {rng}, got {v!r}")

        num("Ts", 0.0, True)
        num("rate_max", 0.0, True)
        num("k_integral", 0.0, False)
        num("integral_limit", 0.0, False, 1.0)
        num("min_vertical", 0.0, True, 1.0)
        num("hover_gain", 0.0, True)
        num("hover_climb", 0.0, False)
        num("hover_kp", 0.0, True)
        num("hover_kd", 0.0, True)
        num("hover_kp_xy", 0.0, False)
        num("hover_kd_xy", 0.0, False)
        num("hover_tilt_max", 0.0, True, math.pi / 2)
        num("fallback_hover_s", 0.0, False)
        v = self.max_fallback_steps
        if not (isinstance(v, int) and not isinstance(v, bool) and v >= 0):
            raise InvalidConfigError(f"LandingControllerConfig.max_fallback_steps must be an "
                                     f"int >= 0 (0: off), got {v!r}")
        if not isinstance(self.hover_hold_xy, bool):
            raise InvalidConfigError(f"LandingControllerConfig.hover_hold_xy must be True or "
                                     f"False, got {self.hover_hold_xy!r}")
        if self.hover_hold_xy and not self.disturbance_estimate:
            raise InvalidConfigError("LandingControllerConfig.hover_hold_xy needs "
                                     "disturbance_estimate=True")
        num("feedforward_horizon", 0.0, False)
        dg = np.asarray(self.drag, float).reshape(-1) if isinstance(self.drag, (tuple, list)) \
            else None
        if dg is None or dg.shape != (3,) or not np.all(np.isfinite(dg)) or np.any(dg < 0):
            raise InvalidConfigError(f"LandingControllerConfig.drag must be three finite "
                                     f"values >= 0 [1/s], got {self.drag!r}")
        if np.any(dg > 0) and not self.disturbance_estimate:
            raise InvalidConfigError("LandingControllerConfig.drag needs "
                                     "disturbance_estimate=True")
        if self.disturbance_rate and not self.disturbance_estimate:
            raise InvalidConfigError("LandingControllerConfig.disturbance_rate needs "
                                     "disturbance_estimate=True")
        a = self.fov_half_angle
        if a is not None and not (isinstance(a, (int, float)) and math.isfinite(a)
                                  and 0 < a < math.pi / 2):
            raise InvalidConfigError(f"LandingControllerConfig.fov_half_angle must be None or "
                                     f"in (0, π/2) rad, got {a!r}")
        bad = set(self.fov_phases) - {"takeoff", "approach", "tracking", "landing"}
        if bad:
            raise InvalidConfigError(f"LandingControllerConfig.fov_phases: {sorted(bad)} are "
                                     f"not NMPC phases; accepted: takeoff, approach, tracking, "
                                     f"landing")
        if not isinstance(self.supervisor, SupervisorConfig):
            raise InvalidConfigError("supervisor must be a SupervisorConfig")
        if not isinstance(self.kf, RelativeKFParams):
            raise InvalidConfigError("kf must be a RelativeKFParams")


OUTDOOR_WEIGHTS = LandingWeights(p_r=(4.0, 4.0, 8.0), v_r=(0.4, 0.4, 0.5))
"""Base weights of :func:`outdoor_config` (before :meth:`LandingWeights.for_vehicle`):
Table 5.2's simulation column with four times its position weights (the experiment column's)
and four to five times its velocity weights (ours). Measured, IRIS with drag, seed 0: on a 3 m
circle at 1.5 m/s the mean offset to the outside of the circle fell from 0.215 m to 0.073 m
with these weights and the KF's faster disturbance (``q_dist`` 5e-2, ``q_dist_rate`` 1e-2, from
5e-3 and 1e-3), 0.144 m with the weights alone and 0.126 m with the KF alone."""


Q_DIST_PER_DRAG2 = 5.25
"""``q_dist`` of :func:`outdoor_config` per squared horizontal linear drag [(m²/s⁴ per Ts)
s²]: a gust of rate ``ẇ`` changes the drag acceleration at ``k ẇ`` (``k`` the vehicle's
linear drag [1/s], :func:`~hmas.control.landing.ocp.linear_drag`), so the disturbance
state's process noise scales with ``k²``. The constant is measured, not derived: on the IRIS
(``k`` = 0.756 1/s) in 4 m/s wind with 1 m/s gusts, the study's cell
``hmas/iris/wind4/straight1`` went from 3 of 10 successes (``q_dist`` 5e-2) to 15 of 20
(1.0) and 19 of 20 (3.0, with the RMS convergence gate, ``converge_rms``); see
``docs/landing_outdoor.md``."""
GAP_TAU = 1.0
"""The outdoor KF's ``gap_tau`` [s]: the slow disturbance held through measurement gaps
(:class:`~hmas.estimation.landing.RelativeKF`)."""
Q_DIST_MIN = 5e-2
"""Floor of the outdoor ``q_dist`` [m²/s⁴ per Ts] (the value measured for circles without a
drag model: the platform's turning acceleration)."""


def outdoor_q_dist(drag) -> float:
    """The outdoor KF's ``q_dist`` [m²/s⁴ per Ts] for a linear drag ``drag`` (3,) [1/s]:
    ``max(Q_DIST_MIN, Q_DIST_PER_DRAG2 k_xy²)``, ``k_xy`` the larger horizontal entry (None or
    zeros: ``Q_DIST_MIN``). RotorPy's crazyflie (0.24 1/s) gets 0.31, its hummingbird (0.45)
    1.05, the IRIS-class vehicle (0.76) 3.0."""
    if drag is None:
        return Q_DIST_MIN
    d = np.asarray(drag, float).reshape(-1)
    if d.shape != (3,) or not np.all(np.isfinite(d)) or np.any(d < 0):
        raise InvalidConfigError(f"drag must be three finite numbers >= 0 [1/s], got {drag!r}")
    return float(max(Q_DIST_MIN, Q_DIST_PER_DRAG2 * float(max(d[0], d[1])) ** 2))


def outdoor_config(vehicle: QuadrotorParams, altitude_sigma: float = 0.02,
                   bearing_sigma: float = float(np.deg2rad(1.0)), integral: bool = False,
                   supervisor: dict | None = None, aero=None, **changes
                   ) -> LandingControllerConfig:
    """The vehicle- and sensor-aware configuration (issue 14; the thesis configuration stays
    :class:`LandingControllerConfig` ``()`` and the presets of
    :class:`~hmas.sim.systems.landing.LandingMission`).

    Weights and thrust bound from the vehicle
    (:meth:`~hmas.control.landing.LandingWeights.for_vehicle`); supervisor gates from the
    sensor noise (:func:`~hmas.control.landing.supervisor.sensor_derived`); KF noise from the
    sensors (each decoded position with its own covariance propagated from ``σ_b`` and
    ``σ_z`` through the decoder, ``meas_model="decoder"``,
    :func:`~hmas.estimation.landing.decoder_covariance`: near the ground and far off the
    decoded position is metres noisier than under the vehicle, and the nadir value that was
    used before made the filter, its disturbance estimate and the vehicle diverge in the
    take-off of some seeds; ``r_alt = σ_z²``; process noise ours:
    ``q_pos`` 1e-5, ``q_vel`` 1e-3, ``q_dist`` :func:`outdoor_q_dist` of the drag model
    (5e-2 without one; a disturbance that follows the gusts of a high-drag vehicle),
    ``q_dist_rate`` 1e-2 per Ts), innovation
    gate on (0.9999), disturbance estimate fed to the NMPC (offset-free: this is the integral
    action), position and velocity weights of :data:`OUTDOOR_WEIGHTS` (four times Table
    5.2's position weights: a stiffer loop against gusts), tracking converged on the RMS of
    the estimated horizontal error over the dwell (``converge_rms``: a vehicle swinging in
    the gusts with an RMS inside the gate converges), the take-off ending within 0.2 m
    of the tracking altitude (the tracking phase's ``converge_z``; the thesis' 0.1 m band
    times out in gusts), a 7 s descent (measured with the 5 s one, a few seeds: touchdowns
    at 0.19-0.67 m/s, up to 0.51 m/s in 4 m/s wind on the hmas plant and 0.67 m/s on
    RotorPy, against the 0.5 m/s of a success), a touchdown declared after 0.5 s below
    ``touchdown_alt`` (measured without: IRIS, line at 3 m/s, 2 m/s wind, seed 0, the motors
    were cut 0.08 s before the contact, descending at 0.08 m/s a few cm above the deck, and
    the vehicle hit it at 0.86 m/s).

    The thrust-effectiveness integral ``δ`` (``integral``) is off by default: with the
    disturbance state both integrate the same vertical error and drift along their
    unobservable sum ``δ f_z / m + d_z``, and ``δ`` scales the horizontal model too. Measured
    (IRIS with drag, 4 m/s wind with 1 m/s gusts, seed 0, 25 s): ``δ`` reached +0.46 and the
    RMS error of ``d`` against the true drag acceleration was (1.9, 0.45, 3.2) m/s² with it,
    (0.86, 0.31, 0.58) without it.

    Parameters
    ----------
    vehicle : QuadrotorParams
    altitude_sigma : float
        [m] (issue 14: 2 cm).
    bearing_sigma : float
        [rad] (issue 14: 1°).
    integral : bool
        Adapt ``δ`` as well (``k_integral`` 0.15, ``integral_limit`` 0.5).
    supervisor : dict, optional
        Further :class:`SupervisorConfig` fields.
    aero : AeroParams, optional
        The vehicle's drag as the controller models it: the linear drag of the prediction
        (``drag``, :func:`~hmas.control.landing.ocp.linear_drag`); None: no drag model.
    **changes
        Further :class:`LandingControllerConfig` fields.
    """
    from hmas.control.landing.supervisor import sensor_derived

    sup = {"takeoff_tol": 0.2, "landing_duration": 7.0, "touchdown_dwell": 0.5,
           "converge_rms": True,
           **sensor_derived(altitude_sigma, bearing_sigma), **(supervisor or {})}
    drag = None if aero is None else tuple(float(v) for v in linear_drag(vehicle, aero))
    kf = RelativeKFParams(gate_prob=0.9999, q_pos=1e-5, q_vel=1e-3, q_dist=outdoor_q_dist(drag),
                          q_dist_rate=1e-2, r_meas=1e-6, meas_model="decoder",
                          bearing_sigma=float(bearing_sigma),
                          altitude_sigma=float(altitude_sigma),
                          r_alt=max(altitude_sigma ** 2, 1e-8), gap_tau=GAP_TAU)
    kw = dict(weights=LandingWeights.for_vehicle(vehicle, base=OUTDOOR_WEIGHTS),
              supervisor=SupervisorConfig(**sup),
              kf=kf, integral_action=bool(integral), integral_limit=0.5,
              disturbance_estimate=True, hover_hold_xy=True, max_fallback_steps=10)
    if drag is not None:
        kw["drag"] = drag
    kw.update(changes)
    return LandingControllerConfig(**kw)


@dataclass
class LandingCommand:
    """Output of :meth:`LandingController.step` (see the module docstring)."""

    thrust_n: float
    body_rates: np.ndarray
    phase: str
    valid: bool
    info: dict = field(default_factory=dict)


def build_landing_solver(desc, backend: str = "auto", options: dict | None = None):
    """Build an NMPC solver from ``hmas.control.nmpc`` for the landing OCP.

    Uses :func:`hmas.control.nmpc.build_solver` when available; falls back to the CasADi RTI
    backend class directly (same interface).
    """
    try:
        from hmas.control.nmpc import build_solver
    except ImportError:
        build_solver = None
    if build_solver is not None:
        return build_solver(desc, backend=backend, options=options or None)
    if backend not in ("auto", "casadi"):
        raise BackendUnavailableError(f"NMPC backend {backend!r} is not available here")
    try:
        from hmas.control.nmpc.casadi_backend import CasadiRtiSolver
    except ImportError as err:
        raise BackendUnavailableError(f"no NMPC backend available: {err}") from err
    return CasadiRtiSolver(desc, options=options)


class LandingController:
    """High-level landing controller (see the module docstring for the contract).

    Parameters
    ----------
    config : LandingControllerConfig
    vehicle : QuadrotorParams
        The vehicle the NMPC model assumes (mass; ``m g`` is the thrust reference).
    backend : str
        NMPC backend: ``"auto"``, ``"casadi"``, ``"acados"`` or ``"ipopt"``.
    """

    def __init__(self, config: LandingControllerConfig, vehicle: QuadrotorParams,
                 backend: str = "auto") -> None:
        if not isinstance(config, LandingControllerConfig):
            raise InvalidConfigError("config must be a LandingControllerConfig")
        if not isinstance(vehicle, QuadrotorParams):
            raise InvalidConfigError("vehicle must be a QuadrotorParams")
        self.config = config
        self.vehicle = vehicle
        self._fov = config.fov_half_angle is not None
        self.desc = landing_ocp(vehicle.mass, config.weights, config.rate_max, config.N,
                                config.Ts, disturbance=bool(config.disturbance_estimate),
                                fov_half_angle=config.fov_half_angle,
                                camera_axis=config.camera_axis, drag=config.drag)
        self._drag = np.asarray(config.drag, float)
        self.solver = build_landing_solver(self.desc, backend, config.backend_options)
        self.backend = getattr(self.solver, "backend", backend)
        self.kf = RelativeKF(config.kf, disturbance=bool(config.disturbance_estimate),
                             disturbance_rate=bool(config.disturbance_rate))
        self.supervisor = MissionSupervisor(config.supervisor)
        self.reset()

    # ---------------------------------------------------------------- run-time tuning
    def set_weights(self, weights: LandingWeights) -> None:
        """Change the NMPC weights and thrust bound at run time (no rebuild), Table 5.2."""
        if not isinstance(weights, LandingWeights):
            raise InvalidConfigError("weights must be a LandingWeights")
        self.solver.set_weights(stage_weight(weights, self._fov), terminal_weight(weights))
        self._fov_on = True
        r = self.config.rate_max
        self.solver.set_bounds(lbu=np.array([0.0, -r, -r, -r]),
                               ubu=np.array([weights.f_z_max, r, r, r]))
        self.weights = weights

    def set_weight_matrices(self, W, W_terminal=None) -> None:
        """Set raw weight matrices ((11, 11), (12, 12) with the view constraint, and (7, 7));
        wrong shapes raise :class:`~hmas.errors.InvalidConfigError`."""
        self.solver.set_weights(W, W_terminal)

    def request_landing(self) -> None:
        """Ask the supervisor to land as soon as tracking has converged."""
        self.supervisor.request_landing()

    @property
    def transitions(self) -> list[tuple[float, str, str]]:
        """Logged phase transitions ``(t, from, to)``."""
        return list(self.supervisor.transitions)

    # ---------------------------------------------------------------- lifecycle
    def reset(self, t0: float = 0.0) -> None:
        """Forget all state (estimator, supervisor, solver warm start, integral)."""
        self.kf.reset()
        self.supervisor.reset(t0)
        self.solver.reset()
        self.weights = self.config.weights
        if self._fov:
            self.solver.set_weights(stage_weight(self.weights, True))
        self._fov_on = True
        self.delta = 0.0
        self.t_prev: float | None = None
        self.counters = {"steps": 0, "invalid_bearing": 0, "missing_bearing": 0,
                         "missing_altitude": 0, "fallbacks": 0, "hover_safe_steps": 0,
                         "rejected_position": 0, "rejected_altitude": 0, "solver_lost": 0}
        self._hover_z: float | None = None
        self._hover_xy: np.ndarray | None = None
        self._fallback_run = 0
        self._hover_acc: float | None = None
        self._cmd_acc: np.ndarray | None = None

    # ---------------------------------------------------------------- the step
    @staticmethod
    def _clean(x, n):
        if x is None:
            return None
        try:
            a = np.asarray(x, float).reshape(-1)
        except (TypeError, ValueError):
            return None
        if a.shape != (n,) or not np.all(np.isfinite(a)):
            return None
        return a

    def step(self, t: float, bearing_body, altitude, q_att) -> LandingCommand:
        """One controller sample (see the module docstring)."""
        c = self.config
        q = self._clean(q_att, 4)
        if q is None or np.linalg.norm(q) < 1e-6:
            raise MeasurementError("q_att must be 4 finite numbers [w, x, y, z], not all zero")
        q = q / np.linalg.norm(q)
        try:
            t = float(t)
        except (TypeError, ValueError) as err:
            raise InvalidInputError(f"t must be a time in seconds, got {t!r}") from err
        if not math.isfinite(t):
            raise InvalidInputError(f"t must be a finite time [s], got {t}")
        if self.t_prev is not None and t < self.t_prev - 1e-9:
            raise InvalidInputError(f"t = {t} s goes backwards (previous step at "
                                    f"{self.t_prev} s); accepted: t >= the previous t")
        dt = c.Ts if self.t_prev is None else max(t - self.t_prev, 0.0)
        self.t_prev = t
        self.counters["steps"] += 1
        if self.kf.z_initialized:
            acc = None
            if self._hover_acc is not None:
                acc = np.array([0.0, 0.0, self._hover_acc])
            D = None
            if c.disturbance_estimate:
                acc = self._cmd_acc if self._cmd_acc is not None else np.zeros(3)
                if np.any(self._drag > 0):
                    R = quat_to_rotation(q)
                    D = R @ np.diag(self._drag) @ R.T
            self.kf.predict(dt, acc, D)
        self._hover_acc = None
        self._cmd_acc = None

        b = self._clean(bearing_body, 3)
        z = self._clean(None if altitude is None else [altitude], 1)
        z = None if z is None else float(z[0])
        if bearing_body is None:
            self.counters["missing_bearing"] += 1
        if z is None:
            self.counters["missing_altitude"] += 1
        dec = try_decode(b, z, q, min_vertical=c.min_vertical)
        if b is not None and z is not None and not dec.valid:
            self.counters["invalid_bearing"] += 1
        measured = False
        if dec.valid:
            measured = self.kf.update(dec.p_r, self._meas_cov(b, z, q))
            self.counters["rejected_position"] += int(not measured)
        elif z is not None and z > -1.0:
            ok = self.kf.update_altitude(z)
            self.counters["rejected_altitude"] += int(not ok)

        sup = self.supervisor
        if sup.phase == "landed":
            return LandingCommand(0.0, np.zeros(3), "landed", True,
                                  {"solve_ms": 0.0, "fallback": False, "p_r": self.kf.p_r,
                                   "v_r": self.kf.v_r, "decode_valid": dec.valid,
                                   "decode_reason": dec.reason})
        est_ok = self.kf.initialized if sup.phase != "takeoff" else self.kf.z_initialized
        phase = sup.update(t, self.kf.p_r, self.kf.v_r, measured, est_ok)
        p_r, v_r = self.kf.p_r, self.kf.v_r
        base_info = {"p_r": p_r, "v_r": v_r, "decode_valid": dec.valid,
                     "decode_reason": dec.reason, "converged": sup.converged,
                     "thrust_correction": self.delta}

        if phase == "landed":
            return LandingCommand(0.0, np.zeros(3), phase, True,
                                  {**base_info, "solve_ms": 0.0, "fallback": False})
        if not self.kf.z_initialized:
            # nothing known yet (on the ground, no altitude): idle
            return LandingCommand(0.0, np.zeros(3), phase, False,
                                  {**base_info, "solve_ms": 0.0, "fallback": False})
        if phase in ("hover_safe", "aborted"):
            self._fallback_run = 0  # no NMPC step: a run of fallbacks ends here
            self.counters["hover_safe_steps"] += int(phase == "hover_safe")
            info = {**base_info, "abort_reason": sup.abort_reason} if phase == "aborted" \
                else base_info
            return self._safe_hover(q, phase, info)
        self._hover_z = None

        # references over the horizon
        N = c.N
        yref = np.zeros((N, self.desc.ny))
        hover_f = self.vehicle.mass * G / (1.0 + self.delta)
        d_hat = self.kf.d
        if c.disturbance_estimate:
            hover_f = self.vehicle.mass * max(G - d_hat[2], 0.2 * G) / (1.0 + self.delta)
        P, V = sup.references([t + k * c.Ts for k in range(N + 1)], p_r)
        yref[:, 0:3] = P[:N]
        yref[:, 3:6] = V[:N]
        yref[:, 7] = hover_f
        yref_N = np.concatenate([P[N], V[N], [0.0]])
        if phase == "takeoff" and not self.kf.initialized:
            yref[:, 0:2] = p_r[:2]
            yref_N[0:2] = p_r[:2]

        if c.integral_action and phase in ("approach", "tracking", "takeoff"):
            ez = yref[0, 2] - p_r[2]
            self.delta = float(np.clip(self.delta - c.k_integral * ez * dt,
                                       -c.integral_limit, c.integral_limit))
        if self._fov:
            self._fov_weight(phase in c.fov_phases)
        if c.disturbance_estimate:
            params = np.tile(np.concatenate([[self.delta], d_hat]), (N + 1, 1))
            if c.disturbance_rate:
                tau = np.minimum(np.arange(N + 1) * c.Ts, c.feedforward_horizon)
                params[:, 1:4] += tau[:, None] * self.kf.d_rate[None, :]
        else:
            params = np.full((N + 1, 1), self.delta)
        x0 = np.concatenate([p_r, v_r, q])
        res = self.solver.step(x0, yref, yref_N, params)
        self.counters["fallbacks"] += int(res.fallback)
        self._fallback_run = self._fallback_run + 1 if res.fallback else 0
        if c.max_fallback_steps and self._fallback_run >= c.max_fallback_steps:
            self._fallback_run = 0
            self.solver.reset()
            self.counters["solver_lost"] += 1
            phase = sup.solver_lost(t, p_r, c.fallback_hover_s)
            if phase == "aborted":
                base_info = {**base_info, "abort_reason": sup.abort_reason}
            self.counters["hover_safe_steps"] += int(phase == "hover_safe")
            cmd = self._safe_hover(q, phase, base_info)
            # the solver did fail at this step: say so (a bridge counting fallbacks, e.g. the
            # MAVLink bridge's fallback_limit, sees the run it would see without the give-up)
            cmd.info.update(solve_ms=1e3 * res.solve_time_s, fallback=True,
                            status=int(res.status), solver_lost=True)
            return cmd
        u = np.asarray(res.u0, float)
        thrust = float(np.clip(u[0], 0.0, self.weights.f_z_max))
        rates = np.clip(u[1:4], -c.rate_max, c.rate_max)
        if c.disturbance_estimate:
            self._cmd_acc = self._thrust_acc(q, thrust)
        info = {**base_info, "solve_ms": 1e3 * res.solve_time_s, "fallback": bool(res.fallback),
                "status": int(res.status), "p_ref": yref[0, 0:3].copy(),
                "v_ref": yref[0, 3:6].copy()}
        return LandingCommand(thrust, rates, phase, True, info)

    def _meas_cov(self, b: np.ndarray, z: float, q: np.ndarray) -> np.ndarray | None:
        """Covariance (3, 3) [m²] of a decoded position under the KF's ``"decoder"`` noise
        model (:func:`~hmas.estimation.landing.decoder_covariance`); None under
        ``"constant"`` (the thesis)."""
        kp = self.config.kf
        if kp.meas_model != "decoder":
            return None
        w = quat_to_rotation(q) @ (b / np.linalg.norm(b))
        return decoder_covariance(w, z, kp.bearing_sigma, kp.altitude_sigma)

    def _fov_weight(self, on: bool) -> None:
        """Weight the view constraint's slack (``weights.e_fov``) or not (0)."""
        if on != self._fov_on:
            W = stage_weight(self.weights, True)
            if not on:
                W[-1, -1] = 0.0
            self.solver.set_weights(W)
            self._fov_on = on

    def _thrust_acc(self, q: np.ndarray, thrust: float) -> np.ndarray:
        """World acceleration (3,) [m/s²] of the collective ``thrust`` [N] at attitude ``q``
        with gravity, as the NMPC model has it (``δ`` included)."""
        R = quat_to_rotation(q)
        return (1.0 + self.delta) * thrust / self.vehicle.mass * R[:, 2] - np.array([0, 0, G])

    def _safe_hover(self, q: np.ndarray, phase: str, info: dict) -> LandingCommand:
        """Hover holding the altitude estimated on entry (plus ``hover_climb``): thrust
        compensating gravity over the tilt with PD feedback on the KF's altitude estimate,
        body rates rotating the body z axis onto the world vertical, or with
        ``hover_hold_xy`` onto the thrust direction that holds the horizontal relative
        position of the entry against the estimated disturbance (tilt at most
        ``hover_tilt_max``). The resulting acceleration feeds the next KF prediction (dead
        reckoning through the gap)."""
        c = self.config
        R = quat_to_rotation(q)
        m = self.vehicle.mass
        zk, vz = float(self.kf.p_r[2]), float(self.kf.v_r[2])
        if self._hover_z is None:
            self._hover_z = max(zk, 0.0) + c.hover_climb
            self._hover_xy = self.kf.p_r[:2]
        up = np.array([0.0, 0.0, 1.0])
        if c.hover_hold_xy:
            a_xy = (c.hover_kp_xy * (self._hover_xy - self.kf.p_r[:2])
                    - c.hover_kd_xy * self.kf.v_r[:2] - self.kf.d[:2])
            lim = G * math.tan(c.hover_tilt_max)
            n_xy = float(np.linalg.norm(a_xy))
            if n_xy > lim:
                a_xy = a_xy * (lim / n_xy)
            up = np.array([a_xy[0], a_xy[1], G])
            up = up / np.linalg.norm(up)
        rates = c.hover_gain * np.cross(np.array([0.0, 0.0, 1.0]), R.T @ up)
        rates = np.clip(rates, -c.rate_max, c.rate_max)
        cos_tilt = max(float(R[2, 2]), 0.5)
        acc = c.hover_kp * (self._hover_z - zk) - c.hover_kd * vz
        thrust = m * (G + acc) / (1.0 + self.delta) / cos_tilt
        thrust = float(np.clip(thrust, 0.0, self.weights.f_z_max))
        self._hover_acc = thrust * (1.0 + self.delta) * float(R[2, 2]) / m - G
        if c.disturbance_estimate:
            self._cmd_acc = self._thrust_acc(q, thrust)
        return LandingCommand(thrust, rates, phase, False,
                              {**info, "solve_ms": 0.0, "fallback": False})
