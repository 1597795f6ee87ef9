"""Relative-heading measurements in heterogeneous sensing rigidity (hmas.rigidity.mixed)."""

from __future__ import annotations

import json

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hmas.cli import main
from hmas.errors import DegenerateGeometryError, InvalidConfigError, InvalidInputError
from hmas.rigidity import GeneralizedFramework, SensingGraph, analyze
from hmas.rigidity.graph import MixedSensing
from hmas.rigidity.io import framework_from_dict
from hmas.rigidity.mixed import (
    heading_jacobian,
    headings,
    mixed_rigidity_matrix,
    mixed_trivial_motions,
)
from test_rigidity_mixed import _moved  # the configuration after a command, first order

ORIENTED = ("SE2", "R3xS1", "R3xS3")


def _fw(domain, pos, bear=(), dist=(), head=(), yaw=None, quats=None):
    n = len(pos)
    f = GeneralizedFramework.homogeneous(domain, SensingGraph.from_edges(n, list(bear)), pos,
                                         headings=yaw, quaternions=quats)
    s = MixedSensing(n, np.array(dist, dtype=int).reshape(-1, 2), np.zeros((0, 3)),
                     np.array(head, dtype=int).reshape(-1, 2))
    return f.with_sensing(None if s.empty else s)


def _random(domain, n, rng, bear=True, dist=False):
    planar = domain == "SE2"
    pos = rng.uniform(-2, 2, (n, 2 if planar else 3))
    quats = yaw = None
    if domain == "R3xS3":
        q = rng.standard_normal((n, 4))
        quats = q / np.linalg.norm(q, axis=1, keepdims=True)
    else:
        yaw = rng.uniform(-np.pi, np.pi, n)
    ring = [(i, (i + 1) % n) for i in range(n)]
    return _fw(domain, pos, bear=ring + [(0, 2)] if bear else (),
               dist=ring + [(0, 2)] if dist else (), head=ring, yaw=yaw, quats=quats)


@pytest.mark.parametrize("domain", ORIENTED)
def test_heading_jacobian_matches_finite_differences(domain):
    rng = np.random.default_rng(5)
    fw = _random(domain, 5, rng)
    eps = 1e-6
    J = heading_jacobian(fw, dense=True)
    M, rows = mixed_rigidity_matrix(fw, dense=True)
    np.testing.assert_array_equal(M[rows["heading"]], J)
    for _ in range(3):
        delta = rng.standard_normal(fw.c)
        fd = (headings(_moved(fw, delta, eps)) - headings(_moved(fw, -delta, eps))) / (2 * eps)
        np.testing.assert_allclose(J @ delta, fd, rtol=1e-6, atol=1e-8)
    assert not np.any(J[:, :int(fw.c_p.sum())])  # positions never change a heading


def test_heading_is_the_yaw_difference_in_se2():
    yaw = np.array([0.3, -2.0, 3.0])
    fw = _fw("SE2", [[0, 0], [1, 0], [0, 1]], bear=[(0, 1)], head=[(0, 1), (1, 2)], yaw=yaw)
    d = np.array([yaw[1] - yaw[0], yaw[2] - yaw[1]])
    np.testing.assert_allclose(headings(fw), np.angle(np.exp(1j * d)), atol=1e-12)
    np.testing.assert_allclose(heading_jacobian(fw, dense=True)[:, 6:],
                               [[-1, 1, 0], [0, -1, 1]], atol=1e-12)


@pytest.mark.parametrize("domain", ORIENTED)
@pytest.mark.parametrize("bear,dist", [(True, False), (False, True), (True, True)])
def test_trivial_motions_keep_the_headings(domain, bear, dist):
    rng = np.random.default_rng(7)
    fw = _random(domain, 5, rng, bear, dist)
    M, _ = mixed_rigidity_matrix(fw, dense=True)
    T = mixed_trivial_motions(fw)
    np.testing.assert_allclose(T.T @ T, np.eye(T.shape[1]), atol=1e-10)
    assert np.linalg.norm(M @ T) <= 1e-9 * np.linalg.norm(M)
    rep = analyze(fw)
    assert rep.kernel_dim >= rep.trivial_dim == T.shape[1]
    assert rep.rows_by_measure["heading"] == 5


def test_headings_pin_the_attitudes_that_distances_leave_free():
    # SE2 distance triangle: rigid with every attitude trivial (3 + 3 trivial motions)
    tri = [[0, 0], [2, 0], [0.5, 1.5]]
    d = [(0, 1), (1, 2), (0, 2)]
    r0 = analyze(_fw("SE2", tri, dist=d))
    assert (r0.trivial_dim, r0.infinitesimally_rigid) == (6, True)
    # one heading: the attitudes are no longer free, only a common rotation is trivial, and
    # agent 2's heading is unmeasured -> one flexible motion
    r1 = analyze(_fw("SE2", tri, dist=d, head=[(0, 1)]))
    assert (r1.trivial_dim, r1.kernel_dim, r1.infinitesimally_rigid) == (4, 5, False)
    r2 = analyze(_fw("SE2", tri, dist=d, head=[(0, 1), (1, 2)]))
    assert (r2.trivial_dim, r2.kernel_dim, r2.infinitesimally_rigid) == (4, 4, True)
    assert r2.rows_by_measure == {"bearing": 0, "distance": 3, "angle": 0, "heading": 2}


def test_headings_with_bearings_keep_the_bearing_trivial_motions():
    # SE2 bearing cycle 0->1->2->0 is flexible (kernel 6, trivial 4, Fig. 2.2 family);
    # headings remove attitude flexes
    tri = [[0, 0], [2, 0], [0.5, 1.5]]
    cyc = [(0, 1), (1, 2), (2, 0)]
    r0 = analyze(_fw("SE2", tri, bear=cyc))
    r1 = analyze(_fw("SE2", tri, bear=cyc, head=[(0, 1), (1, 2)]))
    assert r1.trivial_dim == r0.trivial_dim == 4
    assert r1.rank == r0.rank + 2 and r1.infinitesimally_rigid and not r0.infinitesimally_rigid


def test_bad_heading_input_is_typed():
    with pytest.raises(InvalidInputError, match="has no orientation"):
        _fw("R2", [[0, 0], [1, 0], [0, 1]], bear=[(0, 1)], head=[(0, 1)])
    with pytest.raises(InvalidInputError, match="outside"):
        MixedSensing(3, np.zeros((0, 2)), np.zeros((0, 3)), [[0, 3]])
    with pytest.raises(InvalidInputError, match="repeats an agent"):
        MixedSensing(3, np.zeros((0, 2)), np.zeros((0, 3)), [[1, 1]])
    # relative pitch of 90 degrees: yaw undefined
    q = np.array([[1.0, 0, 0, 0], [np.cos(np.pi / 4), 0, np.sin(np.pi / 4), 0], [1.0, 0, 0, 0]])
    fw = _fw("R3xS3", [[0, 0, 0], [1, 0, 0], [0, 1, 0]], bear=[(0, 1)], head=[(0, 1)],
             quats=q)
    with pytest.raises(DegenerateGeometryError, match="pitch"):
        heading_jacobian(fw)
    base = {"agents": [{"kind": "ugv", "position": [0, 0]}, {"kind": "point2",
                                                              "position": [1, 0]}]}
    with pytest.raises(InvalidConfigError, match="has no orientation"):
        framework_from_dict({**base, "edges": [[0, 1]], "heading_edges": [[0, 1]]})
    with pytest.raises(InvalidConfigError, match=r"heading_edges\[0\] must be a pair"):
        framework_from_dict({**base, "edges": [[0, 1]], "heading_edges": [[0, 1, 1]]})


def test_file_heading_syntax_and_cli_json(tmp_path, capsys):
    agents = "".join(f'[[agents]]\nkind = "ugv"\nposition = {p}\nyaw = {y}\n\n'
                     for p, y in (([0, 0], 0.1), ([2, 0], 1.0), ([0.5, 1.5], -0.4)))
    path = tmp_path / "h.toml"
    path.write_text('edges = [{from = 0, to = 1, measures = ["distance", "heading"]},'
                    ' {from = 1, to = 2, measures = ["distance"]}]\n'
                    'distance_edges = [[0, 2]]\nheading_edges = [[1, 2]]\n' + agents)
    assert main(["rigidity", str(path), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rows_by_measure"] == {"bearing": 0, "distance": 3, "angle": 0, "heading": 2}
    assert out["infinitesimally_rigid"] and out["trivial_dim"] == 4


def test_heading_jacobian_with_custom_selection_matrices():
    from hmas.rigidity.framework import Actuation

    rng = np.random.default_rng(9)
    acts = (Actuation(np.eye(3), np.eye(3)[:, [0, 2]]), Actuation(np.eye(3)[:, :2],
                                                                  np.eye(3)[:, [1]]),
            Actuation(np.eye(3), np.eye(3)), Actuation(np.eye(3), np.eye(3)[:, [2]]))
    q = rng.standard_normal((4, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    s = MixedSensing(4, np.zeros((0, 2)), np.zeros((0, 3)), [[0, 1], [1, 2], [3, 0], [2, 3]])
    fw = GeneralizedFramework(SensingGraph.from_edges(4, [(0, 1), (1, 2), (2, 3)]),
                              rng.uniform(-2, 2, (4, 3)), q, acts, sensing=s)
    J = heading_jacobian(fw, dense=True)
    for _ in range(3):
        delta = rng.standard_normal(fw.c)
        fd = (headings(_moved(fw, delta, 1e-6)) - headings(_moved(fw, -delta, 1e-6))) / 2e-6
        np.testing.assert_allclose(J @ delta, fd, rtol=1e-6, atol=1e-8)
    M, _ = mixed_rigidity_matrix(fw, dense=True)
    T = mixed_trivial_motions(fw)
    assert np.linalg.norm(M @ T) <= 1e-9 * np.linalg.norm(M)


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), domain=st.sampled_from(ORIENTED),
       bear=st.booleans(), dist=st.booleans())
def test_random_heading_frameworks_keep_their_trivial_motions(seed, domain, bear, dist):
    rng = np.random.default_rng(seed)
    fw = _random(domain, int(rng.integers(3, 7)), rng, bear, dist)
    M, rows = mixed_rigidity_matrix(fw, dense=True)
    T = mixed_trivial_motions(fw)
    assert np.linalg.norm(M @ T) <= 1e-9 * np.linalg.norm(M)
    rep = analyze(fw)
    assert rep.kernel_dim >= rep.trivial_dim == T.shape[1]
    assert rep.rows_by_measure["heading"] == rows["heading"].stop - rows["heading"].start


def test_headings_alone_leave_every_position_motion_trivial():
    fw = _fw("SE2", [[0, 0], [2, 0], [0.5, 1.5]], head=[(0, 1), (1, 2)])
    rep = analyze(fw)
    # 6 position dofs + 1 common rotation trivial; the two headings pin the rest
    assert (rep.trivial_dim, rep.kernel_dim, rep.rank, rep.infinitesimally_rigid) == (
        7, 7, 2, True)
