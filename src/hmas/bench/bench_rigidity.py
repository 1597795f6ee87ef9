"""Rigidity test benchmarks: n = 10, 100, 1000 agents on sparse random graphs.

Each run times ``analyze(fw, method="sparse")`` (trivial motions in closed form, ``B^T B + s I``
factorised by SuperLU in symmetric mode, deflated Lanczos for the kernel) and reports the
verdict beside the time; a run whose framework is not found rigid raises, so a benchmark
cannot pass by computing the wrong answer fast. Target: 5 s at n = 1000 (issue 2).

Scale (issue 15): ``rigidity_sparse_knn_n10000`` analyses 10^4 fully actuated agents, each
sensing its 6 nearest neighbours (a formation-like graph; target 60 s), and must find them
rigid (full set only, skipped by ``--quick``); ``rigidity_refusal_n100000`` builds 10^5
agents (random out-degree 6) and times ``analyze`` until its up-front refusal (above
:data:`hmas.rigidity.analysis.SPARSE_MAX_COLUMNS`); a run that does not refuse with a message
naming the limit raises, so the row shows that the refusal costs no work.
"""

from __future__ import annotations

import time

import numpy as np

from hmas.bench.harness import Benchmark, SkipBenchmark, register_benchmark
from hmas.errors import InvalidConfigError, SolverError
from hmas.rigidity import GeneralizedFramework, SensingGraph, analyze

__all__ = ["random_sparse_framework", "large_random_framework", "knn_framework"]


def random_sparse_framework(n: int, degree: int = 4, seed: int = 0) -> GeneralizedFramework:
    """Fully actuated agents at random positions, each sensing ``degree`` random others.

    Positions uniform in ``[-10, 10]^3`` m, attitudes uniform on S³, ``n · degree`` directed
    edges; with ``degree = 4`` such frameworks are infinitesimally bearing rigid.
    """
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


def large_random_framework(n: int, degree: int = 6, seed: int = 0) -> GeneralizedFramework:
    """Like :func:`random_sparse_framework` (out-degree ``<= degree``), vectorised for
    10^5 agents (duplicate draws are dropped, so some agents have fewer out-edges)."""
    rng = np.random.default_rng(seed)
    p = rng.uniform(-10.0, 10.0, (n, 3))
    i = np.repeat(np.arange(n), degree)
    j = (i + rng.integers(1, n, size=i.size)) % n  # never i itself
    edges = np.unique(np.column_stack([i, j]), axis=0)
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return GeneralizedFramework(SensingGraph(n, edges), p, q, ("uav",) * n)


def knn_framework(n: int, k: int = 6, seed: int = 0) -> GeneralizedFramework:
    """``n`` fully actuated agents uniform in a cube of volume ``n`` m³ (unit density), each
    sensing its ``k`` nearest neighbours (out-degree ``k``), random attitudes."""
    from scipy.spatial import cKDTree

    rng = np.random.default_rng(seed)
    p = rng.uniform(0.0, n ** (1.0 / 3.0), (n, 3))
    _, idx = cKDTree(p).query(p, k=k + 1)
    edges = np.column_stack([np.repeat(np.arange(n), k), idx[:, 1:].ravel()])
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    return GeneralizedFramework(SensingGraph(n, edges), p, q, ("uav",) * n)


def _setup_refusal(n: int):
    def setup(quick: bool):
        fw = large_random_framework(n)

        def run() -> dict:
            t0 = time.perf_counter()
            try:
                analyze(fw)
            except InvalidConfigError as err:
                if "accepts up to" not in str(err):
                    raise
                return {"value": time.perf_counter() - t0, "commands": fw.c}
            raise SolverError(f"n={n}: expected an up-front refusal naming the size limit")

        return run
    return setup


def _setup(n: int, build=random_sparse_framework, full_only: bool = False):
    """Time ``analyze(build(n), method="sparse")``; raise unless it is IBR with 7 trivial
    motions. ``full_only`` rows are skipped by ``hmas bench --quick``."""
    def setup(quick: bool):
        if quick and full_only:
            raise SkipBenchmark(f"n={n} takes ~20 s; in the full set only (hmas bench "
                                "without --quick)")
        fw = build(n)

        def run() -> dict:
            t0 = time.perf_counter()
            rep = analyze(fw, method="sparse")
            dt = time.perf_counter() - t0
            if not rep.infinitesimally_rigid or rep.kernel_dim != 7:
                raise SolverError(
                    f"benchmark framework n={n} analysed as {rep.reason or 'not rigid'} "
                    f"(kernel {rep.kernel_dim}); expected IBR with 7 trivial motions"
                )
            return {"value": dt, "commands": rep.n_commands, "rank": rep.rank,
                    "kernel_dim": rep.kernel_dim, "rigidity_index": rep.rigidity_index}

        return run
    return setup


for _n, _target, _rep in ((10, None, 20), (100, None, 10), (1000, 5.0, 3)):
    register_benchmark(Benchmark(
        name=f"rigidity_sparse_n{_n}", setup=_setup(_n), unit="s",
        target=_target, repeat=_rep, quick_repeat=1 if _n == 1000 else 3,
        warmup=0 if _n == 1000 else 1,
        description=f"IBR test (sparse method) of {_n} fully actuated agents, out-degree 4",
    ))

register_benchmark(Benchmark(
    name="rigidity_sparse_knn_n10000", setup=_setup(10_000, knn_framework, full_only=True),
    unit="s", target=60.0,
    repeat=1, quick_repeat=1, warmup=0,
    description="IBR test of 10^4 fully actuated agents, each sensing its 6 nearest neighbours",
))
register_benchmark(Benchmark(
    name="rigidity_refusal_n100000", setup=_setup_refusal(100_000), unit="s", target=1.0,
    repeat=3, quick_repeat=1, warmup=0,
    description="10^5 fully actuated agents, out-degree 6: time to the up-front refusal "
                "(above SPARSE_MAX_COLUMNS)",
))
