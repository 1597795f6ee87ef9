"""Batched active sensing (issue 18): B worlds in one BatchSimulation give each world's
one-world result (same seeds) to 1e-12, leave the generators in the same state, and stop a
world whose localization fails without touching the others."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.control.active_sensing import active_sensing_control, active_sensing_control_batch
from hmas.errors import InvalidInputError
from hmas.scenarios.localization.config import SCENARIOS
from hmas.sim.systems.active_sensing import (
    ActiveSensingParams,
    run_active_sensing,
    run_active_sensing_batch,
)

S_A = np.asarray(SCENARIOS["S_a"])
SIGMA = float(np.deg2rad(1.0))
FIELDS = ("seekers", "estimates", "bearings", "J_estimate", "cond_estimate", "J_true",
          "cond_true", "reward", "distance_to_estimate", "motion_distance_change")


def _close(a, b) -> None:
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert a.shape == b.shape
    assert np.all(np.abs(a - b) <= 1e-12 * np.maximum(1.0, np.abs(b)))


@pytest.mark.parametrize("noise", [{"sigma": SIGMA},
                                   {"cov": np.diag([1.0, 2.0, 0.5]) * SIGMA**2}])
def test_batched_worlds_equal_one_world_runs_with_the_same_seeds(noise):
    seeds = [3, 11, 12, 40]
    starts = np.stack([S_A + 0.5 * k for k in range(len(seeds))])  # one start per world
    params = ActiveSensingParams(duration=2.0)
    r_one = [np.random.default_rng(s) for s in seeds]
    one = [run_active_sensing(starts[k], np.zeros(3), r_one[k], params=params, seed=s, **noise)
           for k, s in enumerate(seeds)]
    r_bat = [np.random.default_rng(s) for s in seeds]
    bat = run_active_sensing_batch(starts, np.zeros(3), r_bat, params=params, seeds=seeds,
                                   **noise)
    for a, b in zip(one, bat):
        assert b.seed == a.seed and b.stop_reason == a.stop_reason == "timeout"
        assert np.array_equal(a.iterations, b.iterations)
        assert np.array_equal(a.converged, b.converged) and np.array_equal(a.t, b.t)
        for f in FIELDS:
            _close(getattr(b, f), getattr(a, f))
    for g1, g2 in zip(r_one, r_bat):  # the generators continue as after the one-world runs
        assert g1.bit_generator.state == g2.bit_generator.state


def test_a_failing_world_stops_alone():
    bad = np.array([[-10.0, 0, 0], [-5.0, 0, 0], [-2.0, 0, 0]])  # collinear with the target
    good = S_A[:3]
    params = ActiveSensingParams(duration=1.0)
    out = run_active_sensing_batch(np.stack([good, bad]), np.zeros(3),
                                   [np.random.default_rng(1), np.random.default_rng(2)],
                                   sigma=1e-9, params=params)
    ref = run_active_sensing(good, np.zeros(3), np.random.default_rng(1), sigma=1e-9,
                             params=params)
    assert out[1].stop_reason == "localization_failed" and out[1].t.size <= 1
    assert out[0].stop_reason == "timeout"
    _close(out[0].estimates, ref.estimates)


def test_batch_controller_equals_the_one_world_law_and_bad_input():
    rng = np.random.default_rng(0)
    S = rng.normal(size=(6, 5, 3)) * 10
    E = rng.normal(size=(6, 3))
    for reward, k in (("det", 0.002), ("trace", 1.0), ("max_eig", 1.0)):
        U = active_sensing_control_batch(E, S, k, sigma=SIGMA, reward=reward)
        ref = np.stack([active_sensing_control(E[b], S[b], k, sigma=SIGMA, reward=reward)
                        for b in range(6)])
        _close(U, ref)
    with pytest.raises(InvalidInputError, match="rngs"):
        run_active_sensing_batch(S_A, np.zeros(3), [0, 1], sigma=SIGMA)
    with pytest.raises(InvalidInputError, match="estimates must be"):
        active_sensing_control_batch(E[0], S, 0.002, sigma=SIGMA)
