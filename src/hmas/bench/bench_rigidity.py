"""Rigidity test benchmarks: n = 10, 100, 1000 agents on sparse random graphs.

Each run times ``analyze(fw, method="sparse")`` (trivial motions in closed form, ``B^T B + s I``
factorised by SuperLU in symmetric mode, deflated Lanczos for the kernel) and reports the
verdict beside the time; a run whose framework is not found rigid raises, so a benchmark
cannot pass by computing the wrong answer fast. Target: 5 s at n = 1000 (issue 2).

Scale (issues 15 and 18): ``rigidity_sparse_knn_n10000`` (target 2 s) and
``rigidity_sparse_knn_n100000`` (target 30 s, full set only) analyse 10^4 / 10^5 fully
actuated agents, each sensing its 6 nearest neighbours (a formation-like graph), and must
find them rigid; ``analyze`` proves it with the local certificate (seed clusters grown agent
by agent and merged, see :func:`hmas.rigidity.analysis._local_certificate`), ``O(m)`` work,
so the rows report ``method`` in ``extra``. They run with BLAS pinned to one thread
(:func:`hmas.campaign.blas.blas_threads`; the certificate's dense blocks are at most a few
hundred columns, where a second BLAS thread only adds contention); ``extra`` also has the
time of the same call with the default BLAS pool (``seconds_default_blas``) for the 10^4 row.
``rigidity_refusal_n100000`` builds 10^5 agents on a *random* graph (out-degree 6, no local
rigid structure) and times ``analyze`` until it refuses (the certificate stops, and the
global method accepts up to :data:`hmas.rigidity.analysis.SPARSE_MAX_COLUMNS`); a run that
does not refuse with a message naming the limit raises.
"""

from __future__ import annotations

import time
from contextlib import nullcontext

import numpy as np

from hmas.bench.harness import Benchmark, SkipBenchmark, register_benchmark
from hmas.campaign.blas import blas_threads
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


def _setup(n: int, build=random_sparse_framework, full_only: bool = False,
           pin_blas: bool = False, compare_default: bool = False):
    """Time ``analyze(build(n), method="sparse")``; raise unless it is IBR with 7 trivial
    motions. ``full_only`` rows are skipped by ``hmas bench --quick``; ``pin_blas`` runs the
    call with one BLAS thread, ``compare_default`` also times it once with the default pool."""
    def setup(quick: bool):
        if quick and full_only:
            raise SkipBenchmark(f"n={n} takes tens of seconds; in the full set only (hmas "
                                "bench without --quick)")
        fw = build(n)

        def once():
            t0 = time.perf_counter()
            rep = analyze(fw, method="sparse")
            return rep, time.perf_counter() - t0

        def run() -> dict:
            with blas_threads(1) if pin_blas else nullcontext():
                rep, dt = once()
            if not rep.infinitesimally_rigid or rep.kernel_dim != 7:
                raise SolverError(
                    f"benchmark framework n={n} analysed as {rep.reason or 'not rigid'} "
                    f"(kernel {rep.kernel_dim}); expected IBR with 7 trivial motions"
                )
            out = {"value": dt, "commands": rep.n_commands, "rank": rep.rank,
                   "kernel_dim": rep.kernel_dim, "method": rep.method,
                   "sv_margin": rep.sv_margin}
            if np.isfinite(rep.rigidity_index):
                out["rigidity_index"] = rep.rigidity_index
            if compare_default:
                out["seconds_default_blas"] = once()[1]
            return out

        return run
    return setup


for _n, _target, _rep in ((10, None, 20), (100, None, 10), (1000, 5.0, 3)):
    register_benchmark(Benchmark(
        name=f"rigidity_sparse_n{_n}", setup=_setup(_n), unit="s",
        target=_target, repeat=_rep, quick_repeat=1 if _n == 1000 else 3,
        warmup=0 if _n == 1000 else 1,
        description=f"IBR test (sparse method) of {_n} fully actuated agents, out-degree 4",
    ))

for _n, _target, _full, _rep in ((10_000, 2.0, False, 3), (100_000, 30.0, True, 1)):
    register_benchmark(Benchmark(
        name=f"rigidity_sparse_knn_n{_n}",
        setup=_setup(_n, knn_framework, full_only=_full, pin_blas=True,
                     compare_default=not _full),
        unit="s", target=_target, repeat=_rep, quick_repeat=1, warmup=0, trace_memory=False,
        description=f"IBR test of {_n} fully actuated agents, each sensing its 6 nearest "
                    "neighbours (local certificate, BLAS 1 thread)",
    ))
register_benchmark(Benchmark(
    name="rigidity_refusal_n100000", setup=_setup_refusal(100_000), unit="s", target=None,
    repeat=1, quick_repeat=1, warmup=0, trace_memory=False,
    description="10^5 fully actuated agents on a random graph (out-degree 6): time until "
                "analyze refuses (no local certificate, above SPARSE_MAX_COLUMNS)",
))
