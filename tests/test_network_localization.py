"""Bearing-only network self-localization (hmas.estimation.network_localization)."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.errors import NotRigidError
from hmas.estimation.network_localization import (
    centralized_solution,
    localizability,
    localization_step,
    localize_network,
    problem_from_positions,
)


def _net(n: int, rng: np.random.Generator, planar: bool = False):
    p = rng.uniform(-3, 3, (n, 2 if planar else 3))
    edges = {(i, (i + 1) % n) for i in range(n)} | {(i, (i + 2) % n) for i in range(n)}
    return p, sorted(edges)


@pytest.mark.parametrize("planar", [False, True])
def test_distributed_matches_centralized_and_truth(planar):
    rng = np.random.default_rng(5)
    p, edges = _net(8, rng, planar)
    prob = problem_from_positions(p, edges, anchors=[0, 3])
    localizability(prob, p)
    central = centralized_solution(prob)
    p3 = np.column_stack([p, np.zeros(len(p))]) if planar else p
    np.testing.assert_allclose(central, p3, atol=1e-9)
    res = localize_network(prob)
    assert res.converged
    assert np.abs(res.positions - central).max() <= 1e-8
    # on noisy bearings the distributed law still converges to the least-squares solution,
    # which is then off the truth
    noisy = problem_from_positions(p, edges, [0, 3], np.random.default_rng(1), np.deg2rad(1.0))
    res = localize_network(noisy)
    c = centralized_solution(noisy)
    assert res.converged and np.abs(res.positions - c).max() <= 1e-8
    assert np.abs(c - p3).max() > 1e-4


def test_one_step_uses_neighbours_only():
    rng = np.random.default_rng(2)
    p, edges = _net(8, rng)
    prob = problem_from_positions(p, edges, [0, 1])
    x = rng.standard_normal((8, 3))
    y = localization_step(prob, x)
    nbrs = {j for i, j in edges if i == 4} | {i for i, j in edges if j == 4}
    far = [k for k in range(8) if k not in nbrs | {4}]
    x2 = x.copy()
    x2[far] += 10.0  # moving non-neighbours leaves agent 4's update unchanged
    np.testing.assert_array_equal(localization_step(prob, x2)[4], y[4])
    np.testing.assert_array_equal(y[[0, 1]], x[[0, 1]])  # anchors keep their positions


def test_reports_when_the_graph_cannot_localize():
    rng = np.random.default_rng(3)
    p, _ = _net(6, rng)
    path = [(i, i + 1) for i in range(5)]  # a path of bearings is flexible in R^3
    prob = problem_from_positions(p, path, [0, 5])
    with pytest.raises(NotRigidError, match="cannot localize"):
        localizability(prob, p)
    with pytest.raises(NotRigidError, match="at least 2"):
        localizability(problem_from_positions(p, path, [0]), p)


def test_monte_carlo_covariance_matches_linearized_prediction():
    rng = np.random.default_rng(7)
    p, edges = _net(7, rng, planar=True)
    sigma = np.deg2rad(1.0)
    est = np.array([centralized_solution(problem_from_positions(p, edges, [0, 3], rng, sigma))
                    for _ in range(400)])
    err = est[:, :, :2].reshape(400, -1) - p.reshape(-1)
    # linearised prediction from finite differences of the LS map in the bearing angles
    base = problem_from_positions(p, edges, [0, 3])
    ang = np.arctan2(base.world_bearings[:, 1], base.world_bearings[:, 0])
    J = []
    for k in range(len(ang)):
        out = []
        for s in (1, -1):
            a = ang.copy()
            a[k] += s * 1e-6
            g = np.column_stack([np.cos(a), np.sin(a), np.zeros_like(a)])
            prob = type(base)(base.n, base.edges, g, base.anchors, base.anchor_positions)
            out.append(centralized_solution(prob)[:, :2].reshape(-1))
        J.append((out[0] - out[1]) / 2e-6)
    J = np.array(J).T
    pred = sigma**2 * np.trace(J @ J.T)
    emp = float(np.mean(np.sum(err**2, axis=1)))
    assert abs(emp / pred - 1.0) < 0.1
