"""Bearing-only network localization with 0 or 1 anchors: up to the trivial motions."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.errors import NotRigidError
from hmas.estimation.network_localization import (
    GAUGES,
    aligned_error,
    centralized_solution,
    localizability,
    localizability_summary,
    localize_up_to_trivial,
    problem_from_positions,
)


def _net(n: int, rng: np.random.Generator, planar: bool = False):
    p = rng.uniform(-3, 3, (n, 2 if planar else 3))
    d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(n) * 1e9
    edges = {tuple(sorted((i, int(j)))) for i in range(n) for j in np.argsort(d[i])[:6]}
    return p, sorted(edges)


@pytest.mark.parametrize("planar", [False, True])
@pytest.mark.parametrize("n", [8, 400])  # 400 agents: the sparse eigensolver path
def test_noiseless_zero_and_one_anchor_match_truth_up_to_trivial_motions(planar, n):
    rng = np.random.default_rng(n + planar)
    p, edges = _net(n, rng, planar)
    p3 = np.column_stack([p, np.zeros(n)]) if planar else p
    assert localizability_summary(problem_from_positions(p, edges, []), p)[
        "infinitesimally_rigid"]
    # 0 anchors: translation + scaling free
    sol = localize_up_to_trivial(problem_from_positions(p, edges, []))
    x = sol.positions
    assert sol.gauge == GAUGES[0] and "scaling" in sol.undetermined
    np.testing.assert_allclose(x.mean(axis=0), 0.0, atol=1e-12)
    assert np.sqrt(np.mean(np.sum(x * x, axis=1))) == pytest.approx(1.0, rel=1e-12)
    assert aligned_error(x, p3) <= 1e-8
    # mirrored through the centroid it is wrong (the scale of the alignment is kept >= 0)
    assert aligned_error(-x, p3) > 0.5
    # 1 anchor: scaling about the anchor free
    sol1 = localize_up_to_trivial(problem_from_positions(p, edges, [3]))
    np.testing.assert_array_equal(sol1.positions[3], p3[3])
    assert sol1.undetermined == ("scaling about anchor 3",)
    assert aligned_error(sol1.positions, p3, [3]) <= 1e-8
    r = np.linalg.norm(sol1.positions - p3[3], axis=1)
    assert np.sqrt(np.mean(r * r)) == pytest.approx(1.0, rel=1e-12)


def test_two_anchors_are_the_centralized_solution_and_summary_says_what_is_free():
    rng = np.random.default_rng(1)
    p, edges = _net(10, rng)
    prob2 = problem_from_positions(p, edges, [0, 4], rng, np.deg2rad(1.0))
    sol = localize_up_to_trivial(prob2)
    np.testing.assert_array_equal(sol.positions, centralized_solution(prob2))
    assert sol.undetermined == () and sol.gauge is None
    assert localizability_summary(prob2, p)["undetermined"] == []
    s0 = localizability_summary(problem_from_positions(p, edges, []), p)
    assert s0["infinitesimally_rigid"] and s0["undetermined"] == [
        "translation x", "translation y", "translation z", "scaling"]
    # anchors at one position count as one
    same = type(prob2)(10, prob2.edges, prob2.world_bearings, [0, 4], np.vstack([p[0], p[0]]))
    assert localizability_summary(same, p)["undetermined"] == ["scaling about anchor 0"]
    with pytest.raises(NotRigidError, match="localize_up_to_trivial"):
        localizability(problem_from_positions(p, edges, [0]), p)
    path = [(i, i + 1) for i in range(9)]
    assert not localizability_summary(problem_from_positions(p, path, []), p)[
        "infinitesimally_rigid"]


def test_noisy_zero_anchor_estimate_is_close_and_deterministic():
    rng = np.random.default_rng(2)
    p, edges = _net(30, rng)
    prob = problem_from_positions(p, edges, [], np.random.default_rng(5), np.deg2rad(1.0))
    x = localize_up_to_trivial(prob).positions
    again = problem_from_positions(p, edges, [], np.random.default_rng(5), np.deg2rad(1.0))
    np.testing.assert_array_equal(x, localize_up_to_trivial(again).positions)
    # aligned error of a 1 degree noise estimate: a fraction of the spread (~6 m), not 0
    err = aligned_error(x, p)
    assert 1e-4 < err < 0.3
