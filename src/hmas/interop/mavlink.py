"""PX4 offboard bridge over MAVLink 2: runs the landing controller against a vehicle.

Consumed (from the vehicle)
    ``HEARTBEAT`` (armed flag, PX4 custom main mode), ``ATTITUDE_QUATERNION`` (attitude
    estimate, NED/FRD), ``DISTANCE_SENSOR`` (downward range finder, turned into altitude with
    the attitude), ``LANDING_TARGET`` (bearing to the platform, see
    :func:`bearing_from_landing_target`).
Sent (to the vehicle)
    ``SET_ATTITUDE_TARGET`` at the controller rate (body rates FRD + normalised thrust through
    :class:`hmas.interop.frames.ThrustModel`, attitude ignored), ``HEARTBEAT`` at 1 Hz
    (``MAV_TYPE_ONBOARD_CONTROLLER``), and only when asked (``arm=True``): ``MAV_CMD_DO_SET_MODE``
    to OFFBOARD after the setpoint stream has started (PX4 refuses OFFBOARD without it) and
    ``MAV_CMD_COMPONENT_ARM_DISARM``; after the landing it disarms.

Safety (latched, announced on stdout, in the MCAP log and in the summary)
    * no attitude or no altitude sample for ``measurement_timeout_s``, or no bearing for
      ``bearing_timeout_s`` (the controller itself hovers through shorter bearing gaps);
    * ``fallback_limit`` consecutive controller steps that fell back (``info["fallback"]``) or
      raised;
    then the bridge stops using the controller and sends *hover-and-descend*: body rates
    that level the vehicle (from the last attitude; zero if the attitude itself is stale) and
    a thrust that descends at ``descend_speed`` (from the altitude rate; 92 % of hover thrust
    without altitude), cut below ``cut_altitude``.
Robustness
    Messages with NaN/inf fields, out-of-range distances, a ``LANDING_TARGET`` in an
    unsupported frame and corrupted packets are counted in :attr:`BridgeCore.counters` and
    skipped; they never stop the loop. A malformed or unreachable connection string raises
    :class:`MavlinkConnectionError`. ``Ctrl-C`` stops streaming and returns the summary.

Frames are converted once, in :mod:`hmas.interop.frames`: the controller sees this library's
conventions (world ENU, body FLU, ``[w, x, y, z]``). pymavlink is imported lazily.
"""

from __future__ import annotations

import math
import os
import re
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from hmas.errors import BackendUnavailableError, HmasError, InvalidConfigError
from hmas.geometry import quat_to_rotation
from hmas.interop.frames import (
    G,
    ThrustModel,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    quat_ned_frd_to_enu_flu,
)

__all__ = [
    "MavlinkConnectionError",
    "ConnectionSpec",
    "parse_connection",
    "open_connection",
    "wait_heartbeat",
    "BridgeConfig",
    "Setpoint",
    "BridgeCore",
    "run_bridge",
    "attitude_from_message",
    "altitude_from_distance_sensor",
    "bearing_from_landing_target",
    "SUPPORTED_TARGET_FRAMES",
    "PX4_MAIN_MODE_OFFBOARD",
    "px4_main_mode",
]

# MAVLink constants used here (values from the common dialect, checked in the tests)
MAV_FRAME_LOCAL_OFFSET_NED = 7
MAV_FRAME_BODY_FRD = 12
SUPPORTED_TARGET_FRAMES = {
    "angles": (MAV_FRAME_BODY_FRD,),
    "position": (MAV_FRAME_BODY_FRD, MAV_FRAME_LOCAL_OFFSET_NED),
}
"""Frames of ``LANDING_TARGET`` understood: angles in ``MAV_FRAME_BODY_FRD``; positions
relative to the vehicle in ``MAV_FRAME_BODY_FRD`` or ``MAV_FRAME_LOCAL_OFFSET_NED``."""
MAV_SENSOR_ROTATION_PITCH_270 = 25  # a downward-facing distance sensor
MAV_MODE_FLAG_SAFETY_ARMED = 128
MAV_MODE_FLAG_CUSTOM_MODE_ENABLED = 1
PX4_MAIN_MODE_OFFBOARD = 6
"""PX4 main mode number of OFFBOARD in HEARTBEAT's custom-mode field."""
ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE = 128
MAV_CMD_DO_SET_MODE = 176
MAV_CMD_COMPONENT_ARM_DISARM = 400


class MavlinkConnectionError(HmasError, ConnectionError):
    """A MAVLink connection string is malformed, or the peer cannot be reached / is silent."""


# --------------------------------------------------------------------------- connection

_NET_RE = re.compile(r"^(udpin|udpout|udp|tcp|tcpin|udpbcast):([^:\s]+):(\d{1,5})$")
_SERIAL_RE = re.compile(r"^(/dev/[^\s,]+|COM\d+)(?:,(\d+))?$")
_ACCEPTED = ("udpin:HOST:PORT, udpout:HOST:PORT, udp:HOST:PORT, tcp:HOST:PORT, tcpin:HOST:PORT, "
             "udpbcast:HOST:PORT, or a serial device /dev/ttyXXX[,BAUD] / COMn[,BAUD]")


@dataclass(frozen=True)
class ConnectionSpec:
    """A validated pymavlink connection string."""

    kind: str  # udpin, udpout, udp, tcp, tcpin, udpbcast, serial
    host: str | None = None
    port: int | None = None
    device: str | None = None
    baud: int = 57600

    def __str__(self) -> str:
        if self.kind == "serial":
            return f"{self.device},{self.baud}"
        return f"{self.kind}:{self.host}:{self.port}"


def parse_connection(s: str) -> ConnectionSpec:
    """Validate a pymavlink connection string; :class:`MavlinkConnectionError` if malformed."""
    if not isinstance(s, str) or not s.strip():
        raise MavlinkConnectionError(f"empty connection string; accepted: {_ACCEPTED}")
    s = s.strip()
    m = _NET_RE.match(s)
    if m:
        port = int(m.group(3))
        if not 1 <= port <= 65535:
            raise MavlinkConnectionError(f"port {port} out of range 1..65535 in {s!r}")
        return ConnectionSpec(m.group(1), m.group(2), port)
    m = _SERIAL_RE.match(s)
    if m:
        return ConnectionSpec("serial", device=m.group(1), baud=int(m.group(2) or 57600))
    raise MavlinkConnectionError(f"malformed connection string {s!r}; accepted: {_ACCEPTED}")


def _mavutil():
    os.environ.setdefault("MAVLINK20", "1")
    try:
        from pymavlink import mavutil
    except ModuleNotFoundError as err:  # pragma: no cover - depends on the install
        raise BackendUnavailableError(
            "the MAVLink bridge needs pymavlink: pip install 'hmas[interop]'") from err
    return mavutil


def open_connection(s: str, *, source_system: int = 1, source_component: int = 191):
    """Open a MAVLink 2 connection (``common`` dialect) after validating ``s``.

    Raises
    ------
    MavlinkConnectionError
        Malformed string, unknown host, refused TCP connection, missing serial device.
    """
    spec = parse_connection(s)
    mavutil = _mavutil()
    kw: dict[str, Any] = dict(source_system=source_system, source_component=source_component,
                              dialect="common", autoreconnect=False)
    if spec.kind == "serial":
        kw["baud"] = spec.baud
    try:
        conn = mavutil.mavlink_connection(str(spec) if spec.kind != "serial" else spec.device,
                                          **kw)
    except (OSError, ValueError) as err:
        raise MavlinkConnectionError(f"cannot open {s!r}: {err}") from err
    except Exception as err:  # serial.SerialException and friends
        raise MavlinkConnectionError(f"cannot open {s!r}: {type(err).__name__}: {err}") from err
    return conn


def wait_heartbeat(conn, timeout_s: float, *, ignore_types: tuple[int, ...] = (6, 18)):
    """Wait for a vehicle ``HEARTBEAT`` (not from a GCS or another onboard controller).

    Returns the message; :class:`MavlinkConnectionError` after ``timeout_s`` seconds.
    """
    t_end = time.monotonic() + timeout_s
    while True:
        left = t_end - time.monotonic()
        if left <= 0:
            raise MavlinkConnectionError(
                f"no HEARTBEAT from a vehicle within {timeout_s:g} s on {conn.address!r}: "
                "is the vehicle (or `hmas mavlink sim`) running and pointed at this address?")
        try:
            msg = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=min(left, 0.5))
        except OSError as err:
            raise MavlinkConnectionError(f"connection {conn.address!r} failed: {err}") from err
        if msg is not None and msg.type not in ignore_types:
            return msg


def px4_main_mode(custom_mode: int) -> int:
    """PX4's main mode from ``HEARTBEAT.custom_mode`` (bits 16-23)."""
    return (int(custom_mode) >> 16) & 0xFF


# --------------------------------------------------------------------------- decoding

def _finite(*vals) -> bool:
    return all(isinstance(v, (int, float)) and math.isfinite(v) for v in vals)


def attitude_from_message(msg) -> np.ndarray | None:
    """``ATTITUDE_QUATERNION`` (PX4: FRD -> NED, ``q1..q4 = w, x, y, z``) to this library's
    attitude ``[w, x, y, z]`` (FLU -> ENU); None if a field is not finite or the norm is 0."""
    q = (msg.q1, msg.q2, msg.q3, msg.q4)
    if not _finite(*q):
        return None
    a = np.array(q, dtype=float)
    n = np.linalg.norm(a)
    if n < 1e-6:
        return None
    return quat_ned_frd_to_enu_flu(a / n)


def altitude_from_distance_sensor(msg, q_att: np.ndarray | None,
                                  tilt_compensate: bool = True) -> tuple[float | None, str]:
    """``DISTANCE_SENSOR`` (downward, ``current_distance`` in cm) to altitude [m].

    The range is measured along the body's down axis; with ``tilt_compensate`` it is projected
    on the vertical with the attitude (``h = d cos(tilt)``; over flat ground). Returns
    ``(h, "")`` or ``(None, reason)`` with reason ``"orientation"``, ``"out_of_range"``,
    ``"nan"`` or ``"no_attitude"``.
    """
    if msg.orientation != MAV_SENSOR_ROTATION_PITCH_270:
        return None, "orientation"
    d_cm = msg.current_distance
    if not _finite(d_cm, msg.min_distance, msg.max_distance):
        return None, "nan"
    if d_cm < msg.min_distance or d_cm >= msg.max_distance:
        return None, "out_of_range"
    d = d_cm / 100.0
    if not tilt_compensate:
        return d, ""
    if q_att is None:
        return None, "no_attitude"
    cos_tilt = float(quat_to_rotation(q_att)[2, 2])
    if cos_tilt < 0.3:
        return None, "out_of_range"
    return d * cos_tilt, ""


def bearing_from_landing_target(msg, q_att: np.ndarray | None) -> tuple[np.ndarray | None, str]:
    """``LANDING_TARGET`` to a unit bearing in this library's body frame (FLU).

    * ``position_valid == 1``: the position fields ``x, y, z`` [m] are the target's offset from
      the vehicle in ``MAV_FRAME_BODY_FRD`` (12) or ``MAV_FRAME_LOCAL_OFFSET_NED`` (7, rotated
      into the body frame with the attitude).
    * otherwise ``angle_x, angle_y`` [rad] are the target's angular offsets in the image of a
      downward camera aligned with the body (``MAV_FRAME_BODY_FRD``): the FRD direction is
      ``normalise([tan angle_x, tan angle_y, 1])`` (x forward, y right, z down).

    Returns ``(b_flu, "")`` or ``(None, reason)``, reason ``"unsupported_frame"``, ``"nan"``,
    ``"zero"`` or ``"no_attitude"``.
    """
    frame = int(msg.frame)
    use_pos = int(getattr(msg, "position_valid", 0) or 0) == 1
    if use_pos:
        if frame not in SUPPORTED_TARGET_FRAMES["position"]:
            return None, "unsupported_frame"
        v = (msg.x, msg.y, msg.z)
        if not _finite(*v):
            return None, "nan"
        v = np.array(v, dtype=float)
        if frame == MAV_FRAME_LOCAL_OFFSET_NED:
            if q_att is None:
                return None, "no_attitude"
            v_enu = ned_to_enu(v)
            b_flu = quat_to_rotation(q_att).T @ v_enu
        else:
            b_flu = frd_to_flu(v)
    else:
        if frame not in SUPPORTED_TARGET_FRAMES["angles"]:
            return None, "unsupported_frame"
        ax, ay = msg.angle_x, msg.angle_y
        if not _finite(ax, ay):
            return None, "nan"
        if abs(ax) >= np.pi / 2 or abs(ay) >= np.pi / 2:
            return None, "out_of_range"
        b_flu = frd_to_flu(np.array([math.tan(ax), math.tan(ay), 1.0]))
    n = float(np.linalg.norm(b_flu))
    if n < 1e-9:
        return None, "zero"
    return b_flu / n, ""


# --------------------------------------------------------------------------- the core

@dataclass(frozen=True)
class BridgeConfig:
    """Parameters of the offboard bridge.

    Attributes
    ----------
    rate_hz : float
        Controller / setpoint rate [Hz] (thesis Ts = 30 ms: 33.3 Hz).
    thrust : ThrustModel
        Newtons -> normalised thrust (mass, hover thrust, model).
    measurement_timeout_s : float
        Largest age of the attitude and altitude samples [s] before hover-and-descend.
    bearing_timeout_s : float
        Largest age of the bearing [s] before hover-and-descend.
    fallback_limit : int
        Consecutive fallen-back (or raising) controller steps before hover-and-descend.
    descend_speed : float
        Descent rate of hover-and-descend [m/s].
    cut_altitude : float
        Altitude [m] below which hover-and-descend cuts the thrust.
    rate_max : float
        Clip of the body rates sent [rad/s].
    level_gain : float
        Levelling gain of hover-and-descend [1/s].
    arm : bool
        Request OFFBOARD and arming (and disarm after the landing). Off: only stream.
    mode_request_delay_s : float
        Setpoint streaming time before the OFFBOARD request [s] (PX4 needs a live stream).
    heartbeat_timeout_s : float
        Time to wait for the vehicle's first HEARTBEAT [s].
    linger_after_landed_s : float
        Keep streaming (zero thrust) this long after ``landed`` before stopping [s].
    tilt_compensate : bool
        Project the range finder on the vertical with the attitude.
    """

    rate_hz: float = 1.0 / 0.03
    thrust: ThrustModel = field(default_factory=lambda: ThrustModel(1.5))
    measurement_timeout_s: float = 0.5
    bearing_timeout_s: float = 3.0
    fallback_limit: int = 10
    descend_speed: float = 0.3
    cut_altitude: float = 0.12
    rate_max: float = 1.5
    level_gain: float = 2.0
    arm: bool = False
    mode_request_delay_s: float = 0.5
    heartbeat_timeout_s: float = 10.0
    linger_after_landed_s: float = 1.0
    tilt_compensate: bool = True

    def __post_init__(self) -> None:
        for k in ("rate_hz", "measurement_timeout_s", "bearing_timeout_s", "descend_speed",
                  "rate_max", "heartbeat_timeout_s"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidConfigError(f"bridge {k} must be a finite number > 0, got {v!r}")
        if int(self.fallback_limit) < 1:
            raise InvalidConfigError(f"fallback_limit must be >= 1, got {self.fallback_limit}")
        if not isinstance(self.thrust, ThrustModel):
            raise InvalidConfigError("thrust must be a hmas.interop.frames.ThrustModel")


@dataclass
class Setpoint:
    """One ``SET_ATTITUDE_TARGET``: both conventions, and where it came from."""

    t: float  # bridge time [s]
    thrust_n: float  # [N]
    thrust_normalized: float  # [0, 1]
    body_rates_flu: np.ndarray  # [rad/s]
    body_rates_frd: np.ndarray  # [rad/s]
    source: str  # "controller" or "hover_descend"
    phase: str
    valid: bool


class BridgeCore:
    """Measurement bookkeeping, controller calls and the safety logic, without any I/O.

    Parameters
    ----------
    controller
        Object with ``reset(t0)`` and ``step(t, bearing_body, altitude, q_att)`` returning an
        object with ``thrust_n``, ``body_rates``, ``phase``, ``valid``, ``info``
        (:class:`hmas.control.landing.LandingController`).
    config : BridgeConfig
    log : callable, optional
        ``log(t, text)`` for announcements (events are also kept in :attr:`events`).
    """

    def __init__(self, controller, config: BridgeConfig,
                 log: Callable[[float, str], None] | None = None) -> None:
        self.controller = controller
        self.config = config
        self._log = log
        self.counters: dict[str, int] = {
            "heartbeat": 0, "attitude": 0, "distance": 0, "landing_target": 0,
            "nan_skipped": 0, "unsupported_frame": 0, "out_of_range": 0, "bad_orientation": 0,
            "no_attitude": 0, "bad_data": 0, "other": 0, "setpoints": 0,
            "controller_errors": 0, "fallbacks": 0, "hover_descend_steps": 0,
        }
        self.events: list[tuple[float, str]] = []
        self.q_att: np.ndarray | None = None
        self.t_att: float | None = None
        self.altitude: float | None = None
        self.t_alt: float | None = None
        self.t_bearing: float | None = None
        self._new_bearing: np.ndarray | None = None
        self._new_alt: float | None = None
        self._alt_hist: list[tuple[float, float]] = []
        self.vehicle_armed = False
        self.vehicle_mode = -1
        self.vehicle_sys: int | None = None
        self.vehicle_comp: int | None = None
        self.failsafe: str | None = None
        self.phase = "init"
        self.t_landed: float | None = None
        self._consec_fallbacks = 0
        self._started: float | None = None
        self.last_setpoint: Setpoint | None = None
        self.last_info: dict = {}

    def _event(self, t: float, text: str) -> None:
        self.events.append((float(t), text))
        if self._log is not None:
            self._log(t, text)

    # -- inputs
    def handle(self, msg, now: float) -> None:
        """Digest one received message (any type; unknown ones are counted as ``other``)."""
        mtype = msg.get_type()
        c = self.counters
        if mtype == "BAD_DATA":
            c["bad_data"] += 1
        elif mtype == "HEARTBEAT":
            if msg.type in (6, 18):  # GCS, onboard controller: not the vehicle
                c["other"] += 1
                return
            c["heartbeat"] += 1
            self.vehicle_sys = msg.get_srcSystem()
            self.vehicle_comp = msg.get_srcComponent()
            armed = bool(msg.base_mode & MAV_MODE_FLAG_SAFETY_ARMED)
            mode = px4_main_mode(msg.custom_mode)
            if armed != self.vehicle_armed:
                self._event(now, "vehicle armed" if armed else "vehicle disarmed")
            if mode != self.vehicle_mode and self.vehicle_mode != -1:
                self._event(now, f"vehicle main mode {mode}"
                            + (" (OFFBOARD)" if mode == PX4_MAIN_MODE_OFFBOARD else ""))
            self.vehicle_armed, self.vehicle_mode = armed, mode
        elif mtype == "ATTITUDE_QUATERNION":
            q = attitude_from_message(msg)
            if q is None:
                c["nan_skipped"] += 1
                return
            c["attitude"] += 1
            self.q_att, self.t_att = q, now
        elif mtype == "DISTANCE_SENSOR":
            h, why = altitude_from_distance_sensor(msg, self.q_att, self.config.tilt_compensate)
            if h is None:
                c[{"nan": "nan_skipped", "orientation": "bad_orientation",
                   "no_attitude": "no_attitude"}.get(why, "out_of_range")] += 1
                return
            c["distance"] += 1
            self.altitude, self.t_alt, self._new_alt = h, now, h
            self._alt_hist.append((now, h))
            if len(self._alt_hist) > 20:
                del self._alt_hist[0]
        elif mtype == "LANDING_TARGET":
            b, why = bearing_from_landing_target(msg, self.q_att)
            if b is None:
                c[{"nan": "nan_skipped", "unsupported_frame": "unsupported_frame",
                   "no_attitude": "no_attitude"}.get(why, "out_of_range")] += 1
                return
            c["landing_target"] += 1
            self._new_bearing, self.t_bearing = b, now
        else:
            c["other"] += 1

    # -- safety
    def _check_timeouts(self, now: float) -> str | None:
        cfg = self.config
        t0 = self._started if self._started is not None else now

        def stale(ts, limit):
            return (now - (ts if ts is not None else t0)) > limit

        if stale(self.t_att, cfg.measurement_timeout_s):
            return f"no attitude for more than {cfg.measurement_timeout_s:g} s"
        if stale(self.t_alt, cfg.measurement_timeout_s):
            return f"no altitude for more than {cfg.measurement_timeout_s:g} s"
        if self.phase not in ("takeoff", "init") and stale(self.t_bearing, cfg.bearing_timeout_s):
            return f"no bearing for more than {cfg.bearing_timeout_s:g} s"
        return None

    def _vertical_speed(self) -> float | None:
        h = self._alt_hist
        if len(h) < 3 or h[-1][0] - h[0][0] < 0.05:
            return None
        t = np.array([a for a, _ in h])
        z = np.array([b for _, b in h])
        return float(np.polyfit(t - t[-1], z, 1)[0])

    def hover_descend(self, now: float) -> tuple[float, np.ndarray]:
        """The failsafe command ``(thrust [N], body rates FLU [rad/s])``."""
        cfg = self.config
        m = cfg.thrust.mass_kg
        tmo = cfg.measurement_timeout_s
        att_ok = self.q_att is not None and self.t_att is not None and now - self.t_att <= tmo
        if att_ok:
            R = quat_to_rotation(self.q_att)
            up_body = R.T @ np.array([0.0, 0.0, 1.0])
            rates = cfg.level_gain * np.cross([0.0, 0.0, 1.0], up_body)
            cos_tilt = max(float(R[2, 2]), 0.5)
        else:
            rates, cos_tilt = np.zeros(3), 1.0
        alt_ok = self.altitude is not None and self.t_alt is not None \
            and now - self.t_alt <= 2 * tmo
        vz = self._vertical_speed() if alt_ok else None
        if alt_ok and self.altitude < cfg.cut_altitude:
            thrust = 0.0
        elif vz is not None:
            thrust = m * (G + 2.0 * (-cfg.descend_speed - vz)) / cos_tilt
        else:
            thrust = 0.92 * m * G / cos_tilt
        return float(np.clip(thrust, 0.0, cfg.thrust.max_newtons)), np.clip(rates, -cfg.rate_max,
                                                                            cfg.rate_max)

    # -- output
    def tick(self, now: float) -> Setpoint:
        """Compute the setpoint to send at bridge time ``now`` [s]."""
        cfg = self.config
        if self._started is None:
            self._started = now
            self.controller.reset(now)
        bearing, self._new_bearing = self._new_bearing, None
        alt, self._new_alt = self._new_alt, None
        if self.failsafe is None:
            why = self._check_timeouts(now)
            if why is not None:
                self._trigger(now, why)
        thrust_n, rates, phase, valid, source = 0.0, np.zeros(3), self.phase, False, "controller"
        if self.failsafe is None and self.q_att is not None:
            try:
                cmd = self.controller.step(now, bearing, alt, self.q_att)
            except Exception as err:  # never let the controller kill the loop
                self.counters["controller_errors"] += 1
                self._consec_fallbacks += 1
                self.last_info = {"error": f"{type(err).__name__}: {err}"}
                cmd = None
            if cmd is not None:
                info = dict(getattr(cmd, "info", {}) or {})
                self.last_info = info
                fb = bool(info.get("fallback", False))
                self.counters["fallbacks"] += int(fb)
                self._consec_fallbacks = self._consec_fallbacks + 1 if fb else 0
                thrust_n = float(cmd.thrust_n)
                rates = np.asarray(cmd.body_rates, dtype=float).reshape(3)
                phase, valid = str(cmd.phase), bool(cmd.valid)
                if not (math.isfinite(thrust_n) and np.all(np.isfinite(rates))):
                    self.counters["controller_errors"] += 1
                    self._consec_fallbacks += 1
                    thrust_n, rates = self.hover_descend(now)
            if self._consec_fallbacks >= cfg.fallback_limit:
                self._trigger(now, f"controller fell back {self._consec_fallbacks} times in a row")
        if self.failsafe is not None:
            thrust_n, rates = self.hover_descend(now)
            source, valid = "hover_descend", False
            phase = "hover_descend"
            self.counters["hover_descend_steps"] += 1
            if thrust_n == 0.0 and self.t_landed is None:
                self.t_landed = now
                self._event(now, "hover-and-descend: below cut altitude, thrust cut")
        elif self.q_att is None:
            phase = "waiting_attitude"
        if phase != self.phase:
            if phase == "landed" and self.t_landed is None:
                self.t_landed = now
            self._event(now, f"phase {self.phase} -> {phase}")
            self.phase = phase
        rates = np.clip(rates, -cfg.rate_max, cfg.rate_max)
        sp = Setpoint(t=now, thrust_n=thrust_n,
                      thrust_normalized=float(cfg.thrust.to_normalized(thrust_n)),
                      body_rates_flu=rates, body_rates_frd=flu_to_frd(rates), source=source,
                      phase=phase, valid=valid)
        self.counters["setpoints"] += 1
        self.last_setpoint = sp
        return sp

    def _trigger(self, now: float, why: str) -> None:
        self.failsafe = why
        self._event(now, f"SAFETY: {why} -> hover-and-descend (latched)")

    @property
    def done(self) -> bool:
        """Landed (or cut by the failsafe) for longer than ``linger_after_landed_s``."""
        return self.t_landed is not None and self.last_setpoint is not None and (
            self.last_setpoint.t - self.t_landed >= self.config.linger_after_landed_s)


# --------------------------------------------------------------------------- the loop

def _send_setpoint(conn, sp: Setpoint, tsys: int, tcomp: int) -> None:
    w = sp.body_rates_frd
    conn.mav.set_attitude_target_send(
        int(sp.t * 1000) & 0xFFFFFFFF, tsys, tcomp, ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE,
        [1.0, 0.0, 0.0, 0.0], float(w[0]), float(w[1]), float(w[2]),
        float(sp.thrust_normalized))


def _log_tick(mlog, core: BridgeCore, sp: Setpoint, bearing_new, alt_new) -> None:
    t = sp.t
    if core.q_att is not None:
        mlog.log_pose("/vehicle/attitude", t, [0.0, 0.0, 0.0], core.q_att,
                      child_frame_id="base_link")
    if bearing_new is not None:
        mlog.log_bearings("/measurement/bearing", t, [0.0, 0.0, 0.0], bearing_new,
                          frame_id="base_link", length=1.0)
    if alt_new is not None:
        mlog.log_scalar("/measurement/altitude", t, alt_new)
    info = core.last_info
    est = {k: info[k] for k in ("p_r", "v_r", "p_ref", "v_ref") if k in info}
    mlog.log_record("/command", t, thrust_n=sp.thrust_n, thrust_normalized=sp.thrust_normalized,
                    body_rates_flu=sp.body_rates_flu, body_rates_frd=sp.body_rates_frd,
                    phase=sp.phase, source=sp.source, valid=sp.valid,
                    solve_ms=info.get("solve_ms"), fallback=info.get("fallback"), **est)


def run_bridge(connection: str, controller, config: BridgeConfig, *,
               duration_s: float | None = None, log_mcap=None,
               print_fn: Callable[[str], None] | None = print) -> dict:
    """Run the offboard loop until landed, ``duration_s``, or Ctrl-C.

    Parameters
    ----------
    connection : str
        pymavlink connection string (see :func:`parse_connection`).
    controller
        The landing controller (see :class:`BridgeCore`).
    config : BridgeConfig
    duration_s : float, optional
        Stop after this many seconds of streaming.
    log_mcap : path, optional
        Write attitude, measurements, commands and events to this MCAP file.
    print_fn : callable or None
        Where announcements go (``print`` by default).

    Returns
    -------
    dict
        Summary: counters, events, final phase, failsafe reason, setpoint rate, duration.
    """
    say = print_fn or (lambda s: None)
    mlog = None
    if log_mcap is not None:
        from hmas.interop.mcap_log import McapLogger

        mlog = McapLogger(log_mcap)

    def log(t: float, text: str) -> None:
        say(f"[{t:7.2f} s] {text}")
        if mlog is not None:
            mlog.log_text("/events", t, text, level=4 if text.startswith("SAFETY") else 2)

    conn = open_connection(connection)
    interrupted = False
    core = BridgeCore(controller, config, log=log)
    send_times: list[float] = []
    busy: list[float] = []  # wall time from the loop's clock read to the setpoint sent [s]
    period = 1.0 / config.rate_hz
    try:
        hb = wait_heartbeat(conn, config.heartbeat_timeout_s)
        tsys, tcomp = hb.get_srcSystem(), hb.get_srcComponent()
        say(f"vehicle found: system {tsys}, component {tcomp} on {connection}")
        t0 = time.monotonic()
        next_tick, next_hb, next_req = 0.0, 0.0, config.mode_request_delay_s
        requests = {"offboard": 0, "arm": 0}
        disarm_sent = False
        core.handle(hb, 0.0)
        while True:
            now = time.monotonic() - t0
            while True:
                try:
                    msg = conn.recv_msg()
                except OSError as err:
                    core.counters["bad_data"] += 1
                    log(now, f"receive error: {err}")
                    msg = None
                if msg is None:
                    break
                if msg.get_srcSystem() == conn.mav.srcSystem and \
                        msg.get_srcComponent() == conn.mav.srcComponent:
                    continue  # our own echo (broadcast links)
                core.handle(msg, now)
            if now >= next_tick:
                bearing_new, alt_new = core._new_bearing, core._new_alt
                sp = core.tick(now)
                _send_setpoint(conn, sp, tsys, tcomp)
                send_times.append(now)
                busy.append(time.monotonic() - t0 - now)
                if mlog is not None:
                    _log_tick(mlog, core, sp, bearing_new, alt_new)
                next_tick += period
                if next_tick < now:  # fell behind: do not burst
                    next_tick = now + period
            if now >= next_hb:
                conn.mav.heartbeat_send(18, 8, 0, 0, 4)  # ONBOARD_CONTROLLER, INVALID, ACTIVE
                next_hb += 1.0
            if config.arm and now >= next_req and core.t_landed is None:
                next_req = now + 1.0
                if core.vehicle_mode != PX4_MAIN_MODE_OFFBOARD and requests["offboard"] < 5:
                    requests["offboard"] += 1
                    log(now, "requesting OFFBOARD mode")
                    conn.mav.command_long_send(tsys, tcomp, MAV_CMD_DO_SET_MODE, 0,
                                               MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                                               PX4_MAIN_MODE_OFFBOARD, 0, 0, 0, 0, 0)
                elif (core.vehicle_mode == PX4_MAIN_MODE_OFFBOARD and not core.vehicle_armed
                      and requests["arm"] < 5):
                    requests["arm"] += 1
                    log(now, "requesting arming")
                    conn.mav.command_long_send(tsys, tcomp, MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                               1, 0, 0, 0, 0, 0, 0)
            if config.arm and core.t_landed is not None and not disarm_sent and core.done:
                conn.mav.command_long_send(tsys, tcomp, MAV_CMD_COMPONENT_ARM_DISARM, 0,
                                           0, 0, 0, 0, 0, 0, 0)
                disarm_sent = True
                log(now, "landed: disarm requested")
            if core.done or (duration_s is not None and now >= duration_s):
                break
            time.sleep(min(0.002, max(0.0, next_tick - (time.monotonic() - t0))))
    except KeyboardInterrupt:
        interrupted = True
        say("interrupted: setpoint stream stopped")
    finally:
        try:
            conn.close()
        except Exception:  # pragma: no cover - best effort
            pass
        if mlog is not None:
            mlog.close()
    dts = np.diff(send_times) if len(send_times) > 2 else np.array([np.nan])
    # each interval against what this process could do: the period, or the time tick k+1 took
    # itself when longer (a loaded machine), so a scheduling bug shows as a ratio far from 1
    ratio = dts / np.maximum(period, np.asarray(busy[1:len(dts) + 1])) \
        if len(send_times) > 2 else np.array([np.nan])
    return {
        "connection": connection,
        "phase": core.phase,
        "landed": core.phase == "landed",
        "failsafe": core.failsafe,
        "interrupted": interrupted,
        "t_landed": core.t_landed,
        "duration_s": send_times[-1] if send_times else 0.0,
        "setpoint_rate_hz": float(1.0 / np.median(dts)) if np.isfinite(dts).all() else None,
        "setpoints_sent": len(send_times),
        "setpoint_busy_median_s": float(np.median(busy)) if busy else None,
        "setpoint_period_ratio_median": float(np.median(ratio))
        if np.isfinite(ratio).all() else None,
        "setpoint_rate_mean_hz": float((len(send_times) - 1) / (send_times[-1] - send_times[0]))
        if len(send_times) > 2 and send_times[-1] > send_times[0] else None,
        "counters": dict(core.counters),
        "events": [[t, e] for t, e in core.events],
        "controller_counters": dict(getattr(controller, "counters", {}) or {}),
    }
