"""Rigidity test benchmarks: n = 10, 100, 1000 agents on sparse random graphs."""

from __future__ import annotations

import numpy as np

from hmas.bench.harness import Benchmark, register_benchmark
from hmas.rigidity import GeneralizedFramework, SensingGraph, analyze


def random_sparse_framework(n: int, degree: int = 4, seed: int = 0) -> GeneralizedFramework:
    """Fully actuated agents at random positions, each sensing ``degree`` random others."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-10.0, 10.0, (n, 3))
    edges = set()
    for i in range(n):
        others = np.delete(np.arange(n), i)
        for j in rng.choice(others, min(degree, n - 1), replace=False):
            edges.add((i, int(j)))
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return GeneralizedFramework(SensingGraph.from_edges(n, sorted(edges)), p, q, ("uav",) * n)


def _setup(n: int):
    def setup(quick: bool):
        fw = random_sparse_framework(n)

        def run() -> None:
            analyze(fw, method="sparse")

        return run
    return setup


for _n, _target, _rep in ((10, None, 20), (100, None, 10), (1000, 5.0, 3)):
    register_benchmark(Benchmark(
        name=f"rigidity_sparse_n{_n}", setup=_setup(_n), unit="s",
        target=_target, repeat=_rep, quick_repeat=1 if _n == 1000 else 3,
        description=f"IBR test (sparse method) of {_n} fully actuated agents, out-degree 4",
    ))
