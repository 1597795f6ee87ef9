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

The closed loop is the one of every landing plant, :class:`hmas.sim.systems.landing.LandingMission`
on the engine (:mod:`hmas.sim.engine`): :class:`RotorPyPlant` only converts the state and the
command; sensors, controller, ground contact (:mod:`hmas.sim.contact`), events and the stop
delay are the mission's. Take off from the ground to 2 m, approach the still platform, track
it; the platform starts moving ``target_delay`` s after tracking starts; after
``tracking_duration`` s of converged tracking the controller lands with the 5 s trapezoidal
profile and cuts the motors at touchdown.
RotorPy itself does not declare pymavlink (and this adapter does not need it).

How a plant step is integrated is a setting (:data:`ROTORPY_INTEGRATORS`): RotorPy's own
``solve_ivp`` RK45 by default, or a fixed-step RK4 of RotorPy's derivative at about 40 % of its
CPU. RotorPy's motor noise is drawn from a seeded :class:`numpy.random.Generator`, never from
numpy's global RNG (see :class:`RotorPyPlant`).
"""

from __future__ import annotations

import inspect
import math
import warnings
from typing import Any

import numpy as np

from hmas.errors import BackendUnavailableError, InvalidConfigError
from hmas.interop.frames import quat_from_xyzw, quat_to_xyzw
from hmas.models.integrators import rk4_step

__all__ = [
    "ROTORPY_DEFAULTS",
    "ROTORPY_VEHICLES",
    "rotorpy_params",
    "quadrotor_params_from_rotorpy",
    "ROTORPY_INTEGRATORS",
    "check_integrator",
    "RotorPyPlant",
    "rotorpy_plant",
    "rotorpy_metrics",
    "run_landing_mission_rotorpy",
]

ROTORPY_VEHICLES = {
    "crazyflie": "rotorpy.vehicles.crazyflie_params",
    "hummingbird": "rotorpy.vehicles.hummingbird_params",
    "px4_sihsim_quadx": "rotorpy.vehicles.px4_sihsim_quadx_params",
}
"""Vehicle name -> RotorPy parameter module (each defines ``quad_params``)."""

ROTORPY_INTEGRATORS = ("rk45", "rk23", "rk4")
"""How :class:`RotorPyPlant` integrates RotorPy's dynamics over one plant step (the physics,
RotorPy's ``Multirotor`` derivative and body wrench, is RotorPy's in all three):

* ``"rk45"``: RotorPy's default, scipy ``solve_ivp`` RK45 (adaptive, rtol 1e-3; about 7-8
  derivative evaluations a 5 ms step);
* ``"rk23"``: RotorPy's public ``integrator_kwargs``: ``solve_ivp`` RK23 started at
  ``first_step = dt`` (adaptive, about 4 evaluations a step);
* ``"rk4"``: one classical fixed-step RK4 step of RotorPy's derivative function a plant step (4
  evaluations, no ``solve_ivp``). It calls ``Multirotor._s_dot_fn`` and ``_pack_state``, which
  are RotorPy's private API: if they are absent or changed the plant warns and falls back to
  ``"rk45"`` (:attr:`RotorPyPlant.integrator` says which one runs).

Measured (5 ms steps, hummingbird in 2 m/s gusty wind; CPU under load, ratios in one
process): the plant's CPU a step is x0.38-0.40 of ``"rk45"`` with ``"rk4"`` and x0.53-0.56
with ``"rk23"``; over 5 s of open-loop flight the position is 2.3e-5 m (``"rk4"``) and
1.2e-4 m (``"rk23"``) from a tight-tolerance reference (``"rk45"``: 2.6e-6 m); in landing
missions ``"rk4"`` and ``"rk45"`` end alike (touchdown error within 6e-5 m, contact speed
within 4e-4 m/s). ``"rk4"`` is the default of the ``landing_outdoor`` study; the adapter's
default stays ``"rk45"`` (RotorPy's own)."""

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
    "integrator": "rk45",  # one of ROTORPY_INTEGRATORS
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
            f"the RotorPy plant needs RotorPy: pip install \"hmas[interop]\" (or pip install "
            f"rotorpy); import failed: {err}") from err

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
    check_integrator(c["integrator"])
    return c


def check_integrator(name: Any) -> str:
    """``name`` if it is one of :data:`ROTORPY_INTEGRATORS`, else
    :class:`~hmas.errors.InvalidConfigError`."""
    if not isinstance(name, str) or name not in ROTORPY_INTEGRATORS:
        raise InvalidConfigError(f"RotorPy integrator {name!r} unknown; accepted: "
                                 f"{', '.join(ROTORPY_INTEGRATORS)}")
    return name


def _private_rk4_available(quad: Any) -> str | None:
    """None if RotorPy's private derivative API the ``rk4`` integrator calls is there (checked
    on one evaluation), else why not."""
    fn = getattr(quad, "_s_dot_fn", None)
    pack = getattr(type(quad), "_pack_state", None)
    if not callable(fn) or not callable(pack):
        return "Multirotor._s_dot_fn / _pack_state are absent"
    try:
        if list(inspect.signature(fn).parameters) != ["t", "s", "cmd_rotor_speeds"]:
            return f"Multirotor._s_dot_fn{inspect.signature(fn)} is not (t, s, cmd_rotor_speeds)"
        s = pack({"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
                  "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": np.zeros(4)})
        d = np.asarray(fn(0.0, s, np.zeros(4)), dtype=float)
    except Exception as err:  # any failure of a private API means: do not use it
        return f"Multirotor._s_dot_fn failed on a test state: {err!r}"
    if d.shape != s.shape or s.shape != (20,):
        return f"Multirotor state layout changed (state {s.shape}, derivative {d.shape})"
    return None


class RotorPyPlant:
    """A RotorPy ``Multirotor`` as an engine plant (:mod:`hmas.sim.engine`) that takes the
    landing command: ``step(x, command, t)`` with ``x`` this library's 13-state ``[p, v, q
    (w, x, y, z), ω]`` and ``command`` a :class:`~hmas.control.landing.LandingCommand`
    (collective thrust [N], body rates [rad/s] -> ``cmd_ctbr``).

    The adapter only converts: the state is the engine's (the one ground-contact rule,
    :class:`hmas.sim.contact.GroundContact`, acts on it; RotorPy's own ground is off); the
    first-order motor speeds are RotorPy's and carried over between steps.

    Parameters
    ----------
    quad_params : dict
        RotorPy vehicle parameters (:func:`rotorpy_params`, ``k_w`` already set).
    aero : bool
        RotorPy's aerodynamics (drag, rotor drag, induced inflow, translational lift).
    dt : float
        Step [s].
    wind : object, optional
        A wind profile with ``update(t, position) -> (3,)`` [m/s] (RotorPy's
        ``rotorpy.wind`` profiles, or :class:`hmas.models.quadrotor.ConstantWind` /
        :class:`hmas.models.quadrotor.GustWind`); None: still air. RotorPy's aerodynamics
        act on the airspeed ``v - wind`` (so ``aero=False`` ignores the wind). Some of
        RotorPy's profiles (its Dryden gusts) draw from numpy's global RNG: a seed of hmas
        does not fix them, only ``np.random.seed`` does; hmas's own winds take a seed.
    integrator : str
        One of :data:`ROTORPY_INTEGRATORS` (default ``"rk45"``, RotorPy's own; the measured
        cost and accuracy of each are there: ``"rk4"`` about 40 % of the CPU of ``"rk45"`` a
        plant step, about 0.6 of a whole mission, which also runs the controller). RotorPy's
        private derivative function is used only after a check, else it falls back to
        ``"rk45"`` with a :class:`RuntimeWarning`.
    motor_noise_rng : numpy.random.Generator, optional
        RotorPy adds motor-speed noise (``motor_noise_std`` [rad/s] a step) from numpy's
        *global* RNG. The adapter turns that off on its ``Multirotor`` and draws the same noise
        from this generator instead, so a seed fixes the mission; a vehicle with
        ``motor_noise_std != 0`` and no generator raises
        :class:`~hmas.errors.InvalidConfigError`. The vehicles of :data:`ROTORPY_VEHICLES`
        have no motor noise (nothing is drawn then). RotorPy's own step (``"rk45"``,
        ``"rk23"``) still draws its zero noise from the global RNG; the plant restores the
        global RNG's state after it, so no integrator moves the caller's ``np.random`` stream.

    Attributes
    ----------
    integrator : str
        The integrator that runs (``"rk45"`` after a fallback).
    """

    name = "rotorpy"

    def __init__(self, quad_params: dict, aero: bool = True, dt: float = 0.005,
                 wind: Any = None, integrator: str = "rk45",
                 motor_noise_rng: np.random.Generator | None = None) -> None:
        from rotorpy.vehicles.multirotor import Multirotor

        if not (math.isfinite(dt) and dt > 0):
            raise InvalidConfigError(f"RotorPy step dt must be a finite time > 0 [s], got {dt}")
        if wind is not None and not callable(getattr(wind, "update", None)):
            raise InvalidConfigError("wind must have update(t, position) -> (3,) [m/s]")
        check_integrator(integrator)
        if motor_noise_rng is not None and not isinstance(motor_noise_rng,
                                                          np.random.Generator):
            raise InvalidConfigError("motor_noise_rng must be a numpy.random.Generator or None")
        self.dt = float(dt)
        self.wind = wind
        self.rotor_speeds = np.zeros(4)
        state = {"x": np.zeros(3), "v": np.zeros(3), "q": np.array([0.0, 0.0, 0.0, 1.0]),
                 "w": np.zeros(3), "wind": np.zeros(3), "rotor_speeds": self.rotor_speeds}
        kwargs = {"method": "RK23", "first_step": self.dt} if integrator == "rk23" else None
        self.quad = Multirotor(quad_params, initial_state=state, control_abstraction="cmd_ctbr",
                               aero=bool(aero), enable_ground=False, integrator_kwargs=kwargs)
        # the vehicle's parameter, not RotorPy's attribute name (a rename would read 0 here)
        self.motor_noise_std = abs(float(quad_params.get("motor_noise_std", 0.0)))
        if self.motor_noise_std > 0 and motor_noise_rng is None:
            raise InvalidConfigError(
                f"this RotorPy vehicle has motor_noise_std = {self.motor_noise_std} rad/s, "
                "which RotorPy draws from numpy's global RNG; pass motor_noise_rng (a "
                "numpy.random.Generator) so a seed fixes the mission")
        self.quad.motor_noise = 0.0  # this instance only; the noise is drawn here instead
        self.motor_noise_rng = motor_noise_rng
        self.integrator = integrator
        if integrator == "rk4":
            why = _private_rk4_available(self.quad)
            if why is not None:
                warnings.warn(f"RotorPy integrator 'rk4' unavailable ({why}); falling back to "
                              "RotorPy's own solve_ivp RK45", RuntimeWarning, stacklevel=2)
                self.integrator = "rk45"

    def _rk4(self, state: dict, control: dict) -> dict:
        """One classical RK4 step of RotorPy's derivative with the rotor command held (the
        rest is what ``Multirotor.step`` does around its ``solve_ivp``: the command clipped
        to the rotor limits, the quaternion renormalised, the rotor speeds clipped)."""
        q = self.quad
        cmd = np.clip(q.get_cmd_motor_speeds(state, control), q.rotor_speed_min,
                      q.rotor_speed_max)
        # RotorPy's derivative is autonomous (its t argument is unused), so the library's
        # one RK4 step takes it with the rotor command as the held input
        s = rk4_step(lambda s_, cmd_, _: q._s_dot_fn(0.0, s_, cmd_),
                     type(q)._pack_state(state), cmd, None, self.dt)
        return {"x": s[0:3], "v": s[3:6], "q": s[6:10] / np.linalg.norm(s[6:10]),
                "w": s[10:13], "rotor_speeds": np.clip(s[16:], q.rotor_speed_min,
                                                       q.rotor_speed_max)}

    def step(self, x: np.ndarray, u: Any, t: float) -> np.ndarray:
        """The state (13,) one RotorPy step after ``x`` with the command ``u`` held."""
        w = np.zeros(3) if self.wind is None else np.asarray(self.wind.update(t, x[0:3]), float)
        state = {"x": x[0:3].copy(), "v": x[3:6].copy(), "q": quat_to_xyzw(x[6:10]),
                 "w": x[10:13].copy(), "wind": w, "rotor_speeds": self.rotor_speeds}
        control = {"cmd_thrust": float(u.thrust_n),
                   "cmd_w": np.asarray(u.body_rates, dtype=float)}
        if self.integrator == "rk4":
            s = self._rk4(state, control)
        else:
            # RotorPy's step adds np.random.normal(scale=motor_noise) to the rotor speeds, from
            # numpy's global RNG: zeros here (its motor_noise is 0 on this instance), but the
            # draw still advances the caller's global stream; put the stream back (~10 us
            # against the ~1 ms of the step's solve_ivp)
            rng_state = np.random.get_state()  # noqa: NPY002 - saved to leave it untouched
            try:
                s = self.quad.step(state, control, self.dt)
            finally:
                np.random.set_state(rng_state)  # noqa: NPY002
        r = np.asarray(s["rotor_speeds"], dtype=float)
        if self.motor_noise_std > 0:
            r = np.clip(r + self.motor_noise_rng.normal(scale=self.motor_noise_std, size=r.shape),
                        self.quad.rotor_speed_min, self.quad.rotor_speed_max)
        self.rotor_speeds = r
        return np.concatenate([s["x"], s["v"], quat_from_xyzw(s["q"]), s["w"]])


def rotorpy_plant(vehicle: str = "px4_sihsim_quadx", k_w: float | None = 25.0,
                  aero: bool = True, dt: float = 0.005, wind: Any = None,
                  integrator: str = "rk45"):
    """``(plant, params)``: a :class:`RotorPyPlant` of the RotorPy ``vehicle`` (body-rate gain
    ``k_w`` [1/s] on a copy of RotorPy's parameters; None keeps RotorPy's; ``wind`` a profile
    and ``integrator`` one of :data:`ROTORPY_INTEGRATORS`, see :class:`RotorPyPlant`) and this
    library's
    :class:`~hmas.models.quadrotor.QuadrotorParams` of the same vehicle (for the controller).
    Fly it with ``LandingMission(..., vehicle=params).run(seed, plant=plant)``.

    Vehicles with real rotor drag (RotorPy's ``k_d``; ``px4_sihsim_quadx`` has none):
    ``crazyflie`` (30 g, ``k_d`` 1.0e-6 kg/rad) and ``hummingbird`` (0.5 kg, 1.19e-4)."""
    qp = rotorpy_params(vehicle)
    if k_w is not None:
        if not (math.isfinite(k_w) and k_w > 0):
            raise InvalidConfigError(f"rotorpy k_w must be > 0 [1/s] or None, got {k_w}")
        qp["k_w"] = float(k_w)
    plant = RotorPyPlant(qp, aero=aero, dt=dt, wind=wind, integrator=integrator)
    plant.k_w = float(qp.get("k_w", 1.0))
    return plant, quadrotor_params_from_rotorpy(qp, vehicle)


def rotorpy_metrics(result, plant: RotorPyPlant, vehicle: str, aero: bool) -> dict:
    """The RotorPy-specific entries added to a landing result's metrics."""
    td = result.sim.signals.get("touchdown")
    v_t = None
    if td is not None and result.platform is not None:
        v_t = float(np.linalg.norm(result.platform.state(td["t"])[1]))
    return {"rotorpy_vehicle": vehicle, "rotorpy_k_w": plant.k_w, "aero": bool(aero),
            "vehicle": vehicle, "mass_kg": float(plant.quad.mass),
            "target_speed_at_touchdown_mps": v_t}


def run_landing_mission_rotorpy(config: dict, seed: int) -> dict:
    """One landing mission on a RotorPy plant; JSON-serialisable metrics.

    The closed loop is :class:`hmas.sim.systems.landing.LandingMission` (the engine's, the one
    ground-contact rule and stop delay) with :class:`RotorPyPlant` as its plant.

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
        The metrics of :meth:`hmas.sim.systems.landing.LandingMission.run`, plus
        ``rotorpy_vehicle``, ``rotorpy_k_w``, ``rotorpy_integrator``, ``aero``, ``mass_kg``,
        ``target_speed_at_touchdown_mps``, ``config`` and, with ``keep_trace``, ``trace``.
    """
    from hmas.control.landing import LandingControllerConfig, LandingWeights
    from hmas.control.landing.supervisor import SupervisorConfig
    from hmas.models.quadrotor import AttitudeEstimateParams
    from hmas.models.target import make_path
    from hmas.sensing.landing_sensors import AltitudeSensorParams, BearingSensorParams
    from hmas.sim.systems.landing import LandingMission

    c = _validate(dict(config))
    if c["weights"] not in ("simulation", "experiment"):
        raise InvalidConfigError("weights must be 'simulation' or 'experiment' (Table 5.2)")
    plant, veh = rotorpy_plant(c["rotorpy_vehicle"], c["rotorpy_k_w"], c["aero"],
                               c["plant_dt"], integrator=c["integrator"])
    ccfg = LandingControllerConfig(
        weights=getattr(LandingWeights, c["weights"])(),
        supervisor=SupervisorConfig(tracking_duration=c["tracking_duration"]))
    kw = {} if c["path"] == "still" else dict(speed=c["target_speed"], ramp_s=c["target_ramp_s"])
    mission = LandingMission(
        vehicle=veh, controller=ccfg, path=make_path(c["path"], **kw, **dict(c["path_args"])),
        target_delay=c["target_delay"], start=tuple(c["start"]),
        bearing=BearingSensorParams(rate_hz=1.0 / ccfg.Ts,
                                    sigma=math.radians(c["bearing_sigma_deg"])),
        altitude=AltitudeSensorParams(rate_hz=1.0 / ccfg.Ts, sigma=c["altitude_sigma"]),
        attitude=AttitudeEstimateParams(sigma=math.radians(c["attitude_sigma_deg"])),
        plant_dt=min(c["plant_dt"], ccfg.Ts), t_max=c["t_max"], backend=c["backend"])
    res = mission.run(seed, plant=plant)
    out = dict(res.metrics)
    out.update(rotorpy_metrics(res, plant, c["rotorpy_vehicle"], c["aero"]))
    out["rotorpy_integrator"] = plant.integrator
    out["config"] = {k: (list(v) if isinstance(v, tuple) else v) for k, v in c.items()}
    if c["keep_trace"]:
        out["trace"] = res.trace()
    return out
