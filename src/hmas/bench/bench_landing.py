"""Landing NMPC benchmarks (issue 6): one RTI step of the landing OCP (5.10)-(5.12) at N = 50.

* ``nmpc_landing_N50_casadi`` [ms per step]: CasADi Gauss-Newton RTI + HPIPM. Target 3 ms.
* ``nmpc_landing_N50_acados`` [ms per step]: acados SQP_RTI (skipped when acados is not
  usable here). Target 0.5 ms (issue 18).
* ``nmpc_landing_offset_free_N50_{casadi,acados}`` [ms per step]: the offset-free OCP of
  issue 14 (parameters ``[δ, d]``, no drag, no camera). Targets 3 and 1 ms (issue 14).
* ``nmpc_landing_outdoor_N50_{casadi,acados}`` [ms per step]: the OCP exactly as
  :meth:`~hmas.sim.systems.landing.LandingMission.outdoor` builds it for the IRIS with the
  study's drag and a camera (:func:`outdoor_step_fn`): disturbance parameters with their
  rate fed forward along the horizon, linear drag in the dynamics, the camera's view
  constraint (ny = 12). Targets 3 and 1 ms (issue 14's "with the added states");
  ``extra.fov_active`` is the fraction of steps whose plan touches the constraint.
  ``nmpc_landing_outdoor_N50_casadi_codegen``: the same with the CasADi backend option
  ``codegen`` (``controller_changes={"backend_options": {"codegen": True}}``; the QP data
  compiled to C, bit-identical steps; the compile is part of the setup, not timed).
* ``nmpc_landing_N50_ipopt`` [ms per solve]: the same problem solved to convergence by IPOPT
  (the baseline of both; the harness reports ``baseline / median``).
* ``landing_plant_realtime`` [x real time, higher is better]: the plant path of the landing
  loop on the engine at its rate (2 ms, the experiment's ``plant_dt``): PX4-like rate PID,
  thrust-priority allocation through the mixer (5.4) and RK4 of (5.3)
  (:func:`hmas.models.quadrotor.quadrotor_step`), simulated seconds per wall-clock second.
  Target 1 (real time); ``extra.us_per_step``.

Each call advances a tracking-like sequence of states (the UAV oscillating around the hover
point over the target, tilted, with a moving reference) so warm starts are realistic; the
reported value is the solver's own step time (``NmpcStep.solve_time_s``), references built
outside the timing. The NMPC rows' ``extra`` has ``qp_iter``, ``mflop_qp`` and ``gflop_s``
(estimated QP flops and rate, see :func:`hmas.control.nmpc.flops.step_flop_summary`).
"""

from __future__ import annotations

import time

import numpy as np

from hmas.bench.harness import Benchmark, SkipBenchmark, register_benchmark
from hmas.control.landing.controller import build_landing_solver
from hmas.control.landing.ocp import LandingWeights, landing_ocp
from hmas.control.nmpc.flops import qp_flops_per_iteration, step_flop_summary
from hmas.errors import BackendUnavailableError
from hmas.geometry import quat_from_axis_angle
from hmas.models.quadrotor import (
    G,
    RateControllerParams,
    iris,
)

__all__ = ["landing_step_fn", "outdoor_step_fn", "plant_realtime_fn", "OUTDOOR_CAMERA_DEG"]


def _tracking_state(k: int) -> np.ndarray:
    """State (10,) of the ``k``-th step of the benchmarks' tracking-like sequence: the UAV
    oscillating ±0.4 m around the point 2 m above the platform, tilted up to 0.1 rad."""
    t = 0.03 * k
    p = np.array([0.4 * np.sin(0.7 * t), 0.3 * np.cos(0.5 * t), 2.0 + 0.1 * np.sin(t)])
    v = np.array([0.28 * np.cos(0.7 * t), -0.15 * np.sin(0.5 * t), 0.1 * np.cos(t)])
    q = quat_from_axis_angle([np.cos(t), np.sin(t), 0.0], 0.1 * np.sin(0.9 * t))
    return np.concatenate([p, v, q])


def _timed_steps(solver, desc, yref, yN, params, after=None):
    """The zero-argument function of an NMPC row: one ``solver.step`` on the next state of
    :func:`_tracking_state`, its own solve time [ms] and (acados, CasADi) the flop columns;
    ``after(step_result) -> dict`` adds entries computed outside the timing."""
    fpi = (qp_flops_per_iteration(desc.nx, desc.nu, desc.N, solver.backend)
           if solver.backend in ("acados", "casadi") else None)
    times: list[float] = []
    cpu: list[float] = []
    state = {"k": 0}

    def fn():
        k = state["k"]
        state["k"] = k + 1
        x0 = _tracking_state(k)
        c0 = time.thread_time()
        st = solver.step(x0, yref, yN, params)
        dc = time.thread_time() - c0
        more = after(st) if after is not None else {}
        if fpi is None:
            return {"value": 1e3 * st.solve_time_s, **more} if more else 1e3 * st.solve_time_s
        times.append(1e3 * st.solve_time_s)
        cpu.append(1e3 * dc)
        its = solver.stats["iterations"][-len(times):]
        return {"value": 1e3 * st.solve_time_s, **step_flop_summary(times, its, fpi, cpu),
                **more}

    return fn


def landing_step_fn(backend: str, disturbance: bool = False):
    """A zero-argument function doing one NMPC step and returning its time [ms];
    ``disturbance``: the offset-free OCP of issue 14 (parameters ``[δ, d]``, a 0.5 m/s²
    disturbance)."""
    veh = iris()
    desc = landing_ocp(veh.mass, LandingWeights.simulation(), disturbance=disturbance)
    try:
        solver = build_landing_solver(desc, backend)
    except BackendUnavailableError as err:
        raise SkipBenchmark(str(err)) from err
    N = desc.N
    yref = np.zeros((N, desc.ny))
    yref[:, 7] = veh.mass * G
    yref[:, 2] = 2.0
    yN = np.array([0, 0, 2.0, 0, 0, 0, 0.0])
    params = np.zeros((N + 1, desc.n_params))
    if disturbance:
        params[:, 1] = 0.5
    return _timed_steps(solver, desc, yref, yN, params)


OUTDOOR_CAMERA_DEG = 20.0
"""Camera half angle [deg] of the outdoor rows (a 17° constraint cone with the default 3°
margin of 1° bearing noise): narrow enough that the tracking sequence's plans reach the cone
edge in part of the steps (``extra.fov_active``), so the hinge's both sides are timed."""


def outdoor_step_fn(backend: str, camera_deg: float = OUTDOOR_CAMERA_DEG,
                    options: dict | None = None):
    """A zero-argument function doing one step of the outdoor NMPC and returning its time.

    The controller is the one :meth:`~hmas.sim.systems.landing.LandingMission.outdoor` gives
    the IRIS with the study's drag (:data:`~hmas.scenarios.landing_outdoor.config.IRIS_AERO`)
    and a camera of ``camera_deg`` half angle [deg]; its solver is stepped on the tracking
    sequence of the other rows with the references and per-stage parameters the controller
    builds in tracking: hover thrust over ``g - d_z``, ``d = (0.5, -0.3, 0.1)`` m/s² with a
    rate ``(0.2, -0.1, 0)`` m/s³ fed forward over 0.6 s (``d_k = d + ḋ min(k Ts, 0.6)``).
    ``options``: the controller's ``backend_options`` (``controller_changes`` of the mission),
    e.g. ``{"codegen": True}`` (CasADi: the QP data compiled to C, same results).
    """
    from hmas.control.landing import LandingController
    from hmas.models.quadrotor import AeroParams
    from hmas.models.target import make_path
    from hmas.scenarios.landing_outdoor.config import IRIS_AERO
    from hmas.sim.systems.landing import LandingMission

    veh = iris()
    mission = LandingMission.outdoor(veh, make_path("straight", speed=1.0, ramp_s=2.0),
                                     aero=AeroParams(**IRIS_AERO),
                                     camera_fov_half_angle_deg=float(camera_deg),
                                     fov_constraint=True, backend=backend,
                                     controller_changes={"backend_options": dict(options or {})})
    cfg = mission.controller
    try:
        ctrl = LandingController(cfg, veh, backend=backend)
    except BackendUnavailableError as err:
        raise SkipBenchmark(str(err)) from err
    desc, solver = ctrl.desc, ctrl.solver
    N = desc.N
    d = np.array([0.5, -0.3, 0.1])
    d_rate = np.array([0.2, -0.1, 0.0])
    yref = np.zeros((N, desc.ny))
    yref[:, 2] = 2.0
    yref[:, 7] = veh.mass * (G - d[2])
    yN = np.array([0, 0, 2.0, 0, 0, 0, 0.0])
    tau = np.minimum(np.arange(N + 1) * cfg.Ts, cfg.feedforward_horizon)
    params = np.concatenate([np.zeros((N + 1, 1)), d + tau[:, None] * d_rate], axis=1)
    cos_cone = float(np.cos(cfg.fov_half_angle))
    axis = np.asarray(cfg.camera_axis, float)
    active: list[bool] = []

    def after(st) -> dict:
        X = np.asarray(st.X, float)
        active.append(bool(np.any(_fov_hinge(X, axis, cos_cone) > 1e-6)))
        return {"fov_active": round(float(np.mean(active)), 3)}

    return _timed_steps(solver, desc, yref, yN, params, after)


def _fov_hinge(X: np.ndarray, axis: np.ndarray, cos_cone: float) -> np.ndarray:
    """``max(0, c(x))`` (K,) of :func:`~hmas.control.landing.ocp.fov_violation` on the
    states ``X`` (K, 10), vectorised in NumPy (outside the timing)."""
    from hmas.geometry import quat_to_rotation

    cam = np.array([quat_to_rotation(x[6:10]) @ axis for x in X])
    p = X[:, 0:3]
    c = cos_cone + np.sum(cam * p, axis=1) / np.sqrt(np.sum(p * p, axis=1) + 1e-4)
    return np.maximum(c, 0.0)


for _name, _backend, _target, _rep, _qrep in (
    ("nmpc_landing_N50_casadi", "casadi", 3.0, 200, 40),
    ("nmpc_landing_N50_acados", "acados", 0.5, 200, 40),
    ("nmpc_landing_N50_ipopt", "ipopt", None, 10, 3),
):
    register_benchmark(Benchmark(
        name=_name,
        setup=lambda quick, b=_backend: landing_step_fn(b),
        unit="ms",
        target=_target,
        baseline=None if _backend == "ipopt" else "nmpc_landing_N50_ipopt",
        repeat=_rep,
        quick_repeat=_qrep,
        warmup=3,
        description=f"landing NMPC (5.10)-(5.12), N=50, Ts=30 ms, one step, backend {_backend}",
    ))

for _name, _backend, _target, _setup, _what in (
    ("nmpc_landing_offset_free_N50_casadi", "casadi", 3.0, "offset_free",
     "offset-free landing NMPC (issue 14: disturbance parameters)"),
    ("nmpc_landing_offset_free_N50_acados", "acados", 1.0, "offset_free",
     "offset-free landing NMPC (issue 14: disturbance parameters)"),
    ("nmpc_landing_outdoor_N50_casadi", "casadi", 3.0, "outdoor",
     f"outdoor landing NMPC (issue 14: LandingMission.outdoor, IRIS: disturbance + rate, "
     f"drag, {OUTDOOR_CAMERA_DEG:g}° camera cone)"),
    ("nmpc_landing_outdoor_N50_acados", "acados", 1.0, "outdoor",
     f"outdoor landing NMPC (issue 14: LandingMission.outdoor, IRIS: disturbance + rate, "
     f"drag, {OUTDOOR_CAMERA_DEG:g}° camera cone)"),
    ("nmpc_landing_outdoor_N50_casadi_codegen", "casadi", 3.0, "outdoor_codegen",
     "outdoor landing NMPC as nmpc_landing_outdoor_N50_casadi with the backend option "
     "codegen (QP data compiled to C)"),
):
    register_benchmark(Benchmark(
        name=_name,
        setup={"outdoor": lambda quick, b=_backend: outdoor_step_fn(b),
               "outdoor_codegen": lambda quick, b=_backend: outdoor_step_fn(
                   b, options={"codegen": True}),
               "offset_free": lambda quick, b=_backend: landing_step_fn(b, disturbance=True),
               }[_setup],
        unit="ms",
        target=_target,
        repeat=200,
        quick_repeat=40,
        warmup=3,
        description=f"{_what}, N=50, backend {_backend}",
    ))


def plant_realtime_fn(quick: bool, dt: float = 0.002):
    """A zero-argument function running the plant path of the landing loop on the engine
    (:class:`~hmas.sim.engine.Simulation`: stage ``state``, a scripted ``landing`` command,
    the :class:`~hmas.sim.systems.landing.Autopilot` (rate PID + allocation) and the
    :class:`~hmas.sim.systems.landing.QuadrotorPlant` (RK4 of (5.3)-(5.4)) at ``dt`` [s]) for
    1 s (0.25 s with ``quick``) and returning the real-time factor.

    The body-rate and thrust commands change every 30 ms (a pseudo-random sequence around
    hover, seeded), as the NMPC's would; the simulation carries over between calls.
    """

    from hmas.control.landing import LandingCommand
    from hmas.models.quadrotor import AttitudeEstimateParams, AttitudeEstimator
    from hmas.sim.engine import Simulation
    from hmas.sim.systems.landing import Autopilot, QuadrotorPlant, state_stage

    veh = iris()
    rng = np.random.default_rng(0)
    t_sim = 0.25 if quick else 1.0

    class Script:
        name, period = "landing", 0.03

        def step(self, t, signals):
            return LandingCommand(veh.hover_thrust * (1.0 + 0.05 * rng.standard_normal()),
                                  np.clip(0.3 * rng.standard_normal(3), -1.5, 1.5),
                                  "tracking", True)

    x0 = np.zeros(13)
    x0[2], x0[6] = 2.0, 1.0
    att = AttitudeEstimator(AttitudeEstimateParams(), np.random.default_rng(1))
    parts = dict(stages=[state_stage(dt)],
                 controllers=[Script(), Autopilot(veh, RateControllerParams(), att, dt)])
    plant, state = QuadrotorPlant(veh, dt), {"x": x0, "t": 0.0}

    def fn():
        sim = Simulation(plant, state["x"], t0=state["t"], **parts)
        t0 = time.perf_counter()
        res = sim.run(state["t"] + t_sim)
        wall = time.perf_counter() - t0
        state.update(x=res.x, t=res.t)
        return {"value": t_sim / wall, "us_per_step": 1e6 * wall / max(res.steps, 1)}

    return fn


register_benchmark(Benchmark(
    name="landing_plant_realtime",
    setup=lambda quick: plant_realtime_fn(quick),
    unit="x real time",
    target=1.0,
    higher_is_better=True,
    repeat=10,
    quick_repeat=3,
    warmup=1,
    description="landing plant path on the engine at 2 ms: rate PID + allocation (5.4) + "
                "RK4 of (5.3), simulated s per wall s",
))
