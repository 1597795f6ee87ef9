"""Heterogeneous sensing rigidity: bearing + distance + angle (hmas.rigidity.mixed)."""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hmas.cli import main
from hmas.errors import DegenerateGeometryError, InvalidConfigError, InvalidInputError
from hmas.geometry.quaternion import quat_integrate
from hmas.rigidity import GeneralizedFramework, SensingGraph, analyze, load_framework
from hmas.rigidity.analysis import RANK_RTOL
from hmas.rigidity.graph import MixedSensing
from hmas.rigidity.io import framework_from_dict
from hmas.rigidity.matrix import bearings, command_offsets, rigidity_matrix
from hmas.rigidity.mixed import (
    angle_jacobian,
    angles,
    distance_jacobian,
    distances,
    mixed_rigidity_matrix,
    mixed_trivial_motions,
)

DOMAINS = ("R2", "SE2", "R3", "R3xS1", "R3xS3")
DOCS = Path(__file__).resolve().parents[1] / "docs" / "rigidity_mixed.md"


def _fw(domain, pos, undirected=(), dist=(), ang=(), directed=None, yaw=None, quats=None):
    n = len(pos)
    g = (SensingGraph.from_edges(n, directed) if directed is not None
         else SensingGraph.undirected(n, undirected))
    f = GeneralizedFramework.homogeneous(domain, g, pos, headings=yaw, quaternions=quats)
    s = MixedSensing(n, np.array(dist, dtype=int).reshape(-1, 2),
                     np.array(ang, dtype=int).reshape(-1, 3))
    return f.with_sensing(None if s.empty else s)


def _random_fw(domain: str, n: int, rng: np.random.Generator) -> GeneralizedFramework:
    planar = domain in ("R2", "SE2")
    pos = rng.uniform(-2, 2, (n, 2 if planar else 3))
    quats = None
    if domain == "R3xS3":
        q = rng.standard_normal((n, 4))
        quats = q / np.linalg.norm(q, axis=1, keepdims=True)
    yaw = rng.uniform(-np.pi, np.pi, n) if quats is None else None
    pairs = [(i, (i + 1) % n) for i in range(n)] + [(0, 2)]
    ang = [(i, (i + 1) % n, (i + 2) % n) for i in range(n)]
    return _fw(domain, pos, directed=pairs, dist=pairs, ang=ang, yaw=yaw, quats=quats)


def _moved(fw: GeneralizedFramework, delta: np.ndarray, eps: float) -> GeneralizedFramework:
    """The configuration after the command ``delta`` for a time ``eps`` (first order exact:
    positions along ``R_a S_p δ_p``, attitudes by the body rate ``S_o δ_o``)."""
    off_p, off_o = command_offsets(fw)
    R = fw.rotations
    p = fw.positions.copy()
    q = fw.quaternions.copy()
    for a, act in enumerate(fw.actuation):
        p[a] += eps * R[a] @ act.S_p @ delta[off_p[a]:off_p[a] + act.c_p]
        if act.c_o:
            w = act.S_o @ delta[off_o[a]:off_o[a] + act.c_o]
            q[a] = quat_integrate(q[a], w, eps)
    return fw.with_configuration(p, q)


@pytest.mark.parametrize("domain", DOMAINS)
def test_jacobians_match_finite_differences(domain):
    rng = np.random.default_rng(11)
    fw = _random_fw(domain, 5, rng)
    eps = 1e-6
    for _ in range(3):
        delta = rng.standard_normal(fw.c)
        fp, fm = _moved(fw, delta, eps), _moved(fw, -delta, eps)
        fd_d = (distances(fp) - distances(fm)) / (2 * eps)
        fd_a = (angles(fp) - angles(fm)) / (2 * eps)
        fd_b = (bearings(fp) - bearings(fm)).ravel() / (2 * eps)
        np.testing.assert_allclose(distance_jacobian(fw, dense=True) @ delta, fd_d,
                                   rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(angle_jacobian(fw, dense=True) @ delta, fd_a,
                                   rtol=1e-6, atol=1e-7)
        M, rows = mixed_rigidity_matrix(fw, dense=True)
        np.testing.assert_allclose(M[rows["bearing"]] @ delta, fd_b, rtol=1e-6, atol=1e-7)
        # distance rows are d ln d / dδ
        np.testing.assert_allclose(M[rows["distance"]] @ delta, fd_d / distances(fw),
                                   rtol=1e-6, atol=1e-7)
        np.testing.assert_allclose(M[rows["angle"]] @ delta, fd_a, rtol=1e-6, atol=1e-7)
    # attitude commands never change a distance or an angle
    _, off_o = command_offsets(fw)
    assert not np.any(distance_jacobian(fw, dense=True)[:, int(fw.c_p.sum()):])
    assert not np.any(angle_jacobian(fw, dense=True)[:, int(fw.c_p.sum()):])
    assert off_o.size == fw.n


@settings(max_examples=15, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), domain=st.sampled_from(DOMAINS),
       kinds=st.sampled_from([("d",), ("a",), ("b", "d"), ("b", "a"), ("d", "a"),
                              ("b", "d", "a")]))
def test_trivial_motions_in_kernel_and_kernel_at_least_trivial(seed, domain, kinds):
    rng = np.random.default_rng(seed)
    fw = _random_fw(domain, int(rng.integers(3, 7)), rng)
    s = fw.sensing
    fw = fw.with_sensing(MixedSensing(
        fw.n, s.distance_edges if "d" in kinds else np.zeros((0, 2)),
        s.angle_edges if "a" in kinds else np.zeros((0, 3))))
    if "b" not in kinds:
        fw = fw.with_graph(SensingGraph(fw.n, np.zeros((0, 2))))
    M, _ = mixed_rigidity_matrix(fw, dense=True)
    T = mixed_trivial_motions(fw)
    np.testing.assert_allclose(T.T @ T, np.eye(T.shape[1]), atol=1e-10)
    assert np.linalg.norm(M @ T) <= 1e-9 * max(np.linalg.norm(M), 1.0)
    rep = analyze(fw)
    assert rep.kernel_dim >= rep.trivial_dim == T.shape[1]
    assert rep.rel_tol == RANK_RTOL
    # scaling the framework does not change the verdict (every row scales as 1 / length)
    big = analyze(fw.with_configuration(fw.positions * 1e3))
    assert (big.rank, big.infinitesimally_rigid) == (rep.rank, rep.infinitesimally_rigid)


TRI = [[0, 0], [2, 0], [0.5, 1.5]]
TRI_E = [(0, 1), (1, 2), (0, 2)]
TWO = [[0, 0], [2, 0], [1, 1.5], [-2, 0.3], [-1, -1.4]]
TWO_E = [(0, 1), (1, 2), (0, 2), (0, 3), (3, 4), (0, 4)]


def _examples() -> dict[str, GeneralizedFramework]:
    cyc = [(0, 1), (1, 2), (2, 0)]
    return {
        "R2 bearing triangle": _fw("R2", TRI, TRI_E),
        "R2 bearing triangle + 1 distance": _fw("R2", TRI, TRI_E, dist=[(0, 1)]),
        "R2 distance triangle": _fw("R2", TRI, (), dist=TRI_E),
        "SE2 bearing cycle": _fw("SE2", TRI, directed=cyc, yaw=[0.1, 0.5, -0.3]),
        "SE2 distance cycle": _fw("SE2", TRI, directed=[], dist=cyc, yaw=[0.1, 0.5, -0.3]),
        "fig2_2c (bearings)": load_framework("fig2_2c"),
        "fig2_2c (distances)": load_framework("mixed_fig2_2c_distances"),
        "two bearing triangles": _fw("R2", TWO, TWO_E),
        "two triangles + 1 distance": _fw("R2", TWO, TWO_E, dist=[(0, 1)]),
        "two triangles + 1 distance each": load_framework("mixed_two_triangles"),
        "R2 two angles + 1 distance": _fw("R2", TRI, directed=[], dist=[(0, 1)],
                                          ang=[(0, 1, 2), (1, 0, 2)]),
    }


def _docs_table() -> dict[str, tuple]:
    """Rows ``| name | rank | kernel | trivial | rigid |`` of the examples table."""
    out = {}
    for line in DOCS.read_text(encoding="utf-8").splitlines():
        m = re.match(r"^\|\s*([^|]+?)\s*\|\s*(\d+)\s*\|\s*(\d+)\s*\|\s*(\d+)\s*\|\s*(yes|no)\s*\|",
                     line)
        if m:
            out[m.group(1)] = (int(m.group(2)), int(m.group(3)), int(m.group(4)),
                               m.group(5) == "yes")
    return out


def test_known_examples_match_the_docs_table():
    table = _docs_table()
    ex = _examples()
    assert set(table) == set(ex)
    for name, fw in ex.items():
        r = analyze(fw)
        assert (r.rank, r.kernel_dim, r.trivial_dim, r.infinitesimally_rigid) == table[name], name


def test_known_examples_trivial_motions():
    ex = _examples()
    assert analyze(ex["R2 bearing triangle"]).trivial_labels == (
        "translation x", "translation y", "scaling")
    assert analyze(ex["R2 bearing triangle + 1 distance"]).trivial_labels == (
        "translation x", "translation y")
    r = analyze(ex["R2 distance triangle"])
    assert (r.rank, r.kernel_dim, r.infinitesimally_rigid) == (3, 3, True)
    assert r.rows_by_measure == {"bearing": 0, "distance": 3, "angle": 0}


@settings(max_examples=12, deadline=None)
@given(seed=st.integers(0, 2**31 - 1), domain=st.sampled_from(DOMAINS))
def test_one_distance_never_rigidifies_a_flexible_bearing_framework(seed, domain):
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 6))
    base = _random_fw(domain, n, rng)
    edges = [e for e in base.graph.edges.tolist() if rng.random() < 0.7] or [[0, 1]]
    # keep it connected with a path
    edges = sorted({tuple(e) for e in edges} | {(i, i + 1) for i in range(n - 1)})
    fw = base.with_graph(SensingGraph.from_edges(n, edges)).with_sensing(None)
    rb = analyze(fw)
    i, j = (int(v) for v in rng.choice(n, 2, replace=False))
    rd = analyze(fw.with_sensing(MixedSensing(n, [[i, j]], np.zeros((0, 3)))))
    # the kernel drops by exactly one (scaling leaves it) and so do the trivial motions
    assert rd.kernel_dim == rb.kernel_dim - 1
    assert rd.trivial_dim == rb.trivial_dim - 1
    assert rd.flexible_dim == rb.flexible_dim
    assert rd.infinitesimally_rigid == rb.infinitesimally_rigid


def test_file_measures_and_cli_json(tmp_path, capsys):
    data = {
        "agents": [{"kind": "R2", "position": p} for p in TRI],
        "edges": [{"from": 0, "to": 1, "measures": ["bearing", "distance"]},
                  [1, 0], [1, 2], [2, 1], {"from": 0, "to": 2}, [2, 0]],
    }
    fw = framework_from_dict(data)
    assert fw.graph.m == 6 and fw.sensing.distance_edges.tolist() == [[0, 1]]
    same = framework_from_dict({**data, "edges": [[0, 1], [1, 0], [1, 2], [2, 1], [0, 2],
                                                  [2, 0]], "distance_edges": [[0, 1]]})
    assert same.sensing.distance_edges.tolist() == [[0, 1]]
    f = tmp_path / "mixed.json"
    f.write_text(json.dumps(data))
    assert main(["rigidity", str(f), "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert {"infinitesimally_rigid", "rank", "kernel_dim", "trivial_dim"} <= set(out)
    assert (out["rank"], out["kernel_dim"], out["trivial_dim"]) == (4, 2, 2)
    assert out["rows_by_measure"] == {"bearing": 18, "distance": 1, "angle": 0}
    # every directed bearing has its reverse, so each one alone is redundant; the only
    # distance is not (without it scaling comes back as a trivial motion, still rigid)
    red = {(e["measure"], tuple(e["agents"])) for e in out["redundant_edges"]}
    assert ("bearing", (0, 1)) in red and len(red) == 7
    # a bearing-only file keeps its meaning and gets the new keys
    assert main(["rigidity", "fig2_2d", "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["rows_by_measure"] == {"bearing": 18} and out["infinitesimally_rigid"]


def test_redundant_edges_give_a_rigid_subset():
    fw = load_framework("mixed_two_triangles")
    rep = analyze(fw)
    red = rep.redundant_edges()
    assert rep.infinitesimally_rigid and red
    # each distance is listed in both directions, so one direction alone is redundant ...
    assert sorted(tuple(e["agents"]) for e in red if e["measure"] == "distance") == [
        (0, 1), (0, 3), (1, 0), (3, 0)]
    # ... but the pair 0-1 is needed: without it triangle (0, 1, 2) scales about agent 0
    one = fw.with_sensing(MixedSensing(fw.n, [[0, 3], [3, 0]], np.zeros((0, 3))))
    assert analyze(one).flexible_dim == 1
    assert analyze(load_framework("fig2_2a")).redundant_edges() == []


def test_bad_input_is_typed():
    base = {"agents": [{"kind": "R2", "position": p} for p in TRI], "edges": [[0, 1], [1, 2]]}
    with pytest.raises(InvalidConfigError, match="unknown measurement kind 'range'"):
        framework_from_dict({**base, "edges": [{"from": 0, "to": 1, "measures": ["range"]}]})
    with pytest.raises(InvalidConfigError, match="angle_edges"):
        framework_from_dict({**base, "edges": [{"from": 0, "to": 1, "measures": ["angle"]}]})
    with pytest.raises(InvalidConfigError, match=r"triple \[i, j, k\]"):
        framework_from_dict({**base, "angle_edges": [[0, 1]]})
    with pytest.raises(InvalidConfigError, match="out of range"):
        framework_from_dict({**base, "angle_edges": [[0, 1, 5]]})
    with pytest.raises(InvalidInputError, match="outside 0..2"):
        MixedSensing(3, np.zeros((0, 2)), [[0, 1, 3]])
    with pytest.raises(InvalidInputError, match="repeats an agent"):
        MixedSensing(3, np.zeros((0, 2)), [[0, 1, 1]])
    coinc = _fw("R2", [[0, 0], [0, 0], [1, 1]], directed=[], dist=[(0, 1), (1, 2)])
    with pytest.raises(DegenerateGeometryError, match="same position"):
        distances(coinc)
    with pytest.raises(DegenerateGeometryError, match="same position"):
        analyze(coinc)
    line = _fw("R2", [[0, 0], [1, 0], [2, 0]], directed=[], ang=[(1, 0, 2)], dist=[(0, 1)])
    with pytest.raises(DegenerateGeometryError, match="collinear"):
        angle_jacobian(line)


def test_bearing_only_frameworks_unchanged():
    fw = load_framework("fig2_2c")
    assert fw.sensing is None
    M, rows = mixed_rigidity_matrix(fw, dense=True)
    np.testing.assert_array_equal(M, rigidity_matrix(fw, dense=True))
    assert rows["distance"] == slice(15, 15)


@pytest.mark.parametrize("name", ["mixed_two_triangles", "fig2_2d", "fig2_2f"])
def test_redundant_edges_agree_with_reanalysis(name):
    from hmas.rigidity.mixed import measurement_list, without_measurement

    fw = load_framework(name)
    rep = analyze(fw)
    fast = {(e["measure"], tuple(e["agents"])) for e in rep.redundant_edges()}
    s = fw.sensing if fw.sensing is not None else MixedSensing(fw.n, np.zeros((0, 2)),
                                                               np.zeros((0, 3)))
    rows = {"bearing": fw.graph.edges, "distance": s.distance_edges}
    slow = {(k, tuple(int(v) for v in rows[k][i])) for k, i in measurement_list(fw)
            if analyze(without_measurement(fw, k, i)).infinitesimally_rigid}
    assert fast == slow
