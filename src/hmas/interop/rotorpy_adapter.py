"""Fly the landing controller on a RotorPy ``Multirotor`` (another simulator).

The plant is RotorPy's multirotor (PyPI ``rotorpy``) with control abstraction ``cmd_ctbr``
(collective thrust [N] + body rates [rad/s]) and its aerodynamics on (``aero=True``: parasitic
drag, rotor drag, induced inflow, translational lift), first-order motors and RotorPy's ground
contact. The target (:mod:`hmas.models.target`), the bearing and altitude sensors
(:mod:`hmas.sensing.landing_sensors`) and the attitude estimate
(:class:`hmas.models.quadrotor.AttitudeEstimator`) are this library's; the controller is
:class:`hmas.control.landing.LandingController`, configured for the RotorPy vehicle through
:func:`quadrotor_params_from_rotorpy`.

Conventions at the boundary (converted here only): RotorPy's world is z up and its body frame
has thrust along +z (the same frames as this library: FLU/ENU-like); its quaternions are
scalar-last ``[x, y, z, w]`` (ours scalar-first); body rates are in the body frame in both.

RotorPy's ``cmd_ctbr`` tracks the rates with ``τ = J k_w (ω_cmd - ω)``; ``k_w`` is a vehicle
parameter (Hummingbird: 1 [1/s], a one-second rate loop; Crazyflie: 200). The landing NMPC
assumes the rates are tracked (PX4's rate loop is tens of Hz), so by default the adapter
sets ``k_w = 25`` on a *copy* of RotorPy's parameter dict (RotorPy's module-level dicts are never
mutated); ``rotorpy_k_w = None`` keeps RotorPy's own value (see the report: with k_w = 1 the
loop is too slow for the controller).

The mission is the one of ``hmas reproduce landing`` (:mod:`hmas.scenarios.landing`): take off
from the ground to 2 m, approach the still platform, track it; the platform starts moving
``target_delay`` s after tracking starts; after ``tracking_duration`` s of converged tracking
the controller lands with the 5 s trapezoidal profile and cuts the motors at touchdown.
RotorPy itself does not declare pymavlink (and this adapter does not need it).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from hmas.errors import BackendUnavailableError, InvalidConfigError
from hmas.interop.frames import G, quat_from_xyzw

__all__ = [
    "ROTORPY_DEFAULTS",
    "ROTORPY_VEHICLES",
    "rotorpy_params",
    "quadrotor_params_from_rotorpy",
    "run_landing_mission_rotorpy",
]

ROTORPY_VEHICLES = {
    "hummingbird": "rotorpy.vehicles.hummingbird_params",
    "px4_sihsim_quadx": "rotorpy.vehicles.px4_sihsim_quadx_params",
}
"""Vehicle name -> RotorPy parameter module (each defines ``quad_params``)."""

ROTORPY_DEFAULTS: dict[str, Any] = {
    "rotorpy_vehicle": "hummingbird",
    "rotorpy_k_w": 25.0,  # body-rate P gain of cmd_ctbr [1/s]; None: RotorPy's own value
    "aero": True,
    "path": "straight",  # hmas.models.target.make_path kind
    "target_speed": 1.0,  # [m/s]
    "target_ramp_s": 2.0,  # [s]
    "path_args": {},  # further make_path keywords (e.g. length_x, corner_radius) [SI]
    "target_delay": 2.0,  # platform starts moving this long after tracking starts [s]
    "start": (-1.0, -0.5),  # UAV start on the ground (x, y) [m]; platform starts at (0, 0)
    "tracking_duration": 5.0,  # [s] of tracking before the landing command
    "weights": "simulation",  # Table 5.2 column
    "bearing_sigma_deg": 0.0,
    "altitude_sigma": 0.0,  # [m]
    "attitude_sigma_deg": 0.0,
    "plant_dt": 0.005,  # RotorPy step [s]
    "t_max": 60.0,  # [s]
    "backend": "auto",  # NMPC backend
    "keep_trace": False,
}
"""Accepted configuration keys and their defaults (types of the defaults are the accepted
types; ``rotorpy_k_w`` accepts None)."""


def rotorpy_params(name: str) -> dict:
    """A *copy* of RotorPy's ``quad_params`` for vehicle ``name`` (arrays copied too)."""
    import importlib

    if name not in ROTORPY_VEHICLES:
        raise InvalidConfigError(
            f"RotorPy vehicle {name!r} unknown; accepted: {', '.join(ROTORPY_VEHICLES)}")
    try:
        mod = importlib.import_module(ROTORPY_VEHICLES[name])
    except ModuleNotFoundError as err:
        raise BackendUnavailableError(
            "the RotorPy plant needs rotorpy: pip install 'hmas[interop]' (or pip install "
            "rotorpy)") from err

    def cp(v):
        if isinstance(v, dict):
            return {k: cp(x) for k, x in v.items()}
        return np.array(v, copy=True) if isinstance(v, np.ndarray) else v

    return cp(mod.quad_params)


def quadrotor_params_from_rotorpy(qp: dict, name: str = "rotorpy"):
    """This library's :class:`~hmas.models.quadrotor.QuadrotorParams` for a RotorPy vehicle.

    RotorPy's yaw torque is ``+rotor_directions[i] k_m w_i² e3``; ours is
    ``-spin[i] k_m w_i² e3``, so ``spin = -rotor_directions``.
    """
    from hmas.models.quadrotor import QuadrotorParams

    J = np.array([[qp["Ixx"], qp["Ixy"], qp["Ixz"]], [qp["Ixy"], qp["Iyy"], qp["Iyz"]],
                  [qp["Ixz"], qp["Iyz"], qp["Izz"]]], dtype=float)
    pos = np.array([qp["rotor_pos"][k] for k in qp["rotor_pos"]], dtype=float)
    if pos.shape != (4, 3):
        raise InvalidConfigError(f"only quadrotors are supported, got {pos.shape[0]} rotors")
    return QuadrotorParams(
        name=name, mass=float(qp["mass"]), inertia=J, k_t=float(qp["k_eta"]),
        k_m=float(qp["k_m"]), rotor_positions=pos,
        spin=-np.sign(np.asarray(qp["rotor_directions"], dtype=float)),
        w_min=float(qp["rotor_speed_min"]), w_max=float(qp["rotor_speed_max"]))


def _validate(config: dict) -> dict:
    unknown = set(config) - set(ROTORPY_DEFAULTS)
    if unknown:
        raise InvalidConfigError(
            f"unknown RotorPy mission keys {sorted(unknown)}; accepted: {sorted(ROTORPY_DEFAULTS)}")
    c = {**ROTORPY_DEFAULTS, **config}
    for k, v in c.items():
        d = ROTORPY_DEFAULTS[k]
        if k == "rotorpy_k_w" and v is None:
            continue
        if isinstance(d, bool):
            ok = isinstance(v, bool)
        elif isinstance(d, float):
            ok = isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)
        elif isinstance(d, tuple):
            ok = isinstance(v, (tuple, list)) and len(v) == len(d)
        else:
            ok = isinstance(v, type(d))
        if not ok:
            raise InvalidConfigError(
                f"RotorPy mission key {k!r} must be like {d!r} ({type(d).__name__}), got {v!r}")
    if c["plant_dt"] <= 0 or c["t_max"] <= 0:
        raise InvalidConfigError("plant_dt and t_max must be > 0 [s]")
    if c["rotorpy_k_w"] is not None and c["rotorpy_k_w"] <= 0:
        raise InvalidConfigError("rotorpy_k_w must be > 0 [1/s] or None")
    return c


def run_landing_mission_rotorpy(config: dict, seed: int) -> dict:
    """One landing mission on a RotorPy plant; JSON-serialisable metrics.

    Parameters
    ----------
    config : dict
        Keys of :data:`ROTORPY_DEFAULTS` (unknown keys or wrong types raise
        :class:`~hmas.errors.InvalidConfigError`).
    seed : int
        Seed of the sensor and attitude noise (RotorPy's own motor noise is off in the
        vehicles listed).

    Returns
    -------
    dict
        The metric keys of :func:`hmas.scenarios.landing.run_mission` that apply here:
        ``landed``, ``t_track``, ``t_converged``, ``t_land_cmd``, ``t_landed``,
        ``t_touchdown``, ``touchdown_error_m``, ``contact_vz_mps``,
        ``max_xy_error_tracking_m``, ``max_xy_error_tracking_after_start_m``,
        ``hover_altitude_m``, ``thrust_over_nominal``, ``solve_ms_median``, ``solve_ms_p99``,
        ``fallbacks``, ``dropouts``, ``hover_safe_steps``, ``transitions``,
        ``target_speed_at_touchdown_mps``, ``landing_duration_s``, ``vehicle``,
        ``target_max_speed_mps``, plus ``plant`` ("rotorpy"), ``rotorpy_vehicle``,
        ``rotorpy_k_w``, ``aero``, ``seed``, ``config`` and, with ``keep_trace``, ``trace``.
    """
    c = _validate(dict(config))
    qp = rotorpy_params(c["rotorpy_vehicle"])
    if c["rotorpy_k_w"] is not None:
        qp["k_w"] = float(c["rotorpy_k_w"])
    k_w_used = float(qp.get("k_w", 1.0))
    from rotorpy.vehicles.multirotor import Multirotor

    from hmas.control.landing import LandingController, LandingControllerConfig, LandingWeights
    from hmas.control.landing.metrics import mission_metrics
    from hmas.control.landing.supervisor import SupervisorConfig
    from hmas.models.quadrotor import AttitudeEstimateParams, AttitudeEstimator
    from hmas.models.target import make_path
    from hmas.sensing.landing_sensors import (
        AltitudeSensor,
        AltitudeSensorParams,
        BearingSensor,
        BearingSensorParams,
        sensor_generators,
    )

    if c["weights"] not in ("simulation", "experiment"):
        raise InvalidConfigError("weights must be 'simulation' or 'experiment' (Table 5.2)")
    veh = quadrotor_params_from_rotorpy(qp, c["rotorpy_vehicle"])
    weights = getattr(LandingWeights, c["weights"])()
    ccfg = LandingControllerConfig(
        weights=weights, supervisor=SupervisorConfig(tracking_duration=c["tracking_duration"]))
    ctrl = LandingController(ccfg, veh, backend=c["backend"])
    ctrl.reset(0.0)
    r_b, r_a, r_q = sensor_generators(seed)
    Ts = ccfg.Ts
    bs = BearingSensor(BearingSensorParams(rate_hz=1.0 / Ts,
                                           sigma=math.radians(c["bearing_sigma_deg"])), r_b)
    als = AltitudeSensor(AltitudeSensorParams(rate_hz=1.0 / Ts, sigma=c["altitude_sigma"]), r_a)
    att = AttitudeEstimator(AttitudeEstimateParams(sigma=math.radians(c["attitude_sigma_deg"])),
                            r_q)
    kw = dict(speed=c["target_speed"], ramp_s=c["target_ramp_s"])
    if c["path"] == "still":
        kw = {}
    base_path = make_path(c["path"], **kw, **dict(c["path_args"]))
    path = base_path.with_start(1e9)

    state = {"x": np.array([c["start"][0], c["start"][1], 0.0]), "v": np.zeros(3),
             "q": np.array([0.0, 0.0, 0.0, 1.0]), "w": np.zeros(3), "wind": np.zeros(3),
             "rotor_speeds": np.zeros(4)}
    quad = Multirotor(qp, initial_state=state, control_abstraction="cmd_ctbr", aero=c["aero"],
                      enable_ground=True)
    dt = c["plant_dt"]
    n_sub = max(1, int(round(Ts / dt)))
    steps = int(c["t_max"] / dt)
    airborne, touchdown, started, t_stop = False, None, False, None
    tr: dict[str, list] = {k: [] for k in ("t", "p", "p_t", "p_r_hat", "f_z", "w_d", "w",
                                          "phase", "solve_ms")}
    cmd = None
    for k in range(steps):
        t = k * dt
        p_t, v_t, _ = path.state(t)
        p = state["x"]
        q = quat_from_xyzw(state["q"])
        if k % n_sub == 0:
            q_hat = att.attitude(q)
            b = bs.measure(t, p, q, p_t) if np.linalg.norm(p - p_t) > 1e-6 else None
            z = als.measure(t, p)
            cmd = ctrl.step(t, b, z, q_hat)
            if not started and ctrl.supervisor.phase == "tracking":
                path = base_path.with_start(t + c["target_delay"])
                started = True
            tr["t"].append(t)
            tr["p"].append(p.tolist())
            tr["p_t"].append(p_t.tolist())
            tr["p_r_hat"].append(np.asarray(cmd.info.get("p_r", np.zeros(3)), float).tolist())
            tr["f_z"].append(float(cmd.thrust_n))
            tr["w_d"].append(np.asarray(cmd.body_rates, float).tolist())
            tr["w"].append(state["w"].tolist())
            tr["phase"].append(cmd.phase)
            tr["solve_ms"].append(float(cmd.info.get("solve_ms", 0.0)))
            if cmd.phase == "landed" and t_stop is None:
                t_stop = t + 1.0
        if t_stop is not None and t >= t_stop:
            break
        control = {"cmd_thrust": float(cmd.thrust_n),
                   "cmd_w": np.asarray(cmd.body_rates, dtype=float)}
        vz_before = float(state["v"][2])
        state = quad.step(state, control, dt)
        if state["x"][2] > 0.3:
            airborne = True
        if airborne and touchdown is None and state["x"][2] <= 0.001:
            p_t_now, v_t_now, _ = path.state(t + dt)
            touchdown = {"t": t + dt,
                         "xy_error": float(np.linalg.norm(state["x"][:2] - p_t_now[:2])),
                         "vz": vz_before, "phase": ctrl.supervisor.phase,
                         "target_speed": float(np.linalg.norm(v_t_now))}
    sup = ctrl.supervisor
    out = {
        "plant": "rotorpy",
        "rotorpy_vehicle": c["rotorpy_vehicle"],
        "rotorpy_k_w": k_w_used,
        "aero": bool(c["aero"]),
        "vehicle": c["rotorpy_vehicle"],
        "mass_kg": veh.mass,
        "target_max_speed_mps": float(getattr(base_path, "speed", c["target_speed"])),
    }
    out.update(mission_metrics(
        tr["t"], tr["p"], tr["p_t"], tr["f_z"], tr["solve_ms"], tr["phase"], sup.transitions,
        sup.t_converged, touchdown, veh.mass * G))
    out.update({
        "target_speed_at_touchdown_mps": touchdown["target_speed"] if touchdown else None,
        "fallbacks": int(ctrl.counters["fallbacks"]),
        "dropouts": int(bs.n_lost),
        "hover_safe_steps": int(ctrl.counters["hover_safe_steps"]),
        "backend": str(getattr(ctrl, "backend", c["backend"])),
        "seed": int(seed),
        "config": {k: (list(v) if isinstance(v, tuple) else v) for k, v in c.items()},
    })
    if c["keep_trace"]:
        out["trace"] = tr
    return out

