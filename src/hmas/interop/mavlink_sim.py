"""A vehicle simulator behind MAVLink, so the offboard loop can be tested on one machine.

It wraps this library's models: the quadrotor (5.1)-(5.4) (:mod:`hmas.models.quadrotor`,
IRIS-like or QAV250-like) with its PX4-like body-rate PID and mixer, the moving platform
(:mod:`hmas.models.target`) and the landing sensors (:mod:`hmas.sensing.landing_sensors`), and
speaks the subset of PX4's MAVLink that :mod:`hmas.interop.mavlink` uses:

sent
    ``HEARTBEAT`` (1 Hz; ``MAV_TYPE_QUADROTOR``, ``MAV_AUTOPILOT_PX4``, PX4 mode flags in
    ``base_mode``, main and sub mode in ``custom_mode``), ``SYS_STATUS``,
    ``EXTENDED_SYS_STATE`` (landed state), ``HOME_POSITION`` (1 Hz), ``LOCAL_POSITION_NED``,
    ``GLOBAL_POSITION_INT``, ``ATTITUDE``, ``ODOMETRY`` (30 Hz), ``ATTITUDE_QUATERNION``
    (NED/FRD), ``DISTANCE_SENSOR`` (downward, cm, the range along the body axis),
    ``LANDING_TARGET`` (angles in ``MAV_FRAME_BODY_FRD`` or the FRD position, when the target is
    in view); on request ``AUTOPILOT_VERSION``, ``PARAM_VALUE``, ``COMMAND_ACK`` (to the
    sender's system and component).
received (only when addressed to system 1 / component 1 or broadcast)
    ``SET_ATTITUDE_TARGET`` honouring ``type_mask`` (body rates, or the attitude through the
    attitude loop; thrust normalised, mapped to newtons with the same
    :class:`~hmas.interop.frames.ThrustModel`), ``SET_POSITION_TARGET_LOCAL_NED`` (position
    and/or velocity through the position loop), ``COMMAND_LONG``/``COMMAND_INT``
    (``COMPONENT_ARM_DISARM``, ``NAV_TAKEOFF``, ``NAV_LAND``, ``NAV_LOITER_UNLIM``,
    ``DO_SET_MODE`` with PX4 sub-modes (OFFBOARD is accepted only while setpoints stream, as
    PX4 does), ``REQUEST_MESSAGE``, ``REQUEST_AUTOPILOT_CAPABILITIES``,
    ``SET_MESSAGE_INTERVAL``), the parameter protocol for :data:`PARAMETERS`,
    ``MISSION_REQUEST_LIST`` (answered with an empty ``MISSION_COUNT``).

Vehicle-side behaviour (PX4-like, simplified): offboard setpoints act only when armed in
OFFBOARD (``auto_arm`` starts it so); when they stop for ``COM_OF_LOSS_T`` while flying the
vehicle lands by itself (AUTO.LAND: position held, ``MPC_LAND_SPEED`` down, using its true
state). The outer loops (attitude, position/velocity) are this module's, on top of the
engine autopilot's rate interface. The physics is an engine
:class:`~hmas.sim.engine.Simulation` with the one ground-contact rule of hmas,
:class:`hmas.sim.contact.GroundContact` (ground plane z = 0, the platform's square deck at the
same height carries a vehicle that touched down on it; touchdown is the first contact after
having flown above 0.3 m, its error the horizontal distance to the platform centre); the
vehicle disarms after ``COM_DISARM_LAND`` (0.5 s) on the ground with low thrust.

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
from hmas.geometry import quat_conjugate, quat_multiply, quat_to_rotation, rotation_to_quat
from hmas.interop.frames import (
    ThrustModel,
    enu_to_ned,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    quat_enu_flu_to_ned_frd,
    quat_ned_frd_to_enu_flu,
)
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

__all__ = ["VehicleSimConfig", "VehicleSim", "run_vehicle_sim", "VEHICLES", "PARAMETERS",
           "SYSTEM_ID", "COMPONENT_ID"]

VEHICLES = ("iris", "qav250")
"""Vehicles ``hmas mavlink sim --vehicle`` accepts (the simulation and lab vehicles)."""
SYSTEM_ID = 1
"""MAVLink system id of the simulated vehicle (commands addressed to another system are ignored)."""
COMPONENT_ID = 1
"""MAVLink component id of the simulated autopilot (``MAV_COMP_ID_AUTOPILOT1``)."""
PX4_MAIN_MODE_MANUAL = 1
PX4_MAIN_MODE_ALTCTL = 2
PX4_MAIN_MODE_POSCTL = 3
PX4_MAIN_MODE_AUTO = 4
PX4_MAIN_MODE_STABILIZED = 7
PX4_SUB_MODE_AUTO_TAKEOFF = 2
PX4_SUB_MODE_AUTO_LOITER = 3
PX4_SUB_MODE_AUTO_LAND = 6
# accepted (main, sub) modes of DO_SET_MODE; the manual modes need an RC link the sim has not
_SETTABLE_MODES = {(PX4_MAIN_MODE_POSCTL, 0), (PX4_MAIN_MODE_ALTCTL, 0),
                   (PX4_MAIN_MODE_OFFBOARD, 0), (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LOITER),
                   (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LAND),
                   (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_TAKEOFF)}
MAV_RESULT_ACCEPTED, MAV_RESULT_TEMPORARILY_REJECTED, MAV_RESULT_DENIED = 0, 1, 2
MAV_RESULT_UNSUPPORTED, MAV_RESULT_FAILED = 3, 4
MAV_CMD_NAV_LAND, MAV_CMD_NAV_TAKEOFF = 21, 22
MAV_CMD_NAV_LOITER_UNLIM = 17
MAV_CMD_SET_MESSAGE_INTERVAL, MAV_CMD_REQUEST_MESSAGE = 511, 512
MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES = 520
MAVLINK_MSG_ID_AUTOPILOT_VERSION, MAVLINK_MSG_ID_HOME_POSITION = 148, 242
MAV_LANDED_STATE_ON_GROUND, MAV_LANDED_STATE_IN_AIR = 1, 2
MAV_LANDED_STATE_TAKEOFF, MAV_LANDED_STATE_LANDING = 3, 4
MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_NED = 1, 8
# MAV_PROTOCOL_CAPABILITY: PARAM_FLOAT 2 | COMMAND_INT 8 | SET_ATTITUDE_TARGET 64 |
# SET_POSITION_TARGET_LOCAL_NED 128 | MAVLINK2 8192
CAPABILITIES = 2 | 8 | 64 | 128 | 8192
# SYS_STATUS sensors: 3D gyro, accel, mag, absolute pressure, GPS, motor outputs, AHRS, prearm
SENSORS = 1 | 2 | 4 | 8 | 32 | 0x8000 | 0x200000 | 0x10000000
HOME_LAT_DEG, HOME_LON_DEG, HOME_ALT_M = 47.397742, 8.545594, 488.0  # PX4 SITL's default
_EARTH_R = 6378137.0
DISARM_FORCE_MAGIC = 21196

PARAMETERS = {
    # name: (default, min, max, meaning); all MAV_PARAM_TYPE_REAL32
    "MPC_THR_HOVER": (0.5, 0.1, 0.9, "normalised hover thrust of the thrust map"),
    "MIS_TAKEOFF_ALT": (2.5, 0.5, 50.0, "NAV_TAKEOFF altitude above home when none given [m]"),
    "MPC_TKO_SPEED": (1.5, 0.5, 5.0, "takeoff climb speed [m/s]"),
    "MPC_LAND_SPEED": (0.7, 0.2, 3.0, "AUTO.LAND descent speed [m/s]"),
    "MPC_XY_VEL_MAX": (3.0, 0.5, 10.0, "horizontal speed limit of the position loop [m/s]"),
    "MPC_Z_VEL_MAX_UP": (2.0, 0.5, 8.0, "climb speed limit of the position loop [m/s]"),
    "MPC_Z_VEL_MAX_DN": (1.0, 0.5, 4.0, "descent speed limit of the position loop [m/s]"),
    "MPC_TILTMAX_AIR": (35.0, 20.0, 60.0, "tilt limit of the position loop [deg]"),
    "COM_OF_LOSS_T": (0.5, 0.1, 60.0, "offboard setpoint loss time before AUTO.LAND [s]"),
    "COM_DISARM_LAND": (0.5, -1.0, 20.0, "auto-disarm time on the ground after landing [s] "
                        "(-1: never)"),
}
"""The parameter set of the simulator (``PARAM_REQUEST_LIST``/``READ``/``SET``), PX4 names:
name -> (default, min, max, meaning). ``MPC_THR_HOVER`` and ``COM_OF_LOSS_T`` start at the
config's ``hover_thrust`` and ``offboard_timeout_s``; a ``PARAM_SET`` outside [min, max] is
refused (the reply carries the unchanged value)."""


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
        self.params_values = {k: float(v[0]) for k, v in PARAMETERS.items()}
        self.params_values["MPC_THR_HOVER"] = float(config.hover_thrust)
        self.params_values["COM_OF_LOSS_T"] = float(config.offboard_timeout_s)
        self.home = np.array(config.start, dtype=float)
        # offboard setpoint kind: "rates", "attitude" (q_ref ENU/FLU) or "position"
        self.sp_kind = "rates"
        self.q_ref = np.array([1.0, 0.0, 0.0, 0.0])
        self.rates_ff = np.zeros(3)
        self.pos_ref: np.ndarray | None = None  # ENU [m]
        self.vel_ref = np.zeros(3)  # ENU [m/s]
        self.yaw_ref: float | None = None  # ENU yaw [rad]
        self.yaw_rate_ref = 0.0
        self.hold_p: np.ndarray | None = None  # the auto modes' target (ENU)
        self.hold_yaw = 0.0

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
        """A body-rate ``SET_ATTITUDE_TARGET`` arrived (rates FRD [rad/s], thrust in [0, 1])."""
        self.apply_attitude_target(thrust_normalized, rates_frd, None, 128, wall_time)

    def apply_attitude_target(self, thrust_normalized: float, rates_frd, q_ned_frd,
                              type_mask: int, wall_time: float) -> None:
        """A ``SET_ATTITUDE_TARGET`` honouring its ``type_mask``.

        Parameters
        ----------
        thrust_normalized : float
            Collective thrust in [0, 1] (ignored with bit 64, THROTTLE_IGNORE: kept).
        rates_frd : array_like, shape (3,)
            Body rates FRD [rad/s]; bits 1, 2, 4 ignore roll, pitch, yaw rate (taken as 0).
        q_ned_frd : array_like, shape (4,) or None
            Attitude ``[w, x, y, z]`` FRD -> NED; used unless bit 128 (ATTITUDE_IGNORE) is set,
            then flown by the attitude loop (:meth:`_attitude_rates`) with the non-ignored
            rates as feed-forward.
        type_mask : int
            ``ATTITUDE_TARGET_TYPEMASK`` bits.
        wall_time : float
            Receive wall time [s] (for the rate statistics).
        """
        self.setpoint_wall.append(wall_time)
        self.t_last_setpoint = self.t
        m = int(type_mask)
        w = np.array(rates_frd, dtype=float)
        w[[bool(m & 1), bool(m & 2), bool(m & 4)]] = 0.0
        u = float(thrust_normalized)
        use_att = not m & 128
        q = None if q_ned_frd is None else np.asarray(q_ned_frd, dtype=float)
        if use_att and (q is None or q.shape != (4,) or not np.all(np.isfinite(q))
                        or np.linalg.norm(q) < 0.5):
            self._event("attitude setpoint with an invalid quaternion ignored")
            return
        if not ((m & 64 or math.isfinite(u)) and np.all(np.isfinite(w))):
            self._event("setpoint with NaN ignored")
            return
        if not m & 64:
            self.cmd_thrust_n = float(self.thrust_model.to_newtons(u))
        if use_att:
            self.sp_kind = "attitude"
            self.q_ref = quat_ned_frd_to_enu_flu(q / np.linalg.norm(q))
            self.rates_ff = frd_to_flu(w)
        else:
            self.sp_kind = "rates"
            self.cmd_rates = frd_to_flu(w)
        self.setpoints_applied += 1

    def apply_position_target(self, frame: int, type_mask: int, pos_ned, vel_ned, yaw: float,
                              yaw_rate: float, wall_time: float) -> None:
        """A ``SET_POSITION_TARGET_LOCAL_NED``: position and/or velocity, flown by the
        position loop (:meth:`_position_control`).

        Parameters
        ----------
        frame : int
            ``MAV_FRAME_LOCAL_NED`` (1; origin: the world origin) or ``MAV_FRAME_BODY_NED``
            (8; velocity in the heading frame, position offset from the vehicle).
        type_mask : int
            ``POSITION_TARGET_TYPEMASK`` bits: 1|2|4 ignore position, 8|16|32 velocity
            (all three or none), 1024 yaw, 2048 yaw rate; accelerations and force are ignored.
        pos_ned, vel_ned : array_like, shape (3,)
            [m], [m/s] NED.
        yaw, yaw_rate : float
            NED heading [rad] (0 north, clockwise) and its rate [rad/s].
        wall_time : float
            Receive wall time [s].
        """
        self.setpoint_wall.append(wall_time)
        self.t_last_setpoint = self.t
        m = int(type_mask)
        use_p, use_v = (m & 7) != 7, (m & 56) != 56
        p = np.asarray(pos_ned, dtype=float)
        v = np.asarray(vel_ned, dtype=float)
        if frame not in (MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_NED):
            self._event(f"position setpoint in unsupported frame {frame} ignored")
            return
        if not (use_p or use_v) or (use_p and not np.all(np.isfinite(p))) or \
                (use_v and not np.all(np.isfinite(v))):
            self._event("position setpoint without a finite position or velocity ignored")
            return
        p_enu, v_enu = ned_to_enu(p) if use_p else None, ned_to_enu(v) if use_v else np.zeros(3)
        if frame == MAV_FRAME_BODY_NED:
            psi = self._yaw()
            c, s_ = math.cos(psi), math.sin(psi)
            rot = np.array([[c, -s_, 0.0], [s_, c, 0.0], [0.0, 0.0, 1.0]])
            # body-NED (forward, right, down) -> heading frame FLU -> ENU
            v_enu = rot @ frd_to_flu(v) if use_v else v_enu
            p_enu = self.p + rot @ frd_to_flu(p) if use_p else None
        self.sp_kind = "position"
        self.pos_ref, self.vel_ref = p_enu, v_enu
        if not m & 1024 and math.isfinite(yaw):
            self.yaw_ref = math.pi / 2 - float(yaw)
        elif self.yaw_ref is None:
            self.yaw_ref = self._yaw()
        self.yaw_rate_ref = float(yaw_rate) if not m & 2048 and math.isfinite(yaw_rate) else 0.0
        self.setpoints_applied += 1

    def _flying(self) -> bool:
        return bool(self.p[2] > 0.05)

    def _yaw(self) -> float:
        """ENU heading of the body x axis [rad]."""
        R = quat_to_rotation(self.q)
        return math.atan2(R[1, 0], R[0, 0])

    def _hold_here(self) -> None:
        self.hold_p = self.p.copy()
        self.hold_yaw = self._yaw()

    def set_mode(self, main: int, sub: int = 0) -> int:
        """Switch to a PX4 (main, sub) mode; returns the ``MAV_RESULT``."""
        main, sub = int(main), int(sub) if int(main) == PX4_MAIN_MODE_AUTO else 0
        if main == PX4_MAIN_MODE_AUTO and sub == 0:
            sub = PX4_SUB_MODE_AUTO_LOITER
        if (main, sub) not in _SETTABLE_MODES:
            self._event(f"mode {main}.{sub} refused: not supported by the simulator")
            return MAV_RESULT_DENIED
        streaming = self.t_last_setpoint is not None and self.t - self.t_last_setpoint < 0.5
        if main == PX4_MAIN_MODE_OFFBOARD:
            if not streaming:
                self._event("OFFBOARD refused: no setpoint stream")
                return MAV_RESULT_FAILED
            self.main_mode, self.sub_mode = PX4_MAIN_MODE_OFFBOARD, 0
            self._event("mode OFFBOARD")
            return MAV_RESULT_ACCEPTED
        if (main, sub) == (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_TAKEOFF):
            return self.takeoff(float("nan"))
        if (main, sub) == (PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LAND):
            return self.land()
        self.main_mode, self.sub_mode = main, sub
        self._hold_here()
        self._event(f"mode {main}.{sub}")
        return MAV_RESULT_ACCEPTED

    def takeoff(self, altitude_amsl: float) -> int:
        """``NAV_TAKEOFF``: climb above the current position to ``altitude_amsl`` (NaN:
        ``MIS_TAKEOFF_ALT`` above home), then hold (AUTO.LOITER), as PX4. Needs to be armed."""
        if not self.armed:
            self._event("takeoff refused: disarmed")
            return MAV_RESULT_DENIED
        if math.isfinite(altitude_amsl):
            z = self.home[2] + float(altitude_amsl) - HOME_ALT_M
        else:
            z = self.home[2] + self.params_values["MIS_TAKEOFF_ALT"]
        self.main_mode, self.sub_mode = PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_TAKEOFF
        self.hold_p = np.array([self.p[0], self.p[1], max(z, self.p[2])])
        self.hold_yaw = self._yaw()
        self._event(f"takeoff to {self.hold_p[2]:.2f} m")
        return MAV_RESULT_ACCEPTED

    def land(self) -> int:
        """``NAV_LAND``: AUTO.LAND here (``MPC_LAND_SPEED`` down, position held)."""
        self.main_mode, self.sub_mode = PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LAND
        self._hold_here()
        self._event("mode AUTO.LAND")
        return MAV_RESULT_ACCEPTED

    def set_param(self, name: str, value: float) -> bool:
        """``PARAM_SET``: True when accepted (known name, finite, within its bounds)."""
        if name not in PARAMETERS or not math.isfinite(value):
            return False
        _, lo, hi, _ = PARAMETERS[name]
        if not lo <= value <= hi:
            self._event(f"PARAM_SET {name}={value} refused: outside [{lo}, {hi}]")
            return False
        self.params_values[name] = float(value)
        if name == "MPC_THR_HOVER":
            self.thrust_model = ThrustModel(self.params.mass, float(value), self.c.thrust_model)
        return True

    def command(self, cmd: int, params) -> int:
        """A ``COMMAND_LONG``/``COMMAND_INT`` addressed to the vehicle; returns the
        ``MAV_RESULT`` (0 accepted, 2 denied, 3 unsupported, 4 failed). ``params`` are its
        param1..param7 (missing ones: NaN)."""
        pr = [float(v) for v in params] + [float("nan")] * (7 - len(params))
        if cmd == MAV_CMD_DO_SET_MODE:
            if not int(pr[0]) & 1:  # MAV_MODE_FLAG_CUSTOM_MODE_ENABLED
                return MAV_RESULT_DENIED
            return self.set_mode(int(pr[1]), int(pr[2]) if math.isfinite(pr[2]) else 0)
        if cmd == MAV_CMD_COMPONENT_ARM_DISARM:
            arm = int(pr[0]) == 1
            if arm and not self.armed:
                self.armed = True
                self.t_disarmed_landed = None
                self._event("armed")
            elif not arm and self.armed:
                forced = math.isfinite(pr[1]) and int(pr[1]) == DISARM_FORCE_MAGIC
                if self._flying() and not self.contact.in_contact and not forced:
                    self._event("disarm refused: flying (param2 21196 forces it)")
                    return MAV_RESULT_DENIED
                self.armed = False
                if self.t_touchdown is not None and self.contact.in_contact:
                    self.t_disarmed_landed = self.t  # landed, disarmed on request
                self._event("disarmed")
            return MAV_RESULT_ACCEPTED
        if cmd == MAV_CMD_NAV_TAKEOFF:
            return self.takeoff(pr[6])
        if cmd == MAV_CMD_NAV_LAND:
            return self.land()
        if cmd == MAV_CMD_NAV_LOITER_UNLIM:
            return self.set_mode(PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LOITER)
        return MAV_RESULT_UNSUPPORTED

    # -- physics
    def _attitude_rates(self, q_ref: np.ndarray, ff=None) -> np.ndarray:
        """Attitude loop (P on the quaternion error, PX4's ``MC_*_P`` ~ 6.5): FLU body rates
        [rad/s] towards ``q_ref`` (ENU/FLU), limited to 3.5 rad/s per axis."""
        e = quat_multiply(quat_conjugate(self.q), q_ref)
        if e[0] < 0:
            e = -e
        w = 2.0 * 6.5 * e[1:]
        if ff is not None:
            w = w + ff
        return np.clip(w, -3.5, 3.5)

    def _position_control(self, p_ref, v_ff, yaw_ref: float,
                          vz_limits: tuple[float, float] | None = None) -> tuple[float, np.ndarray]:
        """Position/velocity loop, the outer loop of the autopilot (PX4-like cascade: P on
        position -> velocity, PD on velocity -> acceleration -> thrust vector and attitude,
        then :meth:`_attitude_rates`). ``p_ref`` None: velocity only. ENU, [m], [m/s]."""
        pv = self.params_values
        x = self.x
        v_cmd = np.array(v_ff, dtype=float)
        if p_ref is not None:
            v_cmd = v_cmd + 1.0 * (np.asarray(p_ref) - x[0:3])
        vxy = float(np.linalg.norm(v_cmd[:2]))
        if vxy > pv["MPC_XY_VEL_MAX"]:
            v_cmd[:2] *= pv["MPC_XY_VEL_MAX"] / vxy
        lo, hi = vz_limits or (-pv["MPC_Z_VEL_MAX_DN"], pv["MPC_Z_VEL_MAX_UP"])
        v_cmd[2] = float(np.clip(v_cmd[2], lo, hi))
        a = 3.0 * (v_cmd - x[3:6])
        a[2] = float(np.clip(a[2], -0.7 * G, 0.8 * G))
        tilt_max = math.radians(pv["MPC_TILTMAX_AIR"])
        axy = float(np.linalg.norm(a[:2]))
        amax = (G + a[2]) * math.tan(tilt_max)
        if axy > amax:
            a[:2] *= amax / axy
        m = self.params.mass
        T = m * (a + np.array([0.0, 0.0, G]))
        zb = T / np.linalg.norm(T)
        xc = np.array([math.cos(yaw_ref), math.sin(yaw_ref), 0.0])
        yb = np.cross(zb, xc)
        yb /= np.linalg.norm(yb)
        R_d = np.column_stack([np.cross(yb, zb), yb, zb])
        q_d = rotation_to_quat(R_d)
        R = quat_to_rotation(self.q)
        f = float(T @ R[:, 2])
        return float(np.clip(f, 0.0, self.params.f_z_max)), self._attitude_rates(q_d)

    def _control(self) -> tuple[float, np.ndarray]:
        """(thrust [N], rate reference FLU) the autopilot applies now."""
        c, pv = self.c, self.params_values
        if not self.armed:
            return 0.0, np.zeros(3)
        flying = self.p[2] > 0.05
        lost = self.t_last_setpoint is None or self.t - self.t_last_setpoint > pv["COM_OF_LOSS_T"]
        if self.main_mode == PX4_MAIN_MODE_OFFBOARD and lost and flying:
            self.main_mode, self.sub_mode = PX4_MAIN_MODE_AUTO, PX4_SUB_MODE_AUTO_LAND
            self._hold_here()
            self._event("offboard setpoints lost: vehicle failsafe AUTO.LAND")
        if self.main_mode == PX4_MAIN_MODE_OFFBOARD and not lost:
            if self.sp_kind == "attitude":
                return self.cmd_thrust_n, self._attitude_rates(self.q_ref, self.rates_ff)
            if self.sp_kind == "position":
                self.yaw_ref = (self.yaw_ref or 0.0) + self.yaw_rate_ref * c.dt
                return self._position_control(self.pos_ref, self.vel_ref, self.yaw_ref)
            return self.cmd_thrust_n, self.cmd_rates
        if self.hold_p is None:
            self._hold_here()
        if self.main_mode == PX4_MAIN_MODE_AUTO and self.sub_mode == PX4_SUB_MODE_AUTO_TAKEOFF:
            if abs(self.p[2] - self.hold_p[2]) < 0.1 and abs(self.x[5]) < 0.3:
                self.sub_mode = PX4_SUB_MODE_AUTO_LOITER
                self._event("takeoff done: AUTO.LOITER")
            return self._position_control(self.hold_p, np.zeros(3), self.hold_yaw,
                                          (-pv["MPC_Z_VEL_MAX_DN"], pv["MPC_TKO_SPEED"]))
        if self.main_mode == PX4_MAIN_MODE_AUTO and self.sub_mode == PX4_SUB_MODE_AUTO_LAND:
            if not flying or self.contact.in_contact:
                return 0.0, np.zeros(3)  # land detector: motors to idle
            self.failsafe_steps += 1
            ref = np.array([self.hold_p[0], self.hold_p[1], self.p[2]])
            vd = pv["MPC_LAND_SPEED"]
            return self._position_control(ref, np.array([0.0, 0.0, -vd]), self.hold_yaw,
                                          (-vd, 0.0))
        if flying:  # POSCTL / ALTCTL without sticks, AUTO.LOITER: hold the position
            return self._position_control(self.hold_p, np.zeros(3), self.hold_yaw)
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
            t_dis = self.params_values["COM_DISARM_LAND"]
            if t_dis >= 0 and self._ground_low_thrust > t_dis and self.t_touchdown is not None:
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

    def landed_state(self) -> int:
        """``MAV_LANDED_STATE`` (EXTENDED_SYS_STATE)."""
        if not self.armed or not self._flying():
            return MAV_LANDED_STATE_ON_GROUND
        if self.main_mode == PX4_MAIN_MODE_AUTO and self.sub_mode == PX4_SUB_MODE_AUTO_TAKEOFF:
            return MAV_LANDED_STATE_TAKEOFF
        if self.main_mode == PX4_MAIN_MODE_AUTO and self.sub_mode == PX4_SUB_MODE_AUTO_LAND:
            return MAV_LANDED_STATE_LANDING
        return MAV_LANDED_STATE_IN_AIR

    def base_mode(self) -> int:
        """HEARTBEAT ``base_mode``: CUSTOM_MODE_ENABLED, SAFETY_ARMED and PX4's mode flags."""
        flags = 1 | (128 if self.armed else 0)
        if self.main_mode in (PX4_MAIN_MODE_AUTO, PX4_MAIN_MODE_OFFBOARD):
            flags |= 16 | 8 | (4 if self.main_mode == PX4_MAIN_MODE_AUTO else 0)
        else:
            flags |= 64 | 16  # manual input + stabilize (POSCTL, ALTCTL)
        return flags

    def custom_mode(self) -> int:
        """HEARTBEAT ``custom_mode``: PX4 main mode in bits 16-23, sub mode in 24-31."""
        return (self.main_mode << 16) | (self.sub_mode << 24)

    def geodetic(self, p_enu) -> tuple[float, float, float]:
        """(lat [deg], lon [deg], alt AMSL [m]) of an ENU point (world origin at the home
        latitude/longitude of PX4's SITL, flat-earth approximation)."""
        lat = HOME_LAT_DEG + math.degrees(p_enu[1] / _EARTH_R)
        lon = HOME_LON_DEG + math.degrees(p_enu[0] / (_EARTH_R * math.cos(
            math.radians(HOME_LAT_DEG))))
        return lat, lon, HOME_ALT_M + float(p_enu[2])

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


def _param_id(msg) -> str:
    pid = msg.param_id
    if isinstance(pid, bytes):
        pid = pid.decode("ascii", "ignore")
    return pid.rstrip("\x00")


class _Link:
    """The MAVLink side of the simulator: answers requests, commands and parameters (only when
    addressed to the vehicle), and sends the telemetry streams."""

    def __init__(self, sim: VehicleSim, conn) -> None:
        self.sim, self.conn, self.mav = sim, conn, conn.mav
        self.names = list(PARAMETERS)
        self.requests_ignored = 0  # addressed to another system / component

    def _for_me(self, msg) -> bool:
        ts = getattr(msg, "target_system", 0)
        tc = getattr(msg, "target_component", 0)
        ok = ts in (0, SYSTEM_ID) and tc in (0, COMPONENT_ID)
        if not ok:
            self.requests_ignored += 1
        return ok

    def handle(self, msg, wall: float) -> None:
        sim, mav = self.sim, self.mav
        mt = msg.get_type()
        if mt == "SET_ATTITUDE_TARGET":
            if self._for_me(msg):
                sim.apply_attitude_target(msg.thrust, [msg.body_roll_rate, msg.body_pitch_rate,
                                                       msg.body_yaw_rate], list(msg.q),
                                          msg.type_mask, wall)
        elif mt == "SET_POSITION_TARGET_LOCAL_NED":
            if self._for_me(msg):
                sim.apply_position_target(msg.coordinate_frame, msg.type_mask,
                                          [msg.x, msg.y, msg.z], [msg.vx, msg.vy, msg.vz],
                                          msg.yaw, msg.yaw_rate, wall)
        elif mt in ("COMMAND_LONG", "COMMAND_INT"):
            if not self._for_me(msg):
                return
            if mt == "COMMAND_LONG":
                pr = [msg.param1, msg.param2, msg.param3, msg.param4, msg.param5, msg.param6,
                      msg.param7]
            else:
                pr = [msg.param1, msg.param2, msg.param3, msg.param4, msg.x * 1e-7,
                      msg.y * 1e-7, msg.z]
            res = self.request(msg.command, pr)
            if res is None:
                res = sim.command(msg.command, pr)
            mav.command_ack_send(msg.command, res, 0, 0, msg.get_srcSystem(),
                                 msg.get_srcComponent())
        elif mt == "PARAM_REQUEST_LIST":
            if self._for_me(msg):
                for i in range(len(self.names)):
                    self.send_param(i)
        elif mt == "PARAM_REQUEST_READ":
            if self._for_me(msg):
                name = _param_id(msg)
                i = msg.param_index if msg.param_index >= 0 else \
                    (self.names.index(name) if name in self.names else -1)
                if 0 <= i < len(self.names):
                    self.send_param(i)
        elif mt == "MISSION_REQUEST_LIST":
            if self._for_me(msg):  # no mission storage: an empty list (QGC asks at connection)
                mav.mission_count_send(msg.get_srcSystem(), msg.get_srcComponent(), 0,
                                       getattr(msg, "mission_type", 0))
        elif mt == "PARAM_SET":
            if self._for_me(msg):
                name = _param_id(msg)
                if name in self.names:
                    sim.set_param(name, float(msg.param_value))
                    self.send_param(self.names.index(name))

    def request(self, cmd: int, pr) -> int | None:
        """The message-request commands (None: not one of them)."""
        if cmd == MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            self.send_autopilot_version()
            return MAV_RESULT_ACCEPTED
        if cmd == MAV_CMD_REQUEST_MESSAGE:
            mid = int(pr[0]) if math.isfinite(pr[0]) else -1
            if mid == MAVLINK_MSG_ID_AUTOPILOT_VERSION:
                self.send_autopilot_version()
                return MAV_RESULT_ACCEPTED
            if mid == MAVLINK_MSG_ID_HOME_POSITION:
                self.send_home()
                return MAV_RESULT_ACCEPTED
            return MAV_RESULT_UNSUPPORTED
        if cmd == MAV_CMD_SET_MESSAGE_INTERVAL:
            return MAV_RESULT_ACCEPTED  # the streams keep their fixed rates
        return None

    def send_param(self, i: int) -> None:
        name = self.names[i]
        self.mav.param_value_send(name.encode("ascii"), float(self.sim.params_values[name]),
                                  9, len(self.names), i)  # MAV_PARAM_TYPE_REAL32

    def send_autopilot_version(self) -> None:
        self.mav.autopilot_version_send(CAPABILITIES, (1 << 24) | (15 << 16), 0, 0, 0,
                                        [0] * 8, [0] * 8, [0] * 8, 0, 0, 0x484D4153, [0] * 18)

    def send_home(self) -> None:
        lat, lon, alt = self.sim.geodetic(self.sim.home)
        h = enu_to_ned(self.sim.home)
        self.mav.home_position_send(int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                                    *map(float, h), [1.0, 0.0, 0.0, 0.0], 0.0, 0.0, 0.0,
                                    int(self.sim.t * 1e6))

    def send_slow(self) -> None:
        """HEARTBEAT, SYS_STATUS, EXTENDED_SYS_STATE, HOME_POSITION (1 Hz)."""
        sim, mav = self.sim, self.mav
        mav.heartbeat_send(2, 12, sim.base_mode(), sim.custom_mode(), 4 if sim.armed else 3)
        mav.sys_status_send(SENSORS, SENSORS, SENSORS, 200, 16000, 500, 90, 0, 0, 0, 0, 0, 0)
        mav.extended_sys_state_send(0, sim.landed_state())
        self.send_home()

    def send_position(self) -> None:
        """LOCAL_POSITION_NED, GLOBAL_POSITION_INT, ATTITUDE, ODOMETRY (30 Hz)."""
        sim, mav = self.sim, self.mav
        t_ms, x = int(sim.t * 1000), sim.x
        p, v = enu_to_ned(x[0:3]), enu_to_ned(x[3:6])
        mav.local_position_ned_send(t_ms, *map(float, p), *map(float, v))
        lat, lon, alt = sim.geodetic(x[0:3])
        q = quat_enu_flu_to_ned_frd(sim.q)
        w = flu_to_frd(x[10:13])
        R = quat_to_rotation(q)  # FRD -> NED
        roll = math.atan2(R[2, 1], R[2, 2])
        pitch = -math.asin(max(-1.0, min(1.0, R[2, 0])))
        yaw = math.atan2(R[1, 0], R[0, 0])
        hdg = int(round(math.degrees(yaw) % 360.0 * 100)) % 36000
        mav.global_position_int_send(t_ms, int(lat * 1e7), int(lon * 1e7), int(alt * 1000),
                                     int((x[2] - sim.home[2]) * 1000),
                                     *(int(round(c * 100)) for c in v), hdg)
        mav.attitude_send(t_ms, roll, pitch, yaw, *map(float, w))
        v_body = R.T @ v
        nan21 = [float("nan")] * 21
        mav.odometry_send(int(sim.t * 1e6), MAV_FRAME_LOCAL_NED, MAV_FRAME_BODY_FRD,
                          *map(float, p), list(map(float, q)), *map(float, v_body),
                          *map(float, w), nan21, nan21, 0, 0, 100)


def run_vehicle_sim(connection: str, config: VehicleSimConfig, *, summary_path=None,
                    log_mcap=None, print_fn=print, stop=None) -> dict:
    """Run the simulator in real time behind ``connection`` until landed, timeout or Ctrl-C.

    Parameters
    ----------
    connection : str
        pymavlink connection string (see :func:`hmas.interop.mavlink.parse_connection`).
    config : VehicleSimConfig
    summary_path : path, optional
        Write the summary there as JSON.
    log_mcap : path, optional
        MCAP log of poses, applied commands and events.
    print_fn : callable or None
        Where events go.
    stop : threading.Event, optional
        Stops the run when set (for in-process use).

    Returns
    -------
    dict
        The summary of :meth:`VehicleSim.summary` plus the link counters.
    """
    say = print_fn or (lambda s: None)
    sim = VehicleSim(config)
    conn = open_connection(connection, source_system=SYSTEM_ID, source_component=COMPONENT_ID)
    link = _Link(sim, conn)
    mlog = None
    if log_mcap is not None:
        from hmas.interop.mcap_log import McapLogger

        mlog = McapLogger(log_mcap)
    mav = conn.mav
    c = config
    next_att = next_hb = next_pos = 0.0
    next_log = 0.0
    n_events = 0
    interrupted = False
    lag_max = 0.0
    shown: tuple = ()
    t0 = time.monotonic()
    try:
        while stop is None or not stop.is_set():
            wall = time.monotonic() - t0
            # incoming
            while True:
                try:
                    msg = conn.recv_msg()
                except OSError:
                    msg = None
                if msg is None:
                    break
                link.handle(msg, wall)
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
                if t >= next_pos:
                    next_pos += 1.0 / 30.0
                    link.send_position()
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
            if sim.t >= next_hb or (sim.armed, sim.main_mode, sim.sub_mode) != shown:
                if sim.t >= next_hb:
                    next_hb += 1.0
                shown = (sim.armed, sim.main_mode, sim.sub_mode)
                link.send_slow()  # at 1 Hz and at once on an arming or mode change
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
    out["requests_ignored"] = link.requests_ignored
    if summary_path is not None:
        Path(summary_path).parent.mkdir(parents=True, exist_ok=True)
        Path(summary_path).write_text(json.dumps(out, indent=2, default=float))
    say("SUMMARY " + json.dumps({k: out[k] for k in (
        "landed", "on_platform", "touchdown_error_m", "t_touchdown", "setpoints_received",
        "setpoint_rate_hz")}))
    return out
