"""Localization benchmarks (issue 4).

* ``iwls_batch_1000`` [ms]: :func:`hmas.estimation.localization.localize_batch` on 1000 noisy
  trials of S_a (σ = 1°, ε = 1e-4 m, line initialisation included). Target 50 ms. Baseline:
* ``iwls_scipy_least_squares_1000`` [ms per 1000 trials]: the same data and weights, one
  ``scipy.optimize.least_squares`` call per trial (method ``"lm"``, analytic Jacobian (3.12),
  same line initialisation, ``xtol`` on the step). In ``--quick`` mode it solves the first 200
  trials and reports the time scaled to 1000 (linear in the number of trials).
* ``localization_validation_3x1000`` [s]: the whole §3.5.1 validation for S_a, S_b, S_c with
  N = 1000 each (noise draws, batched solves, statistics), as run by
  ``hmas reproduce localization``. Target 1 s.
* ``active_sensing_30s`` [s]: the §3.5.3 closed loop from S_a (T = 0.1 s, k = 0.002, reward
  det, 30 s = 301 samples of measure / re-estimate / move), as run by
  ``hmas reproduce localization``.
* ``active_sensing_one_world_100`` [s]: 100 closed loops of ``active_sensing_30s`` shortened
  to 5 s (51 samples; quick: 1 s), seeds 0-99, one world at a time;
* ``active_sensing_batch_100`` [s]: the same 100 loops in one batched run
  (:func:`hmas.sim.systems.active_sensing.run_active_sensing_batch`, same results to 1e-12);
  baseline the row above, the ratio is the batching speed-up.
"""

from __future__ import annotations

import time

import numpy as np

from hmas.bench.harness import Benchmark, register_benchmark
from hmas.estimation.localization import (
    bearing_function,
    bearing_jacobian,
    line_initialization,
    localize_batch,
)
from hmas.geometry import isotropic_cov, perturb_bearings

__all__ = ["benchmark_data", "scipy_localize"]

_SIGMA = float(np.pi / 180.0)
_S_A = np.array([(-15.0, 0.0, 0.0), (-15.0, 3.0, 0.0), (-15.0, 0.0, -1.0)])


def benchmark_data(n_trials: int = 1000, seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """Seekers S_a (3, 3) and ``n_trials`` noisy bearing sets (n_trials, 3, 3), σ = 1°."""
    b = bearing_function(np.zeros(3), _S_A)
    rng = np.random.default_rng(seed)
    B = perturb_bearings(np.broadcast_to(b, (n_trials, 3, 3)), isotropic_cov(_SIGMA), rng)
    return _S_A.copy(), B


def scipy_localize(seekers: np.ndarray, bearings: np.ndarray, sigma: float,
                   eps: float = 1e-4) -> np.ndarray:
    """Baseline: one ``scipy.optimize.least_squares`` per trial on (3.11), shape (N, 3)."""
    from scipy.optimize import least_squares

    w = 1.0 / sigma

    def fun(p, bt):
        return w * (bt - bearing_function(p, seekers)).ravel()

    def jac(p, bt):
        return -w * bearing_jacobian(p, seekers)

    out = np.empty((bearings.shape[0], 3))
    for k, bt in enumerate(bearings):
        p0 = line_initialization(seekers, bt)
        out[k] = least_squares(fun, p0, jac=jac, args=(bt,), method="lm", xtol=1e-8,
                               ftol=1e-12, gtol=1e-12).x
    return out


def _setup_batch(quick: bool):
    P, B = benchmark_data(1000)

    def run() -> None:
        localize_batch(P, B, sigma=_SIGMA)

    return run


def _setup_scipy(quick: bool):
    P, B = benchmark_data(1000)
    m = 200 if quick else 1000
    Bm = B[:m]

    def run() -> float:
        t0 = time.perf_counter()
        scipy_localize(P, Bm, _SIGMA)
        return (time.perf_counter() - t0) * 1e3 * (1000 / m)

    return run


def _setup_validation(quick: bool):
    from hmas.scenarios.localization import run_validation

    def run() -> None:
        run_validation(1000, 2024, _SIGMA)

    return run


def _setup_active_sensing(quick: bool):
    from hmas.sim.systems.active_sensing import ActiveSensingParams, run_active_sensing

    def run() -> None:
        run_active_sensing(_S_A, np.zeros(3), np.random.default_rng(2024), sigma=_SIGMA,
                           params=ActiveSensingParams(duration=30.0))

    return run


def _setup_active_sensing_100(batched: bool):
    def setup(quick: bool):
        from hmas.sim.systems.active_sensing import (
            ActiveSensingParams,
            run_active_sensing,
            run_active_sensing_batch,
        )

        params = ActiveSensingParams(duration=1.0 if quick else 5.0)
        seeds = range(100)

        def run() -> None:
            rngs = [np.random.default_rng(s) for s in seeds]
            if batched:
                run_active_sensing_batch(_S_A, np.zeros(3), rngs, sigma=_SIGMA, params=params)
            else:
                for g in rngs:
                    run_active_sensing(_S_A, np.zeros(3), g, sigma=_SIGMA, params=params)

        return run

    return setup


register_benchmark(Benchmark(
    name="iwls_scipy_least_squares_1000", setup=_setup_scipy, unit="ms", repeat=3,
    quick_repeat=1, warmup=0,
    description="1000 S_a trials, one scipy.optimize.least_squares (lm) per trial "
                "(quick: 200 trials, scaled to 1000)",
))
register_benchmark(Benchmark(
    name="iwls_batch_1000", setup=_setup_batch, unit="ms", target=50.0,
    baseline="iwls_scipy_least_squares_1000", repeat=20, quick_repeat=5,
    description="Algorithm 1 batched over 1000 S_a trials (sigma = 1 deg, eps = 1e-4 m)",
))
register_benchmark(Benchmark(
    name="localization_validation_3x1000", setup=_setup_validation, unit="s", target=1.0,
    repeat=5, quick_repeat=2,
    description="§3.5.1 validation: S_a, S_b, S_c x 1000 trials (draws, solves, statistics)",
))
register_benchmark(Benchmark(
    name="active_sensing_30s", setup=_setup_active_sensing, unit="s", repeat=5,
    quick_repeat=2,
    description="§3.5.3 active sensing from S_a, 30 s (301 samples: measure, IWLS, move)",
))
register_benchmark(Benchmark(
    name="active_sensing_one_world_100", setup=_setup_active_sensing_100(False), unit="s",
    repeat=3, quick_repeat=1, warmup=0, trace_memory=False,
    description="100 active-sensing loops from S_a, 5 s each (quick: 1 s), one at a time",
))
register_benchmark(Benchmark(
    name="active_sensing_batch_100", setup=_setup_active_sensing_100(True), unit="s",
    baseline="active_sensing_one_world_100", repeat=3, quick_repeat=1,
    description="the same 100 loops as one batched run (B = 100 worlds, same results)",
))
