"""Tilting-quadrotor benchmarks: NMPC RTI step (CasADi / acados, N = 30 and 60) against the
same OCP solved to convergence by IPOPT, the real-time factor of the plant + PIDs, and one
second of each kind of closed-loop cell of ``hmas reproduce tilting`` (``tilting_cell_fl_1s``,
``tilting_cell_nmpc_1s``), and the experiment's batch of 14 FL cells run as batched worlds
(``tilting_cell_fl_batch14_1s``, time per world).

The NMPC steps are timed inside a closed loop on trajectory 2 (the state, references and
warm start change every sample, as in the experiment): ``setup`` builds the solver and the
plant and runs 50 warm-up samples; each timed call advances one 10 ms sample and returns the
wall time of the solver step alone [ms]. Each NMPC row's ``extra`` has ``qp_iter`` (mean QP
iterations per step), ``mflop_qp`` (estimated flops of the step's QP,
:func:`hmas.control.nmpc.flops.step_flop_summary`) and ``gflop_s``
(``mflop_qp`` over the median step time so far; the step also linearizes, so this is a lower
bound of the rate inside the QP); ``cpu_ms`` and ``gflop_s_cpu`` use the thread CPU time of
the step instead (less inflated by other jobs on a shared machine). The acados rows also say
whether the backend's partial-condensing bypass ran (``pcond_skipped``: see
:class:`hmas.control.nmpc.acados_backend.AcadosSolver`).
``matmul_peak_gflops_1thread`` measures the machine's single-thread float64 matrix-product
rate (NumPy's BLAS, one thread, in a subprocess), the limit to compare the NMPC rows with
(the solvers are single-threaded).
"""

from __future__ import annotations

import time

import numpy as np

from hmas.bench.harness import Benchmark, register_benchmark

__all__ = ["nmpc_step_setup", "plant_realtime_setup", "cell_setup", "fl_batch_setup",
           "matmul_peak_setup"]


_MATMUL_CODE = """
import json, sys, time
import numpy as np
n, reps = int(sys.argv[1]), int(sys.argv[2])
rng = np.random.default_rng(0)
a, b = rng.standard_normal((n, n)), rng.standard_normal((n, n))
a @ b
out = []
for _ in range(reps):
    t0 = time.perf_counter(); a @ b; dt = time.perf_counter() - t0
    out.append(2.0 * n**3 / dt / 1e9)
print(json.dumps(out))
"""


def matmul_peak_setup(quick: bool, n: int = 1024):
    """Single-thread float64 matrix product rate [GFLOP/s], ``2 n³`` flops per product.

    The products run in a subprocess started with every BLAS thread variable set to 1 (the
    pools of this process are left alone); ``setup`` measures all repetitions there and each
    call returns the next one.
    """
    import itertools
    import json
    import os
    import subprocess
    import sys

    from hmas.campaign.blas import BLAS_ENV_VARS

    reps = 5 if quick else 20
    env = dict(os.environ, **{v: "1" for v in BLAS_ENV_VARS})
    out = subprocess.run([sys.executable, "-c", _MATMUL_CODE, str(n), str(reps + 2)],
                         env=env, capture_output=True, text=True, timeout=600, check=True)
    values = itertools.cycle(json.loads(out.stdout.strip().splitlines()[-1]))

    def fn() -> dict:
        return {"value": next(values), "n": n, "threads": 1}

    return fn


def nmpc_step_setup(N: int, backend: str, options: dict | None = None):
    """``setup(quick)`` of an NMPC row: horizon ``N``, ``backend`` and its ``options``."""

    def setup(quick: bool):
        from hmas.control.nmpc.flops import qp_flops_per_iteration, step_flop_summary
        from hmas.control.tilting.limits import actuator_limits
        from hmas.control.tilting.nmpc import TiltingNmpc, nmpc_references
        from hmas.control.tilting.plant import TiltingPlant
        from hmas.control.tilting.trajectory import trajectory
        from hmas.models.tilting.params import get_params

        p = get_params("authors_code")
        plant = TiltingPlant(p)
        ctrl = TiltingNmpc(p, N=N, backend=backend, options=options)
        ctrl.reset(plant.x)
        tr = trajectory(2)
        state = {"k": 0}
        desc = ctrl.desc
        fpi = (qp_flops_per_iteration(desc.nx, desc.nu, N, ctrl.backend)
               if ctrl.backend in ("acados", "casadi") else None)
        paths = ({"pcond_skipped": bool(ctrl.solver.pcond_skipped)}
                 if ctrl.backend == "acados" else {})
        times: list[float] = []
        cpu: list[float] = []

        def sample() -> float | dict:
            k = state["k"]
            t = (k + np.arange(N + 1)) * 0.01
            d = tr.derivatives(t, 1)
            Y, YN, P = nmpc_references(d[0], d[1])
            c0, t0 = time.thread_time(), time.perf_counter()
            ad, wr = ctrl.control(plant.x, Y, YN, P)
            dt, dc = time.perf_counter() - t0, time.thread_time() - c0
            ad, wr = actuator_limits(ad, wr, plant.x, p)
            plant.advance(ad, wr)
            state["k"] = k + 1
            if fpi is None:
                return 1e3 * dt
            times.append(1e3 * dt)
            cpu.append(1e3 * dc)
            its = ctrl.solver.stats["iterations"][-len(times):]
            return {"value": 1e3 * dt, **step_flop_summary(times, its, fpi, cpu), **paths}

        for _ in range(10 if quick else 50):
            sample()
        times.clear()
        cpu.clear()
        return sample

    return setup


def plant_realtime_setup(quick: bool):
    """Real-time factor of the engine's tilting plant (:class:`TiltingPlantStep`): accurate
    model + PIDs, one 10 ms interval per call, hover references.

    Each call also steps the CasADi-VM interval function
    (:func:`hmas.control.tilting.plant.plant_step_function`, what the plant called before it
    ran compiled) over the same intervals and reports ``vm_realtime`` and ``ratio_vs_vm``
    (the two paths interleaved in one call, so the ratio survives a loaded machine),
    ``native`` (whether the compiled step was available) and ``same_bits_as_vm`` (the final
    states of both paths compared bitwise).
    """
    from hmas.control.tilting.plant import plant_step_function
    from hmas.models.tilting.params import get_params
    from hmas.sim.systems.tilting import TiltingPlantStep

    p = get_params("authors_code")
    plant = TiltingPlantStep(p)
    vm = plant_step_function(p, "physical", 1e-3, plant.substeps)
    xs0 = plant.initial_state()
    u = np.concatenate([np.zeros(4), xs0[21:25]])
    n = 100 if quick else 500

    def run() -> dict:
        xs = xs0
        t0 = time.perf_counter()
        for k in range(n):
            xs = plant.step(xs, u, k * plant.dt)
        t1 = time.perf_counter()
        xv = xs0
        for _ in range(n):
            xv = vm(xv, u).full().reshape(-1)
        t2 = time.perf_counter()
        return {"value": n * plant.dt / (t1 - t0), "vm_realtime": n * plant.dt / (t2 - t1),
                "ratio_vs_vm": (t2 - t1) / (t1 - t0), "native": bool(plant._f.native),
                "same_bits_as_vm": bool(np.array_equal(xs, xv))}

    return run


def cell_setup(controller: str, seconds: float = 1.0):
    """``setup(quick)`` of a closed-loop row: :func:`hmas.sim.systems.tilting.fly` on
    trajectory 2 for ``seconds`` simulated seconds with ``controller`` (NMPC: the ``auto``
    backend); each call is one run, timed whole (plant, controller, engine, metrics)."""

    def setup(quick: bool):
        from hmas.sim.systems.tilting import fly

        fly(2, controller, duration=0.2, t_start=0.1, backend="auto")  # builds and caches

        def run() -> None:
            fly(2, controller, duration=seconds, t_start=0.5 * seconds, backend="auto")

        return run

    return setup


def fl_batch_setup(worlds: int = 14, seconds: float = 1.0):
    """``setup(quick)`` of the batched FL row: ``worlds`` FL closed loops (trajectories 1-6 on
    the nominal plant, then trajectory 2 on the plants of Table 4.5's ``m_b`` and ``k_m``
    mismatches of 5-20 %, as the experiment's FL batch) for ``seconds`` simulated seconds in
    one :func:`hmas.sim.systems.tilting.simulate_many` call; each call returns the wall time
    per world [s] (compare ``tilting_cell_fl_1s``, one world per run).

    ``setup`` runs the same worlds for 0.05 s first, so the compiled plant of every parameter
    set is built (or loaded from the cache) before anything is timed.
    """

    def setup(quick: bool):
        from dataclasses import replace

        from hmas.control.tilting.trajectory import trajectory
        from hmas.models.tilting.params import get_params, with_mismatch
        from hmas.sim.systems.tilting import SimConfig, simulate_many

        p = get_params("authors_code")
        plants = [p] * 6 + [with_mismatch(p, **{k: f}) for k in ("m_b", "k_m")
                            for f in (0.05, 0.1, 0.15, 0.2)]
        cfg = SimConfig(controller="FL", duration=seconds, t_start=0.5 * seconds)
        runs = [(trajectory(1 + i if i < 6 else 2), p, plants[i % len(plants)], cfg)
                for i in range(worlds)]
        warm = replace(cfg, duration=0.05, t_start=0.025)
        simulate_many([(tr, cp, pp, warm) for tr, cp, pp, _ in runs])

        def run() -> float:
            t0 = time.perf_counter()
            simulate_many(runs)
            return (time.perf_counter() - t0) / worlds

        return run

    return setup


def _acados_ok() -> bool:
    try:
        from hmas.control.nmpc import available_backends

        return available_backends().get("acados") == "ok"
    except Exception:  # noqa: BLE001 - optional backend
        return False


register_benchmark(Benchmark(
    name="nmpc_tilting_N30_ipopt", setup=nmpc_step_setup(30, "ipopt"), unit="ms",
    repeat=10, quick_repeat=2,
    description="tilting NMPC (N=30) solved to convergence by IPOPT, warm-started, in the loop",
))
# targets of issue 18: CasADi N = 30 <= 4 ms; acados N = 30 <= 0.7 ms, N = 60 <= 1.5 ms
for _N, _target in ((30, 4.0), (60, None)):
    register_benchmark(Benchmark(
        name=f"nmpc_tilting_N{_N}_casadi", setup=nmpc_step_setup(_N, "casadi"), unit="ms",
        target=_target, baseline="nmpc_tilting_N30_ipopt", repeat=100, quick_repeat=20,
        description=f"tilting NMPC RTI step (N={_N}), CasADi GN-RTI + HPIPM, closed loop",
    ))
register_benchmark(Benchmark(
    name="nmpc_tilting_N30_casadi_codegen",
    setup=nmpc_step_setup(30, "casadi", {"codegen": True}), unit="ms", target=4.0,
    baseline="nmpc_tilting_N30_casadi", repeat=100, quick_repeat=20,
    description="as nmpc_tilting_N30_casadi with option codegen=True (QP data compiled with "
                "gcc -O2 into the cache; the first build compiles, later ones load it)",
))
if _acados_ok():
    for _N, _target in ((30, 0.7), (60, 1.5)):
        register_benchmark(Benchmark(
            name=f"nmpc_tilting_N{_N}_acados", setup=nmpc_step_setup(_N, "acados"), unit="ms",
            target=_target, baseline="nmpc_tilting_N30_ipopt", repeat=100, quick_repeat=20,
            description=f"tilting NMPC SQP_RTI step (N={_N}), acados, closed loop",
        ))
register_benchmark(Benchmark(
    name="matmul_peak_gflops_1thread", setup=matmul_peak_setup, unit="GFLOP/s",
    higher_is_better=True, repeat=20, quick_repeat=5, warmup=2,
    description="float64 1024x1024 matrix product, one BLAS thread: the single-core rate the "
                "NMPC rows' gflop_s compare with",
))
register_benchmark(Benchmark(
    name="tilting_plant_realtime", setup=plant_realtime_setup, unit="x real time",
    target=1.0, higher_is_better=True, repeat=5, quick_repeat=2,
    description="accurate model RK4 1 ms + 8 PIDs per 10 ms interval, compiled step "
                "(extra: the CasADi-VM path in the same call and the ratio)",
))
# the two kinds of cells of `hmas reproduce tilting` (FL: 1 ms control period, 20 s runs)
for _ctrl in ("FL", "NMPC"):
    register_benchmark(Benchmark(
        name=f"tilting_cell_{_ctrl.lower()}_1s", setup=cell_setup(_ctrl), unit="s",
        repeat=5, quick_repeat=2, trace_memory=False,
        description=f"one {_ctrl} closed loop, 1 s simulated on trajectory 2 (the thesis-size "
                    f"experiment runs 20 s cells; NMPC: backend auto)",
    ))
register_benchmark(Benchmark(
    name="tilting_cell_fl_batch14_1s", setup=fl_batch_setup(14), unit="s",
    baseline="tilting_cell_fl_1s", repeat=5, quick_repeat=2, trace_memory=False,
    description="14 FL closed loops of 1 s (trajectories 1-6, trajectory 2 with m_b/k_m "
                "mismatches) as batched worlds in one simulate_many call: time per world",
))
