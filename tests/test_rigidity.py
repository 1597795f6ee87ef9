"""Bearing rigidity of generalized frameworks (thesis §2.2-2.4, Def. 2.4-2.13, errata (2.24)).

The analytic rigidity matrix is checked against central finite differences of the bearing
function along admissible motions, built here independently of ``hmas.rigidity.matrix``:
``p_i += ε R_i S_p,i δ_p,i`` and ``q_i`` integrated with the body rate ``ω_i = S_o,i δ_o,i``
((2.9)-(2.10)). With ε = 1e-6 the truncation error is O(ε² / d²) ≈ 1e-12 and the rounding
error O(1e-16 / ε) ≈ 1e-10, so entries must agree to 1e-7.
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hmas.errors import (
    DegenerateGeometryError,
    DisconnectedGraphError,
    InvalidConfigError,
    InvalidInputError,
    NotRigidError,
)
from hmas.geometry import quat_from_axis_angle, quat_integrate, quat_to_rotation
from hmas.rigidity import (
    AMBIENT_LABELS,
    Actuation,
    GeneralizedFramework,
    SensingGraph,
    analysis,
    analyze,
    bearing_congruent,
    bearing_equivalent,
    bearings,
    coincident_pair,
    command_labels,
    command_offsets,
    formation_shape,
    is_collinear,
    load_framework,
    require_rigid,
    rigidity_matrix,
    selection_matrix,
    trivial_motions,
    velocity_rigidity_matrix,
)
from hmas.rigidity.io import bundled_frameworks

FD_EPS = 1e-6
FD_TOL = 1e-7


# ----------------------------------------------------------------------------- helpers
def random_actuation(rng: np.random.Generator, kind: str):
    """A named kind, or a custom agent with random orthonormal S_p (1-3 cols), S_o (0-3)."""
    if kind != "custom":
        return kind
    Q1 = np.linalg.qr(rng.standard_normal((3, 3)))[0]
    Q2 = np.linalg.qr(rng.standard_normal((3, 3)))[0]
    return Actuation(Q1[:, : rng.integers(1, 4)], Q2[:, : rng.integers(0, 4)])


def random_graph(rng: np.random.Generator, n: int, extra: int, out_degree: int = 0
                 ) -> SensingGraph:
    """A random spanning tree (random directions), every agent sensing ``out_degree`` random
    others, plus ``extra`` random directed edges."""
    edges = set()
    for i in range(n):
        for j in rng.choice(np.delete(np.arange(n), i), min(out_degree, n - 1), replace=False):
            edges.add((i, int(j)))
    extra += len(edges)
    perm = rng.permutation(n)
    for k in range(1, n):
        a, b = int(perm[k]), int(perm[rng.integers(0, k)])
        edges.add((a, b) if rng.random() < 0.5 else (b, a))
    while len(edges) < n - 1 + extra:
        i, j = (int(x) for x in rng.choice(n, 2, replace=False))
        edges.add((i, j))
    return SensingGraph.from_edges(n, sorted(edges))


def random_framework(rng, n, kinds=("uav", "uav_4dof", "ugv", "point3", "custom"),
                     extra=None, spread=5.0, out_degree=0) -> GeneralizedFramework:
    p = rng.uniform(-spread, spread, (n, 3))
    q = rng.standard_normal((n, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    act = tuple(random_actuation(rng, str(rng.choice(kinds))) for _ in range(n))
    g = random_graph(rng, n, extra if extra is not None else 2 * n, out_degree)
    return GeneralizedFramework(g, p, q, act)


def split_commands(fw: GeneralizedFramework, delta: np.ndarray):
    """Body velocities (n, 3), (n, 3) from δ in the order of (2.10), without library helpers."""
    n = fw.n
    v, w = np.zeros((n, 3)), np.zeros((n, 3))
    k = 0
    for i, a in enumerate(fw.actuation):
        v[i] = a.S_p @ delta[k:k + a.c_p]
        k += a.c_p
    for i, a in enumerate(fw.actuation):
        w[i] = a.S_o @ delta[k:k + a.c_o]
        k += a.c_o
    assert k == len(delta)
    return v, w


def moved(fw: GeneralizedFramework, delta: np.ndarray, eps: float) -> GeneralizedFramework:
    """Configuration after applying the command ``δ`` for time ``eps`` (D(q) S δ of (2.10))."""
    v, w = split_commands(fw, delta)
    R = quat_to_rotation(fw.quaternions)
    p = fw.positions + eps * np.einsum("nij,nj->ni", R, v)
    q = quat_integrate(fw.quaternions, w, eps)
    return fw.with_configuration(p, q)


def fd_jacobian(fw: GeneralizedFramework, graph: SensingGraph | None = None) -> np.ndarray:
    cols = []
    for k in range(fw.c):
        e = np.zeros(fw.c)
        e[k] = 1.0
        bp = bearings(moved(fw, e, FD_EPS), graph)
        bm = bearings(moved(fw, e, -FD_EPS), graph)
        cols.append(((bp - bm) / (2 * FD_EPS)).ravel())
    return np.column_stack(cols)


def same_subspace(A: np.ndarray, B: np.ndarray, tol: float = 1e-6) -> bool:
    """Orthonormal-column bases spanning the same subspace (projector difference)."""
    if A.shape[1] != B.shape[1]:
        return False
    return bool(np.linalg.norm(A @ A.T - B @ B.T, 2) < tol)


def planar_heading_quats(yaw):
    return quat_from_axis_angle(np.tile([0.0, 0.0, 1.0], (len(yaw), 1)), np.asarray(yaw))


# ----------------------------------------------------------------------------- matrix vs FD
@pytest.mark.parametrize("seed", range(6))
def test_rigidity_matrix_matches_finite_differences_heterogeneous(seed):
    rng = np.random.default_rng(seed)
    fw = random_framework(rng, int(rng.integers(3, 7)))
    B = rigidity_matrix(fw, dense=True)
    assert B.shape == (3 * fw.graph.m, fw.c)
    assert np.abs(B - fd_jacobian(fw)).max() < FD_TOL
    # the complete graph's matrix B_K too
    K = fw.graph.complete()
    assert np.abs(rigidity_matrix(fw, K, dense=True) - fd_jacobian(fw, K)).max() < FD_TOL


@pytest.mark.parametrize("domain", ["R2", "SE2", "R3", "R3xS1", "R3xS3"])
def test_rigidity_matrix_matches_finite_differences_each_domain(domain):
    rng = np.random.default_rng(len(domain))
    n = 5
    g = random_graph(rng, n, 4)
    planar = domain in ("R2", "SE2")
    p = rng.uniform(-3, 3, (n, 2 if planar else 3))
    if domain == "R3xS3":
        q = rng.standard_normal((n, 4))
        fw = GeneralizedFramework.homogeneous(domain, g, p,
                                              quaternions=q / np.linalg.norm(q, axis=1)[:, None])
    else:
        fw = GeneralizedFramework.homogeneous(domain, g, p, headings=rng.uniform(-3, 3, n))
    assert np.abs(rigidity_matrix(fw, dense=True) - fd_jacobian(fw)).max() < FD_TOL


@pytest.mark.parametrize("seed", range(4))
def test_rows_of_2_24_and_B_transpose_b_is_zero(seed):
    """Errata row (2.24) block by block, B = B_u S, and B_G^T b_G = 0."""
    rng = np.random.default_rng(100 + seed)
    fw = random_framework(rng, 6)
    B = rigidity_matrix(fw, dense=True)
    Bu = velocity_rigidity_matrix(fw).toarray()
    S = selection_matrix(fw).toarray()
    assert np.allclose(B, Bu @ S, atol=1e-14)
    b = bearings(fw)
    assert np.allclose(np.linalg.norm(b, axis=1), 1.0)
    assert np.abs(B.T @ b.ravel()).max() < 1e-12
    assert np.abs(Bu.T @ b.ravel()).max() < 1e-12
    R = fw.rotations
    off_p, off_o = command_offsets(fw)
    for k, (i, j) in enumerate(fw.graph.edges):
        d = np.linalg.norm(fw.positions[j] - fw.positions[i])
        bk = R[i].T @ (fw.positions[j] - fw.positions[i]) / d
        P = np.eye(3) - np.outer(bk, bk)
        rows = B[3 * k:3 * k + 3]
        ai, aj = fw.actuation[i], fw.actuation[j]
        assert np.allclose(rows[:, off_p[i]:off_p[i] + ai.c_p], -P @ ai.S_p / d, atol=1e-13)
        assert np.allclose(rows[:, off_p[j]:off_p[j] + aj.c_p],
                           P @ R[i].T @ R[j] @ aj.S_p / d, atol=1e-13)
        assert np.allclose(rows[:, off_o[i]:off_o[i] + ai.c_o],
                           np.cross(bk, ai.S_o.T).T if ai.c_o else np.zeros((3, 0)), atol=1e-13)
        assert np.allclose(rows[:, off_o[j]:off_o[j] + aj.c_o], 0.0)


# ----------------------------------------------------------------------------- Fig. 2.2
FIG22 = {  # name: (rigid, trivial dim of its domain)
    "fig2_2a": (False, 3),  # R^2: translations x, y + scaling
    "fig2_2b": (False, 4),  # SE(2): + common rotation about z
    "fig2_2c": (False, 7),  # R^3 x S^3: 3 translations, scaling, 3 rotations
    "fig2_2d": (True, 3),
    "fig2_2e": (True, 4),
    "fig2_2f": (True, 7),
}


@pytest.mark.parametrize("name", sorted(FIG22))
@pytest.mark.parametrize("method", ["dense", "sparse"])
def test_fig_2_2_examples_are_classified(name, method):
    """Fig. 2.2: (a, b, c) bearing flexible, (d, e, f) bearing rigid, in R², SE(2), R³×S³."""
    rigid, t = FIG22[name]
    rep = analyze(load_framework(name), method=method)
    assert rep.infinitesimally_rigid is rigid
    assert rep.trivial_dim == t
    assert rep.flexible_dim == (0 if rigid else 1)
    assert rep.nondegenerate and rep.connected
    assert rep.flexible_basis.shape[1] == rep.flexible_dim


def test_every_bundled_figure_example_is_covered():
    assert set(FIG22) <= set(bundled_frameworks())


@pytest.mark.parametrize("domain,t,labels", [
    ("R3", 4, ["translation x", "translation y", "translation z", "scaling"]),
    ("R3xS1", 5, ["translation x", "translation y", "translation z", "scaling", "rotation z"]),
])
def test_3d_domains_rigid_and_flexible(domain, t, labels):
    """The two domains Fig. 2.2 does not draw: a tetrahedron with all bidirectional edges is
    rigid; with the path 0-1-2-3 it is flexible."""
    p = np.array([[0, 0, 0], [2, 0, 0], [0.5, 1.7, 0.2], [0.7, 0.6, 1.5]], float)
    yaw = [0.1, -0.7, 2.0, 1.1]
    full = SensingGraph.undirected(4, [(a, b) for a in range(4) for b in range(a + 1, 4)])
    path = SensingGraph.undirected(4, [(0, 1), (1, 2), (2, 3)])
    rep = analyze(GeneralizedFramework.homogeneous(domain, full, p, headings=yaw))
    assert rep.infinitesimally_rigid and rep.trivial_dim == t
    assert list(rep.trivial_labels) == labels
    rep = analyze(GeneralizedFramework.homogeneous(domain, path, p, headings=yaw))
    assert not rep.infinitesimally_rigid and rep.flexible_dim > 0


# ----------------------------------------------------------------------------- trivial motions
def _in_span(coeffs: np.ndarray, a: np.ndarray) -> bool:
    a = a / np.linalg.norm(a)
    return bool(np.linalg.norm(a - coeffs @ (coeffs.T @ a)) < 1e-8)


@pytest.mark.parametrize("seed,kinds,t", [
    (0, ("uav", "uav_4dof", "ugv", "point3", "custom"), None),
    (1, ("uav", "uav_4dof", "ugv", "point3", "custom"), None),
    (2, ("uav",), 7),
    (3, ("uav", "uav_4dof"), 4),  # random attitudes: no common yaw axis
    (4, ("uav", "point3"), 4),
])
def test_closed_form_trivial_motions_equal_kernel_of_B_K(seed, kinds, t):
    """The closed form (similarities admissible for every agent) equals ker B_K computed
    literally, for random heterogeneous non-degenerate frameworks."""
    rng = np.random.default_rng(200 + seed)
    fw = random_framework(rng, 7, kinds=kinds)
    Tb, coeffs = trivial_motions(fw)
    if t is not None:
        assert Tb.shape[1] == t
    BK = rigidity_matrix(fw, fw.graph.complete(), dense=True)
    _, s, Vt = np.linalg.svd(BK)
    kk = Vt[int(np.sum(s > 1e-10 * s[0])):].T
    assert same_subspace(Tb, kk)
    assert np.abs(BK @ Tb).max(initial=0.0) < 1e-10
    assert np.allclose(coeffs.T @ coeffs, np.eye(coeffs.shape[1]), atol=1e-12)


def test_fully_actuated_formation_has_all_seven_similarities():
    rng = np.random.default_rng(5)
    fw = random_framework(rng, 6, kinds=("uav",))
    rep = analyze(fw)
    assert rep.trivial_dim == 7 and list(rep.trivial_labels) == list(AMBIENT_LABELS)
    # each trivial motion preserves the whole shape b_K to second order
    K = fw.graph.complete()
    for k in range(7):
        d = rep.trivial_basis[:, k]
        db = (bearings(moved(fw, d, FD_EPS), K) - bearings(moved(fw, d, -FD_EPS), K)) / (2 * FD_EPS)
        assert np.abs(db).max() < FD_TOL


def seven_agent_formation(graph: SensingGraph | None = None) -> GeneralizedFramework:
    """§2.5-like: 3 fully actuated UAVs in a triangle above 4 UGVs on a square (z = 0)."""
    p = np.array([[0, 0, 0], [4, 0, 0], [4, 4, 0], [0, 4, 0],
                  [1, 1, 3], [3, 1.5, 3.5], [2, 3, 3]], dtype=float)
    q = np.vstack([planar_heading_quats([0.3, 1.2, -2.0, 2.5]),
                   quat_from_axis_angle([[1.0, 0.2, 0], [0, 1, 1], [1, 1, 1]], [0.4, -0.3, 1.0])])
    if graph is None:
        graph = SensingGraph.undirected(7, [(0, 1), (1, 2), (2, 3), (3, 0), (0, 4), (1, 5),
                                            (2, 6), (4, 5), (5, 6), (6, 4), (3, 6), (0, 2)])
    return GeneralizedFramework(graph, p, q, ("ugv",) * 4 + ("uav",) * 3,
                                ("ugv0", "ugv1", "ugv2", "ugv3", "uav0", "uav1", "uav2"))


def test_uav_ugv_formation_trivial_motions():
    """UGVs bound to the plane z = 0: the trivial motions are exactly the xy-translations, the
    rotation about z and a scaling about a point *on the ground* (z-translation and tilting
    rotations are not admissible for the UGVs)."""
    fw = seven_agent_formation()
    rep = analyze(fw)
    assert rep.infinitesimally_rigid, rep.reason
    assert rep.trivial_dim == 4
    assert set(rep.trivial_labels) == {"translation x", "translation y", "rotation z",
                                       "scaling (about a point other than the centroid)"}
    _, coeffs = trivial_motions(fw)
    zbar = fw.positions[:, 2].mean()
    scaling_about_ground = np.array([0, 0, zbar, 1, 0, 0, 0], float)  # v = p - (c_x, c_y, 0)
    assert _in_span(coeffs, scaling_about_ground)
    for k in (2, 3, 4, 5):  # tz, scaling about the centroid, rotations x and y
        assert not _in_span(coeffs, np.eye(7)[k])
    # the explicit scaling about the ground point c = (1, 2, 0) is in ker B_G and ker B_K
    c = np.array([1.0, 2.0, 0.0])
    R = fw.rotations
    delta = []
    for i, a in enumerate(fw.actuation):
        delta.append(np.linalg.lstsq(a.S_p, R[i].T @ (fw.positions[i] - c), rcond=None)[0])
    delta.append(np.zeros(4 + 9))  # no rotation
    delta = np.concatenate(delta)
    v, _ = split_commands(fw, delta)
    assert np.allclose(np.einsum("nij,nj->ni", R, v), fw.positions - c, atol=1e-12)
    assert np.abs(rigidity_matrix(fw, dense=True) @ delta).max() < 1e-12
    assert np.abs(rigidity_matrix(fw, fw.graph.complete(), dense=True) @ delta).max() < 1e-12


def test_under_actuated_trivial_dims():
    rng = np.random.default_rng(9)
    p = rng.uniform(-3, 3, (5, 3))
    g = SensingGraph.undirected(5, [(a, b) for a in range(5) for b in range(a + 1, 5)])
    level = planar_heading_quats(rng.uniform(-3, 3, 5))
    tilted = quat_from_axis_angle(rng.standard_normal((5, 3)), rng.uniform(0.2, 1.0, 5))
    # 4-dof UAVs level: common yaw rotation admissible; tilted body z axes: no common rotation
    assert analyze(GeneralizedFramework(g, p, level, ("uav_4dof",) * 5)).trivial_dim == 5
    assert analyze(GeneralizedFramework(g, p, tilted, ("uav_4dof",) * 5)).trivial_dim == 4
    # a point agent cannot rotate its frame, so the formation cannot rotate
    rep = analyze(GeneralizedFramework(g, p, tilted, ("uav",) * 4 + ("point3",)))
    assert rep.trivial_dim == 4 and "rotation z" not in rep.trivial_labels


# ----------------------------------------------------------------------------- dense vs sparse
@pytest.mark.parametrize("seed,n,kinds,extra,rigid", [
    (0, 40, ("uav", "uav", "uav_4dof"), 10, True),  # + out-degree 4
    (1, 40, ("uav",), 10, True),
    (2, 40, ("uav", "uav", "uav_4dof"), 30, False),  # kernel of dim ~70
    (3, 50, ("uav", "uav_4dof", "ugv", "point3", "custom"), 60, False),
])
def test_dense_and_sparse_methods_agree(seed, n, kinds, extra, rigid, monkeypatch):
    """Medium frameworks; the dense-eigh fallback of the sparse method is lowered to 100
    command dofs so that SuperLU + deflated Lanczos run on frameworks small enough for the
    dense SVD to stay cheap.

    Flexible cases have large kernels: plain Lanczos missed copies of the zero eigenvalue
    on such frameworks (44 of 66 found), which the deflated search fixes."""
    monkeypatch.setattr(analysis, "SPARSE_DENSE_FALLBACK", 100)
    rng = np.random.default_rng(300 + seed)
    fw = random_framework(rng, n, kinds=kinds, extra=extra, out_degree=4 if rigid else 0)
    if not rigid:  # a pendant agent seen by one bearing only can slide along it
        n = fw.n
        edges = [tuple(e) for e in fw.graph.edges if n - 1 not in e] + [(n - 1, 0)]
        fw = fw.with_graph(SensingGraph.from_edges(n, edges))
    assert fw.c > 100
    d = analyze(fw, method="dense")
    s = analyze(fw, method="sparse")
    assert (d.method, s.method) == ("dense", "sparse")
    assert d.infinitesimally_rigid is s.infinitesimally_rigid is rigid
    for key in ("rank", "kernel_dim", "trivial_dim", "flexible_dim"):
        assert getattr(d, key) == getattr(s, key), key
    assert same_subspace(d.trivial_basis, s.trivial_basis)
    assert same_subspace(d.flexible_basis, s.flexible_basis, tol=1e-5)
    assert np.isclose(d.rigidity_index, s.rigidity_index, rtol=1e-6)
    B = rigidity_matrix(fw)
    assert np.abs(B @ s.flexible_basis).max(initial=0.0) < 1e-6


def test_sparse_small_problem_fallback_and_auto():
    fw = load_framework("fig2_2f")
    s = analyze(fw, method="sparse")
    d = analyze(fw, method="dense")
    assert s.method == "sparse" and analyze(fw).method == "dense"
    assert (s.rank, s.kernel_dim, s.trivial_dim) == (d.rank, d.kernel_dim, d.trivial_dim)
    assert np.isclose(s.rigidity_index, d.rigidity_index, rtol=1e-8)


def test_benchmark_framework_is_rigid_with_sparse_method():
    from hmas.bench.bench_rigidity import random_sparse_framework

    rep = analyze(random_sparse_framework(150), method="sparse")
    assert rep.infinitesimally_rigid and rep.trivial_dim == 7 and rep.kernel_dim == 7


# ----------------------------------------------------------------------------- degeneracies
def test_collinear_framework_is_not_ibr_and_says_why():
    """Errata to Def. 2.12: the bare rank test passes on a line (B_K is as flexible as B_G),
    so the non-degeneracy condition of Def. 2.2 must be checked and reported."""
    p = np.array([[0, 0, 0], [1, 1, 1], [3, 3, 3]], float)
    g = SensingGraph.undirected(3, [(0, 1), (1, 2), (0, 2)])
    for dom in ("R3xS3", "R3"):
        rep = analyze(GeneralizedFramework.homogeneous(dom, g, p))
        assert not rep.infinitesimally_rigid
        assert not rep.nondegenerate
        assert rep.kernel_dim == rep.trivial_dim  # the rank test alone would say rigid
        assert "collinear" in rep.reason
    assert is_collinear(p) and not is_collinear(p + np.eye(3) * [0, 0, 0.1])


def test_coincident_agents_raise_typed_error():
    p = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0], [0, 1, 0]], float)
    fw = GeneralizedFramework.homogeneous("R3", SensingGraph.undirected(4, [(0, 1), (2, 3),
                                                                           (0, 3)]), p)
    with pytest.raises(DegenerateGeometryError, match="agents 1 .* and 2 .*same position"):
        analyze(fw)
    assert coincident_pair(p) == (1, 2)
    assert coincident_pair(np.eye(3)) is None
    many = np.random.default_rng(0).uniform(size=(3000, 3))
    many[2999] = many[17]
    assert coincident_pair(many) == (17, 2999)


def test_disconnected_graph_raises_typed_error():
    p = np.random.default_rng(1).uniform(size=(4, 3))
    fw = GeneralizedFramework.homogeneous("R3", SensingGraph.undirected(4, [(0, 1), (2, 3)]), p)
    with pytest.raises(DisconnectedGraphError, match="2 weakly connected components"):
        analyze(fw)


def test_bad_arguments_are_typed():
    fw = load_framework("fig2_2d")
    with pytest.raises(InvalidConfigError, match="accepted"):
        analyze(fw, method="qr")
    with pytest.raises(InvalidConfigError):
        analyze(fw, rel_tol=2.0)
    with pytest.raises(InvalidInputError):
        GeneralizedFramework(fw.graph, fw.positions, fw.quaternions * 2, fw.actuation)
    with pytest.raises(InvalidInputError):
        Actuation(np.ones((3, 2)), np.zeros((3, 0)))  # dependent columns
    with pytest.raises(InvalidInputError):
        SensingGraph.from_edges(3, [(0, 0)])
    four = GeneralizedFramework.homogeneous(
        "R2", SensingGraph.undirected(4, [(0, 1), (1, 2), (2, 3)]), np.eye(4)[:, :2] + 0.1)
    with pytest.raises(InvalidInputError, match="same agents"):
        bearing_equivalent(fw, four)


def test_require_rigid():
    assert require_rigid(load_framework("fig2_2f")).infinitesimally_rigid
    with pytest.raises(NotRigidError, match="non-trivial"):
        require_rigid(load_framework("fig2_2c"))


# ----------------------------------------------------------------------------- Def. 2.4-2.6
def test_bearing_equivalence_and_congruence_fig_2_1():
    """Fig. 2.1 in (R²)³ with E = {(1, 2), (1, 3)} (0-based (0, 1), (0, 2)): (a) moving agent 3
    along its bearing from agent 1 keeps b_G (equivalent) but changes b_23 (not congruent);
    (b) scaling keeps every bearing (congruent)."""
    g = SensingGraph.from_edges(3, [(0, 1), (0, 2)])
    p = np.array([[0.0, 0.0], [2.0, 0.0], [1.0, 1.5]])
    x = GeneralizedFramework.homogeneous("R2", g, p)
    moved3 = x.with_configuration(np.array([[0.0, 0.0], [2.0, 0.0], [1.6, 2.4]]))
    assert bearing_equivalent(x, moved3) and not bearing_congruent(x, moved3)
    scaled = x.with_configuration(2.5 * p + [1.0, -3.0])
    assert bearing_equivalent(x, scaled) and bearing_congruent(x, scaled)
    assert np.allclose(formation_shape(x), formation_shape(scaled))
    # congruence implies equivalence (Prop. 2.1), not conversely
    assert not bearing_equivalent(x, x.with_configuration(p + [[0, 0], [0, 1], [0, 0]]))


def test_common_rotation_is_congruent_in_local_frames():
    rng = np.random.default_rng(4)
    fw = random_framework(rng, 5, kinds=("uav",))
    qr = quat_from_axis_angle([0.3, -1.0, 0.5], 1.1)
    Rr = quat_to_rotation(qr)
    from hmas.geometry import quat_multiply

    rot = fw.with_configuration(fw.positions @ Rr.T + 2.0, quat_multiply(qr, fw.quaternions))
    assert bearing_congruent(fw, rot)
    # rotating positions only (not the attitudes) changes the local bearings
    assert not bearing_equivalent(fw, fw.with_configuration(fw.positions @ Rr.T))
    shape = formation_shape(fw)
    assert shape.shape == (fw.n * (fw.n - 1), 3)
    assert np.allclose(np.linalg.norm(shape, axis=1), 1.0)


# ----------------------------------------------------------------------------- labels
def test_command_labels_name_agents_and_components():
    fw = seven_agent_formation()
    labels = command_labels(fw)
    assert len(labels) == fw.c == 4 * 3 + 3 * 6
    assert labels[:3] == ("ugv0.v_x", "ugv0.v_y", "ugv1.v_x")
    assert labels[8:14] == ("uav0.v_x", "uav0.v_y", "uav0.v_z", "uav1.v_x", "uav1.v_y",
                            "uav1.v_z")
    off_p, off_o = command_offsets(fw)
    assert labels[off_o[2]] == "ugv2.w_z"
    assert labels[off_o[6]:off_o[6] + 3] == ("uav2.w_x", "uav2.w_y", "uav2.w_z")
    s2 = np.sqrt(0.5)
    custom = Actuation(np.array([[s2, 0], [s2, 0], [0, -1.0]]), np.array([[0], [0], [2.0]]))
    g = SensingGraph.undirected(3, [(0, 1), (1, 2)])
    fw2 = GeneralizedFramework(g, np.eye(3), np.tile([1.0, 0, 0, 0], (3, 1)),
                               (custom, "uav", "ugv"), ("c", "a", "g"))
    lab = command_labels(fw2)
    assert lab[0] == "c.v·(0.71,0.71,0)" and lab[1] == "c.-v_z"
    assert "c.2*w_z" in lab


def test_summary_labels_flexible_motions_by_agent():
    rep = analyze(load_framework("fig2_2c"))
    text = rep.summary()
    assert "FLEXIBLE" in text and "flexible motions" in text
    line = text.splitlines()[-1]
    assert "a2.w_" in line and "[" not in line
    assert rep.to_dict(with_motions=True)["command_labels"][0] == "a0.v_x"
    assert "RIGID" in analyze(load_framework("fig2_2f")).summary()


def test_rigidity_benchmarks_are_registered_and_check_their_verdict():
    from hmas.bench import bench_rigidity
    from hmas.bench.harness import _BENCH

    for n in (10, 100, 1000):
        assert f"rigidity_sparse_n{n}" in _BENCH
    assert _BENCH["rigidity_sparse_n1000"].target == 5.0
    out = bench_rigidity._setup(10)(True)()
    assert out["kernel_dim"] == 7 and out["rank"] == out["commands"] - 7 and out["value"] > 0


def test_trivial_labels_account_for_every_dimension():
    from hmas.rigidity.analysis import _describe

    screw = np.zeros((7, 1))
    screw[[0, 6], 0] = np.sqrt(0.5)  # translation x bound to rotation z
    assert _describe(screw) == ["1 combined similarity motion(s)"]
    two = np.zeros((7, 2))
    two[0, 0] = 1.0
    two[[2, 3], 1] = np.sqrt(0.5)
    assert _describe(two) == ["translation x", "scaling (about a point other than the centroid)"]


def test_sparse_method_falls_back_to_dense_for_huge_kernels(monkeypatch):
    """A very flexible framework (a tree: kernel > c / 2) leaves the Lanczos route."""
    monkeypatch.setattr(analysis, "SPARSE_DENSE_FALLBACK", 50)
    monkeypatch.setattr(analysis, "LANCZOS_MAX_BLOCK", 16)
    rng = np.random.default_rng(8)
    fw = random_framework(rng, 20, kinds=("uav",), extra=0)  # spanning tree only
    d, s = analyze(fw, method="dense"), analyze(fw, method="sparse")
    assert s.kernel_dim == d.kernel_dim > fw.c // 2
    assert same_subspace(d.flexible_basis, s.flexible_basis, tol=1e-6)
    rng = np.random.default_rng(9)
    fw = random_framework(rng, 30, kinds=("uav",), extra=40)  # kernel beyond 16 per round
    d, s = analyze(fw, method="dense"), analyze(fw, method="sparse")
    assert s.kernel_dim == d.kernel_dim > 16


@settings(max_examples=15, deadline=None)
@given(st.integers(0, 10_000), st.floats(0.2, 5.0),
       st.lists(st.floats(-1, 1), min_size=3, max_size=3).filter(
           lambda a: np.linalg.norm(a) > 0.1), st.floats(-np.pi, np.pi))
def test_rigidity_is_invariant_under_similarities(seed, scale, axis, angle):
    """A common rotation (positions and attitudes), translation and scaling maps the
    framework to a congruent one: same bearings in local frames, same rank and kernel."""
    rng = np.random.default_rng(seed)
    fw = random_framework(rng, 5, kinds=("uav", "uav_4dof", "point3", "custom"), extra=5)
    qr = quat_from_axis_angle(axis, angle)
    from hmas.geometry import quat_multiply

    g = fw.with_configuration(scale * fw.positions @ quat_to_rotation(qr).T + [1.0, -2.0, 3.0],
                              quat_multiply(qr, fw.quaternions))
    assert bearing_congruent(fw, g, atol=1e-9)
    a, b = analyze(fw), analyze(g)
    assert (a.rank, a.kernel_dim, a.trivial_dim) == (b.rank, b.kernel_dim, b.trivial_dim)
    # position columns scale by 1/scale, attitude columns are unchanged
    Ba, Bb = rigidity_matrix(fw, dense=True), rigidity_matrix(g, dense=True)
    cp = int(fw.c_p.sum())
    assert np.allclose(Bb[:, :cp] * scale, Ba[:, :cp], atol=1e-9)
    assert np.allclose(Bb[:, cp:], Ba[:, cp:], atol=1e-9)
