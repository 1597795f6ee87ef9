"""Benchmarks of distributed localization and moving-target tracking (issue 17).

* ``distributed_consensus_round_1000`` [ms]: one consensus round ``X <- W X`` of the 9 numbers
  each seeker sends, for 1000 seekers on a k-nearest (k = 6) graph (sparse Metropolis
  weights); the time of 50 rounds divided by 50 (quick: 10). Target 5 ms.
* ``distributed_iwls_100_knn`` [ms]: a whole distributed localization of 100 seekers on a
  k-nearest (k = 4) graph, rounds from the bound ``ρ^r <= 1e-6``.
* ``tracker_update_10`` [ms]: one :class:`~hmas.estimation.tracking.BearingEKF` predict + update
  with 10 seekers; the time of 500 cycles divided by 500 (quick: 100). Target 0.2 ms. The
  process CPU time per cycle is reported beside it (``cpu_ms``: on a loaded machine the wall
  time mostly measures waiting for a core).
"""

from __future__ import annotations

import time

import numpy as np

from hmas.bench.harness import Benchmark, register_benchmark
from hmas.estimation.distributed import consensus, distributed_localize, knn_graph
from hmas.estimation.localization import bearing_function
from hmas.estimation.tracking import BearingEKF
from hmas.geometry import isotropic_cov, perturb_bearings

__all__: list[str] = []

_SIGMA = float(np.pi / 180.0)


def _shell(n: int, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    u = rng.normal(size=(n, 3))
    P = 15.0 * u / np.linalg.norm(u, axis=1, keepdims=True)
    return P, perturb_bearings(bearing_function(np.zeros(3), P), isotropic_cov(_SIGMA), rng)


def _setup_round(quick: bool):
    P, _ = _shell(1000)
    W = knn_graph(P, 6).weights
    X = np.random.default_rng(1).normal(size=(1000, 9))
    m = 10 if quick else 50

    def run() -> float:
        t0 = time.perf_counter()
        consensus(W, X, m)
        return (time.perf_counter() - t0) * 1e3 / m

    return run


def _setup_iwls(quick: bool):
    P, B = _shell(100)
    g = knn_graph(P, 4)
    g.mixing_rate  # noqa: B018 - the spectral bound once, outside the timing

    def run() -> None:
        distributed_localize(P, B, g, sigma=_SIGMA, consensus_tol=1e-6)

    return run


def _setup_tracker(quick: bool):
    P, B = _shell(10)
    ekf = BearingEKF(0.05, _SIGMA)
    ekf.initialize(P, B, v_sigma=2.0)
    m = 100 if quick else 500

    def run() -> dict:
        t0, c0 = time.perf_counter(), time.process_time()
        for _ in range(m):
            ekf.predict(0.1)
            ekf.update(P, B)
        return {"value": (time.perf_counter() - t0) * 1e3 / m,
                "cpu_ms": (time.process_time() - c0) * 1e3 / m}

    return run


register_benchmark(Benchmark(
    name="distributed_consensus_round_1000", setup=_setup_round, unit="ms", target=5.0,
    repeat=10, quick_repeat=3,
    description="one consensus round (9 floats per seeker), 1000 seekers, knn k = 6",
))
register_benchmark(Benchmark(
    name="distributed_iwls_100_knn", setup=_setup_iwls, unit="ms", repeat=5, quick_repeat=2,
    description="distributed IWLS, 100 seekers, knn k = 4, rounds from rho^r <= 1e-6",
))
register_benchmark(Benchmark(
    name="tracker_update_10", setup=_setup_tracker, unit="ms", target=0.2, repeat=10,
    quick_repeat=3, description="BearingEKF predict + update, 10 seekers",
))
