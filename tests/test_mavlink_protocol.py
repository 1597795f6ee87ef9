"""The MAVLink vehicle simulator as standard clients (MAVSDK, QGroundControl) see it.

Vehicle logic in simulated time (no sockets, no wall clock): setpoint ``type_mask`` handling,
the position loop, takeoff / hold / land, arming rules. Then the protocol over loopback UDP
with pymavlink against the real :func:`run_vehicle_sim` loop in a thread: heartbeat modes,
AUTOPILOT_VERSION, the parameter protocol, telemetry, and command addressing / ACK targets.
Every network wait is bounded by a deadline."""

import math
import os
import socket
import threading
import time

import numpy as np
import pytest

pytest.importorskip("pymavlink", reason="pymavlink (extra hmas[interop]) is not installed")
os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mv  # noqa: E402

from hmas.geometry import quat_from_axis_angle, quat_to_rotation  # noqa: E402
from hmas.interop.frames import quat_enu_flu_to_ned_frd  # noqa: E402
from hmas.interop.mavlink import open_connection  # noqa: E402
from hmas.interop.mavlink_sim import (  # noqa: E402
    PARAMETERS,
    VehicleSim,
    VehicleSimConfig,
    run_vehicle_sim,
)

HOVER = 0.5
DT = 0.004  # plant step of the simulated-time tests (the default 2 ms doubles their cost)


def _roll_pitch(sim):
    R = quat_to_rotation(sim.q)
    return math.atan2(R[2, 1], R[2, 2]), -math.asin(R[2, 0])


def _run(sim, seconds, setpoint=None):
    """Step ``seconds`` of simulated time, re-sending ``setpoint()`` every 20 ms."""
    n = int(round(seconds / sim.c.dt))
    for k in range(n):
        if setpoint is not None and k % 10 == 0:
            setpoint()
        sim.step()


def _airborne(z=2.0):
    """Armed, taken off to ``z`` and holding (AUTO.LOITER)."""
    sim = VehicleSim(VehicleSimConfig(path="still", target_origin=(5.0, 5.0), dt=DT))
    sim.set_param("MIS_TAKEOFF_ALT", z)
    assert sim.command(mv.MAV_CMD_COMPONENT_ARM_DISARM, [1]) == 0
    assert sim.command(mv.MAV_CMD_NAV_TAKEOFF, [0] * 6 + [float("nan")]) == 0
    _run(sim, 6.0)
    return sim


def test_takeoff_reaches_the_parameter_altitude_then_holds():
    sim = VehicleSim(VehicleSimConfig(path="still"))
    # disarmed: takeoff denied
    assert sim.command(mv.MAV_CMD_NAV_TAKEOFF, [0] * 6 + [float("nan")]) == \
        mv.MAV_RESULT_DENIED
    sim = _airborne(2.0)
    assert abs(sim.p[2] - 2.0) < 0.1 and np.linalg.norm(sim.p[:2]) < 0.1
    assert (sim.main_mode, sim.sub_mode) == (4, 3)  # AUTO.LOITER after AUTO.TAKEOFF
    assert sim.landed_state() == mv.MAV_LANDED_STATE_IN_AIR
    p0 = sim.p.copy()
    _run(sim, 2.0)
    assert np.linalg.norm(sim.p - p0) < 0.05


def test_attitude_setpoint_is_flown_as_an_attitude_not_as_zero_rates():
    """The old bug: an attitude SET_ATTITUDE_TARGET (ATTITUDE_IGNORE clear, rates ignored)
    was flown as zero body rates. Roll 10 deg (NED/FRD quaternion) must give roll 10 deg."""
    sim = _airborne()
    q_flu = quat_from_axis_angle([1.0, 0.0, 0.0], math.radians(10.0))  # roll right in FRD...
    q_ned = quat_enu_flu_to_ned_frd(q_flu)

    def sp():
        sim.apply_attitude_target(HOVER, [0.0, 0.0, 0.0], q_ned, 0b111, 0.0)

    sp()
    assert sim.command(mv.MAV_CMD_DO_SET_MODE, [1, 6, 0]) == 0
    _run(sim, 1.0, sp)
    roll, pitch = _roll_pitch(sim)
    assert abs(math.degrees(roll) - 10.0) < 1.0 and abs(math.degrees(pitch)) < 1.0
    assert sim.sp_kind == "attitude"
    # the same message with ATTITUDE_IGNORE and roll rate 0.5 rad/s (FRD): a body-rate setpoint
    sim.apply_attitude_target(HOVER, [0.5, 0.0, 0.0], q_ned, 128 | 2 | 4, 0.0)
    assert sim.sp_kind == "rates" and np.allclose(sim.cmd_rates, [0.5, 0.0, 0.0])
    # rates ignored by their bits are zero even when the message carries values
    sim.apply_attitude_target(HOVER, [0.5, 0.7, 0.9], q_ned, 128 | 1 | 2 | 4, 0.0)
    assert np.allclose(sim.cmd_rates, 0.0)
    # THROTTLE_IGNORE keeps the previous thrust
    f = sim.cmd_thrust_n
    sim.apply_attitude_target(float("nan"), [0.0, 0.0, 0.0], q_ned, 64 | 7, 0.0)
    assert sim.cmd_thrust_n == f
    # an invalid quaternion is refused, not flown
    n = sim.setpoints_applied
    sim.apply_attitude_target(HOVER, [0, 0, 0], [0, 0, 0, 0], 7, 0.0)
    assert sim.setpoints_applied == n and any("invalid quaternion" in e for _, e in sim.events)


def test_velocity_and_position_setpoints_through_the_position_loop():
    sim = _airborne()
    # velocity 1 m/s north (NED x) = +y ENU, yaw 0 (north); MAVSDK's set_velocity_ned mask
    mask = 0b0000_1001_1100_0111  # ignore position, acceleration, yaw rate

    def sp_vel():
        sim.apply_position_target(1, mask, [0, 0, 0], [1.0, 0.0, 0.0], 0.0, 0.0, 0.0)

    sp_vel()
    assert sim.command(mv.MAV_CMD_DO_SET_MODE, [1, 6, 0]) == 0
    _run(sim, 4.0, sp_vel)
    assert np.allclose(sim.x[3:6], [0.0, 1.0, 0.0], atol=0.1)
    assert abs(sim._yaw() - math.pi / 2) < 0.05  # ENU heading of north
    # position 3 m east, 2.5 m up (NED (0, 3, -2.5))
    pmask = 0b0000_1101_1111_1000

    def sp_pos():
        sim.apply_position_target(1, pmask, [0.0, 3.0, -2.5], [0, 0, 0], 0.0, 0.0, 0.0)

    _run(sim, 8.0, sp_pos)
    assert np.allclose(sim.p, [3.0, 0.0, 2.5], atol=0.1)
    # unsupported frame and all-ignored masks are refused
    n = sim.setpoints_applied
    sim.apply_position_target(6, pmask, [0, 0, 0], [0, 0, 0], 0, 0, 0.0)
    sim.apply_position_target(1, 0b111_111, [0, 0, 0], [0, 0, 0], 0, 0, 0.0)
    assert sim.setpoints_applied == n


def test_land_disarms_on_the_ground_and_disarm_in_flight_is_refused():
    sim = _airborne(1.5)
    assert sim.command(mv.MAV_CMD_COMPONENT_ARM_DISARM, [0, 0]) == mv.MAV_RESULT_DENIED
    assert sim.armed
    assert sim.command(mv.MAV_CMD_NAV_LAND, []) == 0
    assert sim.landed_state() == mv.MAV_LANDED_STATE_LANDING
    _run(sim, 1.0)
    assert -0.8 < sim.x[5] < -0.6  # MPC_LAND_SPEED
    _run(sim, 3.5)
    assert sim.t_touchdown is not None and not sim.armed
    assert sim.landed_state() == mv.MAV_LANDED_STATE_ON_GROUND


def test_modes_and_commands_the_simulator_refuses():
    sim = VehicleSim(VehicleSimConfig(path="still"))
    assert sim.command(mv.MAV_CMD_DO_SET_MODE, [1, 1, 0]) == mv.MAV_RESULT_DENIED  # MANUAL
    assert sim.command(mv.MAV_CMD_DO_SET_MODE, [0, 3, 0]) == mv.MAV_RESULT_DENIED  # no custom
    assert sim.command(mv.MAV_CMD_DO_SET_MODE, [1, 4, 3]) == 0 and sim.sub_mode == 3
    assert sim.command(mv.MAV_CMD_DO_SET_MODE, [1, 3, 0]) == 0 and sim.main_mode == 3
    assert sim.command(mv.MAV_CMD_DO_FLIGHTTERMINATION, [1]) == mv.MAV_RESULT_UNSUPPORTED
    assert not sim.set_param("MPC_THR_HOVER", 2.0) and not sim.set_param("NOPE", 1.0)
    assert sim.set_param("MPC_THR_HOVER", 0.6) and sim.thrust_model.hover_thrust == 0.6


# ------------------------------------------------------------------ over loopback UDP

def _free_port():
    with socket.socket(socket.AF_INET, socket.SOCK_DGRAM) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.fixture(scope="module")
def link():
    """The real simulator loop in a thread (udpout) and a GCS-like pymavlink peer (udpin,
    system 42, component 190). Stopped by its event; the run is bounded by ``duration_s``."""
    port = _free_port()
    gcs = open_connection(f"udpin:127.0.0.1:{port}", source_system=42, source_component=190)
    stop = threading.Event()
    out = {}
    th = threading.Thread(target=lambda: out.update(run_vehicle_sim(
        f"udpout:127.0.0.1:{port}", VehicleSimConfig(path="still", duration_s=60.0),
        print_fn=None, stop=stop)), daemon=True)
    th.start()
    try:
        yield gcs, out
    finally:
        stop.set()
        th.join(10)
        gcs.close()


def _recv(gcs, types, timeout_s=5.0, pred=lambda m: True):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        m = gcs.recv_match(type=types, blocking=True, timeout=0.2)
        if m is not None and pred(m):
            return m
    return None


def _ping(gcs):
    """The sim sends to us once it has heard from us (udpout), so say hello first."""
    gcs.mav.heartbeat_send(6, 8, 0, 0, 4)
    return _recv(gcs, "HEARTBEAT", 5.0)


def test_heartbeat_version_and_telemetry(link):
    gcs, _ = link
    hb = _ping(gcs)
    assert hb is not None and hb.type == mv.MAV_TYPE_QUADROTOR
    assert hb.autopilot == mv.MAV_AUTOPILOT_PX4 and hb.base_mode & 1
    assert (hb.custom_mode >> 16) & 0xFF == 3 and hb.get_srcSystem() == 1  # POSCTL
    gcs.mav.command_long_send(1, 1, mv.MAV_CMD_REQUEST_MESSAGE, 0, 148, 0, 0, 0, 0, 0, 0)
    av = _recv(gcs, "AUTOPILOT_VERSION")
    assert av is not None
    for cap in (mv.MAV_PROTOCOL_CAPABILITY_PARAM_FLOAT, mv.MAV_PROTOCOL_CAPABILITY_MAVLINK2,
                mv.MAV_PROTOCOL_CAPABILITY_SET_ATTITUDE_TARGET,
                mv.MAV_PROTOCOL_CAPABILITY_SET_POSITION_TARGET_LOCAL_NED):
        assert av.capabilities & cap
    for t in ("SYS_STATUS", "EXTENDED_SYS_STATE", "HOME_POSITION", "LOCAL_POSITION_NED",
              "ODOMETRY", "GLOBAL_POSITION_INT", "ATTITUDE", "ATTITUDE_QUATERNION"):
        assert _recv(gcs, t) is not None, t
    es = _recv(gcs, "EXTENDED_SYS_STATE")
    assert es.landed_state == mv.MAV_LANDED_STATE_ON_GROUND
    home = _recv(gcs, "HOME_POSITION")
    assert abs(home.latitude * 1e-7 - 47.397742) < 1e-6


def test_commands_are_answered_only_when_addressed_and_acked_to_the_sender(link):
    gcs, _ = link
    _ping(gcs)
    # addressed to another system, then another component: silence
    gcs.mav.command_long_send(7, 1, mv.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0)
    gcs.mav.command_long_send(1, 100, mv.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0)
    assert _recv(gcs, "COMMAND_ACK", 1.5) is None
    # addressed to it: ACK to system 42 component 190
    gcs.mav.command_long_send(1, 1, mv.MAV_CMD_DO_FLIGHTTERMINATION, 0, 1, 0, 0, 0, 0, 0, 0)
    ack = _recv(gcs, "COMMAND_ACK")
    assert ack.command == mv.MAV_CMD_DO_FLIGHTTERMINATION
    assert ack.result == mv.MAV_RESULT_UNSUPPORTED
    assert (ack.target_system, ack.target_component) == (42, 190)
    # broadcast (0/0) is answered too, and the mode shows in the heartbeat
    gcs.mav.command_long_send(0, 0, mv.MAV_CMD_DO_SET_MODE, 0, 1, 4, 3, 0, 0, 0, 0)
    ack = _recv(gcs, "COMMAND_ACK")
    assert ack.result == 0
    hb = _recv(gcs, "HEARTBEAT", 3.0, lambda m: (m.custom_mode >> 16) & 0xFF == 4)
    assert hb is not None and hb.custom_mode >> 24 == 3  # AUTO.LOITER
    gcs.mav.command_long_send(1, 1, mv.MAV_CMD_DO_SET_MODE, 0, 1, 3, 0, 0, 0, 0, 0)
    assert _recv(gcs, "COMMAND_ACK").result == 0


def test_parameter_protocol(link):
    gcs, _ = link
    _ping(gcs)
    gcs.mav.param_request_list_send(1, 1)
    seen = {}
    deadline = time.monotonic() + 5.0
    while len(seen) < len(PARAMETERS) and time.monotonic() < deadline:
        m = _recv(gcs, "PARAM_VALUE", 1.0)
        if m is not None:
            seen[m.param_id] = m
    assert set(seen) == set(PARAMETERS)
    assert all(m.param_count == len(PARAMETERS) and m.param_type == 9 for m in seen.values())
    assert {m.param_index for m in seen.values()} == set(range(len(PARAMETERS)))
    gcs.mav.param_request_read_send(1, 1, b"MIS_TAKEOFF_ALT", -1)
    m = _recv(gcs, "PARAM_VALUE", 3.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT")
    assert m is not None and math.isclose(m.param_value, 2.5)
    gcs.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 4.0, 9)
    m = _recv(gcs, "PARAM_VALUE", 3.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT")
    assert m is not None and math.isclose(m.param_value, 4.0)
    gcs.mav.param_set_send(1, 1, b"MIS_TAKEOFF_ALT", 500.0, 9)  # out of range: unchanged
    m = _recv(gcs, "PARAM_VALUE", 3.0, lambda m: m.param_id == "MIS_TAKEOFF_ALT")
    assert m is not None and math.isclose(m.param_value, 4.0)
    gcs.mav.param_request_read_send(9, 1, b"MIS_TAKEOFF_ALT", -1)  # another system's
    assert _recv(gcs, "PARAM_VALUE", 1.0) is None


def test_mission_list_is_empty(link):
    gcs, _ = link
    _ping(gcs)
    gcs.mav.mission_request_list_send(1, 1, 0)
    m = _recv(gcs, "MISSION_COUNT", 3.0)
    assert m is not None and m.count == 0 and (m.target_system, m.target_component) == (42, 190)
