"""Formation-control benchmarks (thesis §2.5): the SA law at scale and the Monte Carlo speed.

* ``formation_sa_step_n100``: one evaluation of the SA law (2.25) for n = 100 heterogeneous
  agents (half fully actuated UAVs, half 4-dof UAVs) on a sparse random graph (out-degree 4,
  checked IBR), edge-vectorised; baseline ``formation_sa_step_n100_matrix``: the same law as
  ``k_c B_G(x)^T b*`` with the sparse rigidity matrix rebuilt at the current state (what a
  matrix implementation needs every step, since ``B_G`` depends on ``x``).
* ``formation_sa_run_cpu``: CPU milliseconds per *simulated* second of one noisy 7-agent SA
  run of the ``formation`` experiment (target 10 ms: "milliseconds, not seconds").
* ``formation_sa_campaign_100``: wall time of 100 SA runs of the ``formation`` experiment on
  2 worker processes through the run function's batch entry point (``run_one.batch``: one
  batched engine call per chunk, one chunk of 50 per worker; target 1 s), with the optional
  compiled kernels when Numba is installed (loaded in the setup, before the pool forks its
  workers, as ``hmas reproduce formation`` does; ``extra.kernels`` says which path ran),
  beside its baseline
  ``formation_sa_campaign_100_one_world`` (the same campaign one world per run); both without
  the extra tracemalloc call (the runs are in the worker processes, where the driver's
  tracemalloc sees nothing: it would only repeat the campaign). ``--quick``
  runs 10 and reports the time scaled ×10 (labelled in the result's ``extra``; batches of 5
  gain less than batches of 50).
* ``formation_sa_batch_kernels``: CPU time of one batched chunk of 50 SA runs with the
  optional compiled kernels (:mod:`hmas.sim.systems.formation_kernels`) and, interleaved in
  each repetition, with the numpy reference path (``extra``: both, their ratio, and whether
  the metrics are equal); without Numba only the numpy path runs.
* ``formation_sa_batch_inproc``: the same runs in this process, one world at a time and then
  batched, interleaved in each repetition (``extra``: both times and their ratio), the
  comparison least exposed to the load of a shared machine.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path

import numpy as np

from hmas.bench.harness import Benchmark, register_benchmark
from hmas.control.formation.common import edge_topology, relative_geometry, true_bearings
from hmas.control.formation.sa import sa_command, sa_command_matrix
from hmas.models.kinematics import selection_arrays
from hmas.rigidity import GeneralizedFramework, SensingGraph, analyze, bearings

__all__ = ["heterogeneous_sparse_framework"]


def heterogeneous_sparse_framework(n: int = 100, degree: int = 4, seed: int = 0
                                   ) -> tuple[GeneralizedFramework, np.ndarray]:
    """A random IBR framework of ``n`` agents (uav / uav_4dof alternating) and desired
    bearings ``b*`` of another random configuration: ``(fw, b_star)``."""
    rng = np.random.default_rng(seed)
    while True:
        p = rng.uniform(-10.0, 10.0, (n, 3))
        edges = set()
        for i in range(n):
            for j in rng.choice(np.delete(np.arange(n), i), degree, replace=False):
                edges.add((i, int(j)))
        q = rng.standard_normal((n, 4))
        q /= np.linalg.norm(q, axis=1, keepdims=True)
        kinds = tuple("uav" if i % 2 == 0 else "uav_4dof" for i in range(n))
        for i in range(1, n, 2):  # 4-dof agents: yaw-only attitude
            yaw = rng.uniform(-np.pi, np.pi)
            q[i] = [np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)]
        fw = GeneralizedFramework(SensingGraph.from_edges(n, sorted(edges)), p, q, kinds)
        if analyze(fw, method="sparse").infinitesimally_rigid:
            break
        degree += 1
    b_star = bearings(fw.with_configuration(rng.uniform(-10.0, 10.0, (n, 3))))
    return fw, b_star


def _step_setup(quick: bool):
    fw, b_star = heterogeneous_sparse_framework()
    topo = edge_topology(fw.graph)
    sel = selection_arrays(fw.actuation)

    def run() -> None:
        b, d = true_bearings(topo, fw.positions, fw.rotations)
        _, rel = relative_geometry(topo, fw.positions, fw.quaternions)
        sa_command(topo, sel, b, b_star, d, rel, 1.0)

    return run


def _matrix_setup(quick: bool):
    fw, b_star = heterogeneous_sparse_framework()

    def run() -> None:
        sa_command_matrix(fw, b_star, 1.0)

    return run


def _scenario_config(gain: float | None = None) -> dict:
    from hmas.scenarios.formation import FormationConfig, run_config

    c = FormationConfig()
    return run_config(c, "SA", c.k_c_init if gain is None else gain)


def _run_cpu_setup(quick: bool):
    from hmas.scenarios.formation.run import simulate_run

    cfg = _scenario_config()
    seeds = [11, 12] if quick else [11, 12, 13, 14, 15]

    def run() -> dict:
        cpu = 0.0
        sim = 0.0
        for s in seeds:
            t0 = time.process_time()
            res, _ = simulate_run(cfg, s)
            cpu += time.process_time() - t0
            sim += res.steps * cfg["scenario"]["dt"]
        return {"value": 1e3 * cpu / sim, "simulated_s": sim, "runs": len(seeds)}

    return run


def one_world_run(config: dict, run_index: int, seed: int) -> dict:
    """The formation run function without its batch entry point (the one-world baseline)."""
    from hmas.scenarios.formation import run_one

    return run_one(config, run_index, seed)


def _campaign(fn, runs: int, chunk: int | None):
    from hmas.campaign import CampaignOptions, run_campaign
    from hmas.sim.systems import formation_kernels as kernels

    cfg = _scenario_config()
    tmp = tempfile.TemporaryDirectory(prefix="hmas-bench-formation-")
    opts = CampaignOptions(workers=2, backend="process", progress=False, chunk_size=chunk)
    counter = [0]

    def run() -> dict:
        counter[0] += 1
        t0 = time.perf_counter()
        res = run_campaign("bench/formation_sa", fn, cfg, runs, 1000 + counter[0],
                           Path(tmp.name) / f"b{counter[0]}.db", opts)
        wall = time.perf_counter() - t0
        return {"value": wall * 100.0 / runs, "runs_measured": runs,
                "scaled_to_100": runs != 100, "failed": res.n_failed,
                "k_c": cfg["gain"], "chunk_size": chunk,
                "kernels": "numba" if chunk is not None and kernels.enabled() else "numpy"}

    run.close = tmp.cleanup  # type: ignore[attr-defined]
    return run


def _campaign_one_world_setup(quick: bool):
    return _campaign(one_world_run, 10 if quick else 100, None)


def _campaign_setup(quick: bool):
    from hmas.scenarios.formation import run_one
    from hmas.sim.systems.formation import warm_up_kernels

    warm_up_kernels()  # load the optional compiled kernels once; forked workers inherit them
    runs = 10 if quick else 100
    return _campaign(run_one, runs, runs // 2)  # one batched chunk per worker


def _interleaved_setup(quick: bool):
    """Same runs, in this process: one-world loop then one batched call, alternately."""
    from hmas.scenarios.formation.run import run_batch

    cfg = _scenario_config()
    runs = 6 if quick else 20
    items = [(i, 500 + i) for i in range(runs)]
    one_s: list[float] = []

    def run() -> dict:
        t0 = time.perf_counter()
        for i, sd in items:
            one_world_run(cfg, i, sd)
        t1 = time.perf_counter()
        run_batch(cfg, items)
        t2 = time.perf_counter()
        one_s.append(t1 - t0)
        return {"value": t2 - t1, "one_world_s": t1 - t0, "ratio": (t1 - t0) / (t2 - t1),
                "one_world_all_s": list(one_s), "runs": runs}

    return run


def _kernels_setup(quick: bool):
    """One batched chunk of SA runs with the compiled kernels and with the numpy path,
    interleaved, CPU time of each (the ratio is the kernels' gain; the metrics must agree)."""
    from hmas.scenarios.formation.run import run_batch
    from hmas.sim.systems import formation_kernels as kernels
    from hmas.sim.systems.formation import warm_up_kernels

    cfg = _scenario_config()
    items = [(i, 1000 + i) for i in range(10 if quick else 50)]
    on = warm_up_kernels()

    def run() -> dict:
        out: dict = {}
        for fused in ((True, False) if on else (False,)):
            old = kernels.set_enabled(fused)
            try:
                t0 = time.process_time()
                res = run_batch(cfg, items)
                out[fused] = (time.process_time() - t0, res)
            finally:
                kernels.set_enabled(old)
        cpu = out[on][0]
        extra = {"value": cpu, "runs": len(items), "kernels": "numba" if on else "numpy"}
        if on:
            extra |= {"numpy_cpu_s": out[False][0], "ratio": out[False][0] / cpu,
                      "same_metrics": out[True][1] == out[False][1]}
        return extra

    return run


register_benchmark(Benchmark(
    name="formation_sa_step_n100_matrix", setup=_matrix_setup, unit="ms", repeat=20,
    quick_repeat=5,
    description="SA law as k_c B_G^T b* with the sparse rigidity matrix rebuilt, n = 100",
))
register_benchmark(Benchmark(
    name="formation_sa_step_n100", setup=_step_setup, unit="ms", repeat=50, quick_repeat=10,
    baseline="formation_sa_step_n100_matrix",
    description="one SA step (2.25), edge-vectorised, n = 100 heterogeneous agents, ~400 edges",
))
register_benchmark(Benchmark(
    name="formation_sa_run_cpu", setup=_run_cpu_setup, unit="ms/sim-s", target=10.0, repeat=1,
    quick_repeat=1, warmup=0,
    description="CPU ms per simulated second, noisy 7-agent SA run of the formation experiment",
))
register_benchmark(Benchmark(
    name="formation_sa_campaign_100_one_world", setup=_campaign_one_world_setup, unit="s",
    repeat=1, quick_repeat=1, warmup=0, trace_memory=False,
    description="100 SA runs, one world per run, on 2 workers (quick: 10 runs, x10)",
))
register_benchmark(Benchmark(
    name="formation_sa_campaign_100", setup=_campaign_setup, unit="s", target=1.0, repeat=1,
    quick_repeat=1, warmup=0, baseline="formation_sa_campaign_100_one_world",
    trace_memory=False,
    description="100 SA runs through the campaign's batch entry point (one batched chunk "
                "per worker, 2 workers; quick: 10 runs, x10)",
))
register_benchmark(Benchmark(
    name="formation_sa_batch_kernels", setup=_kernels_setup, unit="s", repeat=3,
    quick_repeat=1, warmup=0,
    description="CPU s of one batched chunk of 50 SA runs with the optional Numba kernels; "
                "extra: the numpy path's CPU s interleaved, the ratio and whether the "
                "metrics agree (quick: 10 runs)",
))
register_benchmark(Benchmark(
    name="formation_sa_batch_inproc", setup=_interleaved_setup, unit="s", repeat=3,
    quick_repeat=1, warmup=0,
    description="20 SA runs in this process, batched; extra: the same runs one world at a "
                "time measured interleaved with it, and the ratio (quick: 6 runs)",
))
