"""MAVLink bridge: connection strings, message decoding, safety logic, and the loopback test."""

import json
import os
import re
import socket
import subprocess
import sys
import time
from types import SimpleNamespace

import numpy as np
import pytest

pytest.importorskip("pymavlink", reason="pymavlink (extra hmas[interop]) is not installed")
os.environ.setdefault("MAVLINK20", "1")
from pymavlink.dialects.v20 import common as mv  # noqa: E402

from hmas.geometry import quat_from_axis_angle, quat_multiply, quat_rotate  # noqa: E402
from hmas.interop.frames import ThrustModel, flu_to_frd, quat_enu_flu_to_ned_frd  # noqa: E402
from hmas.interop.mavlink import (  # noqa: E402
    MAV_FRAME_BODY_FRD,
    MAV_FRAME_LOCAL_OFFSET_NED,
    BridgeConfig,
    BridgeCore,
    MavlinkConnectionError,
    altitude_from_distance_sensor,
    attitude_from_message,
    bearing_from_landing_target,
    open_connection,
    parse_connection,
    wait_heartbeat,
)


def test_constants_match_the_dialect():
    assert MAV_FRAME_BODY_FRD == mv.MAV_FRAME_BODY_FRD
    assert MAV_FRAME_LOCAL_OFFSET_NED == mv.MAV_FRAME_LOCAL_OFFSET_NED
    assert mv.MAV_SENSOR_ROTATION_PITCH_270 == 25
    assert mv.ATTITUDE_TARGET_TYPEMASK_ATTITUDE_IGNORE == 128


# ------------------------------------------------------------------ connection strings

@pytest.mark.parametrize("s", ["udpin:127.0.0.1:14540", "udpout:localhost:14550",
                               "tcp:127.0.0.1:5760", "/dev/ttyACM0,921600", "COM3"])
def test_parse_connection_accepts(s):
    spec = parse_connection(s)
    assert spec.kind in ("udpin", "udpout", "tcp", "serial")


@pytest.mark.parametrize("s", ["", "udpin:127.0.0.1", "udpin:127.0.0.1:abc", "foo:bar",
                               "udp:1.2.3.4:70000", "http://127.0.0.1:80"])
def test_parse_connection_rejects_malformed(s):
    with pytest.raises(MavlinkConnectionError, match="connection string|port"):
        parse_connection(s)


def _free_port(kind=socket.SOCK_DGRAM):
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_unreachable_connections_raise_typed_errors():
    # refused TCP connection (pymavlink retries for about 2 s before giving up)
    with pytest.raises(MavlinkConnectionError, match="cannot open"):
        open_connection(f"tcp:127.0.0.1:{_free_port(socket.SOCK_STREAM)}")
    # a silent peer: no HEARTBEAT within the timeout
    conn = open_connection(f"udpin:127.0.0.1:{_free_port()}")
    try:
        with pytest.raises(MavlinkConnectionError, match="no HEARTBEAT"):
            wait_heartbeat(conn, 0.3)
    finally:
        conn.close()


def test_cli_malformed_connection_is_one_line_exit_2(capsys):
    from hmas.cli import main

    assert main(["mavlink", "land", "--connection", "udpin:nowhere"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "malformed connection string" in err


# ------------------------------------------------------------------ decoding

def att_msg(q_enu_flu):
    q = quat_enu_flu_to_ned_frd(q_enu_flu)
    return mv.MAVLink_attitude_quaternion_message(0, *q, 0.0, 0.0, 0.0, [0, 0, 0, 0])


def lt_msg(frame, angle_x=0.0, angle_y=0.0, xyz=(0.0, 0.0, 0.0), position_valid=0):
    return mv.MAVLink_landing_target_message(0, 0, frame, angle_x, angle_y, 1.0, 0.0, 0.0,
                                             *xyz, [1, 0, 0, 0], 0, position_valid)


def ds_msg(cm, orientation=25, lo=1, hi=4000):
    return mv.MAVLink_distance_sensor_message(0, lo, hi, cm, 0, 0, orientation, 0)


def test_attitude_message_round_trip_and_nan():
    q = quat_from_axis_angle([0.3, -0.2, 1.0], 0.7)
    back = attitude_from_message(att_msg(q))
    assert min(np.abs(back - q).max(), np.abs(back + q).max()) < 1e-6
    bad = mv.MAVLink_attitude_quaternion_message(0, float("nan"), 0, 0, 0, 0, 0, 0, [0] * 4)
    assert attitude_from_message(bad) is None


def test_landing_target_angles_give_the_body_bearing():
    # target 1 m ahead and 0.5 m to the left, 2 m below a level vehicle (FLU: +x, +y, -z)
    b_true = np.array([1.0, 0.5, -2.0]) / np.linalg.norm([1.0, 0.5, -2.0])
    ax, ay = np.arctan2(1.0, 2.0), np.arctan2(-0.5, 2.0)  # FRD: right = -left
    b, why = bearing_from_landing_target(lt_msg(MAV_FRAME_BODY_FRD, ax, ay), np.eye(4)[0])
    assert why == "" and np.allclose(b, b_true)


def test_landing_target_positions_in_both_supported_frames():
    q = quat_multiply(quat_from_axis_angle([0, 0, 1], 0.8), quat_from_axis_angle([1, 0, 0], 0.2))
    rel_world = np.array([0.7, -0.4, -1.5])  # ENU offset target - vehicle
    b_true = quat_rotate(np.array([q[0], *-q[1:]]), rel_world)
    b_true /= np.linalg.norm(b_true)
    ned = (rel_world[1], rel_world[0], -rel_world[2])
    b, why = bearing_from_landing_target(
        lt_msg(MAV_FRAME_LOCAL_OFFSET_NED, xyz=ned, position_valid=1), q)
    assert why == "" and np.allclose(b, b_true, atol=1e-6)
    frd = (b_true[0] * 2, -b_true[1] * 2, -b_true[2] * 2)
    b, why = bearing_from_landing_target(lt_msg(MAV_FRAME_BODY_FRD, xyz=frd, position_valid=1), q)
    assert why == "" and np.allclose(b, b_true, atol=1e-6)


def test_landing_target_bad_samples_are_flagged():
    q = np.eye(4)[0]
    assert bearing_from_landing_target(lt_msg(mv.MAV_FRAME_LOCAL_NED, 0.1, 0.1), q)[1] == \
        "unsupported_frame"
    assert bearing_from_landing_target(lt_msg(MAV_FRAME_BODY_FRD, float("nan"), 0.1), q)[1] \
        == "nan"
    assert bearing_from_landing_target(
        lt_msg(MAV_FRAME_LOCAL_OFFSET_NED, xyz=(1, 0, 1), position_valid=1), None)[1] == \
        "no_attitude"


def test_distance_sensor_tilt_compensation():
    level = np.eye(4)[0]
    assert altitude_from_distance_sensor(ds_msg(200), level) == (2.0, "")
    tilted = quat_from_axis_angle([1, 0, 0], np.deg2rad(30))
    h, _ = altitude_from_distance_sensor(ds_msg(200), tilted)
    assert np.isclose(h, 2.0 * np.cos(np.deg2rad(30)))
    assert altitude_from_distance_sensor(ds_msg(4000), level)[1] == "out_of_range"
    assert altitude_from_distance_sensor(ds_msg(200, orientation=0), level)[1] == "orientation"


# ------------------------------------------------------------------ core safety logic

class FakeController:
    """Stand-in for hmas.control.landing.LandingController (same step contract)."""

    def __init__(self, fallback=False, raise_at=()):
        self.fallback, self.raise_at, self.calls = fallback, set(raise_at), 0

    def reset(self, t0):
        self.calls = 0

    def step(self, t, bearing, altitude, q_att):
        self.calls += 1
        if self.calls in self.raise_at:
            raise RuntimeError("boom")
        return SimpleNamespace(thrust_n=14.7, body_rates=np.array([0.1, 0.0, 0.0]),
                               phase="tracking", valid=True, info={"fallback": self.fallback})


def feed(core, t, alt_cm=200, bearing=True):
    core.handle(att_msg(np.eye(4)[0]), t)
    core.handle(ds_msg(alt_cm), t)
    if bearing:
        core.handle(lt_msg(MAV_FRAME_BODY_FRD, 0.05, 0.0), t)


def test_core_streams_controller_commands_in_px4_conventions():
    core = BridgeCore(FakeController(), BridgeConfig(thrust=ThrustModel(1.5, 0.5)))
    feed(core, 0.0)
    sp = core.tick(0.0)
    assert sp.source == "controller" and np.isclose(sp.thrust_normalized, 0.5 * 14.7 / 14.715)
    assert np.allclose(sp.body_rates_frd, [0.1, 0.0, 0.0])  # roll rate: same sign in FRD
    assert core.counters["attitude"] == 1 and core.counters["landing_target"] == 1


def test_core_nan_and_unsupported_messages_are_counted_and_skipped():
    core = BridgeCore(FakeController(), BridgeConfig())
    feed(core, 0.0)
    core.handle(mv.MAVLink_attitude_quaternion_message(0, float("nan"), 0, 0, 0, 0, 0, 0,
                                                       [0] * 4), 0.01)
    core.handle(lt_msg(mv.MAV_FRAME_GLOBAL, 0.1, 0.1), 0.01)
    core.handle(lt_msg(MAV_FRAME_BODY_FRD, float("nan"), 0.1), 0.01)
    core.handle(mv.MAVLink_bad_data(b"\x00\x01", "bad CRC"), 0.01)
    sp = core.tick(0.02)
    assert core.counters["nan_skipped"] == 2 and core.counters["unsupported_frame"] == 1
    assert core.counters["bad_data"] == 1 and sp.source == "controller"


def test_core_measurement_timeout_switches_to_hover_and_descend():
    events = []
    cfg = BridgeConfig(measurement_timeout_s=0.5)
    core = BridgeCore(FakeController(), cfg, log=lambda t, s: events.append(s))
    for k in range(10):
        feed(core, 0.03 * k)
        core.tick(0.03 * k)
    assert core.failsafe is None
    sp = core.tick(1.0)  # nothing since 0.27 s
    assert sp.source == "hover_descend" and "no attitude" in core.failsafe
    assert any(e.startswith("SAFETY") for e in events)
    # latched: fresh measurements do not give control back
    feed(core, 1.1)
    assert core.tick(1.1).source == "hover_descend"
    # level attitude, descending: rates ~0, thrust below hover
    assert np.allclose(sp.body_rates_flu, 0.0, atol=1e-9) and sp.thrust_n < 1.5 * 9.81


def test_core_repeated_fallbacks_and_errors_switch_to_hover_and_descend():
    core = BridgeCore(FakeController(fallback=True), BridgeConfig(fallback_limit=5))
    for k in range(6):
        feed(core, 0.03 * k)
        sp = core.tick(0.03 * k)
    assert "fell back 5 times" in core.failsafe and sp.source == "hover_descend"
    core = BridgeCore(FakeController(raise_at={2, 3}), BridgeConfig(fallback_limit=5))
    for k in range(6):
        feed(core, 0.03 * k)
        sp = core.tick(0.03 * k)
    assert core.failsafe is None and core.counters["controller_errors"] == 2
    assert sp.source == "controller"


def test_hover_descend_levels_a_tilted_vehicle_and_cuts_near_the_ground():
    core = BridgeCore(FakeController(), BridgeConfig())
    q = quat_from_axis_angle([1, 0, 0], 0.3)  # rolled left-wing-up... +x rotation
    core.handle(att_msg(q), 0.0)
    core.handle(ds_msg(200), 0.0)
    thrust, rates = core.hover_descend(0.0)
    assert rates[0] < 0 and abs(rates[1]) < 1e-9  # rolls back
    core.handle(ds_msg(5), 0.05)
    assert core.hover_descend(0.05)[0] == 0.0


# ------------------------------------------------------------------ loopback (two processes)

def test_loopback_sim_and_bridge_land_on_the_moving_platform(tmp_path):
    """`hmas mavlink sim` + `hmas mavlink land --arm` over UDP on 127.0.0.1, both started and
    ended here. The platform starts moving (1 m/s) at 8 s, so the landing happens on a moving
    deck. Checks: the vehicle lands on the deck (touchdown error below 0.15 m, the criterion of
    the landing issue), the bridge ticks at the controller period (or as fast as the work of a
    tick allows on a loaded machine), every setpoint sent is received and applied, no
    failsafe triggered."""
    port = _free_port()
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    sim_json, land_json = tmp_path / "sim.json", tmp_path / "land.json"
    sim = subprocess.Popen(
        [sys.executable, "-m", "hmas", "mavlink", "sim", "--connection",
         f"udpout:127.0.0.1:{port}", "--target-start", "8", "--duration", "45",
         "--summary", str(sim_json)], env=env, stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT, text=True)
    try:
        land = subprocess.run(
            [sys.executable, "-m", "hmas", "mavlink", "land", "--connection",
             f"udpin:127.0.0.1:{port}", "--arm", "--tracking-duration", "2", "--duration", "40",
             "--summary", str(land_json), "--log-mcap", str(tmp_path / "land.mcap")],
            env=env, capture_output=True, text=True, timeout=90)  # startup is slow under load
        sim_out, _ = sim.communicate(timeout=20)
    finally:
        if sim.poll() is None:
            sim.kill()
            sim.wait()
    assert land.returncode == 0, land.stdout + land.stderr
    s = json.loads(sim_json.read_text())
    b = json.loads(land_json.read_text())
    assert b["landed"] and b["failsafe"] is None, land.stdout
    assert s["landed"] and s["on_platform"], sim_out
    assert s["touchdown_error_m"] < 0.15
    # Setpoint rate, robust to a loaded machine: each interval between two sends is compared
    # with what the sender actually got, the 30 ms period or the wall time the next tick's own
    # work took when longer (median ratio ~1; a tick scheduling bug, a doubled or skipped
    # period or a burst, moves it far off); and the vehicle received and applied every
    # setpoint sent (loopback UDP: a lost or unapplied one is a bug).
    assert 0.85 < b["setpoint_period_ratio_median"] < 1.3, b
    assert abs(s["setpoints_received"] - b["setpoints_sent"]) <= 2
    assert s["setpoints_applied"] == s["setpoints_received"] > 200
    # the platform was moving at touchdown
    assert s["t_touchdown"] > 8.0 + 2.0
    assert (tmp_path / "land.mcap").stat().st_size > 1000


class _LineReader:
    """Collects a subprocess's stdout lines on a thread, so the test can wait for a line with a
    timeout (a bare ``readline`` blocks forever if the process goes silent)."""

    def __init__(self, stream, lines: list[str]):
        import threading

        self._lines = lines
        self._cond = threading.Condition()
        self._thread = threading.Thread(target=self._run, args=(stream,), daemon=True)
        self._thread.start()

    def _run(self, stream) -> None:
        for line in stream:
            with self._cond:
                self._lines.append(line)
                self._cond.notify_all()
        with self._cond:
            self._cond.notify_all()

    def wait_for(self, text: str, timeout_s: float) -> bool:
        """True once a line containing ``text`` was read; False on timeout or end of output."""
        deadline = time.monotonic() + timeout_s
        with self._cond:
            while True:
                if any(text in ln for ln in self._lines):
                    return True
                left = deadline - time.monotonic()
                if left <= 0 or not self._thread.is_alive():
                    return any(text in ln for ln in self._lines)
                self._cond.wait(left)

    def join(self, timeout_s: float) -> None:
        self._thread.join(timeout_s)


def test_loopback_vehicle_silence_triggers_hover_and_descend_and_ctrl_c_stops(tmp_path):
    """Over real UDP: the simulator is killed in flight, the bridge announces the safety
    switch (no attitude / altitude for 0.5 s) and keeps streaming hover-and-descend; SIGINT (Ctrl-C)
    then stops it cleanly with exit code 0 and a summary."""
    import signal

    port = _free_port()
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    land_json = tmp_path / "land.json"
    sim = subprocess.Popen(
        [sys.executable, "-m", "hmas", "mavlink", "sim", "--connection",
         f"udpout:127.0.0.1:{port}", "--auto-arm", "--path", "still", "--duration", "30"],
        env=env, stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    land = subprocess.Popen(
        [sys.executable, "-m", "hmas", "mavlink", "land", "--connection",
         f"udpin:127.0.0.1:{port}", "--duration", "120", "--summary", str(land_json)],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    lines: list[str] = []
    reader = _LineReader(land.stdout, lines)
    try:
        # Every wait is on a condition with a bounded timeout (generous: CI is this shared 2-core
        # machine), never a fixed sleep that a slow scheduler can outrun.
        assert reader.wait_for("takeoff -> approach", 90), "".join(lines)  # flying
        sim.kill()
        sim.wait()
        assert reader.wait_for("SAFETY", 30), "".join(lines)
        # the phase event "-> hover_descend" is printed after the first hover-and-descend setpoint
        # was counted, so the summary's hover_descend_steps is > 0 once it is seen
        assert reader.wait_for("-> hover_descend", 30), "".join(lines)
        n0 = len(lines)
        land.send_signal(signal.SIGINT)
        land.wait(timeout=30)
        reader.join(10)
        out = "".join(lines[n0:])
    finally:
        for pr in (sim, land):
            if pr.poll() is None:
                pr.kill()
                pr.wait()
    text = "".join(lines)
    assert land.returncode == 0, text
    assert "interrupted: setpoint stream stopped" in out, text
    # attitude (100 Hz) and altitude (30 Hz) stop together: whichever ages first is named
    assert re.search(r"SAFETY: no (attitude|altitude) for more than 0.5 s -> hover-and-descend",
                     text), text
    s = json.loads(land_json.read_text())
    assert s["interrupted"] and s["failsafe"].startswith("no a")
    assert s["counters"]["hover_descend_steps"] > 0


# ------------------------------------------------------------------ the simulated vehicle

def test_sim_steps_the_library_model():
    """The MAVLink simulator has no copy of the equations: one step is the library's rate PID,
    thrust-priority allocation and RK4 of (5.3)-(5.4) (hmas.models.quadrotor), bit for bit;
    and the library step agrees with hmas.sim.rk4_step on quadrotor_dynamics (an independent
    integration of the same right-hand side) to rounding."""
    from hmas.interop.mavlink_sim import VehicleSim, VehicleSimConfig
    from hmas.models import quadrotor as qm
    from hmas.models.integrators import rk4_step

    sim = VehicleSim(VehicleSimConfig(vehicle="qav250", path="still", auto_arm=True,
                                      start=(0.0, 0.0, 1.0)))
    P = sim.params
    rc = qm.RateController(qm.RateControllerParams(), P)
    x = sim.x.copy()
    rng = np.random.default_rng(3)
    for _ in range(20):
        rates = rng.normal(scale=0.5, size=3)
        sim.apply_setpoint(0.55, flu_to_frd(rates), 0.0)
        f_cmd, w_ref = sim.cmd_thrust_n, sim.cmd_rates
        w2 = qm.allocate(f_cmd, rc.torque(w_ref, x[10:13], sim.c.dt), P.mixer_inv, P)
        ref = rk4_step(qm.quadrotor_dynamics, x, w2, P, sim.c.dt)
        x = qm.quadrotor_step(x, w2, P, sim.c.dt)
        sim.step()
        assert np.array_equal(sim.x, x)
        ref[6:10] /= np.linalg.norm(ref[6:10])
        assert np.allclose(ref, x, rtol=1e-12, atol=1e-12)
    assert sim.p[2] > 0.0 and sim.setpoints_applied == 20


def test_sim_px4_like_mode_logic():
    from hmas.interop.mavlink_sim import VehicleSim, VehicleSimConfig

    sim = VehicleSim(VehicleSimConfig(path="still"))
    assert sim.command(mv.MAV_CMD_DO_SET_MODE, [1, 6, 0]) == 4  # no setpoint stream yet
    sim.apply_setpoint(0.6, [0.0, 0.0, 0.0], 0.0)
    assert sim.command(mv.MAV_CMD_DO_SET_MODE, [1, 6, 0]) == 0
    assert sim.command(mv.MAV_CMD_COMPONENT_ARM_DISARM, [1, 0, 0]) == 0 and sim.armed
    for _ in range(200):  # 0.4 s of 1.2 x hover thrust: climbs
        sim.apply_setpoint(0.6, [0.0, 0.0, 0.0], 0.0)
        sim.step()
    assert sim.p[2] > 0.05
    for _ in range(400):  # setpoints stop: the vehicle lands by itself
        sim.step()
    assert sim.main_mode == 4 and sim.failsafe_steps > 0
    sim.apply_setpoint(float("nan"), [0, 0, 0], 0.0)  # ignored, no crash
    assert any("NaN" in e for _, e in sim.events)
