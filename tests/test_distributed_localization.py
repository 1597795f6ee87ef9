"""Distributed IWLS on communication graphs (issue 17): equals the centralized Algorithm 1 on a
complete graph, converges to it on sparse connected graphs, typed results on bad input."""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hmas.control.active_sensing import active_sensing_control
from hmas.control.distributed_active_sensing import distributed_active_sensing_control
from hmas.errors import (
    DisconnectedGraphError,
    InvalidConfigError,
    InvalidInputError,
    MeasurementError,
)
from hmas.estimation.distributed import (
    CommGraph,
    algebraic_connectivity,
    complete_graph,
    distributed_localize,
    knn_graph,
    make_graph,
    path_graph,
    random_geometric_graph,
    ring_graph,
)
from hmas.estimation.localization import bearing_function, localize
from hmas.geometry import isotropic_cov, perturb_bearings
from hmas.scenarios.localization.config import SCENARIOS

SIGMA = float(np.deg2rad(1.0))


def _shell(n: int, rng: np.random.Generator, r: float = 15.0) -> np.ndarray:
    u = rng.normal(size=(n, 3))
    return r * u / np.linalg.norm(u, axis=1, keepdims=True)


def _bearings(P: np.ndarray, rng: np.random.Generator) -> np.ndarray:
    return perturb_bearings(bearing_function(np.zeros(3), P), isotropic_cov(SIGMA), rng)


@pytest.mark.parametrize("name", list(SCENARIOS))
def test_complete_graph_equals_centralized_to_1e10(name):
    P = np.asarray(SCENARIOS[name])
    B = _bearings(P, np.random.default_rng(3))
    c = localize(P, B, sigma=SIGMA)
    d = distributed_localize(P, B, complete_graph(3), sigma=SIGMA)
    assert d.status == "ok" and d.rounds_per_consensus == 1
    assert np.max(np.abs(d.estimates - c.estimate)) <= 1e-10
    assert np.max(np.abs(d.covariances - c.covariance)) <= 1e-10 * np.abs(c.covariance).max()
    assert d.iterations == c.iterations


def test_messages_and_rounds_are_counted():
    n = 6
    P = _shell(n, np.random.default_rng(0))
    d = distributed_localize(P, _bearings(P, np.random.default_rng(1)), complete_graph(n),
                             sigma=SIGMA)
    # consensus: init + one per iteration + covariance, 1 round each; stop flag: diam = 1 round
    rounds = 1 + d.iterations * (1 + 1) + 1
    assert d.rounds == rounds and d.messages == rounds * n * (n - 1)


def test_sparse_graph_converges_with_rounds_from_the_bound():
    """Rounds chosen with rho^r <= 1e-12: the estimate is within 1e-8 m of the centralized one;
    with a fixed small number of rounds it is not, and more rounds get closer."""
    n = 16
    rng = np.random.default_rng(5)
    P = _shell(n, rng)
    B = _bearings(P, rng)
    c = localize(P, B, sigma=SIGMA)
    g = ring_graph(n)
    d = distributed_localize(P, B, g, sigma=SIGMA, consensus_tol=1e-12)
    assert d.status == "ok" and g.mixing_rate ** d.rounds_per_consensus <= 1e-12
    assert np.max(np.abs(d.estimates - c.estimate)) <= 1e-8
    err = [np.max(np.abs(distributed_localize(P, B, g, sigma=SIGMA, rounds=r,
                                              max_iter=200).estimates - c.estimate))
           for r in (4, 40, 400)]
    assert err[0] > 1e-3 and err[2] < err[1] < err[0]


@st.composite
def _connected_graphs(draw):
    n = draw(st.integers(3, 10))
    parent = [draw(st.integers(0, i - 1)) for i in range(1, n)]  # random spanning tree
    A = np.zeros((n, n), dtype=bool)
    for i, p in enumerate(parent, start=1):
        A[i, p] = A[p, i] = True
    extra = draw(st.lists(st.tuples(st.integers(0, n - 1), st.integers(0, n - 1)),
                          max_size=n))
    for i, j in extra:
        if i != j:
            A[i, j] = A[j, i] = True
    return A, draw(st.integers(0, 2**31 - 1))


@settings(max_examples=15, deadline=None)
@given(_connected_graphs())
def test_property_random_connected_graphs_match_centralized(case):
    A, seed = case
    rng = np.random.default_rng(seed)
    P = _shell(A.shape[0], rng)
    B = _bearings(P, rng)
    c = localize(P, B, sigma=SIGMA)
    g = CommGraph(A)
    assert g.connected and g.algebraic_connectivity > 0
    d = distributed_localize(P, B, g, sigma=SIGMA, consensus_tol=1e-12)
    assert d.status == "ok"
    assert np.max(np.abs(d.estimates - c.estimate)) <= 1e-7
    assert np.max(np.abs(d.covariances - c.covariance)) <= 1e-6 * np.abs(c.covariance).max()


def test_algebraic_connectivity_of_known_graphs():
    n = 7
    assert algebraic_connectivity(complete_graph(n).adjacency) == pytest.approx(n, rel=1e-12)
    assert path_graph(n).algebraic_connectivity == pytest.approx(
        2 * (1 - np.cos(np.pi / n)), rel=1e-10)
    assert ring_graph(n).algebraic_connectivity == pytest.approx(
        2 * (1 - np.cos(2 * np.pi / n)), rel=1e-10)
    A = np.zeros((4, 4), dtype=bool)
    A[0, 1] = A[1, 0] = A[2, 3] = A[3, 2] = True
    assert CommGraph(A).algebraic_connectivity == pytest.approx(0.0, abs=1e-12)


def test_graph_builders_and_their_errors():
    P = _shell(10, np.random.default_rng(2))
    g = knn_graph(P, 3)
    assert np.array_equal(g.adjacency, g.adjacency.T) and np.all(g.degrees >= 3)
    far = random_geometric_graph(P, 1e-3)
    assert far.n_edges == 0 and far.n_components == 10
    with pytest.raises(InvalidConfigError, match="accepted: complete, path, ring"):
        make_graph("star", P)
    with pytest.raises(InvalidConfigError, match="needs radius"):
        make_graph("random_geometric", P)
    with pytest.raises(InvalidInputError, match="1..n-1"):
        knn_graph(P, 10)
    with pytest.raises(InvalidInputError, match="symmetric"):
        CommGraph(np.triu(np.ones((3, 3), dtype=bool), 1))
    with pytest.raises(InvalidInputError, match="one node per seeker"):
        distributed_localize(P, _bearings(P, np.random.default_rng(0)), complete_graph(4),
                             sigma=SIGMA)


def test_disconnected_graph_gives_one_estimate_per_component():
    rng = np.random.default_rng(7)
    P = _shell(6, rng)
    B = _bearings(P, rng)
    A = np.zeros((6, 6), dtype=bool)
    A[:3, :3] = A[3:, 3:] = True
    d = distributed_localize(P, B, CommGraph(A), sigma=SIGMA)
    assert d.status == "disconnected" and set(d.components) == {0, 1}
    for part in (slice(0, 3), slice(3, 6)):
        c = localize(P[part], B[part], sigma=SIGMA)
        assert np.max(np.abs(d.estimates[part] - c.estimate)) <= 1e-10
    with pytest.raises(DisconnectedGraphError, match="2 components"):
        d.raise_for_status()


def test_nan_bearing_and_invisible_seekers_are_excluded_others_used():
    rng = np.random.default_rng(11)
    P = _shell(5, rng)
    B = _bearings(P, rng)
    B[1] = np.nan
    vis = np.array([True, True, True, False, True])
    d = distributed_localize(P, B, complete_graph(5), sigma=SIGMA, visible=vis)
    assert d.excluded == {1: "NaN or inf bearing", 3: "does not see the target"}
    keep = [0, 2, 4]
    c = localize(P[keep], B[keep], sigma=SIGMA)
    assert d.status == "ok"
    assert np.max(np.abs(d.estimates - c.estimate)) <= 1e-10  # relays get the estimate too


def test_no_seeker_sees_the_target_is_a_typed_result():
    P = _shell(4, np.random.default_rng(1))
    B = _bearings(P, np.random.default_rng(2))
    d = distributed_localize(P, B, ring_graph(4), sigma=SIGMA, visible=np.zeros(4, bool))
    assert d.status == "too_few_seeing" and np.all(np.isnan(d.estimates))
    assert np.all(d.node_status == 2)
    with pytest.raises(MeasurementError, match="fewer than 2 seekers"):
        d.raise_for_status()


def test_distributed_control_equals_centralized_on_complete_graph():
    P = np.asarray(SCENARIOS["S_a"])
    B = _bearings(P, np.random.default_rng(4))
    c = localize(P, B, sigma=SIGMA)
    d = distributed_localize(P, B, complete_graph(3), sigma=SIGMA)
    u_c = active_sensing_control(c.estimate, P, 0.002, sigma=SIGMA)
    u_d = distributed_active_sensing_control(d.estimates, P, d.information, 0.002, sigma=SIGMA)
    assert np.max(np.abs(u_c - u_d)) <= 1e-10 * np.abs(u_c).max()
    # tangential: no seeker moves towards its own estimate
    assert np.max(np.abs(np.sum(u_d * (d.estimates - P), axis=1))) <= 1e-12


def test_distributed_closed_loop_on_complete_graph_follows_the_centralized_one():
    from hmas.sim.systems.active_sensing import ActiveSensingParams, run_active_sensing
    from hmas.sim.systems.distributed_sensing import (
        DistributedSensingParams,
        run_distributed_sensing,
    )

    P = np.asarray(SCENARIOS["S_a"])
    c = run_active_sensing(P, np.zeros(3), np.random.default_rng(9), sigma=SIGMA,
                           params=ActiveSensingParams(duration=2.0))
    d = run_distributed_sensing(P, np.zeros(3), np.random.default_rng(9), sigma=SIGMA,
                                params=DistributedSensingParams(duration=2.0, graph="complete"),
                                seed=9)
    assert d.seekers.shape == c.seekers.shape and d.seed == 9
    assert np.max(np.abs(d.seekers - c.seekers)) <= 1e-8
    assert np.max(np.abs(d.J_true - c.J_true)) <= 1e-8 * c.J_true.max()
