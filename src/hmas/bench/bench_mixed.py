"""Heterogeneous sensing and network localization benchmarks (issue 16).

``rigidity_mixed_n1000``: ``analyze(fw, method="sparse")`` of 1000 fully actuated agents with
mixed measurements (:func:`mixed_framework`: bearings on out-degree 4, a distance on one
edge in four, an angle at every agent); a run whose framework is not found rigid raises, so
the row cannot pass by computing the wrong answer fast. Target 5 s.

``rigidity_mixed_heading_n1000``: the same with a relative heading on every fourth edge
(offset by two from the distances), so all four kinds are present; target 5 s.

``network_localization_step_n1000``: one distributed bearing-only localization update
(:func:`hmas.estimation.network_localization.localization_step` with the operator built once)
for 1000 agents on the same graph; target 10 ms.
"""

from __future__ import annotations

import time

import numpy as np

from hmas.bench.bench_rigidity import random_sparse_framework
from hmas.bench.harness import Benchmark, register_benchmark
from hmas.errors import SolverError
from hmas.estimation.network_localization import LocalizationOperator, problem_from_positions
from hmas.rigidity import GeneralizedFramework, MixedSensing, analyze

__all__ = ["mixed_framework"]


def mixed_framework(n: int, seed: int = 0, headings: bool = False) -> GeneralizedFramework:
    """:func:`hmas.bench.bench_rigidity.random_sparse_framework` (bearings, out-degree 4)
    with a distance on every fourth edge and, at every agent, the angle between its first two
    sensed neighbours; with ``headings``, a relative heading on every fourth edge from the
    third."""
    fw = random_sparse_framework(n, 4, seed)
    e = fw.graph.edges
    dist = e[::4]
    first = np.flatnonzero(np.r_[True, e[1:, 0] != e[:-1, 0]])
    ang = np.column_stack([e[first, 0], e[first, 1], e[first + 1, 1]])
    head = e[2::4] if headings else None
    return fw.with_sensing(MixedSensing(n, dist, ang, head))


def _setup_rigidity(n: int, headings: bool = False):
    def setup(quick: bool):
        fw = mixed_framework(n, headings=headings)

        def run() -> dict:
            t0 = time.perf_counter()
            rep = analyze(fw, method="sparse")
            dt = time.perf_counter() - t0
            if not rep.infinitesimally_rigid or rep.kernel_dim != rep.trivial_dim:
                raise SolverError(f"mixed benchmark framework (n={n}) not found rigid: "
                                  f"{rep.reason}")
            return {"value": dt, "rank": rep.rank, "rows": rep.rows_by_measure}

        return run
    return setup


def _setup_step(n: int):
    def setup(quick: bool):
        fw = random_sparse_framework(n, 4, 0)
        prob = problem_from_positions(fw.positions, fw.graph.edges, [0, 1])
        op = LocalizationOperator(prob)
        x = np.random.default_rng(0).standard_normal(3 * n)

        def run() -> None:
            op(x)

        return run
    return setup


register_benchmark(Benchmark(
    name="rigidity_mixed_n1000", setup=_setup_rigidity(1000), unit="s", target=5.0,
    repeat=3, quick_repeat=1, warmup=0,
    description="IBR test (sparse) of 1000 fully actuated agents: bearings (out-degree 4), "
                "distances on 1/4 of the edges, one angle per agent",
))
register_benchmark(Benchmark(
    name="rigidity_mixed_heading_n1000", setup=_setup_rigidity(1000, True), unit="s",
    target=5.0, repeat=3, quick_repeat=1, warmup=0,
    description="the same IBR test with a relative heading on 1/4 of the edges (bearing, "
                "distance, angle and heading rows)",
))
register_benchmark(Benchmark(
    name="network_localization_step_n1000", setup=_setup_step(1000), unit="s", target=0.01,
    repeat=20, quick_repeat=10, warmup=2,
    description="one distributed bearing-only localization update, 1000 agents, out-degree 4",
))
