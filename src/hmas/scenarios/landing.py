"""Experiment "landing" (thesis chapter 5, §5.4): bearing-and-altitude landing on a moving
platform, the decoder noise study of Fig. 5.3, and the lab effect of §5.4.5.

Parts (``results.json`` keys):

* ``simulation``: the §5.4 mission in simulation, IRIS-like vehicle, Table 5.2 simulation
  weights, target on a rounded rectangle with straight segments above 1 m/s (§5.4.4);
* ``experiment``: QAV250-like vehicle, experiment weights, a propeller-constant mismatch
  (rotors produce ``1/thrust_mismatch`` of the thrust the autopilot's allocation assumes, the
  lab effect of §5.4.5: thrust about 10 % above nominal, hover below 2 m), no integral action;
* ``experiment_integral``: the same with the integral action on altitude (thesis future work);
* ``decoder_study``: Fig. 5.3, UAV at (2.5 k, 0, 5) m, k = 0..8, σ_b = 5°, N samples each.

Plant of the ``simulation`` mission (config key ``plant``): ``"hmas"`` (default) is this
library's model below; ``"rotorpy"`` flies the same mission (path, start, sensors, weights,
tracking time) on a RotorPy multirotor with its aerodynamic drag
(:func:`hmas.interop.rotorpy_adapter.run_landing_mission_rotorpy`, vehicle ``rotorpy_vehicle``,
body-rate gain ``rotorpy_k_w``, step ``rotorpy_dt``; needs ``pip install "hmas[interop]"``).
The two ``experiment`` missions always use this library's plant (the k mismatch is a property
of that model). Every mission entry of ``results.json`` records its ``plant``.

The closed loop (:func:`run_mission`) is: plant (5.3) with the mixer (5.4) and rotor limits
integrated by RK4 at ``plant_dt``; PX4-like rate PID and noisy attitude estimate at the plant
rate; bearing and altitude sensors at 1/Ts; :class:`~hmas.control.landing.LandingController`
every Ts = 30 ms. Ground contact: the vehicle cannot go below ``z = 0`` (the platform is a
point on the ground, as in (5.5)).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hmas.campaign import run_campaign
from hmas.control.landing import LandingController, LandingControllerConfig, LandingWeights
from hmas.control.landing.metrics import mission_metrics
from hmas.control.landing.supervisor import PHASES, SupervisorConfig
from hmas.errors import BackendUnavailableError, InvalidConfigError
from hmas.estimation.landing import try_decode
from hmas.geometry import isotropic_cov, perturb_bearings
from hmas.models.quadrotor import (
    AttitudeEstimateParams,
    AttitudeEstimator,
    G,
    QuadrotorParams,
    RateController,
    RateControllerParams,
    allocate,
    iris,
    qav250,
    quadrotor_step,
)
from hmas.models.target import TargetPath, make_path
from hmas.report import Row, Section
from hmas.scenarios.registry import Experiment, register
from hmas.sensing.landing_sensors import (
    AltitudeSensor,
    AltitudeSensorParams,
    BearingSensor,
    BearingSensorParams,
    sensor_generators,
)

__all__ = ["MissionSetup", "run_mission", "decoder_case", "decoder_study", "mission_setup",
           "mission_run", "check_config", "rotorpy_mission_config", "require_rotorpy",
           "DEFAULTS", "QUICK", "MISSIONS", "PLANTS", "THESIS"]

DEG = np.pi / 180.0


@dataclass(frozen=True)
class MissionSetup:
    """Everything one closed-loop mission needs.

    Attributes
    ----------
    vehicle : QuadrotorParams
        The vehicle the controller and the autopilot's allocation assume.
    plant : QuadrotorParams
        The true vehicle (differs from ``vehicle`` under a parameter mismatch).
    controller : LandingControllerConfig
    path : TargetPath
        Target path; it starts moving ``target_delay`` seconds after tracking starts.
    target_delay : float
        [s].
    start : tuple
        UAV start position on the ground (x, y) [m].
    bearing, altitude : sensor parameters
    attitude : AttitudeEstimateParams
    rate : RateControllerParams
    plant_dt : float
        Plant / low-level step [s].
    t_max : float
        Simulation limit [s].
    backend : str
        NMPC backend.
    """

    vehicle: QuadrotorParams
    plant: QuadrotorParams
    controller: LandingControllerConfig
    path: TargetPath
    target_delay: float = 2.0
    start: tuple = (-3.0, -2.0)
    bearing: BearingSensorParams = field(default_factory=BearingSensorParams)
    altitude: AltitudeSensorParams = field(default_factory=AltitudeSensorParams)
    attitude: AttitudeEstimateParams = field(default_factory=AttitudeEstimateParams)
    rate: RateControllerParams = field(default_factory=RateControllerParams)
    plant_dt: float = 0.002
    t_max: float = 80.0
    backend: str = "auto"


def run_mission(setup: MissionSetup, seed: int, keep_trace: bool = True) -> dict:
    """Simulate one landing mission; returns metrics (and a control-rate trace).

    Metrics: ``landed`` (touchdown while landing), ``t_track``, ``t_land_cmd``, ``t_landed``
    (the supervisor's transition times [s]; None if not reached), ``t_touchdown`` (ground
    contact), ``max_xy_error_tracking_m`` (largest true horizontal relative error from the
    convergence of tracking to touchdown), ``max_xy_error_tracking_after_start_m`` (same but
    from the tracking start), ``touchdown_error_m`` (horizontal UAV-target distance at
    contact), ``hover_altitude_m`` (median true relative altitude over the converged
    tracking phase), ``thrust_over_nominal`` (median commanded f_z there over ``m g``),
    ``solve_ms_median``, ``solve_ms_p99``, ``fallbacks``, ``dropouts`` (bearing samples lost),
    ``hover_safe_steps``, ``transitions``, ``contact_vz_mps`` (vertical speed at ground
    contact, after the motor cut when the cut comes first), ``descent_vz_at_cut_mps``
    (vertical speed when the supervisor declared touchdown and cut the motors).
    """
    r_b, r_a, r_q = sensor_generators(seed)
    veh, plant = setup.vehicle, setup.plant
    ctrl = LandingController(setup.controller, veh, backend=setup.backend)
    ctrl.reset(0.0)
    bs = BearingSensor(setup.bearing, r_b)
    als = AltitudeSensor(setup.altitude, r_a)
    att = AttitudeEstimator(setup.attitude, r_q)
    rc = RateController(setup.rate, veh)
    Finv = veh.mixer_inv  # the autopilot allocates with the vehicle it assumes
    path = setup.path.with_start(1e9)
    x = np.zeros(13)
    x[0:2] = setup.start
    x[6] = 1.0
    dt = setup.plant_dt
    Ts = setup.controller.Ts
    n_sub = max(1, int(round(Ts / dt)))
    steps = int(setup.t_max / dt)
    cmd = None
    airborne = False
    touchdown = None
    tr = {k: [] for k in ("t", "p", "p_t", "p_r_hat", "f_z", "w_d", "w", "phase", "solve_ms")}
    started_target = False
    t_stop = None
    vz_cut = None
    for k in range(steps):
        t = k * dt
        p_t, v_t, _ = path.state(t)
        if k % n_sub == 0:
            q_hat = att.attitude(x[6:10])
            b = bs.measure(t, x[0:3], x[6:10], p_t) if np.linalg.norm(x[0:3] - p_t) > 1e-6 \
                else None
            z = als.measure(t, x[0:3])
            cmd = ctrl.step(t, b, z, q_hat)
            if not started_target and ctrl.supervisor.phase == "tracking":
                path = setup.path.with_start(t + setup.target_delay)
                started_target = True
            tr["t"].append(t)
            tr["p"].append(x[0:3].tolist())
            tr["p_t"].append(p_t.tolist())
            tr["p_r_hat"].append(cmd.info.get("p_r", np.zeros(3)).tolist())
            tr["f_z"].append(cmd.thrust_n)
            tr["w_d"].append(cmd.body_rates.tolist())
            tr["w"].append(x[10:13].tolist())
            tr["phase"].append(PHASES.index(cmd.phase))
            tr["solve_ms"].append(cmd.info.get("solve_ms", 0.0))
            if cmd.phase == "landed" and t_stop is None:
                t_stop = t + 0.5
                vz_cut = float(x[5])
        if t_stop is not None and t >= t_stop:
            break
        if cmd.thrust_n <= 0.0:
            w2 = np.zeros(4)
            rc.reset()
        else:
            tau = rc.torque(cmd.body_rates, att.rate(x[10:13]), dt)
            w2 = allocate(cmd.thrust_n, tau, Finv, veh)
        x = quadrotor_step(x, w2, plant, dt)  # the true vehicle (RK4, (5.3)-(5.4))
        if x[2] > 0.3:
            airborne = True
        if x[2] <= 0.0:
            p_t_now, _, _ = path.state(t + dt)
            if airborne and touchdown is None:
                touchdown = {"t": t + dt, "xy_error": float(np.linalg.norm(x[0:2] - p_t_now[:2])),
                             "vz": float(x[5]), "phase": ctrl.supervisor.phase,
                             "offset": x[0:2] - p_t_now[:2]}
            x[2] = 0.0
            if x[5] <= 0:
                x[3:6] = 0.0
                x[10:13] = 0.0
                qw, qz = x[6], x[9]
                n = np.hypot(qw, qz)
                x[6:10] = [qw / n, 0.0, 0.0, qz / n] if n > 1e-9 else [1.0, 0, 0, 0]
            if touchdown is not None:
                # sitting on the platform: carried along with it
                x[0:2] = p_t_now[:2] + touchdown["offset"]
    sup = ctrl.supervisor
    out = mission_metrics(
        tr["t"], tr["p"], tr["p_t"], tr["f_z"], tr["solve_ms"],
        [PHASES[i] for i in tr["phase"]], sup.transitions, sup.t_converged, touchdown,
        veh.mass * G)
    out.update({
        "descent_vz_at_cut_mps": vz_cut,
        "fallbacks": int(ctrl.counters["fallbacks"]),
        "dropouts": int(bs.n_lost),
        "hover_safe_steps": int(ctrl.counters["hover_safe_steps"]),
        "invalid_bearing": int(ctrl.counters["invalid_bearing"]),
        "backend": ctrl.backend,
        "plant": "hmas",
        "vehicle": veh.name,
        "target_max_speed_mps": float(setup.path.speed),
        "seed": int(seed),
    })
    if keep_trace:
        stride = 2
        out["trace"] = {k: v[::stride] for k, v in tr.items()}
    return out


# ---------------------------------------------------------------------- decoder study
def decoder_case(p_x: float, p_z: float, sigma: float, n: int,
                 rng: np.random.Generator) -> dict:
    """Fig. 5.3: decode ``p'_t = p - p'_r`` from ``n`` noisy bearings (exp-map, σ [rad]) of a
    target at the origin seen from ``p = (p_x, 0, p_z)``, altitude and attitude exact.

    Returns spread (``std_x``, ``std_y`` [m], ``spread_m = sqrt(trace cov)``), the mean,
    normality measures of the x component (skewness, excess kurtosis, D'Agostino-Pearson
    K² and its p-value), the number of flagged invalid samples, and up to 1000 decoded points.
    """
    from scipy import stats

    p = np.array([p_x, 0.0, p_z])
    b0 = -p / np.linalg.norm(p)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    bs = perturb_bearings(np.tile(b0, (n, 1)), isotropic_cov(sigma), rng, model="exp")
    pts, invalid = [], 0
    for b in bs:
        d = try_decode(b, p_z, q)
        if d.valid:
            pts.append(p - d.p_r)
        else:
            invalid += 1
    P = np.asarray(pts)
    C = np.cov(P[:, :2].T)
    k2, pval = stats.normaltest(P[:, 0])
    k2y, pvaly = stats.normaltest(P[:, 1])
    return {
        "p_x": float(p_x), "p_z": float(p_z), "n": int(n), "n_invalid": int(invalid),
        "mean_x": float(P[:, 0].mean()), "mean_y": float(P[:, 1].mean()),
        "median_x": float(np.median(P[:, 0])),
        "std_x": float(P[:, 0].std(ddof=1)), "std_y": float(P[:, 1].std(ddof=1)),
        "iqr_x": float(np.subtract(*np.percentile(P[:, 0], [75, 25]))),
        "spread_m": float(np.sqrt(np.trace(C))),
        "skew_x": float(stats.skew(P[:, 0])), "kurtosis_x": float(stats.kurtosis(P[:, 0])),
        "normality_k2": float(k2), "normality_p": float(pval),
        "normality_k2_y": float(k2y), "normality_p_y": float(pvaly),
        "points": P[:1000, :2].round(4).tolist(),
    }


def decoder_study(cases: int, n: int, sigma_deg: float, seed: int,
                  altitude: float = 5.0) -> list[dict]:
    """All Fig. 5.3 cases ``k = 0..cases-1``: UAV at ``(2.5 k, 0, altitude)`` m (seeds from
    ``seed`` per case)."""
    out = []
    for k in range(cases):
        rng = np.random.default_rng([seed, k])
        out.append(decoder_case(2.5 * k, float(altitude), sigma_deg * DEG, n, rng))
    return out


# ---------------------------------------------------------------------- configuration
# Thesis values: Table 5.1/5.2 (inside LandingControllerConfig / LandingWeights), 2 m tracking
# altitude, 5 s trapezoid, target speed above 1 m/s in simulation, 10 % thrust mismatch, the
# Fig. 5.3 study (9 cases, 1000 samples, 5°, 5 m). Not printed, chosen here and stated: start
# points, path sizes (sim corner radius 2 m -> 0.72 m/s² in the corners, plus the 0.6 m/s²
# start ramp), the lab target speed (0.3 m/s, turtlebot-like), sensor noise levels (sim 0.5°,
# 1 cm; lab (MOCAP-mimicked) 0.2°, 5 mm), attitude-estimate noise 0.2°, tracking_duration
# (26.7 s = 44.19 - 17.46, the thesis's time in tracking, a mission setting).
# bearing_dropout_prob: probability of losing each bearing sample; camera_fov_half_angle_deg:
# 0 = unlimited field of view; attitude_bias_deg: constant body-frame attitude-estimate bias
# (a rotation vector, degrees; it biases the decoder (5.8) by about p_z times the tilt bias).
# plant: "hmas" or "rotorpy" for the simulation mission; rotorpy_vehicle: a RotorPy vehicle
# (px4_sihsim_quadx: RotorPy's PX4-SIH quad, 1 kg, 20 N of thrust = the Table 5.2 simulation
# bound, the closest to the thesis's PX4/Gazebo IRIS; or hummingbird, 0.5 kg); rotorpy_k_w:
# RotorPy's cmd_ctbr body-rate gain [1/s] (see hmas.interop.rotorpy_adapter); rotorpy_aero:
# RotorPy's drag on/off; rotorpy_dt: RotorPy step [s].
DEFAULTS = {
    "plant_dt": 0.002,
    "backend": "auto",
    "tracking_duration": 26.7,
    "target_delay": 2.0,
    "attitude_sigma_deg": 0.2,
    "attitude_bias_deg": [0.0, 0.0, 0.0],
    "sim_start": [-3.0, -2.0],
    "sim_speed": 1.2,
    "sim_rect_x": 10.0,
    "sim_rect_y": 5.0,
    "sim_corner_radius": 2.0,
    "sim_bearing_sigma_deg": 0.5,
    "sim_altitude_sigma": 0.01,
    "exp_start": [-1.5, -1.0],
    "exp_speed": 0.3,
    "exp_rect_x": 2.0,
    "exp_rect_y": 1.0,
    "exp_corner_radius": 0.5,
    "exp_bearing_sigma_deg": 0.2,
    "exp_altitude_sigma": 0.005,
    "thrust_mismatch": 1.10,
    "bearing_dropout_prob": 0.0,
    "camera_fov_half_angle_deg": 0.0,
    "k_integral": 0.15,
    "plant": "hmas",
    "rotorpy_vehicle": "px4_sihsim_quadx",
    "rotorpy_k_w": 25.0,
    "rotorpy_aero": True,
    "rotorpy_dt": 0.005,
    "decoder_cases": 9,
    "decoder_samples": 1000,
    "decoder_sigma_deg": 5.0,
    "decoder_altitude": 5.0,
}
QUICK = {"tracking_duration": 12.0}
MISSIONS = ("simulation", "experiment", "experiment_integral")
PLANTS = ("hmas", "rotorpy")


def _check_plant(c: dict) -> str:
    plant = c["plant"]
    if plant not in PLANTS:
        raise InvalidConfigError(f"[landing] plant {plant!r} unknown; accepted: "
                                 f"{', '.join(PLANTS)}")
    return plant


_POSITIVE = ("plant_dt", "tracking_duration", "sim_speed", "sim_rect_x", "sim_rect_y",
             "sim_corner_radius", "exp_speed", "exp_rect_x", "exp_rect_y", "exp_corner_radius",
             "thrust_mismatch", "rotorpy_k_w", "rotorpy_dt", "decoder_sigma_deg",
             "decoder_altitude")
_NON_NEGATIVE = ("target_delay", "attitude_sigma_deg", "sim_bearing_sigma_deg",
                 "sim_altitude_sigma", "exp_bearing_sigma_deg", "exp_altitude_sigma",
                 "k_integral")
_LENGTHS = {"sim_start": 2, "exp_start": 2, "attitude_bias_deg": 3}


def check_config(config: dict) -> None:
    """Value checks of a landing configuration (types are checked by the registry).

    Raises
    ------
    InvalidConfigError
        Naming the key, the value and what is accepted.
    """
    c = {**DEFAULTS, **config}

    def bad(key: str, accepted: str) -> InvalidConfigError:
        return InvalidConfigError(f"[landing].{key} = {c[key]!r}; accepted: {accepted}")

    for k in _POSITIVE:
        if not float(c[k]) > 0.0:
            raise bad(k, "a number > 0")
    for k in _NON_NEGATIVE:
        if not float(c[k]) >= 0.0:
            raise bad(k, "a number >= 0")
    for k, n in _LENGTHS.items():
        if len(c[k]) != n:
            raise bad(k, f"a list of {n} numbers")
    if float(c["plant_dt"]) > LandingControllerConfig().Ts:
        raise bad("plant_dt", f"a step (0, {LandingControllerConfig().Ts:g}] s (at most the "
                  "controller period Ts)")
    if not 0.0 <= float(c["bearing_dropout_prob"]) < 1.0:
        raise bad("bearing_dropout_prob", "a probability in [0, 1)")
    if not 0.0 <= float(c["camera_fov_half_angle_deg"]) < 180.0:
        raise bad("camera_fov_half_angle_deg", "[0, 180) degrees (0 = unlimited)")
    if int(c["decoder_cases"]) < 1:
        raise bad("decoder_cases", "an integer >= 1")
    if int(c["decoder_samples"]) < 20:
        raise bad("decoder_samples", "an integer >= 20 (the normality test needs samples)")
    _check_plant(c)


def rotorpy_mission_config(config: dict) -> dict:
    """The configuration of :func:`~hmas.interop.rotorpy_adapter.run_landing_mission_rotorpy`
    for the ``simulation`` mission of an experiment config (same path, start, sensors, weights,
    tracking time and delays as :func:`mission_setup`)."""
    c = {**DEFAULTS, **config}
    unsupported = [k for k, off in (("bearing_dropout_prob", 0.0),
                                    ("camera_fov_half_angle_deg", 0.0)) if c[k] != off]
    if any(float(v) != 0.0 for v in c["attitude_bias_deg"]):
        unsupported.append("attitude_bias_deg")
    if unsupported:
        raise InvalidConfigError(
            f"[landing] {', '.join(unsupported)} not supported with plant = 'rotorpy' (the "
            "RotorPy adapter has no dropouts, field of view or attitude bias); set them to 0")
    return {
        "rotorpy_vehicle": str(c["rotorpy_vehicle"]), "rotorpy_k_w": float(c["rotorpy_k_w"]),
        "aero": bool(c["rotorpy_aero"]), "path": "rounded_rectangle",
        "target_speed": float(c["sim_speed"]), "target_ramp_s": 2.0,
        "path_args": {"length_x": float(c["sim_rect_x"]), "length_y": float(c["sim_rect_y"]),
                      "corner_radius": float(c["sim_corner_radius"])},
        "target_delay": float(c["target_delay"]), "start": tuple(c["sim_start"]),
        "tracking_duration": float(c["tracking_duration"]), "weights": "simulation",
        "bearing_sigma_deg": float(c["sim_bearing_sigma_deg"]),
        "altitude_sigma": float(c["sim_altitude_sigma"]),
        "attitude_sigma_deg": float(c["attitude_sigma_deg"]),
        "plant_dt": float(c["rotorpy_dt"]), "t_max": float(c["tracking_duration"]) + 45.0,
        "backend": str(c["backend"]), "keep_trace": True,
    }


def require_rotorpy(config: dict) -> None:
    """Raise :class:`~hmas.errors.BackendUnavailableError` (with the install command) when
    RotorPy is not importable, :class:`~hmas.errors.InvalidConfigError` for an unknown
    ``rotorpy_vehicle``."""
    from hmas.interop.rotorpy_adapter import rotorpy_params

    c = {**DEFAULTS, **config}
    try:
        rotorpy_params(str(c["rotorpy_vehicle"]))
        import rotorpy.vehicles.multirotor  # noqa: F401
    except ModuleNotFoundError as err:
        raise BackendUnavailableError(
            "[landing] plant = 'rotorpy' needs RotorPy: pip install \"hmas[interop]\" (or "
            f"pip install rotorpy); import failed: {err}") from err
    except BackendUnavailableError as err:
        raise BackendUnavailableError(
            "[landing] plant = 'rotorpy' needs RotorPy: pip install \"hmas[interop]\" (or "
            "pip install rotorpy)") from err


def mission_setup(config: dict, kind: str) -> MissionSetup:
    """The :class:`MissionSetup` of one of :data:`MISSIONS` from an experiment config."""
    c = {**DEFAULTS, **config}
    sup = SupervisorConfig(tracking_duration=float(c["tracking_duration"]))
    att = AttitudeEstimateParams(sigma=c["attitude_sigma_deg"] * DEG,
                                 bias=np.asarray(c["attitude_bias_deg"], float) * DEG)
    if kind == "simulation":
        veh = iris()
        plant = veh
        weights = LandingWeights.simulation()
        pre = "sim_"
        integral = False
    elif kind in ("experiment", "experiment_integral"):
        veh = qav250()
        s = 1.0 / float(c["thrust_mismatch"])
        plant = veh.scaled(k_t=s, k_m=s)
        weights = LandingWeights.experiment()
        pre = "exp_"
        integral = kind == "experiment_integral"
    else:
        raise InvalidConfigError(f"unknown mission {kind!r}; accepted: {', '.join(MISSIONS)}")
    path = make_path("rounded_rectangle", speed=c[pre + "speed"], length_x=c[pre + "rect_x"],
                     length_y=c[pre + "rect_y"], corner_radius=c[pre + "corner_radius"],
                     ramp_s=2.0)
    ccfg = LandingControllerConfig(weights=weights, supervisor=sup, integral_action=integral,
                                   k_integral=float(c["k_integral"]))
    return MissionSetup(
        vehicle=veh, plant=plant, controller=ccfg, path=path,
        target_delay=float(c["target_delay"]), start=tuple(c[pre + "start"]),
        bearing=BearingSensorParams(
            rate_hz=1.0 / ccfg.Ts, sigma=c[pre + "bearing_sigma_deg"] * DEG,
            dropout_prob=float(c["bearing_dropout_prob"]),
            fov_half_angle=(c["camera_fov_half_angle_deg"] * DEG
                            if c["camera_fov_half_angle_deg"] > 0 else None)),
        altitude=AltitudeSensorParams(rate_hz=1.0 / ccfg.Ts, sigma=c[pre + "altitude_sigma"]),
        attitude=att, plant_dt=float(c["plant_dt"]), backend=str(c["backend"]),
        t_max=float(c["tracking_duration"]) + 45.0,
    )


def mission_run(config: dict, run_index: int, seed: int) -> dict:
    """Campaign function: run index 0/1/2 -> simulation / experiment / experiment_integral;
    index 3 -> the decoder study. With ``plant = "rotorpy"`` run 0 flies on RotorPy."""
    if run_index == 0 and _check_plant({**DEFAULTS, **config}) == "rotorpy":
        from hmas.interop.rotorpy_adapter import run_landing_mission_rotorpy

        return run_landing_mission_rotorpy(rotorpy_mission_config(config), seed)
    if run_index < len(MISSIONS):
        return run_mission(mission_setup(config, MISSIONS[run_index]), seed)
    return {"decoder_study": decoder_study(int(config["decoder_cases"]),
                                           int(config["decoder_samples"]),
                                           float(config["decoder_sigma_deg"]), seed,
                                           float(config.get("decoder_altitude", 5.0)))}


# ---------------------------------------------------------------------- figures
def _figures(results: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figs = []
    for kind in MISSIONS:
        r = results.get(kind) or {}
        tr = r.get("trace")
        if not tr:
            continue
        t = np.asarray(tr["t"])
        P = np.asarray(tr["p"])
        PT = np.asarray(tr["p_t"])
        PR = P - PT
        ph = np.asarray(tr["phase"])
        # Fig. 5.4: trajectories
        fig = plt.figure(figsize=(6, 5))
        ax = fig.add_subplot(projection="3d")
        ax.plot(*PT.T, "C1", label="target $p_t$")
        ax.plot(*P.T, "C0", label="UAV $p$")
        ax.scatter(*P[0], c="k", s=60)
        ax.scatter(*PT[0], c="k", s=60)
        for key in ("t_track", "t_land_cmd"):
            if r.get(key) is not None:
                i = int(np.searchsorted(t, r[key]))
                i = min(i, len(t) - 1)
                ax.scatter(*P[i], c="k", s=15)
        ax.scatter(*P[-1], marker="*", c="C0", s=80)
        ax.scatter(*PT[-1], marker="*", c="C1", s=80)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        ax.legend()
        ax.set_title(f"{kind}: trajectories (cf. Fig. 5.4)")
        f = out / f"fig5_4_{kind}.png"
        fig.savefig(f, dpi=110, bbox_inches="tight")
        plt.close(fig)
        figs.append(f)
        # Fig. 5.5: absolute and relative positions
        fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        for i, c in enumerate("rgb"):
            axs[0].plot(t, P[:, i], c, label=f"$p_{'xyz'[i]}$")
            axs[0].plot(t, PT[:, i], c + "--", lw=0.8)
            axs[1].plot(t, PR[:, i], c, label=f"$p_{{r,{'xyz'[i]}}}$")
        for key in ("t_track", "t_land_cmd", "t_landed"):
            if r.get(key) is not None:
                for a in axs:
                    a.axvline(r[key], color="k", lw=0.6, ls=":")
        axs[0].set_ylabel("absolute [m] (dashed: target)")
        axs[1].set_ylabel("relative $p - p_t$ [m]")
        axs[1].set_xlabel("t [s]")
        axs[0].legend(loc="upper left", ncol=3)
        axs[1].legend(loc="upper left", ncol=3)
        axs[0].set_title(f"{kind}: positions (cf. Fig. 5.5 / 5.8)")
        f = out / f"fig5_5_{kind}.png"
        fig.savefig(f, dpi=110, bbox_inches="tight")
        plt.close(fig)
        figs.append(f)
        # Fig. 5.6: NMPC outputs
        fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
        axs[0].plot(t, tr["f_z"], "k")
        mg = r.get("hover_thrust_n")
        if mg:
            axs[0].axhline(mg, color="k", ls="--", lw=0.8)
        axs[0].set_ylabel("$f_z$ [N]")
        W = np.asarray(tr["w_d"])
        for i, c in enumerate("rgb"):
            axs[1].plot(t, W[:, i], c, lw=0.8, label=f"$\\omega_{{d,{'xyz'[i]}}}$")
        axs[1].set_ylabel("body-rate set-points [rad/s]")
        axs[1].set_xlabel("t [s]")
        axs[1].legend(ncol=3)
        axs[0].set_title(f"{kind}: NMPC outputs (cf. Fig. 5.6 / 5.9)")
        del ph
        f = out / f"fig5_6_{kind}.png"
        fig.savefig(f, dpi=110, bbox_inches="tight")
        plt.close(fig)
        figs.append(f)
    ds = results.get("decoder_study") or []
    if ds:
        fig, axs = plt.subplots(3, 3, figsize=(10, 9))
        for a, case in zip(axs.flat, ds):
            pts = np.asarray(case["points"])
            a.scatter(pts[:, 0], pts[:, 1], s=2, alpha=0.5)
            a.plot(0, 0, "r+")
            a.set_title(f"p_x = {case['p_x']:.1f} m, K²={case['normality_k2']:.0f}", fontsize=9)
            a.set_aspect("equal", adjustable="datalim")
        fig.suptitle("Decoded target position $p'_t$ (cf. Fig. 5.3), σ_b = 5°")
        f = out / "fig5_3_decoder.png"
        fig.savefig(f, dpi=110, bbox_inches="tight")
        plt.close(fig)
        figs.append(f)
    return figs


# ---------------------------------------------------------------------- experiment
def run(ctx) -> dict:
    """Run the three missions and the decoder study through one campaign (4 runs)."""
    cfg = dict(ctx.config)
    if _check_plant({**DEFAULTS, **cfg}) == "rotorpy":
        require_rotorpy(cfg)  # a clear error before any run, not a failed campaign run
        rotorpy_mission_config(cfg)
    res = run_campaign("landing", mission_run, cfg, runs=4, seed=ctx.seed,
                       store=ctx.out / "campaign.db", options=ctx.campaign)
    results: dict = {"seed": int(ctx.seed), "config": cfg, "errors": {}}
    for i, kind in enumerate(MISSIONS):
        m = res.metrics[i]
        if m is not None:
            m = dict(m)
            if m.get("plant") == "rotorpy":
                m["hover_thrust_n"] = float(m["mass_kg"]) * G
            else:
                m["hover_thrust_n"] = mission_setup(cfg, kind).vehicle.mass * G
        results[kind] = m
    dm = res.metrics[3]
    results["decoder_study"] = dm["decoder_study"] if dm else []
    results["errors"] = {str(k): str(v) for k, v in (res.errors or {}).items()} \
        if isinstance(res.errors, dict) else [str(e) for e in (res.errors or [])]
    results["failed_runs"] = sum(m is None for m in res.metrics)
    results["figures"] = [p.name for p in _figures(results, ctx.out)]
    (ctx.out / "results.json").write_text(json.dumps(results, indent=1))
    return results


def _v(x, fmt="{:.3g}"):
    return None if x is None else (fmt.format(x) if isinstance(x, float) else x)


# Published values of §5.4.4-5.4.5 (the only numbers typed here are the thesis's).
THESIS = {
    "t_track": 17.46,  # s, §5.4.4
    "t_tracked": 20.0,  # s, "approximately", §5.4.4
    "t_landing": 44.19,  # s, §5.4.4
    "t_landed": 49.68,  # s, §5.4.4
    "sim_xy_max": 0.4,  # m, §5.4.4
    "lab_xy_max": 0.15,  # m, §5.4.5
    "lab_touchdown": 0.05,  # m, §5.4.5
    "lab_thrust": 1.10,  # -, §5.4.5 / Fig. 5.9a
    "lab_hover": 1.9,  # m, Fig. 5.8b
    "z_track": 2.0,  # m, §5.4.3
}


def _r(x, nd=3):
    return None if x is None else round(float(x), nd)


def _diff(a, b):
    return None if a is None or b is None else float(a) - float(b)


def report(results: dict, out: Path) -> Section:
    """Thesis (§5.4.4-5.4.5, Fig. 5.3) vs. this run, from stored results only.

    Every ``ours`` value is read from ``results``; the thesis values are those printed in
    §5.4.4-5.4.5 (:data:`THESIS`). Tolerances are stated per row with their reason; a row whose
    quantity depends on settings the thesis does not print says so in its note.
    """
    rows: list[Row] = []
    sim = results.get("simulation") or {}
    exp = results.get("experiment") or {}
    exi = results.get("experiment_integral") or {}
    cfg = {**DEFAULTS, **(results.get("config") or {})}
    T = THESIS
    # which plant produced each mission's numbers (results without "plant" predate the key)
    if sim.get("plant") == "rotorpy":
        S = (f"simulation [RotorPy {sim.get('rotorpy_vehicle')}, "
             f"drag {'on' if sim.get('aero') else 'off'}]")
    else:
        S = f"simulation [hmas plant, {sim.get('vehicle', 'iris')}-like]"
    E = f"experiment [hmas plant, {exp.get('vehicle', 'qav250')}-like]"
    EI = f"experiment + integral action [hmas plant, {exi.get('vehicle', 'qav250')}-like]"

    def num(quantity, thesis, ours, unit, tol, ok, note="", source=""):
        if ours is None:
            rows.append(Row(quantity, thesis, None, unit, tol, "not run",
                            (note + "; " if note else "") + "not reached in this run", source))
        else:
            rows.append(Row(quantity, thesis, _r(ours), unit, tol,
                            "reproduced" if ok(float(ours)) else "differs", note, source))

    def claim(quantity, thesis, ours, holds, note="", source=""):
        if ours is None:
            rows.append(Row(quantity, thesis, None, "", "", "not run", note or "not reached",
                            source))
        else:
            rows.append(Row(quantity, thesis, ours, "", "", "holds" if holds else "fails", note,
                            source))

    def info(quantity, thesis, ours, unit="", note="", source=""):
        rows.append(Row(quantity, thesis, ours, unit, "", "info", note, source))

    td = float(cfg["tracking_duration"])
    quick_note = (f"tracking_duration shortened to {td:g} s (--quick); "
                  if td != DEFAULTS["tracking_duration"] else "")

    # ---- mission timing (simulation): absolute times vs. the comparable durations
    dur_track = _diff(sim.get("t_land_cmd"), sim.get("t_track"))
    dur_land = sim.get("landing_duration_s")
    if dur_land is None:
        dur_land = _diff(sim.get("t_landed"), sim.get("t_land_cmd"))
    th_track, th_land = T["t_landing"] - T["t_track"], T["t_landed"] - T["t_landing"]
    side = (f"comparable durations, thesis vs ours: tracking {th_track:.2f} vs "
            f"{'–' if dur_track is None else f'{dur_track:.2f}'} s (ours a mission setting), "
            f"landing {th_land:.2f} vs {'–' if dur_land is None else f'{dur_land:.2f}'} s")
    why = (f"not comparable as such: the thesis does not print the start point nor the take-off "
           f"and approach speeds (ours: start {tuple(cfg['sim_start'])} m, take-off "
           f"{SupervisorConfig().takeoff_speed} m/s, approach {SupervisorConfig().approach_speed}"
           f" m/s); ±2 s is about 10 % of t_track, a chosen band; ")
    tol_t = "±2 s (chosen)"
    num(f"{S}: tracking start t_track", T["t_track"], sim.get("t_track"), "s", tol_t,
        lambda v: abs(v - T["t_track"]) <= 2.0, why + side, "§5.4.4")
    short = "inherits t_track's offset (start point, take-off/approach speeds not printed); "
    num(f"{S}: landing command t_landing", T["t_landing"], sim.get("t_land_cmd"), "s", tol_t,
        lambda v: abs(v - T["t_landing"]) <= 2.0,
        quick_note + "= t_track + the tracking time (a setting) once converged; " + short
        + side, "§5.4.4")
    num(f"{S}: landed t_landed", T["t_landed"], sim.get("t_landed"), "s", tol_t,
        lambda v: abs(v - T["t_landed"]) <= 2.0, short + side, "§5.4.4")
    if dur_track is not None:
        info(f"{S}: time in tracking t_landing - t_track", round(th_track, 2), _r(dur_track),
             "s", quick_note + f"a mission setting here (tracking_duration = {td:g} s, chosen "
             "as the thesis's 26.73 s), plus the wait for convergence: not a result", "§5.4.4")
    num(f"{S}: landing duration t_landed - t_landing", round(th_land, 2), dur_land, "s",
        "±0.5 s", lambda v: abs(v - th_land) <= 0.5,
        "comparable: both use a 5 s trapezoidal descent; the thesis's extra 0.49 s is its "
        "touchdown detection, which is not described (ours: relative altitude < "
        f"{SupervisorConfig().touchdown_alt * 100:g} cm), hence ±0.5 s", "§5.4.3-5.4.4")
    conv = _diff(sim.get("t_converged"), sim.get("t_track"))
    if conv is not None:
        info(f"{S}: tracking start to 'tracked' t_tracked - t_track",
             f"≈ {T['t_tracked'] - T['t_track']:.1f}", _r(conv), "s",
             "thesis: tracked 'approximately at 20 s'; ours: xy < "
             f"{SupervisorConfig().converge_xy} m and z within {SupervisorConfig().converge_z} m"
             f" held {SupervisorConfig().converge_dwell:g} s (a definition of ours)", "§5.4.4")

    # ---- tracking and altitude (simulation)
    num(f"{S}: max xy error once tracked", f"< {T['sim_xy_max']}",
        sim.get("max_xy_error_tracking_m"), "m", f"< {T['sim_xy_max']} (the thesis's bound)",
        lambda v: v < T["sim_xy_max"],
        "true horizontal relative error from our 'tracked' time to touchdown; target path: "
        f"rounded rectangle {cfg['sim_rect_x']:g} x {cfg['sim_rect_y']:g} m, corner radius "
        f"{cfg['sim_corner_radius']:g} m, {cfg['sim_speed']:g} m/s (sizes not printed, ours)",
        "§5.4.4")
    if sim.get("max_xy_error_tracking_after_start_m") is not None:
        info(f"{S}: max xy error from tracking start", "–",
             _r(sim["max_xy_error_tracking_after_start_m"]), "m",
             "includes the convergence transient, which the thesis's bound excludes", "")
    num(f"{S}: hover altitude", T["z_track"], sim.get("hover_altitude_m"), "m", "±0.03",
        lambda v: abs(v - T["z_track"]) <= 0.03,
        "median true relative altitude once tracked; thesis: 'almost zero error' with the "
        "model known; ±3 cm = 3 x our altitude-sensor σ "
        f"({cfg['sim_altitude_sigma'] * 100:g} cm)", "§5.4.4, Fig. 5.6a")
    if sim.get("thrust_over_nominal") is not None:
        info(f"{S}: thrust over nominal once tracked", "≈ 1 (Fig. 5.6a)",
             _r(sim["thrust_over_nominal"]), "", "median commanded f_z / (m g)",
             "§5.4.4, Fig. 5.6a")
    if sim.get("descent_vz_at_cut_mps") is not None:
        info(f"{S}: vertical speed at touchdown detection", "≈ 0",
             _r(sim["descent_vz_at_cut_mps"]), "m/s",
             f"then the motors are cut at {SupervisorConfig().touchdown_alt * 100:g} cm",
             "§5.4.4, Fig. 5.6a")
    claim(f"{S}: lands on the moving target", "yes",
          None if not sim else ("yes" if sim.get("landed") else "no"), bool(sim.get("landed")),
          "touchdown during the landing phase", "§5.4.4")
    if sim.get("touchdown_error_m") is not None:
        info(f"{S}: touchdown error", "–", _r(sim["touchdown_error_m"]), "m",
             "horizontal UAV-target distance at contact (not printed for the simulation)", "")

    # ---- laboratory experiment (always this library's plant, with a k mismatch)
    lab = (f"lab target speed and path not printed (ours: {cfg['exp_speed']:g} m/s, "
           f"{cfg['exp_rect_x']:g} x {cfg['exp_rect_y']:g} m rounded rectangle, turtlebot-like)")
    num(f"{E}: max xy error once tracked", f"< {T['lab_xy_max']}",
        exp.get("max_xy_error_tracking_m"), "m", f"< {T['lab_xy_max']} (the thesis's bound)",
        lambda v: v < T["lab_xy_max"], lab, "§5.4.5, Fig. 5.8")
    num(f"{E}: touchdown misalignment", T["lab_touchdown"], exp.get("touchdown_error_m"), "m",
        "±0.05", lambda v: abs(v - T["lab_touchdown"]) <= 0.05,
        "one landing in the thesis (its spread is unknown) and one here: ±5 cm, the size of "
        "the value itself", "§5.4.5")
    if exp.get("thrust_over_nominal") is not None:
        info(f"{E}: thrust over nominal (k mismatch)", T["lab_thrust"],
             _r(exp["thrust_over_nominal"]), "",
             f"by construction, not a result: the mismatch is an input (thrust_mismatch = "
             f"{cfg['thrust_mismatch']:g}); this checks the loop settles at the thrust it needs",
             "§5.4.5, Fig. 5.9a")
    num(f"{E}: hover altitude without integral action", T["lab_hover"],
        exp.get("hover_altitude_m"), "m", "±0.05", lambda v: abs(v - T["lab_hover"]) <= 0.05,
        "a consequence of the mismatch and of the e_fz vs p_z weights of Table 5.2; the thesis "
        "value is read off Fig. 5.8b to one decimal, hence ±5 cm", "§5.4.5, Fig. 5.8b")
    claim(f"{E}: lands", "yes", None if not exp else ("yes" if exp.get("landed") else "no"),
          bool(exp.get("landed")), "", "§5.4.5")
    h = exi.get("hover_altitude_m")
    claim(f"{EI}: integral action removes the hover offset", "proposed (future work)",
          None if h is None else f"hover {h:.3f} m", h is not None and abs(h - 2.0) <= 0.03,
          "holds when the hover altitude is within ±3 cm of 2 m (as without mismatch); "
          "the integral action is our addition", "§5.4.5")

    # ---- solver statistics and landings of every mission
    for name, r in ((S, sim), (E, exp), (EI, exi)):
        if not r:
            continue
        bk = f"backend {r.get('backend')}"
        for key, unit in (("solve_ms_median", "ms"), ("solve_ms_p99", "ms"),
                          ("fallbacks", ""), ("hover_safe_steps", "")):
            if r.get(key) is not None:
                info(f"{name}: {key}", "–", _v(r.get(key)), unit, bk, "")
        if r is exi and r.get("touchdown_error_m") is not None:
            info(f"{name}: touchdown error", "–", _r(r["touchdown_error_m"]), "m", "", "")

    # ---- decoder study (Fig. 5.3)
    ds = results.get("decoder_study") or []
    if ds:
        spreads = [c["spread_m"] for c in ds]
        k2 = [c["normality_k2"] for c in ds]
        grows = all(b >= a for a, b in zip(spreads, spreads[1:]))
        claim("decoder: spread grows with distance", "yes",
              ", ".join(f"{s:.2f}" for s in spreads) + " m", grows,
              "sqrt(trace cov) of p'_t per p_x = " + ", ".join(f"{c['p_x']:g}" for c in ds)
              + f" m ({ds[0]['n']} samples each)", "Fig. 5.3")
        less_gauss = k2[-1] > 10 * max(k2[0], 1.0) and ds[0]["normality_p"] > 1e-3
        claim("decoder: loses its Gaussian shape away from the vertical", "yes",
              ", ".join(f"{v:.0f}" for v in k2), less_gauss,
              "D'Agostino-Pearson K² of the x component (≈ 2 for a Gaussian); holds when the "
              "vertical case is not rejected as Gaussian (p > 1e-3, here "
              f"p = {ds[0]['normality_p']:.2g}) and the farthest K² is > 10 x the first",
              "Fig. 5.3")
        inv = [c["n_invalid"] for c in ds]
        if any(inv):
            info("decoder: samples flagged invalid (near/above horizon)", "–",
                 ", ".join(map(str, inv)), "", "", "")
    figs = [out / f for f in results.get("figures", [])]
    plant_text = ("the simulation mission flew on RotorPy (its vehicle, drag and rate loop); "
                  if sim.get("plant") == "rotorpy" else "")
    return Section("landing", "Landing on a moving platform (ch. 5)", rows, figs,
                   text=("Closed loop: plant (5.3)+(5.4) RK4, PX4-like rate PID, sensors at "
                         "1/Ts, KF (5.9), NMPC (5.10)-(5.12) RTI, supervisor. The thesis used "
                         "Gazebo/PX4 and a lab vehicle; absolute mission times depend on "
                         "unprinted settings (start point, take-off and approach speeds), so "
                         "the comparable durations are shown beside them. " + plant_text
                         + "The experiment missions always use this library's plant."),
                   params={k: results.get("config", {}).get(k) for k in DEFAULTS})


register(Experiment(
    name="landing",
    title="Bearing-based landing on a moving platform (thesis ch. 5)",
    run=run, report=report, defaults=DEFAULTS, quick=QUICK, chapter="5", check=check_config,
))

