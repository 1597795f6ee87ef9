"""Tilting-quadrotor benchmarks: NMPC RTI step (CasADi / acados, N = 30 and 60) against the
same OCP solved to convergence by IPOPT, and the real-time factor of the plant + PIDs.

The NMPC steps are timed inside a closed loop on trajectory 2 (the state, references and
warm start change every sample, as in the experiment): ``setup`` builds the solver and the
plant and runs 50 warm-up samples; each timed call advances one 10 ms sample and returns the
wall time of the solver step alone [ms].
"""

from __future__ import annotations

import time

import numpy as np

from hmas.bench.harness import Benchmark, register_benchmark

__all__ = ["nmpc_step_setup", "plant_realtime_setup"]


def nmpc_step_setup(N: int, backend: str):
    def setup(quick: bool):
        from hmas.control.tilting.limits import actuator_limits
        from hmas.control.tilting.nmpc import TiltingNmpc, nmpc_references
        from hmas.control.tilting.plant import TiltingPlant
        from hmas.control.tilting.trajectory import trajectory
        from hmas.models.tilting.params import get_params

        p = get_params("authors_code")
        plant = TiltingPlant(p)
        ctrl = TiltingNmpc(p, N=N, backend=backend)
        ctrl.reset(plant.x)
        tr = trajectory(2)
        state = {"k": 0}

        def sample() -> float:
            k = state["k"]
            t = (k + np.arange(N + 1)) * 0.01
            d = tr.derivatives(t, 1)
            Y, YN, P = nmpc_references(d[0], d[1])
            t0 = time.perf_counter()
            ad, wr = ctrl.control(plant.x, Y, YN, P)
            dt = time.perf_counter() - t0
            ad, wr = actuator_limits(ad, wr, plant.x, p)
            plant.advance(ad, wr)
            state["k"] = k + 1
            return 1e3 * dt

        for _ in range(10 if quick else 50):
            sample()
        return sample

    return setup


def plant_realtime_setup(quick: bool):
    """Real-time factor of the engine's tilting plant (:class:`TiltingPlantStep`): accurate
    model + PIDs, one 10 ms interval per call, hover references."""
    from hmas.models.tilting.params import get_params
    from hmas.sim.systems.tilting import TiltingPlantStep

    p = get_params("authors_code")
    plant = TiltingPlantStep(p)
    xs0 = plant.initial_state()
    u = np.concatenate([np.zeros(4), xs0[21:25]])
    n = 100 if quick else 500

    def run() -> float:
        xs = xs0
        t0 = time.perf_counter()
        for k in range(n):
            xs = plant.step(xs, u, k * plant.dt)
        return n * plant.dt / (time.perf_counter() - t0)

    return run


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
for _N, _target in ((30, 4.0), (60, None)):
    register_benchmark(Benchmark(
        name=f"nmpc_tilting_N{_N}_casadi", setup=nmpc_step_setup(_N, "casadi"), unit="ms",
        target=_target, baseline="nmpc_tilting_N30_ipopt", repeat=100, quick_repeat=20,
        description=f"tilting NMPC RTI step (N={_N}), CasADi GN-RTI + HPIPM, closed loop",
    ))
if _acados_ok():
    for _N, _target in ((30, 1.5), (60, 3.0)):
        register_benchmark(Benchmark(
            name=f"nmpc_tilting_N{_N}_acados", setup=nmpc_step_setup(_N, "acados"), unit="ms",
            target=_target, baseline="nmpc_tilting_N30_ipopt", repeat=100, quick_repeat=20,
            description=f"tilting NMPC SQP_RTI step (N={_N}), acados, closed loop",
        ))
register_benchmark(Benchmark(
    name="tilting_plant_realtime", setup=plant_realtime_setup, unit="x real time",
    target=1.0, higher_is_better=True, repeat=5, quick_repeat=2,
    description="accurate model RK4 1 ms + 8 PIDs, one CasADi call per 10 ms interval",
))
