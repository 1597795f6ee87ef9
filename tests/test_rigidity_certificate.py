"""The local rigidity certificate (issue 18): it only ever proves what the dense SVD finds.

``_local_certificate`` grows clusters on which every motion is a similarity and merges them;
when it covers all agents the framework is IBR. It is sufficient, not necessary: it may give
no verdict (None) on a rigid framework, never a proof on a flexible one.
"""

from __future__ import annotations

import numpy as np
import pytest

from hmas.bench.bench_rigidity import knn_framework, random_sparse_framework
from hmas.errors import InvalidConfigError
from hmas.rigidity import GeneralizedFramework, SensingGraph, analyze
from hmas.rigidity import analysis as an


def _dense(fw):
    from hmas.campaign.blas import blas_threads

    with blas_threads(1):  # small SVDs: a second BLAS thread only contends on a busy machine
        return analyze(fw, method="dense")


@pytest.mark.parametrize("n,k,seed", [
    (30, 6, 0), (60, 6, 1), (120, 6, 2), pytest.param(200, 6, 3, marks=pytest.mark.slow),
    (60, 4, 4), (120, 3, 5), (40, 3, 7)])
def test_certificate_agrees_with_the_dense_svd(n, k, seed):
    fw = knn_framework(n, k=k, seed=seed)
    cert = an._local_certificate(fw, an.RANK_RTOL)
    dense = _dense(fw)
    if cert is not None:  # a proof: the dense SVD must agree
        assert dense.infinitesimally_rigid and dense.kernel_dim == 7 and dense.trivial_dim == 7
        tau, margin, _ = cert
        assert tau >= dense.tolerance and margin > 1.0


def test_certificate_proves_rigid_near_neighbour_frameworks():
    proved = [an._local_certificate(knn_framework(n, seed=s), an.RANK_RTOL) is not None
              for n, s in ((60, 10), (120, 11), (200, 12))]
    assert all(proved)


def test_certificate_refuses_flexible_frameworks():
    """Rigid kNN frameworks made flexible in two ways: an agent keeps a single out-edge and
    nobody senses it (its attitude and a position direction are free), and a bridge of one
    edge between two rigid halves. No proof, and the dense SVD finds flexible motions."""
    fw = knn_framework(80, seed=3)
    E = fw.graph.edges
    keep = (E[:, 1] != 5) & ((E[:, 0] != 5) | (np.arange(len(E)) == np.flatnonzero(
        E[:, 0] == 5)[0]))
    loose = fw.with_graph(SensingGraph(fw.n, E[keep]))
    assert an._local_certificate(loose, an.RANK_RTOL) is None
    assert not _dense(loose).infinitesimally_rigid
    a, b = knn_framework(40, seed=4), knn_framework(40, seed=5)
    p = np.vstack([a.positions, b.positions + [100.0, 0.0, 0.0]])
    edges = np.vstack([a.graph.edges, b.graph.edges + 40, [[0, 40]]])
    two = GeneralizedFramework(SensingGraph(80, edges), p,
                               np.vstack([a.quaternions, b.quaternions]), ("uav",) * 80)
    assert an._local_certificate(two, an.RANK_RTOL) is None
    assert _dense(two).flexible_dim > 0


def test_certificate_does_not_apply_to_underactuated_or_random_graphs():
    fw = knn_framework(60, seed=1)
    mixed = GeneralizedFramework(fw.graph, fw.positions, fw.quaternions,
                                 ("uav_4dof",) + ("uav",) * 59)
    assert not an._certificate_applies(mixed) and an._certificate_applies(fw)
    assert an._local_certificate(random_sparse_framework(300, seed=2), an.RANK_RTOL) is None


def test_analyze_uses_the_certificate_above_its_size_with_the_global_answer(monkeypatch):
    fw = knn_framework(510, seed=8)  # 3060 command dofs >= CERTIFICATE_MIN_COLUMNS
    assert fw.c >= an.CERTIFICATE_MIN_COLUMNS
    fast = analyze(fw, method="sparse")
    monkeypatch.setattr(an, "_certificate_applies", lambda fw: False)
    slow = analyze(fw, method="sparse")
    assert (fast.method, slow.method) == ("certificate", "sparse")
    assert (fast.rank, fast.kernel_dim, fast.trivial_dim) == (slow.rank, slow.kernel_dim, 7)
    assert fast.infinitesimally_rigid and slow.infinitesimally_rigid
    assert np.isnan(fast.rigidity_index) and fast.to_dict()["rigidity_index"] is None
    assert "not computed" in fast.summary()
    # the same trivial motions (orthonormal bases of one subspace)
    P = fast.trivial_basis @ fast.trivial_basis.T
    assert np.allclose(P @ slow.trivial_basis, slow.trivial_basis, atol=1e-8)


def test_large_random_graphs_are_refused_after_the_certificate_gives_up(monkeypatch):
    monkeypatch.setattr(an, "SPARSE_MAX_COLUMNS", 3000)
    with pytest.raises(InvalidConfigError, match="accepts up to 3000"):
        analyze(random_sparse_framework(600, degree=6, seed=1))


def test_mixed_sensing_above_the_global_limit_is_refused_before_any_work(monkeypatch):
    from hmas.rigidity import MixedSensing

    fw = knn_framework(600, seed=9)
    d = fw.graph.edges[:10]
    mixed = fw.with_sensing(MixedSensing(fw.n, d, np.zeros((0, 3), dtype=int)))
    monkeypatch.setattr(an, "SPARSE_MAX_COLUMNS", 3000)
    with pytest.raises(InvalidConfigError, match="distance/angle sensing"):
        analyze(mixed)
