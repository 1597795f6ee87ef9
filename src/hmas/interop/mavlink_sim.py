"""A vehicle simulator behind MAVLink, so the offboard loop can be tested on one machine.

It wraps this library's models: the quadrotor (5.1)-(5.4) (:mod:`hmas.models.quadrotor`,
IRIS-like or QAV250-like) with its PX4-like body-rate PID and mixer, the moving platform
(:mod:`hmas.models.target`) and the landing sensors (:mod:`hmas.sensing.landing_sensors`), and
speaks the subset of PX4's MAVLink that :mod:`hmas.interop.mavlink` uses:

sent
    ``HEARTBEAT`` (1 Hz; ``MAV_TYPE_QUADROTOR``, ``MAV_AUTOPILOT_PX4``, armed flag, PX4 main
    mode in ``custom_mode``), ``ATTITUDE_QUATERNION`` (NED/FRD), ``DISTANCE_SENSOR`` (downward,
    cm, the range along the body axis), ``LANDING_TARGET`` (angles in ``MAV_FRAME_BODY_FRD`` or
    the FRD position, when the target is in view), ``COMMAND_ACK``.
received
    ``SET_ATTITUDE_TARGET`` (body rates + normalised thrust, mapped to newtons with the same
    :class:`~hmas.interop.frames.ThrustModel`), ``COMMAND_LONG`` ``DO_SET_MODE`` (OFFBOARD is
    accepted only while setpoints stream, as PX4 does) and ``COMPONENT_ARM_DISARM``.

Vehicle-side behaviour (PX4-like, simplified): setpoints act only when armed in OFFBOARD
(``auto_arm`` starts it so); when they stop for ``offboard_timeout_s`` while flying the vehicle
lands by itself (level, 0.5 m/s down, using its true state). The physics is an engine
:class:`~hmas.sim.engine.Simulation` with the one ground-contact rule of hmas,
:class:`hmas.sim.contact.GroundContact` (ground plane z = 0, the platform's square deck at the
same height carries a vehicle that touched down on it; touchdown is the first contact after
having flown above 0.3 m, its error the horizontal distance to the platform centre); the
vehicle disarms after 0.5 s on the ground with low thrust.

The simulation runs in real time (plant step ``dt``, telemetry at their rates) and writes a
JSON summary: landed, on the platform, touchdown error, setpoint count and rate.
"""

from __future__ import annotations

import json
import math
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

import numpy as np

from hmas.errors import InvalidConfigError
from hmas.geometry import quat_to_rotation
from hmas.interop.frames import ThrustModel, flu_to_frd, frd_to_flu, quat_enu_flu_to_ned_frd
from hmas.interop.mavlink import (
    MAV_CMD_COMPONENT_ARM_DISARM,
    MAV_CMD_DO_SET_MODE,
    MAV_FRAME_BODY_FRD,
    MAV_SENSOR_ROTATION_PITCH_270,
    PX4_MAIN_MODE_OFFBOARD,
    open_connection,
)
from hmas.models.quadrotor import G
from hmas.sim.contact import GroundContact
from hmas.sim.engine import Simulation
from hmas.sim.systems.landing import QuadrotorPlant

__all__ = ["VehicleSimConfig", "VehicleSim", "run_vehicle_sim", "VEHICLES"]

VEHICLES = ("iris", "qav250")
PX4_MAIN_MODE_POSCTL = 3
PX4_MAIN_MODE_AUTO = 4
PX4_SUB_MODE_AUTO_LAND = 6


@dataclass(frozen=True)
class VehicleSimConfig:
    """Scenario of the MAVLink vehicle simulator.

    Attributes
    ----------
    vehicle : str
        ``"iris"`` or ``"qav250"`` (:mod:`hmas.models.quadrotor`).
    start : tuple
        Initial UAV position [m] (world ENU; z = 0: on the ground).
    path : str
        Target path kind (:func:`hmas.models.target.make_path`: still, straight, ...).
    target_speed : float
        Platform cruise speed [m/s].
    target_origin : tuple
        Platform start point (x, y) [m].
    target_start_s : float
        Time the platform starts moving [s].
    dt : float
        Plant step [s].
    attitude_hz, distance_hz, target_hz : float
        Telemetry rates [Hz].
    bearing_sigma : float
        Bearing noise [rad] (exp-map model).
    altitude_sigma : float
        Altitude noise [m].
    fov_half_angle : float or None
        Camera half field of view [rad] (None: unlimited below the horizon).
    landing_target_mode : str
        ``"angles"`` or ``"position"`` (which ``LANDING_TARGET`` fields are filled).
    platform_half_size : float
        Half side of the square deck [m].
    hover_thrust : float
        Normalised hover thrust of the thrust map (must match the bridge's).
    thrust_model : str
        ``"linear"`` or ``"quadratic"``.
    auto_arm : bool
        Start armed in OFFBOARD (no requests needed).
    offboard_timeout_s : float
        Setpoint loss time before the vehicle lands by itself [s] (PX4 ``COM_OF_LOSS_T``).
    duration_s : float
        Longest run [s].
    exit_after_landed_s : float
        Stop this long after the vehicle disarmed on the ground [s].
    seed : int
        Seed of the sensor noise.
    """

    vehicle: str = "iris"
    start: tuple = (0.0, 0.0, 0.0)
    path: str = "straight"
    target_speed: float = 1.0
    target_origin: tuple = (0.5, 0.0)
    target_start_s: float = 0.0
    dt: float = 0.002
    attitude_hz: float = 100.0
    distance_hz: float = 30.0
    target_hz: float = 30.0
    bearing_sigma: float = 0.0
    altitude_sigma: float = 0.0
    fov_half_angle: float | None = None
    landing_target_mode: str = "angles"
    platform_half_size: float = 0.5
    hover_thrust: float = 0.5
    thrust_model: str = "linear"
    auto_arm: bool = False
    offboard_timeout_s: float = 0.5
    duration_s: float = 120.0
    exit_after_landed_s: float = 1.5
    seed: int = 0
    extra_path_args: dict = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.vehicle not in VEHICLES:
            raise InvalidConfigError(
                f"vehicle {self.vehicle!r} unknown; accepted: {', '.join(VEHICLES)}")
        if self.landing_target_mode not in ("angles", "position"):
            raise InvalidConfigError("landing_target_mode must be 'angles' or 'position'")
        if len(self.start) != 3 or len(self.target_origin) != 2:
            raise InvalidConfigError("start must be (x, y, z) and target_origin (x, y) [m]")
        if not all(math.isfinite(float(v)) for v in (*self.start, *self.target_origin)):
            raise InvalidConfigError(
                f"start {tuple(self.start)} and target_origin {tuple(self.target_origin)} must be "
                "finite [m]")
        if isinstance(self.seed, bool) or not isinstance(self.seed, int) or self.seed < 0:
            raise InvalidConfigError(f"sim seed must be an integer >= 0, got {self.seed!r}")
        for k in ("dt", "attitude_hz", "distance_hz", "target_hz", "duration_s",
                  "offboard_timeout_s", "platform_half_size"):
            v = getattr(self, k)
            if not (math.isfinite(v) and v > 0):
                raise InvalidConfigError(f"sim {k} must be > 0, got {v}")


class _State:
    """Engine stage ``state``: the true state, read by the autopilot's rate loop."""

    name = "state"

    def __init__(self, dt: float) -> None:
        self.period = dt

    def measure(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray:
        return x


class _Autopilot:
    """Engine controller ``autopilot`` at the plant step: the mode logic of
    :meth:`VehicleSim._control`, the rate PID and the allocation -> squared rotor speeds."""

    name = "autopilot"

    def __init__(self, vs: VehicleSim) -> None:
        self.vs, self.period = vs, vs.c.dt

    def step(self, t: float, signals: dict) -> np.ndarray:
        vs = self.vs
        f_cmd, w_ref = vs._control()
        tau = vs.rate_ctrl.torque(w_ref, signals["state"][10:13], self.period)
        w2 = np.zeros(4) if f_cmd <= 0.0 else \
            vs.qm.allocate(f_cmd, tau, vs.params.mixer_inv, vs.params)
        vs.f_z = float(vs.params.mixer[0] @ w2)
        return w2


class VehicleSim:
    """The simulated vehicle, platform and sensors (no I/O; driven by :func:`run_vehicle_sim`).
    The physics is an engine :class:`~hmas.sim.engine.Simulation` (:attr:`engine`)."""

    def __init__(self, config: VehicleSimConfig) -> None:
        from hmas.models import quadrotor as qm
        from hmas.models.target import make_path
        from hmas.sensing.landing_sensors import (
            AltitudeSensor,
            AltitudeSensorParams,
            BearingSensor,
            BearingSensorParams,
        )

        self.c = config
        self.qm = qm
        self.params = qm.iris() if config.vehicle == "iris" else qm.qav250()
        self.rate_ctrl = qm.RateController(qm.RateControllerParams(), self.params)
        kw = dict(speed=config.target_speed, t_start=config.target_start_s,
                  origin=tuple(config.target_origin), **config.extra_path_args)
        if config.path == "still":
            kw.pop("speed")
        self.path = make_path(config.path, **kw)
        rng = np.random.default_rng(config.seed)
        self.bearing_sensor = BearingSensor(
            BearingSensorParams(rate_hz=config.target_hz, sigma=config.bearing_sigma,
                                fov_half_angle=config.fov_half_angle), rng)
        self.alt_sensor = AltitudeSensor(
            AltitudeSensorParams(rate_hz=config.distance_hz, sigma=config.altitude_sigma), rng)
        self.thrust_model = ThrustModel(self.params.mass, config.hover_thrust, config.thrust_model)
        x0 = np.zeros(13)
        x0[0:3] = config.start
        x0[6] = 1.0
        self.contact = GroundContact(lambda t: self.path.state(t)[0],
                                     deck_half_size=config.platform_half_size)
        self.f_z = 0.0
        self.engine = Simulation(
            QuadrotorPlant(self.params, config.dt), x0, contact=self.contact,
            stages=[_State(config.dt)], controllers=[_Autopilot(self)])
        self.armed = config.auto_arm
        self.main_mode = PX4_MAIN_MODE_OFFBOARD if config.auto_arm else PX4_MAIN_MODE_POSCTL
        self.sub_mode = 0
        self.cmd_thrust_n = 0.0
        self.cmd_rates = np.zeros(3)
        self.t_last_setpoint: float | None = None
        self.setpoint_wall: list[float] = []
        self.setpoints_applied = 0
        self.max_altitude = float(config.start[2])
        self.in_contact = config.start[2] <= 0.0
        self.t_touchdown: float | None = None
        self.touchdown_error: float | None = None
        self.on_platform: bool | None = None
        self.t_disarmed_landed: float | None = None
        self._ground_low_thrust = 0.0
        self.events: list[tuple[float, str]] = []
        self.failsafe_steps = 0

    # -- state
    @property
    def x(self) -> np.ndarray:
        """True state (13,) ``[p, v, q, ω]`` (world ENU, body FLU)."""
        return self.engine.x

    @property
    def t(self) -> float:
        """Simulated time [s]."""
        return self.engine.t

    @property
    def p(self) -> np.ndarray:
        return self.x[0:3]

    @property
    def q(self) -> np.ndarray:
        return self.x[6:10]

    def target(self, t: float | None = None):
        p, v, _ = self.path.state(self.t if t is None else t)
        return p, v

    def _event(self, text: str) -> None:
        self.events.append((self.t, text))

    # -- inputs
    def apply_setpoint(self, thrust_normalized: float, rates_frd, wall_time: float) -> None:
        """A ``SET_ATTITUDE_TARGET`` arrived (rates FRD [rad/s], thrust in [0, 1])."""
        self.setpoint_wall.append(wall_time)
        self.t_last_setpoint = self.t
        u = float(thrust_normalized)
        w = np.asarray(rates_frd, dtype=float)
        if not (math.isfinite(u) and np.all(np.isfinite(w))):
            self._event("setpoint with NaN ignored")
            return
        self.cmd_thrust_n = float(self.thrust_model.to_newtons(u))
        self.cmd_rates = frd_to_flu(w)
        self.setpoints_applied += 1

    def command(self, cmd: int, params) -> int:
        """A ``COMMAND_LONG``; returns the ``MAV_RESULT`` (0 accepted, 4 failed, 3 unsupported)."""
        streaming = self.t_last_setpoint is not None and self.t - self.t_last_setpoint < 0.5
        if cmd == MAV_CMD_DO_SET_MODE:
            if int(params[1]) == PX4_MAIN_MODE_OFFBOARD:
                if not streaming:
                    self._event("OFFBOARD refused: no setpoint stream")
                    return 4
                self.main_mode, self.sub_mode = PX4_MAIN_MODE_OFFBOARD, 0
                self._event("mode OFFBOARD")
                return 0
            self.main_mode = int(params[1])
            return 0
        if cmd == MAV_CMD_COMPONENT_ARM_DISARM:
            arm = int(params[0]) == 1
            if arm and not self.armed:
                self.armed = True
                self.t_disarmed_landed = None
                self._event("armed")
            elif not arm and self.armed:
                self.armed = False
                self._event("disarmed")
            return 0
        return 3

    # -- physics
    def _control(self) -> tuple[float, np.ndarray]:
        """(thrust [N], rate reference FLU) the autopilot applies now."""
        c = self.c
        if not self.armed:
            return 0.0, np.zeros(3)
        flying = self.p[2] > 0.05
        lost = self.t_last_setpoint is None or self.t - self.t_last_setpoint > c.offboard_timeout_s
        if self.main_mode == PX4_MAIN_MODE_OFFBOARD and lost and flying:
            self.main_mode, self.sub_mode = PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LAND
            self._event("offboard setpoints lost: vehicle failsafe AUTO.LAND")
        if self.main_mode == PX4_MAIN_MODE_OFFBOARD and not lost:
            return self.cmd_thrust_n, self.cmd_rates
        if self.main_mode == PX4_MAIN_MODE_AUTO and flying:
            self.failsafe_steps += 1
            R = quat_to_rotation(self.q)
            rates = 2.0 * np.cross([0.0, 0.0, 1.0], R.T @ np.array([0.0, 0.0, 1.0]))
            m = self.params.mass
            f = m * (G + 2.0 * (-0.5 - self.x[5])) / max(R[2, 2], 0.5)
            return float(np.clip(f, 0, self.params.f_z_max)), rates
        return 0.0, np.zeros(3)

    def step(self) -> None:
        """Advance by ``dt``: one tick of the engine :class:`~hmas.sim.engine.Simulation` (the
        autopilot: rate PID and thrust-priority allocation (5.4) with the rotor limits; the
        plant :class:`~hmas.sim.systems.landing.QuadrotorPlant`, RK4 of (5.3); the one ground
        contact rule :class:`~hmas.sim.contact.GroundContact` with the platform's deck), then
        the vehicle-side bookkeeping (touchdown event, auto-disarm)."""
        was_in_contact = self.contact.in_contact
        self.engine.tick()
        x, dt, weight = self.x, self.c.dt, self.params.mass * G
        if self.contact.in_contact and self.f_z < weight:
            self.rate_ctrl.reset()  # resting on the ground: the rate loop does not wind up
        td = self.contact.touchdown
        if td is not None and self.t_touchdown is None and not was_in_contact:
            self.t_touchdown = td["t"]
            self.touchdown_error = td["xy_error"]
            self.on_platform = bool(td["on_platform"])
            self._event(f"touchdown, {self.touchdown_error:.3f} m from the platform "
                        f"centre ({'on' if self.on_platform else 'off'} the platform)")
        self.in_contact = self.contact.in_contact
        self.max_altitude = max(self.max_altitude, float(x[2]))
        if self.in_contact and self.armed and self.f_z < 0.3 * weight:
            self._ground_low_thrust += dt
            if self._ground_low_thrust > 0.5 and self.t_touchdown is not None:
                self.armed = False
                self.t_disarmed_landed = self.t
                self._event("landed: auto-disarm")
        else:
            self._ground_low_thrust = 0.0

    # -- telemetry
    def bearing_frd(self) -> np.ndarray | None:
        """Noisy FRD bearing to the target when sampled and in view (None otherwise)."""
        pt, _ = self.target()
        d = pt - self.p
        if np.linalg.norm(d) < 1e-6:
            return None
        b = self.bearing_sensor.measure(self.t, self.p, self.q, pt)
        if b is None:
            return None
        b_frd = flu_to_frd(b)
        return b_frd if b_frd[2] > 1e-3 else None  # behind the downward camera's image plane

    def range_cm(self) -> int | None:
        """Downward range [cm] when sampled (altitude / cos(tilt))."""
        h = self.alt_sensor.measure(self.t, self.p)
        if h is None:
            return None
        cos_tilt = float(quat_to_rotation(self.q)[2, 2])
        if cos_tilt < 0.3:
            return None
        return int(round(max(h, 0.0) / cos_tilt * 100.0))

    def summary(self) -> dict:
        wall = np.asarray(self.setpoint_wall)
        dts = np.diff(wall) if wall.size > 2 else np.array([])
        pt, _ = self.target()
        return {
            "t_end": self.t,
            "landed": self.t_disarmed_landed is not None and bool(self.on_platform),
            "touchdown": self.t_touchdown is not None,
            "t_touchdown": self.t_touchdown,
            "t_disarmed": self.t_disarmed_landed,
            "on_platform": self.on_platform,
            "touchdown_error_m": self.touchdown_error,
            "max_altitude_m": self.max_altitude,
            "final_position": self.p.tolist(),
            "final_target": pt.tolist(),
            "final_xy_error_m": float(np.linalg.norm(self.p[:2] - pt[:2])),
            "setpoints_received": int(wall.size),
            "setpoints_applied": self.setpoints_applied,
            "setpoint_rate_hz": float((wall.size - 1) / (wall[-1] - wall[0]))
            if dts.size and wall[-1] > wall[0] else None,
            "setpoint_interval_median_s": float(np.median(dts)) if dts.size else None,
            "setpoint_gap_max_s": float(dts.max()) if dts.size else None,
            "setpoint_gap_p95_s": float(np.percentile(dts, 95)) if dts.size else None,
            "failsafe_steps": self.failsafe_steps,
            "events": [[t, e] for t, e in self.events],
            "config": {k: v for k, v in asdict(self.c).items()},
        }


def run_vehicle_sim(connection: str, config: VehicleSimConfig, *, summary_path=None,
                    log_mcap=None, print_fn=print) -> dict:
    """Run the simulator in real time behind ``connection`` until landed, timeout or Ctrl-C.

    Returns (and writes to ``summary_path`` as JSON) the summary of :meth:`VehicleSim.summary`.
    """
    say = print_fn or (lambda s: None)
    sim = VehicleSim(config)
    conn = open_connection(connection, source_system=1, source_component=1)
    mlog = None
    if log_mcap is not None:
        from hmas.interop.mcap_log import McapLogger

        mlog = McapLogger(log_mcap)
    mav = conn.mav
    c = config
    next_att = next_hb = 0.0
    next_log = 0.0
    n_events = 0
    interrupted = False
    lag_max = 0.0
    t0 = time.monotonic()
    try:
        while True:
            wall = time.monotonic() - t0
            # incoming
            while True:
                try:
                    msg = conn.recv_msg()
                except OSError:
                    msg = None
                if msg is None:
                    break
                mt = msg.get_type()
                if mt == "SET_ATTITUDE_TARGET":
                    sim.apply_setpoint(msg.thrust, [msg.body_roll_rate, msg.body_pitch_rate,
                                                    msg.body_yaw_rate], wall)
                elif mt == "COMMAND_LONG":
                    res = sim.command(msg.command, [msg.param1, msg.param2, msg.param3])
                    mav.command_ack_send(msg.command, res)
            # physics up to wall time
            steps = 0
            while sim.t + c.dt <= wall and steps < 10:
                sim.step()
                steps += 1
                t = sim.t
                if t >= next_att:
                    next_att += 1.0 / c.attitude_hz
                    q = quat_enu_flu_to_ned_frd(sim.q)
                    w = flu_to_frd(sim.x[10:13])
                    mav.attitude_quaternion_send(int(t * 1000), *map(float, q), *map(float, w))
                r = sim.range_cm()
                if r is not None:
                    mav.distance_sensor_send(int(t * 1000), 1, 4000, min(max(r, 1), 4000), 0, 0,
                                             MAV_SENSOR_ROTATION_PITCH_270, 0)
                b = sim.bearing_frd()
                if b is not None:
                    pt, _ = sim.target()
                    dist = float(np.linalg.norm(pt - sim.p))
                    if c.landing_target_mode == "angles":
                        mav.landing_target_send(int(t * 1e6), 0, MAV_FRAME_BODY_FRD,
                                                math.atan2(b[0], b[2]), math.atan2(b[1], b[2]),
                                                dist, 0.0, 0.0)
                    else:
                        xyz = b * dist
                        mav.landing_target_send(int(t * 1e6), 0, MAV_FRAME_BODY_FRD, 0.0, 0.0,
                                                dist, 0.0, 0.0, float(xyz[0]), float(xyz[1]),
                                                float(xyz[2]), [1.0, 0, 0, 0], 0, 1)
                if mlog is not None and t >= next_log:
                    next_log += 0.02
                    pt, _ = sim.target()
                    mlog.log_pose("/uav/pose", t, sim.p, sim.q, child_frame_id="uav")
                    mlog.log_pose("/target/pose", t, pt, child_frame_id="target")
                    mlog.log_record("/uav/applied", t, thrust_n=sim.cmd_thrust_n,
                                    body_rates_flu=sim.cmd_rates, armed=sim.armed,
                                    main_mode=sim.main_mode)
            lag_max = max(lag_max, wall - sim.t)
            if sim.t >= next_hb:
                next_hb += 1.0
                base = 1 | (128 if sim.armed else 0)
                custom = (sim.main_mode << 16) | (sim.sub_mode << 24)
                mav.heartbeat_send(2, 12, base, custom, 4 if sim.armed else 3)
            while n_events < len(sim.events):
                te, text = sim.events[n_events]
                say(f"[sim {te:7.2f} s] {text}")
                if mlog is not None:
                    mlog.log_text("/events", te, text)
                n_events += 1
            done = sim.t_disarmed_landed is not None and \
                sim.t - sim.t_disarmed_landed >= c.exit_after_landed_s
            if done or sim.t >= c.duration_s:
                break
            time.sleep(0.001)
    except KeyboardInterrupt:
        interrupted = True
        say("sim interrupted")
    finally:
        try:
            conn.close()
        except Exception:  # pragma: no cover
            pass
        if mlog is not None:
            mlog.close()
    out = sim.summary()
    out["interrupted"] = interrupted
    out["lag_max_s"] = lag_max
    out["connection"] = connection
    if summary_path is not None:
        Path(summary_path).parent.mkdir(parents=True, exist_ok=True)
        Path(summary_path).write_text(json.dumps(out, indent=2, default=float))
    say("SUMMARY " + json.dumps({k: out[k] for k in (
        "landed", "on_platform", "touchdown_error_m", "t_touchdown", "setpoints_received",
        "setpoint_rate_hz")}))
    return out
