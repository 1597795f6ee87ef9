"""``hmas mavlink land | sim`` (the PX4 offboard bridge and its MAVLink vehicle simulator) and
``hmas media DIR`` (MCAP logs and animations from stored results).

Hooked into :mod:`hmas.cli` through :func:`add_subcommands`. Nothing here imports pymavlink
at import time (the bridge imports it when a command runs).
"""

from __future__ import annotations

import argparse
import json
import math
from pathlib import Path

from hmas.errors import InvalidConfigError

__all__ = ["add_subcommands", "build_landing_controller"]


def build_landing_controller(vehicle: str = "iris", *, rate_hz: float = 1.0 / 0.03,
                             backend: str = "auto", weights: str = "simulation",
                             tracking_duration: float | None = None):
    """The thesis landing controller (:mod:`hmas.control.landing`) for a named vehicle.

    Returns ``(controller, vehicle_params)``.
    """
    from hmas.control.landing import LandingController, LandingControllerConfig
    from hmas.control.landing.ocp import LandingWeights
    from hmas.control.landing.supervisor import SupervisorConfig
    from hmas.models.quadrotor import iris, qav250

    if not (math.isfinite(rate_hz) and rate_hz > 0):
        raise InvalidConfigError(f"controller rate must be a finite number > 0 [Hz], got {rate_hz}")
    vehicles = {"iris": iris, "qav250": qav250}
    if vehicle not in vehicles:
        raise InvalidConfigError(f"vehicle {vehicle!r} unknown; accepted: {', '.join(vehicles)}")
    if weights not in ("simulation", "experiment"):
        raise InvalidConfigError("weights must be 'simulation' or 'experiment' (Table 5.2)")
    params = vehicles[vehicle]()
    sup = SupervisorConfig() if tracking_duration is None else SupervisorConfig(
        tracking_duration=float(tracking_duration))
    cfg = LandingControllerConfig(weights=getattr(LandingWeights, weights)(), Ts=1.0 / rate_hz,
                                  supervisor=sup)
    return LandingController(cfg, params, backend=backend), params


def _check_output_files(args: argparse.Namespace) -> None:
    """``--summary`` / ``--log-mcap`` must be writable file paths: checked before the run
    starts, not after a flight (their folders are created when missing).

    Raises
    ------
    InvalidConfigError
        If a path is a folder, lies under a file, or its folder cannot be written.
    """
    from hmas.campaign.store import check_writable_folder

    for flag, value in (("--summary", args.summary), ("--log-mcap", args.log_mcap)):
        if value is None:
            continue
        path = Path(value)
        if path.is_dir():
            raise InvalidConfigError(f"{flag} {value} is a directory; give a file path")
        check_writable_folder(path.parent, f"{flag} {value} (checked before the run starts)")


def _write_text(flag: str, path: Path, text: str) -> None:
    """Write an output file atomically (:func:`hmas.campaign.store.write_atomic`); OS errors
    are one typed line."""
    from hmas.campaign.store import describe_os_error, write_atomic

    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        write_atomic(path, text)
    except OSError as err:
        raise InvalidConfigError(f"cannot write {flag} {path} ({describe_os_error(err)})"
                                 ) from err


def _cmd_land(args: argparse.Namespace) -> int:
    from hmas.interop.frames import ThrustModel
    from hmas.interop.mavlink import BridgeConfig, parse_connection, run_bridge

    parse_connection(args.connection)  # fail fast on a malformed string
    _check_output_files(args)
    if args.duration is not None and not (math.isfinite(args.duration) and args.duration > 0):
        raise InvalidConfigError(f"--duration must be a finite number > 0 [s], got {args.duration}")
    ctrl, params = build_landing_controller(
        args.vehicle, rate_hz=args.rate, backend=args.backend, weights=args.weights,
        tracking_duration=args.tracking_duration)
    cfg = BridgeConfig(
        rate_hz=args.rate,
        thrust=ThrustModel(params.mass, args.hover_thrust, args.thrust_model),
        measurement_timeout_s=args.timeout, bearing_timeout_s=args.bearing_timeout,
        fallback_limit=args.fallback_limit, arm=args.arm,
        heartbeat_timeout_s=args.heartbeat_timeout)
    if not args.arm:
        print("streaming setpoints only (no OFFBOARD / arming requests: pass --arm for those)")
    summary = run_bridge(args.connection, ctrl, cfg, duration_s=args.duration,
                         log_mcap=args.log_mcap)
    if args.summary:
        _write_text("--summary", Path(args.summary),
                    json.dumps(summary, indent=2, default=_json_default))
    keys = ("phase", "landed", "failsafe", "setpoint_rate_hz", "duration_s")
    print("SUMMARY " + json.dumps({k: summary[k] for k in keys}, default=_json_default))
    if args.log_mcap:
        print(f"mcap: {Path(args.log_mcap).resolve()}")
    return 0


def _cmd_sim(args: argparse.Namespace) -> int:
    from hmas.interop.mavlink import parse_connection
    from hmas.interop.mavlink_sim import VehicleSimConfig, run_vehicle_sim

    parse_connection(args.connection)
    _check_output_files(args)
    cfg = VehicleSimConfig(
        vehicle=args.vehicle, start=tuple(args.start), path=args.path,
        target_speed=args.target_speed, target_origin=tuple(args.target_origin),
        target_start_s=args.target_start, bearing_sigma=math.radians(args.bearing_sigma_deg),
        altitude_sigma=args.altitude_sigma,
        fov_half_angle=None if args.fov_deg is None else math.radians(args.fov_deg),
        landing_target_mode=args.landing_target, hover_thrust=args.hover_thrust,
        thrust_model=args.thrust_model, auto_arm=args.auto_arm, duration_s=args.duration,
        seed=args.seed)
    run_vehicle_sim(args.connection, cfg, summary_path=args.summary, log_mcap=args.log_mcap)
    return 0


def _cmd_media(args: argparse.Namespace) -> int:
    from pathlib import Path

    from hmas.interop.results_media import write_media
    from hmas.report.build import experiments_in

    if Path(args.dir).is_dir() and not experiments_in(Path(args.dir)):
        raise InvalidConfigError(
            f"{args.dir} holds no results of hmas reproduce (no status.json, no "
            "<experiment>/results.json); give the --out folder of hmas reproduce")

    formats = ("gif", "mp4") if not args.gif_only else ("gif",)
    if args.no_mcap and args.no_animation:
        raise InvalidConfigError("--no-mcap and --no-animation together leave nothing to "
                                 "write; drop one of them")
    try:
        written = write_media(args.dir, mcap=not args.no_mcap, animation=not args.no_animation,
                              formats=formats)
    except OSError as err:
        from hmas.campaign.store import describe_os_error

        raise InvalidConfigError(
            f"cannot write the media of {args.dir} ({describe_os_error(err)}); give a "
            "writable results folder") from err
    for p in written:
        print(p)
    if not written:
        print("media: nothing to write (no stored time series found)")
    return 0


def _json_default(o):
    try:
        import numpy as np

        if isinstance(o, np.ndarray):
            return o.tolist()
        if isinstance(o, np.generic):
            return o.item()
    except ImportError:  # pragma: no cover
        pass
    return str(o)


def add_subcommands(subparsers) -> None:
    """Add ``hmas mavlink land`` and ``hmas mavlink sim`` to the main parser."""
    mv = subparsers.add_parser("mavlink", help="PX4 offboard bridge over MAVLink and a "
                               "MAVLink vehicle simulator (extra hmas[interop])")
    sub = mv.add_subparsers(dest="mavlink_command", metavar="SUBCOMMAND")
    sub.required = True  # ``hmas mavlink`` alone is a usage error (exit 2), like ``hmas``

    common = argparse.ArgumentParser(add_help=False)
    common.add_argument("--connection", required=True,
                        help="pymavlink connection: udpin:HOST:PORT, udpout:HOST:PORT, "
                        "tcp:HOST:PORT, /dev/ttyACM0,921600 ...")
    common.add_argument("--vehicle", default="iris", choices=("iris", "qav250"))
    common.add_argument("--hover-thrust", type=float, default=0.5,
                        help="normalised hover thrust (PX4 MPC_THR_HOVER, default 0.5)")
    common.add_argument("--thrust-model", default="linear", choices=("linear", "quadratic"))
    common.add_argument("--log-mcap", default=None, metavar="FILE", help="write an MCAP log")
    common.add_argument("--summary", default=None, metavar="FILE",
                        help="write the run summary as JSON")

    ld = sub.add_parser("land", parents=[common],
                        help="run the landing controller against a vehicle (offboard)")
    ld.add_argument("--arm", action="store_true",
                    help="request OFFBOARD mode and arming (and disarm after landing)")
    ld.add_argument("--rate", type=float, default=1.0 / 0.03,
                    help="controller / setpoint rate [Hz] (default 33.3, Ts = 30 ms)")
    ld.add_argument("--backend", default="auto", help="NMPC backend (auto, casadi, acados)")
    ld.add_argument("--weights", default="simulation", choices=("simulation", "experiment"))
    ld.add_argument("--tracking-duration", type=float, default=None,
                    help="seconds of converged tracking before landing (default: controller's)")
    ld.add_argument("--timeout", type=float, default=0.5,
                    help="attitude/altitude silence before hover-and-descend [s]")
    ld.add_argument("--bearing-timeout", type=float, default=3.0,
                    help="bearing silence before hover-and-descend [s]")
    ld.add_argument("--fallback-limit", type=int, default=10,
                    help="consecutive controller fallbacks before hover-and-descend")
    ld.add_argument("--heartbeat-timeout", type=float, default=10.0,
                    help="wait this long for the vehicle's first HEARTBEAT [s]")
    ld.add_argument("--duration", type=float, default=None, help="stop after this time [s]")
    ld.set_defaults(func=_cmd_land)

    sm = sub.add_parser("sim", parents=[common],
                        help="simulated vehicle + moving platform speaking MAVLink")
    sm.add_argument("--start", type=float, nargs=3, default=(0.0, 0.0, 0.0),
                    metavar=("X", "Y", "Z"))
    sm.add_argument("--path", default="straight",
                    help="target path: still, straight, rounded_rectangle, circle, ...")
    sm.add_argument("--target-speed", type=float, default=1.0, help="[m/s]")
    sm.add_argument("--target-origin", type=float, nargs=2, default=(0.5, 0.0),
                    metavar=("X", "Y"))
    sm.add_argument("--target-start", type=float, default=0.0,
                    help="time the platform starts moving [s]")
    sm.add_argument("--bearing-sigma-deg", type=float, default=0.0)
    sm.add_argument("--altitude-sigma", type=float, default=0.0, help="[m]")
    sm.add_argument("--fov-deg", type=float, default=None, help="camera half field of view")
    sm.add_argument("--landing-target", default="angles", choices=("angles", "position"))
    sm.add_argument("--auto-arm", action="store_true", help="start armed in OFFBOARD")
    sm.add_argument("--duration", type=float, default=120.0, help="longest run [s]")
    sm.add_argument("--seed", type=int, default=0)
    sm.set_defaults(func=_cmd_sim)

    md = subparsers.add_parser("media", help="MCAP logs (Foxglove) and GIF/MP4 animations "
                               "from the stored results of hmas reproduce")
    md.add_argument("dir", help="a folder written by hmas reproduce")
    md.add_argument("--no-mcap", action="store_true", help="animations only")
    md.add_argument("--no-animation", action="store_true", help="MCAP logs only")
    md.add_argument("--gif-only", action="store_true", help="no MP4 even with ffmpeg")
    md.set_defaults(func=_cmd_media)
