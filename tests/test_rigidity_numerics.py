"""Property tests of the rigidity numerics (issue 15): one tolerance, ``kernel_dim >=
trivial_dim`` always, the matrix against finite differences and the verdict against an
independent dense SVD, on random and nearly collinear frameworks in every domain of Fig. 2.2.

Independent means: the finite differences move the agents with Rodrigues' formula and
evaluate bearings ``R_i^T (p_j - p_i) / |p_j - p_i|`` written here, and the singular values
come from ``numpy.linalg.svd`` of the matrices, counted with the documented threshold
``τ = RANK_RTOL · σ_max(B_G)`` (module docstring of :mod:`hmas.rigidity.analysis`).
"""

from __future__ import annotations

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from hmas.rigidity import GeneralizedFramework, SensingGraph, analyze, rigidity_matrix
from hmas.rigidity.analysis import NEAR_FACTOR, RANK_RTOL

DOMAINS = ("R2", "SE2", "R3", "R3xS1", "R3xS3")
PLANAR = {"R2", "SE2"}
SETTINGS = settings(max_examples=25, deadline=None, derandomize=True,
                    suppress_health_check=[HealthCheck.too_slow])


def _rodrigues(w: np.ndarray) -> np.ndarray:
    th = float(np.linalg.norm(w))
    if th < 1e-300:
        return np.eye(3)
    k = w / th
    K = np.array([[0, -k[2], k[1]], [k[2], 0, -k[0]], [-k[1], k[0], 0]])
    return np.eye(3) + np.sin(th) * K + (1 - np.cos(th)) * K @ K


def _bearings(p: np.ndarray, R: np.ndarray, edges: np.ndarray) -> np.ndarray:
    i, j = edges[:, 0], edges[:, 1]
    d = p[j] - p[i]
    b = d / np.linalg.norm(d, axis=1)[:, None]
    return np.einsum("kji,kj->ki", R[i], b)  # R_i^T b


def _fd_matrix(fw: GeneralizedFramework, edges: np.ndarray, h: float = 1e-6) -> np.ndarray:
    """Central differences of the bearings under each command dof (own kinematics)."""
    n = fw.n
    R0 = fw.rotations
    cols = []
    for k in range(fw.c):
        delta = np.zeros(fw.c)
        delta[k] = 1.0
        out = []
        for sgn in (1.0, -1.0):
            p = fw.positions.copy()
            R = R0.copy()
            off = 0
            for a in range(n):  # δ_p of every agent first, then δ_o (2.10)
                cp = fw.actuation[a].c_p
                p[a] = p[a] + sgn * h * R0[a] @ (fw.actuation[a].S_p @ delta[off:off + cp])
                off += cp
            for a in range(n):
                co = fw.actuation[a].c_o
                w = fw.actuation[a].S_o @ delta[off:off + co] if co else np.zeros(3)
                R[a] = R0[a] @ _rodrigues(sgn * h * w)
                off += co
            out.append(_bearings(p, R, edges))
        cols.append(((out[0] - out[1]) / (2 * h)).ravel())
    return np.column_stack(cols)


def _framework(domain: str, seed: int, n: int, p_edge: float, offset: float | None
               ) -> GeneralizedFramework:
    """Random connected graph; positions random, or on a line plus ``offset`` off it."""
    rng = np.random.default_rng(seed)
    dim = 2 if domain in PLANAR else 3
    if offset is None:
        p = rng.uniform(-3.0, 3.0, (n, dim))
    else:
        u = rng.standard_normal(dim)
        u /= np.linalg.norm(u)
        t = np.sort(rng.uniform(-3.0, 3.0, n)) + np.arange(n)  # distinct points on a line
        p = t[:, None] * u
        perp = rng.standard_normal(dim)
        perp -= perp @ u * u
        p[int(rng.integers(n))] += offset * perp / np.linalg.norm(perp)
    order = rng.permutation(n)
    edges = {(int(order[k]), int(order[k + 1])) for k in range(n - 1)}  # a spanning path
    for i in range(n):
        for j in range(n):
            if i != j and rng.uniform() < p_edge:
                edges.add((i, j))
    g = SensingGraph.from_edges(n, sorted(edges))
    if domain == "R3xS3":
        q = rng.standard_normal((n, 4))
        return GeneralizedFramework.homogeneous(domain, g, p,
                                                quaternions=q / np.linalg.norm(q, axis=1)[:, None])
    return GeneralizedFramework.homogeneous(domain, g, p, headings=rng.uniform(-3, 3, n))


frameworks = st.builds(
    _framework,
    domain=st.sampled_from(DOMAINS),
    seed=st.integers(0, 2**32 - 1),
    n=st.integers(3, 6),
    p_edge=st.sampled_from([0.0, 0.2, 0.5, 1.0]),
    offset=st.one_of(st.none(), st.sampled_from([0.0, 1e-9, 1e-8, 1e-7, 3e-7, 1e-6, 3e-6,
                                                 1e-5, 1e-3])),
)


def _independent_counts(fw: GeneralizedFramework, tau: float) -> tuple[int, int, np.ndarray]:
    """Kernel dims of B_G and B_K from numpy SVDs, and all singular values involved."""
    BG = rigidity_matrix(fw, dense=True)
    BK = rigidity_matrix(fw, fw.graph.complete(), dense=True)
    sG = np.linalg.svd(BG, compute_uv=False)
    sK = np.linalg.svd(BK, compute_uv=False)
    return (fw.c - int(np.sum(sG > tau)), fw.c - int(np.sum(sK > tau)),
            np.concatenate([sG, sK]))


@SETTINGS
@given(fw=frameworks)
def test_kernel_never_smaller_than_trivial_and_dense_svd_agrees(fw):
    rep = analyze(fw, method="dense")
    assert rep.kernel_dim >= rep.trivial_dim and rep.flexible_dim >= 0
    assert rep.rank + rep.kernel_dim == fw.c
    tau = RANK_RTOL * np.linalg.norm(rigidity_matrix(fw, dense=True), 2)
    assert rep.tolerance == pytest.approx(tau, rel=1e-9)
    kG, kK, sv = _independent_counts(fw, tau)
    # a singular value within a factor 10 of τ may fall either side with rounding: then the
    # report must say near_degenerate; away from τ the counts are exact
    near = np.any((sv > tau / 10) & (sv < tau * 10))
    if near:
        assert rep.near_degenerate
    else:
        assert rep.trivial_dim == kK
        assert rep.kernel_dim == kG
    if rep.infinitesimally_rigid:
        assert rep.nondegenerate and rep.kernel_dim == rep.trivial_dim
    d = rep.to_dict()
    assert d["near_degenerate"] == rep.near_degenerate and d["flexible_dim"] >= 0
    assert (d["sv_margin"] is None) or d["sv_margin"] > 0


@SETTINGS
@given(fw=frameworks)
def test_sparse_method_keeps_the_invariant_and_agrees_when_not_degenerate(fw):
    s = analyze(fw, method="sparse")
    d = analyze(fw, method="dense")
    assert s.kernel_dim >= s.trivial_dim
    if d.nondegenerate and s.nondegenerate and not (d.near_degenerate or s.near_degenerate):
        assert (s.kernel_dim, s.trivial_dim, s.infinitesimally_rigid) == (
            d.kernel_dim, d.trivial_dim, d.infinitesimally_rigid)
    assert s.infinitesimally_rigid <= (d.infinitesimally_rigid or d.near_degenerate)


@settings(max_examples=15, deadline=None, derandomize=True)
@given(fw=frameworks)
def test_rigidity_matrix_matches_independent_finite_differences(fw):
    B = rigidity_matrix(fw, dense=True)
    F = _fd_matrix(fw, np.asarray(fw.graph.edges))
    scale = max(1.0, float(np.abs(B).max()))
    assert np.abs(B - F).max() < 1e-5 * scale


@settings(max_examples=15, deadline=None, derandomize=True)
@given(fw=frameworks, scale=st.sampled_from([1e-3, 1e3]))
def test_the_verdict_is_scale_invariant(fw, scale):
    a = analyze(fw, method="dense")
    b = analyze(fw.with_configuration(fw.positions * scale, fw.quaternions), method="dense")
    if not (a.near_degenerate or b.near_degenerate):
        assert (a.kernel_dim, a.trivial_dim, a.infinitesimally_rigid) == (
            b.kernel_dim, b.trivial_dim, b.infinitesimally_rigid)


# ----------------------------------------------------------------------------- issue examples


def _line3(offset: float, complete: bool) -> GeneralizedFramework:
    edges = [(i, j) for i in range(3) for j in range(3) if i != j] if complete else [(0, 1),
                                                                                      (1, 2)]
    return GeneralizedFramework.homogeneous(
        "R2", SensingGraph.from_edges(3, edges), np.array([[0, 0], [1, 0], [2, offset]], float))


@pytest.mark.parametrize("method", ["dense", "sparse"])
def test_issue_example_path_is_flexible_with_three_trivial_motions(method):
    rep = analyze(_line3(3e-6, complete=False), method=method)
    assert not rep.infinitesimally_rigid
    assert rep.trivial_dim == 3 and rep.kernel_dim == 4 and rep.flexible_dim == 1
    assert rep.near_degenerate and rep.sv_margin < NEAR_FACTOR  # 3e-6 off the line: warned
    assert "WARNING" in rep.summary() and "near-degenerate" in rep.summary()


@pytest.mark.parametrize("method", ["dense", "sparse"])
def test_issue_example_complete_graph_is_rigid_near_degenerate_without_bad_advice(method):
    rep = analyze(_line3(3e-6, complete=True), method=method)
    assert rep.infinitesimally_rigid and rep.kernel_dim == rep.trivial_dim == 3
    assert rep.near_degenerate
    assert "method='dense'" not in rep.reason and "inconsistent" not in rep.reason


def test_far_below_the_tolerance_the_line_is_degenerate_and_consistent():
    rep = analyze(_line3(1e-9, complete=True), method="dense")
    assert not rep.nondegenerate and not rep.infinitesimally_rigid
    assert rep.kernel_dim >= rep.trivial_dim == 4 and "collinear" in rep.reason


def test_a_clearly_rigid_framework_is_not_flagged():
    rep = analyze(_line3(1.0, complete=True))
    assert rep.infinitesimally_rigid and not rep.near_degenerate
    assert rep.to_dict()["near_degenerate"] is False
