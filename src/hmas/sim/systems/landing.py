"""The landing closed loop (thesis ch. 5) on the engine, for every plant.

:class:`LandingMission` is the whole mission as one documented object: the vehicle the
controller and the autopilot assume, the true vehicle, the platform path, the sensors, the
controller (KF (5.9), NMPC (5.10)-(5.12), supervisor) and the plant step. Its
:meth:`~LandingMission.run` assembles a :class:`hmas.sim.engine.Simulation` and returns a
:class:`LandingResult` (metrics and the recorder's arrays)::

    from hmas.sim.systems.landing import LandingMission

    mission = LandingMission.thesis_simulation(tracking_duration=10.0)
    result = mission.run(seed=1)
    result.metrics["touchdown_error_m"], result.records["p"].shape  # (K, 3)

Parts of the loop (engine names; all stages and the landing controller every ``Ts``):

* stage ``target``: the platform state ``(p_t, v_t)`` (:class:`MovingPlatform`; it starts
  moving ``target_delay`` s after the supervisor enters ``tracking``);
* stage ``attitude``: the noisy attitude estimate ``q̂``
  (:class:`~hmas.models.quadrotor.AttitudeEstimator`); stage ``bearing``: the body-frame unit
  bearing to the platform (None when lost or at zero distance); stage ``altitude``;
* stage ``state`` (every plant step): the true state, read by the autopilot's rate estimate;
* controller ``landing``: :class:`~hmas.control.landing.LandingController` -> a
  :class:`~hmas.control.landing.LandingCommand` (collective thrust [N], body rates [rad/s]);
* controller ``autopilot`` (every plant step; hmas plant only): PX4-like rate PID and the
  thrust-priority allocation (5.4) with the rotor limits of the vehicle it *assumes*; the
  motors are off (and the PID reset) when the commanded thrust is <= 0;
* plant: :class:`QuadrotorPlant` (RK4 of (5.3)-(5.4) of the *true* vehicle) or any plant taking
  the landing command directly (``plant=``, e.g. the RotorPy adapter of
  :mod:`hmas.interop.rotorpy_adapter`);
* contact: :class:`hmas.sim.contact.GroundContact` carrying the platform;
* probe (every ``Ts``): ``t, p, p_t, p_r_hat, f_z, w_d, w, phase, solve_ms``; ``phase`` is the
  supervisor's phase name;
* events: ``touchdown`` (the contact rule's first contact after take-off), ``landed`` (the
  supervisor declared the touchdown and cut the motors; terminal after ``stop_delay`` s) and
  ``aborted`` (the supervisor gave the mission up; terminal after ``stop_delay`` s).

Every run ends with a typed outcome (:func:`hmas.control.landing.metrics.mission_outcome`):
``landed``, ``aborted: <reason>``, ``crashed`` (contact faster than ``crash_vz`` or a contact
the supervisor did not declare) or ``timeout`` (``t_max`` reached first).

The three sensor streams and the attitude noise come from
:func:`hmas.sensing.landing_sensors.sensor_generators` ``(seed)``: the same seed gives the same
run.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import Any

import numpy as np

from hmas.control.landing import LandingController, LandingControllerConfig, LandingWeights
from hmas.control.landing.metrics import mission_metrics, mission_outcome
from hmas.control.landing.supervisor import SupervisorConfig, touchdown_rule
from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.estimation.landing import RelativeKFParams
from hmas.models.quadrotor import (
    AeroParams,
    AttitudeEstimateParams,
    AttitudeEstimator,
    G,
    QuadrotorParams,
    RateController,
    RateControllerParams,
    aero_force,
    allocate,
    iris,
    qav250,
    quadrotor_step,
)
from hmas.models.target import TargetPath, make_path
from hmas.sensing.landing_sensors import (
    AltitudeSensor,
    AltitudeSensorParams,
    BearingSensor,
    BearingSensorParams,
    sensor_generators,
)
from hmas.sim.contact import GroundContact
from hmas.sim.engine import Event, Probe, SimResult, Simulation

__all__ = ["Autopilot", "LandingMission", "LandingResult", "MovingPlatform", "OUTDOOR_START",
           "QuadrotorPlant", "TOUCHDOWN_RULES", "TRACE_KEYS", "state_stage"]

DEG = math.pi / 180.0
TOUCHDOWN_RULES = ("thrust", "cut")
"""Touchdown rules of the thesis presets (:meth:`LandingMission.preset`)."""
OUTDOOR_START = (-1.5, -1.0)
"""Default UAV start ``(x, y)`` [m] of :meth:`LandingMission.outdoor` (the platform starts at
the path origin)."""
TRACE_KEYS = ("t", "p", "p_t", "p_r_hat", "f_z", "w_d", "w", "phase", "solve_ms")
"""Channels recorded every ``Ts`` (see the module docstring)."""


@dataclass(frozen=True)
class QuadrotorPlant:
    """The hmas quadrotor as an engine plant: ``u`` = squared rotor speeds (4,) [rad²/s²] held
    over the step, RK4 of (5.3)-(5.4) (:func:`~hmas.models.quadrotor.quadrotor_step`).

    Attributes
    ----------
    params : QuadrotorParams
        The true vehicle.
    dt : float
        Step [s].
    aero : AeroParams, optional
        Drag (issue 14); None: the thesis' drag-free model.
    wind : object, optional
        Wind profile (``update(t, position)``), used with ``aero``.
    """

    params: QuadrotorParams
    dt: float = 0.002
    name: str = "hmas"
    aero: AeroParams | None = None
    wind: Any = None

    def step(self, x: np.ndarray, u: np.ndarray, t: float) -> np.ndarray:
        """State (13,) after one step from ``x`` with the rotor speeds ``u`` held; with
        ``aero`` (and ``wind``, a profile ``update(t, position) -> (3,)`` [m/s]) the drag force
        of :func:`~hmas.models.quadrotor.aero_force` at the start of the step is held over it
        (added exactly: it enters only the translational acceleration)."""
        if self.aero is None:
            return quadrotor_step(x, u, self.params, self.dt)
        w = np.zeros(3) if self.wind is None else np.asarray(self.wind.update(t, x[0:3]), float)
        a = aero_force(x, u, w, self.aero) / self.params.mass
        out = quadrotor_step(x, u, self.params, self.dt)
        out[0:3] += 0.5 * self.dt * self.dt * a
        out[3:6] += self.dt * a
        return out


class MovingPlatform:
    """A target path that starts moving when told (:meth:`start_at`), as in §5.4.

    Parameters
    ----------
    path : TargetPath
        The path; its own ``t_start`` is replaced by the time given to :meth:`start_at`.
    """

    def __init__(self, path: TargetPath) -> None:
        self.base = path
        self.path = path.with_start(1e9)
        self.t_start: float | None = None

    def start_at(self, t: float) -> None:
        """Start moving at ``t`` [s] (only the first call counts)."""
        if self.t_start is None:
            self.t_start = float(t)
            self.path = self.base.with_start(t)

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray]:
        """``(p, v)`` (3,) [m], [m/s] at ``t`` [s]."""
        p, v, _ = self.path.state(t)
        return p, v

    def position(self, t: float) -> np.ndarray:
        """``p`` (3,) [m] at ``t`` [s]."""
        return self.path.state(t)[0]


@dataclass
class LandingResult:
    """One mission run.

    Attributes
    ----------
    metrics : dict
        JSON-serialisable metrics (see :meth:`LandingMission.run`).
    records : dict
        The recorder's arrays (:data:`TRACE_KEYS`, one row per controller sample).
    sim : SimResult
        The engine's result (end time, stop reason, events, last signals).
    platform : MovingPlatform, optional
        The platform as it moved in this run.
    """

    metrics: dict
    records: dict
    sim: SimResult
    platform: MovingPlatform | None = None

    def trace(self, stride: int = 1) -> dict:
        """The records as JSON lists, every ``stride``-th sample."""
        out = {}
        for k in TRACE_KEYS:
            v = self.records.get(k, [])
            v = v.tolist() if isinstance(v, np.ndarray) else list(v)
            out[k] = v[::stride]
        return out


# ---------------------------------------------------------------------- engine parts
class _Stage:
    def __init__(self, name: str, period: float, fn) -> None:
        self.name, self.period, self._fn = name, period, fn

    def measure(self, t: float, x: Any, signals: dict) -> Any:
        return self._fn(t, x, signals)


def state_stage(dt: float) -> _Stage:
    """Engine stage ``state`` every ``dt`` [s]: the true plant state (read by the autopilot)."""
    return _Stage("state", dt, lambda t, x, s: x)


class _LandingStep:
    """Controller ``landing``: the LandingController; starts the platform on ``tracking``."""

    name = "landing"

    def __init__(self, ctrl: LandingController, platform: MovingPlatform, delay: float) -> None:
        self.ctrl, self.platform, self.delay = ctrl, platform, delay
        self.period = ctrl.config.Ts

    def step(self, t: float, s: dict):
        cmd = self.ctrl.step(t, s["bearing"], s["altitude"], s["attitude"])
        if self.platform.t_start is None and self.ctrl.supervisor.phase == "tracking":
            self.platform.start_at(t + self.delay)
        return cmd


class Autopilot:
    """Engine controller ``autopilot`` at the plant step: PX4-like rate PID and the
    thrust-priority allocation (5.4) of the vehicle it assumes; reads the command of the
    ``landing`` controller and the true state of the stage ``state`` (its rate measured by
    ``att``); returns the squared rotor speeds (4,) [rad²/s²] (zero, PID reset, when the
    commanded thrust is <= 0)."""

    name = "autopilot"

    def __init__(self, vehicle: QuadrotorParams, rate: RateControllerParams,
                 att: AttitudeEstimator, dt: float) -> None:
        self.veh, self.att, self.period = vehicle, att, dt
        self.rc = RateController(rate, vehicle)
        self.Finv = vehicle.mixer_inv

    def step(self, t: float, s: dict) -> np.ndarray:
        cmd = s["landing"]
        if cmd.thrust_n <= 0.0:
            self.rc.reset()
            return np.zeros(4)
        tau = self.rc.torque(cmd.body_rates, self.att.rate(s["state"][10:13]), self.period)
        return allocate(cmd.thrust_n, tau, self.Finv, self.veh)


# ---------------------------------------------------------------------- the mission
@dataclass(frozen=True)
class LandingMission:
    """A bearing-and-altitude landing on a moving platform (thesis §5.4), ready to run.

    Attributes
    ----------
    vehicle : QuadrotorParams
        The vehicle the controller and the autopilot's allocation assume.
    controller : LandingControllerConfig
        Weights (Table 5.2), horizon and Ts (Table 5.1), KF, supervisor, integral action.
    path : TargetPath
        Platform path; it starts moving ``target_delay`` s after tracking starts.
    plant_vehicle : QuadrotorParams, optional
        The true vehicle of the hmas plant (differs from ``vehicle`` under a parameter
        mismatch); None: ``vehicle``.
    target_delay : float
        [s].
    start : tuple
        UAV start on the ground ``(x, y)`` [m]; the platform starts at the path origin.
    bearing, altitude : BearingSensorParams, AltitudeSensorParams
    attitude : AttitudeEstimateParams
    rate : RateControllerParams
        The autopilot's rate PID (hmas plant).
    plant_dt : float
        Plant (and autopilot) step [s]; ``Ts`` must be a whole multiple of it.
    t_max : float
        Time limit [s].
    stop_delay : float
        The run stops this long after the supervisor declared ``landed`` [s].
    backend : str
        NMPC backend (``"auto"``, ``"casadi"``, ``"acados"``, ...).
    crash_vz : float
        A ground contact faster than this is ``crashed`` [m/s] (issue 14: 1).
    success_xy, success_vz : float
        Success: ``landed`` within ``success_xy`` [m] of the platform centre at ``|v_z| <=
        success_vz`` [m/s] (issue 14: 0.25 m, 0.5 m/s).
    aero : AeroParams, optional
        Drag of the hmas plant (None: drag-free, the thesis).
    wind : object, optional
        Wind profile of the hmas plant (``update(t, position) -> (3,)`` [m/s]); a RotorPy
        plant takes its own (:class:`hmas.interop.rotorpy_adapter.RotorPyPlant`).
    """

    vehicle: QuadrotorParams
    controller: LandingControllerConfig
    path: TargetPath
    plant_vehicle: QuadrotorParams | None = None
    target_delay: float = 2.0
    start: tuple = (-3.0, -2.0)
    bearing: BearingSensorParams = field(default_factory=BearingSensorParams)
    altitude: AltitudeSensorParams = field(default_factory=AltitudeSensorParams)
    attitude: AttitudeEstimateParams = field(default_factory=AttitudeEstimateParams)
    rate: RateControllerParams = field(default_factory=RateControllerParams)
    plant_dt: float = 0.002
    t_max: float = 80.0
    stop_delay: float = 0.5
    backend: str = "auto"
    crash_vz: float = 1.0
    success_xy: float = 0.25
    success_vz: float = 0.5
    aero: AeroParams | None = None
    wind: Any = None

    def __post_init__(self) -> None:
        if not isinstance(self.vehicle, QuadrotorParams):
            raise InvalidInputError("LandingMission.vehicle must be a QuadrotorParams")
        for k in ("target_delay", "stop_delay"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v >= 0):
                raise InvalidConfigError(f"LandingMission.{k} must be a finite time >= 0 [s], "
                                         f"got {v}")
        for k in ("plant_dt", "t_max", "crash_vz", "success_xy", "success_vz"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise InvalidConfigError(f"LandingMission.{k} must be a finite time > 0 [s], "
                                         f"got {v}")
        if self.plant_dt > self.controller.Ts:
            raise InvalidConfigError(f"LandingMission.plant_dt = {self.plant_dt} s; accepted: "
                                     f"(0, {self.controller.Ts:g}] s (at most Ts)")
        m = round(self.controller.Ts / self.plant_dt)
        if abs(m * self.plant_dt - self.controller.Ts) > 1e-9:
            raise InvalidConfigError(f"LandingMission.plant_dt = {self.plant_dt} s; accepted: a "
                                     f"step that divides Ts = {self.controller.Ts:g} s")
        if len(self.start) != 2:
            raise InvalidConfigError(f"LandingMission.start must be (x, y) [m], got "
                                     f"{self.start!r}")
        kf = self.controller.kf
        if kf.gap_tau > 0 and self.controller.disturbance_estimate:
            period = 1.0 / min(self.bearing.rate_hz, self.altitude.rate_hz)
            if kf.gap_after < 1.5 * period - 1e-9:
                raise InvalidConfigError(
                    f"the KF's gap_after = {kf.gap_after:g} s is shorter than 1.5 periods of "
                    f"the slowest sensor ({period:g} s): every sample interval would be a "
                    f"measurement gap; accepted: gap_after >= {1.5 * period:g} s "
                    f"(RelativeKFParams.gap_after) or gap_tau = 0")

    # ------------------------------------------------------------------ presets
    @classmethod
    def thesis_simulation(cls, *, tracking_duration: float = 20.0, **settings: Any
                          ) -> LandingMission:
        """The §5.4.4 simulation: IRIS-like vehicle, Table 5.2 simulation weights, platform on
        a rounded rectangle above 1 m/s. ``settings``: see :meth:`preset`."""
        return cls.preset("simulation", tracking_duration=tracking_duration, **settings)

    @classmethod
    def thesis_experiment(cls, *, thrust_mismatch: float = 1.10, integral: bool = False,
                          tracking_duration: float = 20.0, **settings: Any) -> LandingMission:
        """The §5.4.5 laboratory experiment: QAV250-like vehicle, experiment weights, rotors
        producing ``1/thrust_mismatch`` of the thrust the allocation assumes, optional integral
        action on altitude (thesis future work). ``settings``: see :meth:`preset`."""
        return cls.preset("experiment", tracking_duration=tracking_duration,
                          thrust_mismatch=thrust_mismatch, integral=integral, **settings)

    @classmethod
    def preset(cls, kind: str, *, tracking_duration: float = 20.0, target_delay: float = 2.0,
               start: tuple | None = None, speed: float | None = None,
               rect_x: float | None = None, rect_y: float | None = None,
               corner_radius: float | None = None,
               bearing_sigma_deg: float | None = None, altitude_sigma: float | None = None,
               attitude_sigma_deg: float = 0.2, attitude_bias_deg: tuple = (0.0, 0.0, 0.0),
               bearing_dropout_prob: float = 0.0, camera_fov_half_angle_deg: float = 0.0,
               thrust_mismatch: float = 1.10, integral: bool = False, k_integral: float = 0.15,
               plant_dt: float = 0.002, stop_delay: float = 0.5, backend: str = "auto",
               vehicle: QuadrotorParams | None = None, gate_prob: float = 1.0,
               touchdown: str = "thrust") -> LandingMission:
        """The mission ``kind`` (``"simulation"`` or ``"experiment"``) with its settings.

        The thesis prints the vehicles' class, the weights, the 2 m tracking altitude and the
        5 s descent; the rest is chosen here (None: the kind's default): ``start`` (sim
        (-3, -2), lab (-1.5, -1) m), ``speed`` (1.2 / 0.3 m/s), ``rect_x`` x ``rect_y`` (10 x 5
        / 2 x 1 m),
        ``corner_radius`` (2 / 0.5 m), ``bearing_sigma_deg`` (0.5 / 0.2°), ``altitude_sigma``
        (0.01 / 0.005 m); ``attitude_sigma_deg`` [deg] white attitude noise,
        ``attitude_bias_deg`` (3,) [deg] constant bias, ``bearing_dropout_prob`` bearing loss
        probability, ``camera_fov_half_angle_deg`` (0: unlimited), ``tracking_duration`` [s] in
        tracking before the landing command (issued once converged), ``vehicle`` replaces the
        kind's vehicle, ``gate_prob`` the KF's innovation gate
        (:class:`~hmas.estimation.landing.RelativeKFParams`; the thesis has none: 1.0, which
        keeps these presets bit-identical to the thesis reproduction; the library default of
        a bare :class:`~hmas.estimation.landing.RelativeKFParams` is 0.9999), ``touchdown``
        the touchdown rule (the thesis prints none and lands "with almost zero vertical
        velocity", §5.4.4): ``"thrust"`` (default) lands under thrust with
        :func:`~hmas.control.landing.supervisor.touchdown_rule` of the kind's altitude noise
        (descent to ``-3 σ_z``, motors cut after 0.5 s below ``3 σ_z`` at under 0.15 m/s);
        ``"cut"`` the former rule of ours (descent to 0, cut at the first estimate below
        1.5 cm: a cut 2-3 cm above the deck with 1 cm of noise, contact at 0.6-0.8 m/s).
        """
        sim = kind == "simulation"
        if kind not in ("simulation", "experiment"):
            raise InvalidConfigError(f"mission kind {kind!r}; accepted: simulation, experiment")
        if touchdown not in TOUCHDOWN_RULES:
            raise InvalidConfigError(f"touchdown rule {touchdown!r}; accepted: "
                                     f"{', '.join(TOUCHDOWN_RULES)}")

        def pick(v, s, e):
            return (s if sim else e) if v is None else v

        veh = vehicle if vehicle is not None else (iris() if sim else qav250())
        true = None
        if not sim:
            s = 1.0 / float(thrust_mismatch)
            true = veh.scaled(k_t=s, k_m=s)
        path = make_path("rounded_rectangle", speed=pick(speed, 1.2, 0.3),
                         length_x=pick(rect_x, 10.0, 2.0), length_y=pick(rect_y, 5.0, 1.0),
                         corner_radius=pick(corner_radius, 2.0, 0.5), ramp_s=2.0)
        sigma_z = float(pick(altitude_sigma, 0.01, 0.005))
        rule = touchdown_rule(sigma_z) if touchdown == "thrust" else {}
        ccfg = LandingControllerConfig(
            weights=LandingWeights.simulation() if sim else LandingWeights.experiment(),
            supervisor=SupervisorConfig(tracking_duration=float(tracking_duration), **rule),
            kf=RelativeKFParams(gate_prob=float(gate_prob)),
            integral_action=bool(integral) and not sim, k_integral=float(k_integral))
        fov = float(camera_fov_half_angle_deg)
        return cls(
            vehicle=veh, plant_vehicle=true, controller=ccfg, path=path,
            target_delay=float(target_delay),
            start=tuple(pick(start, (-3.0, -2.0), (-1.5, -1.0))),
            bearing=BearingSensorParams(
                rate_hz=1.0 / ccfg.Ts, sigma=pick(bearing_sigma_deg, 0.5, 0.2) * DEG,
                dropout_prob=float(bearing_dropout_prob),
                fov_half_angle=fov * DEG if fov > 0 else None),
            altitude=AltitudeSensorParams(rate_hz=1.0 / ccfg.Ts, sigma=sigma_z),
            attitude=AttitudeEstimateParams(sigma=attitude_sigma_deg * DEG,
                                            bias=np.asarray(attitude_bias_deg, float) * DEG),
            plant_dt=float(plant_dt), backend=str(backend), stop_delay=float(stop_delay),
            t_max=float(tracking_duration) + 45.0)

    @classmethod
    def outdoor(cls, vehicle: QuadrotorParams, path: TargetPath, *, wind: Any = None,
                aero: AeroParams | None = None, bearing_sigma_deg: float = 1.0,
                altitude_sigma: float = 0.02, integral: bool = False,
                tracking_duration: float = 8.0, target_delay: float = 1.0,
                start: tuple = OUTDOOR_START, plant_vehicle: QuadrotorParams | None = None,
                bearing_dropouts: tuple = (), altitude_dropouts: tuple = (),
                bearing_corrupt: tuple = (), altitude_corrupt: tuple = (),
                camera_fov_half_angle_deg: float = 0.0, plant_dt: float = 0.005,
                t_max: float = 90.0, backend: str = "auto", fov_constraint: bool = False,
                fov_margin_deg: float | None = None, disturbance_rate: bool = True,
                model_aero: Any = "plant", controller_changes: dict | None = None
                ) -> LandingMission:
        """An outdoor mission (issue 14): the vehicle- and sensor-aware controller
        (:func:`~hmas.control.landing.controller.outdoor_config`: thrust bound and weight
        from the vehicle, gates from the noise, innovation gate, disturbance estimate; the
        thrust-effectiveness integral ``integral`` off, see there),
        issue 14's sensors (1° bearing, 2 cm altitude at 1/Ts), optional drag and wind of the
        hmas plant, fault windows of the sensors (see
        :mod:`hmas.sensing.landing_sensors`).

        With a camera field of view (``camera_fov_half_angle_deg`` > 0) the bearing sensor
        loses the platform outside the camera's cone. ``fov_constraint=True`` also gives the
        NMPC a soft constraint keeping the platform inside a cone ``fov_margin_deg`` narrower
        than the camera's (default: 3 bearing sigmas, so that the noise does not carry the
        measured bearing out). It is off by default: with this controller's drag-scaled
        disturbance noise it was measured to make every closed-loop case tried worse (the
        approach stalls, since tilting towards the platform turns a body-fixed camera away
        from it); it keeps the view through platform acceleration spikes with a calm
        disturbance estimate and the constraint in approach and tracking only
        (``controller_changes={"kf": replace(kf, q_dist=Q_DIST_MIN), "fov_phases":
        ("approach", "tracking")}``; the documentation's landing-outdoors page).
        ``disturbance_rate`` (default on) extrapolates the disturbance estimate along the
        horizon (platform acceleration on circles);
        ``model_aero`` the drag the controller's prediction models
        (:class:`~hmas.models.quadrotor.AeroParams`, linearised at hover; ``"plant"``, the
        default: ``aero``; None: no drag model; for a RotorPy plant pass
        ``AeroParams.from_rotorpy(params)``); ``controller_changes``: further
        :class:`~hmas.control.landing.LandingControllerConfig` fields."""
        from hmas.control.landing.controller import outdoor_config

        if isinstance(model_aero, str) and model_aero == "plant":
            model_aero = aero
        elif model_aero is not None and not isinstance(model_aero, AeroParams):
            raise InvalidConfigError(f"model_aero = {model_aero!r}; accepted: \"plant\" (the "
                                     f"drag of aero), None (no drag model) or an AeroParams")
        fov = float(camera_fov_half_angle_deg)
        if not (math.isfinite(fov) and 0.0 <= fov < 90.0):
            raise InvalidConfigError(f"camera_fov_half_angle_deg must be in [0, 90) deg (0: "
                                     f"unlimited), got {camera_fov_half_angle_deg}")
        margin = 3.0 * float(bearing_sigma_deg) if fov_margin_deg is None else \
            float(fov_margin_deg)
        changes = {"disturbance_rate": bool(disturbance_rate)}
        if fov > 0 and fov_constraint:
            if not (math.isfinite(margin) and 0.0 <= margin < fov):
                raise InvalidConfigError(f"fov_margin_deg must be in [0, {fov:g}) deg, got "
                                         f"{margin}")
            changes["fov_half_angle"] = (fov - margin) * DEG
        changes.update(controller_changes or {})
        ccfg = outdoor_config(vehicle, altitude_sigma=float(altitude_sigma),
                              bearing_sigma=float(bearing_sigma_deg) * DEG,
                              integral=bool(integral),
                              supervisor={"tracking_duration": float(tracking_duration)},
                              aero=model_aero, **changes)
        return cls(
            vehicle=vehicle, plant_vehicle=plant_vehicle, controller=ccfg, path=path,
            target_delay=float(target_delay), start=tuple(start),
            bearing=BearingSensorParams(rate_hz=1.0 / ccfg.Ts, sigma=bearing_sigma_deg * DEG,
                                        dropouts=tuple(bearing_dropouts),
                                        corrupt=tuple(bearing_corrupt),
                                        fov_half_angle=fov * DEG if fov > 0 else None),
            altitude=AltitudeSensorParams(rate_hz=1.0 / ccfg.Ts, sigma=float(altitude_sigma),
                                          dropouts=tuple(altitude_dropouts),
                                          corrupt=tuple(altitude_corrupt)),
            plant_dt=float(plant_dt), t_max=float(t_max), backend=str(backend), aero=aero,
            wind=wind)

    def with_(self, **changes: Any) -> LandingMission:
        """A copy with some attributes replaced (``dataclasses.replace``)."""
        return replace(self, **changes)

    # ------------------------------------------------------------------ the loop
    def simulation(self, seed: int, plant: Any = None) -> tuple[Simulation, dict]:
        """The engine :class:`~hmas.sim.engine.Simulation` of this mission (not yet run) and
        its parts (``controller``, ``bearing_sensor``, ``contact``, ``platform``, ``cut``).

        Parameters
        ----------
        seed : int
            Seed of the sensor and attitude streams.
        plant : object, optional
            None: :class:`QuadrotorPlant` of ``plant_vehicle`` at ``plant_dt`` behind the
            autopilot. Otherwise a plant with ``dt`` and ``step(x, command, t) -> x`` (13,)
            that takes the :class:`~hmas.control.landing.LandingCommand` itself.
        """
        r_b, r_a, r_q = sensor_generators(seed)
        ctrl = LandingController(self.controller, self.vehicle, backend=self.backend)
        ctrl.reset(0.0)
        bs = BearingSensor(self.bearing, r_b)
        als = AltitudeSensor(self.altitude, r_a)
        att = AttitudeEstimator(self.attitude, r_q)
        platform = MovingPlatform(self.path)
        contact = GroundContact(platform.position)
        Ts = self.controller.Ts
        hmas_plant = plant is None
        if hmas_plant:
            plant = QuadrotorPlant(self.plant_vehicle or self.vehicle, self.plant_dt,
                                   aero=self.aero, wind=self.wind)
        dt = float(plant.dt)

        def bearing(t, x, s):
            p_t = s["target"][0]
            return bs.measure(t, x[0:3], x[6:10], p_t) if np.linalg.norm(x[0:3] - p_t) > 1e-6 \
                else None

        stages = [_Stage("target", Ts, lambda t, x, s: platform.state(t)),
                  _Stage("attitude", Ts, lambda t, x, s: att.attitude(x[6:10])),
                  _Stage("bearing", Ts, bearing),
                  _Stage("altitude", Ts, lambda t, x, s: als.measure(t, x[0:3]))]
        controllers: list = [_LandingStep(ctrl, platform, self.target_delay)]
        if hmas_plant:
            stages.append(state_stage(dt))
            controllers.append(Autopilot(self.vehicle, self.rate, att, dt))

        def probe(t, x, s):
            cmd = s["landing"]
            return {"t": t, "p": x[0:3].tolist(), "p_t": s["target"][0].tolist(),
                    "p_r_hat": np.asarray(cmd.info.get("p_r", np.zeros(3)), float).tolist(),
                    "f_z": float(cmd.thrust_n), "w_d": np.asarray(cmd.body_rates).tolist(),
                    "w": x[10:13].tolist(), "phase": cmd.phase,
                    "solve_ms": float(cmd.info.get("solve_ms", 0.0))}

        cut: dict = {}

        def landed(t, x, s):
            if s["landing"].phase != "landed":
                return None
            cut.update(t=t, vz=float(x[5]))
            return "supervisor: touchdown, motors cut"

        def aborted(t, x, s):
            if s["landing"].phase != "aborted":
                return None
            return f"supervisor: {ctrl.supervisor.abort_reason}"

        def touchdown(t, x, s):
            td = contact.touchdown
            if td is None:
                return None
            td["phase"] = ctrl.supervisor.phase
            return f"{td['xy_error']:.3f} m from the platform centre"

        x0 = np.zeros(13)
        x0[0:2] = self.start
        x0[6] = 1.0
        sim = Simulation(plant, x0, stages=stages, controllers=controllers,
                         probes=[Probe(probe, Ts)], contact=contact,
                         events=[Event("touchdown", touchdown, when="step", terminal=False),
                                 Event("landed", landed, delay=self.stop_delay),
                                 Event("aborted", aborted, delay=self.stop_delay)],
                         command="autopilot" if hmas_plant else "landing")
        parts = {"controller": ctrl, "bearing_sensor": bs, "contact": contact,
                 "platform": platform, "cut": cut, "plant": plant}
        return sim, parts

    def run(self, seed: int, plant: Any = None) -> LandingResult:
        """Fly the mission once.

        Metrics (:func:`~hmas.control.landing.metrics.mission_metrics` and these): ``landed``,
        ``t_track``, ``t_converged``, ``t_land_cmd``, ``t_landed``, ``t_touchdown``,
        ``landing_duration_s`` [s]; ``max_xy_error_tracking_m`` (true horizontal relative
        error from convergence to touchdown), ``max_xy_error_tracking_after_start_m``,
        ``touchdown_error_m`` [m]; ``contact_vz_mps``, ``descent_vz_at_cut_mps`` [m/s];
        ``hover_altitude_m``, ``thrust_over_nominal``; ``solve_ms_median``, ``solve_ms_p99``
        [ms]; ``fallbacks``, ``dropouts``, ``hover_safe_steps``, ``invalid_bearing``,
        ``transitions``, ``backend``, ``plant``, ``vehicle``, ``target_max_speed_mps``,
        ``seed``; the typed outcome (:func:`~hmas.control.landing.metrics.mission_outcome`):
        ``outcome``, ``outcome_kind``, ``success``, ``abort_reason``; ``rejected_position``,
        ``rejected_altitude`` (samples refused by the KF's innovation gate); ``gap_holds``
        (measurement gaps in which the KF held its slow disturbance,
        :class:`~hmas.estimation.landing.RelativeKF`, summed over the axes: a bearing dropout
        with the altimeter on counts 2, x and y; 0 with ``gap_tau`` 0); ``solver_lost``
        (times the NMPC was given up after ``max_fallback_steps`` fallbacks in a row);
        ``fov_exits``,
        ``fov_recoveries``, ``fov_samples_lost`` (the platform leaving and re-entering the
        camera's field of view, due samples outside it, counted from the start, on the
        ground too); ``fov_exits_airborne``, ``fov_samples_lost_airborne`` (the same after
        the first sample in view, with the camera more than ``airborne_height`` above the
        platform: the losses in flight).
        """
        sim, parts = self.simulation(seed, plant)
        t_end = int(self.t_max / sim.dt) * sim.dt
        res = sim.run(t_end)
        ctrl, sup = parts["controller"], parts["controller"].supervisor
        rec = res.records
        td = parts["contact"].touchdown
        out = mission_metrics(rec.get("t", []), rec.get("p", []), rec.get("p_t", []),
                              rec.get("f_z", []), rec.get("solve_ms", []),
                              list(rec.get("phase", [])), sup.transitions, sup.t_converged,
                              td, self.vehicle.mass * G)
        out.update({
            "descent_vz_at_cut_mps": parts["cut"].get("vz"),
            "fallbacks": int(ctrl.counters["fallbacks"]),
            "dropouts": int(parts["bearing_sensor"].n_lost),
            "hover_safe_steps": int(ctrl.counters["hover_safe_steps"]),
            "invalid_bearing": int(ctrl.counters["invalid_bearing"]),
            "backend": ctrl.backend,
            "plant": str(getattr(parts["plant"], "name", "hmas")),
            "vehicle": self.vehicle.name,
            "target_max_speed_mps": float(self.path.speed),
            "seed": int(seed),
            "rejected_position": int(ctrl.counters["rejected_position"]),
            "rejected_altitude": int(ctrl.counters["rejected_altitude"]),
            "gap_holds": int(np.sum(ctrl.kf.gap_holds)),
            "solver_lost": int(ctrl.counters["solver_lost"]),
            "fov_exits": int(parts["bearing_sensor"].fov_exits),
            "fov_recoveries": int(parts["bearing_sensor"].fov_recoveries),
            "fov_samples_lost": int(parts["bearing_sensor"].fov_samples_lost),
            "fov_exits_airborne": int(parts["bearing_sensor"].fov_exits_airborne),
            "fov_samples_lost_airborne": int(parts["bearing_sensor"].fov_samples_lost_airborne),
        })
        out.update(mission_outcome(sup.phase, sup.abort_reason, td, self.crash_vz,
                                   self.success_xy, self.success_vz))
        return LandingResult(metrics=out, records=rec, sim=res, platform=parts["platform"])
