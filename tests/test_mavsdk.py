"""A standard client flies `hmas mavlink sim`: MAVSDK (the gRPC wrapper with its bundled
``mavsdk_server``) connects over loopback UDP, reads and sets parameters, arms, takes off, holds,
flies an attitude and a velocity setpoint in offboard, lands and disarms.

The whole flight is bounded (``asyncio.wait_for``, 60 s wall) and every wait is on a telemetry
condition with its own timeout; the simulator is a subprocess with its own ``--duration``."""

import asyncio
import math
import os
import socket
import subprocess
import sys
import warnings

import pytest

pytest.importorskip("pymavlink", reason="pymavlink (extra hmas[interop]) is not installed")
with warnings.catch_warnings():
    warnings.simplefilter("ignore")  # mavsdk 3.x announces its rename to mavsdk-grpc
    try:
        import mavsdk_grpc as mavsdk
    except ImportError:
        mavsdk = pytest.importorskip(
            "mavsdk", reason="MAVSDK-Python (PyPI 'mavsdk<4' or 'mavsdk-grpc') is not installed")
    try:
        offboard = __import__(f"{mavsdk.__name__}.offboard", fromlist=["Attitude"])
    except ImportError:
        pytest.skip("the installed 'mavsdk' is the native binding (>= 4) without the gRPC API this "
                    "test uses; install 'mavsdk<4' or 'mavsdk-grpc'", allow_module_level=True)


def _free_port(kind=socket.SOCK_DGRAM):
    with socket.socket(socket.AF_INET, kind) as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


async def _until(stream, pred, timeout_s, what):
    """First item of the telemetry ``stream`` satisfying ``pred`` (AssertionError on timeout)."""
    async def first():
        async for item in stream:
            if pred(item):
                return item
        raise AssertionError(f"stream ended before {what}")
    try:
        return await asyncio.wait_for(first(), timeout_s)
    except asyncio.TimeoutError:
        raise AssertionError(f"timed out ({timeout_s} s) waiting for {what}") from None


async def _fly(drone, port, log):
    await drone.connect(system_address=f"udpin://127.0.0.1:{port}")
    tel = drone.telemetry
    await _until(drone.core.connection_state(), lambda s: s.is_connected, 20, "connection")
    log.append("connected")
    # parameters: read, set (accepted and refused), read back
    assert math.isclose(await drone.param.get_param_float("MPC_THR_HOVER"), 0.5)
    names = {p.name for p in (await drone.param.get_all_params()).float_params}
    assert {"MPC_THR_HOVER", "MIS_TAKEOFF_ALT", "COM_OF_LOSS_T"} <= names, names
    await drone.param.set_param_float("COM_DISARM_LAND", -1.0)  # no auto-disarm: we disarm
    assert await drone.param.get_param_float("COM_DISARM_LAND") == -1.0
    await drone.action.set_takeoff_altitude(2.0)
    assert math.isclose(await drone.action.get_takeoff_altitude(), 2.0, abs_tol=1e-6)
    log.append("parameters")
    await _until(tel.health(), lambda h: h.is_home_position_ok and h.is_global_position_ok, 10,
                 "health: home and global position")
    # arm, take off, hold
    await drone.action.arm()
    await _until(tel.armed(), bool, 5, "armed")
    await drone.action.takeoff()
    await _until(tel.in_air(), bool, 10, "in air")
    await _until(tel.position_velocity_ned(), lambda pv: pv.position.down_m < -1.85, 15,
                 "takeoff altitude 2 m")
    await _until(tel.flight_mode(), lambda m: m.name == "HOLD", 10, "HOLD after takeoff")
    log.append("took off")
    await drone.action.hold()
    p0 = (await _until(tel.position_velocity_ned(), lambda pv: True, 2, "position")).position
    await asyncio.sleep(1.5)
    p1 = (await _until(tel.position_velocity_ned(), lambda pv: True, 2, "position")).position
    drift = math.dist((p0.north_m, p0.east_m, p0.down_m), (p1.north_m, p1.east_m, p1.down_m))
    assert drift < 0.3, f"hold drifted {drift:.2f} m"
    log.append("held")
    # offboard: attitude (roll 10 deg at hover thrust), then a velocity setpoint
    await drone.offboard.set_attitude(offboard.Attitude(10.0, 0.0, 0.0, 0.5))
    await drone.offboard.start()
    await _until(tel.flight_mode(), lambda m: m.name == "OFFBOARD", 5, "OFFBOARD")
    await _until(tel.attitude_euler(), lambda a: abs(a.roll_deg - 10.0) < 1.5, 5,
                 "roll 10 deg from the attitude setpoint")
    log.append("attitude setpoint flown")
    await drone.offboard.set_velocity_ned(offboard.VelocityNedYaw(1.0, 0.0, 0.0, 0.0))
    await _until(tel.position_velocity_ned(),
                 lambda pv: abs(pv.velocity.north_m_s - 1.0) < 0.15 and
                 abs(pv.velocity.east_m_s) < 0.15 and abs(pv.velocity.down_m_s) < 0.15, 10,
                 "1 m/s north from the velocity setpoint")
    log.append("velocity setpoint flown")
    await drone.offboard.set_velocity_ned(offboard.VelocityNedYaw(0.0, 0.0, 0.0, 0.0))
    await drone.offboard.stop()
    # land, disarm (auto-disarm is off, so the disarm request is what disarms it)
    await drone.action.land()
    await _until(tel.in_air(), lambda a: not a, 20, "landed (not in air)")
    log.append("landed")
    await asyncio.sleep(1.0)
    assert await _until(tel.armed(), lambda a: True, 3, "armed state"), "disarmed by itself"
    await drone.action.disarm()
    await _until(tel.armed(), lambda a: not a, 5, "disarmed")
    log.append("disarmed")


def test_mavsdk_flies_the_simulator(tmp_path):
    port = _free_port()
    env = dict(os.environ, MPLBACKEND="Agg", PYTHONUNBUFFERED="1")
    sim = subprocess.Popen(
        [sys.executable, "-m", "hmas", "mavlink", "sim", "--connection",
         f"udpout:127.0.0.1:{port}", "--path", "still", "--duration", "70",
         "--summary", str(tmp_path / "sim.json")],
        env=env, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    drone = mavsdk.System(port=_free_port(socket.SOCK_STREAM))
    log: list[str] = []
    try:
        asyncio.run(asyncio.wait_for(_fly(drone, port, log), 60))
    except BaseException as err:
        sim.kill()
        out, _ = sim.communicate(timeout=10)
        raise AssertionError(f"steps done: {log}; {err!r}\nsimulator:\n{out}") from err
    finally:
        try:
            drone._stop_mavsdk_server()
        except Exception:  # pragma: no cover - best effort
            pass
        if sim.poll() is None:
            sim.kill()
        sim.wait(timeout=10)
    assert log[-1] == "disarmed"
