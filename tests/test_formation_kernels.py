"""The optional compiled kernels of the batched formation loop
(hmas.sim.systems.formation_kernels) give the bits of the numpy path they replace.

Without Numba the kernels run as plain Python on floats (the same IEEE operations and libm
calls), so these tests check the replayed arithmetic either way; with Numba they check the
compiled code, and the batch tests compare whole runs with the kernels on and off."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import numpy as np
import pytest

from hmas.control.formation.common import edge_topology, measure_bearings3
from hmas.control.formation.sa import sa_command3
from hmas.models.kinematics import dot3, matTmat3, matTvec3, matvec3, rotations3, step_poses3
from hmas.sim.systems import formation as fsys
from hmas.sim.systems import formation_kernels as K


@pytest.fixture(scope="module")
def setup():
    team = fsys.thesis_team()
    topo = edge_topology(team.graph)
    rng = np.random.default_rng(3)
    k, n = 4, team.n
    X = rng.standard_normal((7, k, n)) * 10.0 ** rng.integers(-3, 3, (1, k, n))
    X[3:] /= np.sqrt((X[3:] ** 2).sum(0))
    X[2, :, :4] = 0.0  # UGVs on the ground
    return team, topo, rng, X


def _geometry_numpy(X, src, dst):
    R3 = rotations3(X[3:])
    diff = X[:3][:, :, dst] - X[:3][:, :, src]
    d = np.sqrt(dot3(diff, diff))
    return R3, d, matTvec3(R3[:, :, :, src], diff) / d


def test_geometry_and_noise_are_the_numpy_bits(setup):
    team, topo, rng, X = setup
    src, dst = topo.src.astype(np.int64), topo.dst.astype(np.int64)
    R3, d, b3, dmin = K.geometry(X, src, dst)
    R3n, dn, b3n = _geometry_numpy(X, src, dst)
    for a, b in ((R3, R3n), (d, dn), (b3, b3n), (dmin, dn.min(axis=1))):
        assert a.tobytes() == b.tobytes()
    for sigma in (np.deg2rad(0.5), 1e-9, 0.3):
        z = rng.standard_normal(b3.shape)
        assert K.noisy_bearings(b3, sigma, z).tobytes() == \
            measure_bearings3(b3n, sigma, z).tobytes()


@pytest.mark.parametrize("scaling", ["inverse", "distance"])
def test_sa_law_is_the_numpy_bits(setup, scaling):
    team, topo, rng, X = setup
    src, dst = topo.src.astype(np.int64), topo.dst.astype(np.int64)
    R3, d, b3, _ = K.geometry(X, src, dst)
    c = fsys.sa_controller(team, 1.7, scaling)
    S_p3, S_o3 = c._sel3()
    dp, do = sa_command3(c.topo, S_p3, S_o3, b3, c.b_star.T[:, None, :], d,
                         matTmat3(R3[:, :, :, src], R3[:, :, :, dst]), 1.7, scaling)
    ref = (dp, do, matvec3(S_p3, dp), matvec3(S_o3, do))
    got = K.sa_law(b3, d, R3, src, dst, np.ascontiguousarray(c.b_star.T),
                   K.csr_lists(c.topo.dst, team.n), K.csr_lists(c.topo.src, team.n),
                   np.ascontiguousarray(S_p3[:, :, 0]), np.ascontiguousarray(S_o3[:, :, 0]),
                   1.7, scaling == "inverse")
    for a, b in zip(got, ref):
        assert a.tobytes() == b.tobytes()


@pytest.mark.parametrize("M", [1, 5, 7, 8, 9, 30, 31, 64, 127, 128])
def test_alpha_sums_are_numpy_row_sums(M):
    """α of each world: numpy's pairwise row sum (8 accumulators from 8 values on) of the
    arccos errors, for every row length the kernel accepts."""
    rng = np.random.default_rng(M)
    k = 3
    b = rng.standard_normal((3, k, M))
    b /= np.sqrt(dot3(b, b))
    bs = rng.standard_normal((3, M))
    bs /= np.sqrt(dot3(bs, bs))
    b[:, 0, 0] = bs[:, 0]  # an exact zero error
    met = np.arange(M, dtype=np.int64)
    sub = np.flatnonzero(rng.random(M) < 0.5)
    rows = [met, sub]
    gl = (np.cumsum([0] + [len(r) for r in rows]).astype(np.int64),
          np.concatenate(rows).astype(np.int64))
    gs = np.array([M, max(len(sub), 1)], dtype=float)
    got = K.alpha_sums(b, met, bs, gl, gs)
    err = np.ascontiguousarray(np.arccos(np.clip(dot3(b, bs[:, None, :]), -1.0, 1.0)))
    want = np.stack([np.add.reduce(err, axis=1),
                     np.add.reduce(np.ascontiguousarray(err[:, sub]), axis=1)]) / gs[:, None]
    assert got.tobytes() == want.tobytes()


def test_pose_flow_is_the_numpy_bits(setup):
    """Large, small (series branch) and zero body rates, planar agents."""
    team, topo, rng, X = setup
    R3 = rotations3(X[3:])
    planar = np.asarray(team.planar, dtype=bool)
    for scale in (1.0, 1e-5, 0.0):
        v = rng.standard_normal((3,) + X.shape[1:])
        w = scale * rng.standard_normal((3,) + X.shape[1:])
        p, q = step_poses3(X[:3], X[3:], v, w, 0.05, planar, R3)
        got = K.step_poses(X, R3, v, w, 0.05, planar)
        assert got.tobytes() == np.concatenate([p, q]).tobytes()


def _runs(controller: str, fused: bool, seeds=(3, 8, 21, 40)):
    from hmas.scenarios.formation import FormationConfig, run_config
    from hmas.scenarios.formation.run import run_batch

    c = FormationConfig(horizon=40.0)
    old = K.set_enabled(fused)
    try:
        return run_batch(run_config(c, controller, 2.0 if controller == "SA" else 1.0),
                         [(i, s) for i, s in enumerate(seeds)])
    finally:
        K.set_enabled(old)


@pytest.mark.skipif(not K.available(), reason="Numba not installed (the numpy path runs)")
def test_batch_with_kernels_equals_numpy_batch():
    """Whole SA batches (settled and timed-out worlds) with the kernels on and off: every
    metric the same value, printed to the last digit."""
    a, b = _runs("SA", True), _runs("SA", False)
    assert json.dumps(a, sort_keys=True) == json.dumps(b, sort_keys=True)
    assert {m["t_s"] is None for m in a} == {True, False}  # both kinds of stop covered


def test_numba_can_be_switched_off_by_the_environment():
    code = ("from hmas.sim.systems import formation_kernels as K; "
            "print(K.available(), K.enabled())")
    env = dict(os.environ, HMAS_NUMBA="0")
    out = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                         text=True, timeout=120, check=True).stdout.split()
    assert out == ["False", "False"]


def test_fused_without_numba_is_a_config_error(monkeypatch):
    from hmas.errors import InvalidConfigError

    team = fsys.thesis_team()
    rng = np.random.default_rng(0)
    start = fsys.sample_start(team, rng)
    monkeypatch.setitem(K._STATE, "loaded", True)
    monkeypatch.setitem(K._STATE, "numba", None)  # as without Numba
    with pytest.raises(InvalidConfigError, match="Numba"):
        fsys.run_closed_loop_batch(fsys.sa_controller(team), start.positions[None],
                                   start.quaternions[None], team.graph, team.b_star, [rng],
                                   fsys.SimSettings(horizon=0.2), fused=True)
    runs = fsys.run_closed_loop_batch(fsys.sa_controller(team), start.positions[None],
                                      start.quaternions[None], team.graph, team.b_star, [rng],
                                      fsys.SimSettings(horizon=0.2), fused=None)
    assert runs[0].steps == 4  # the numpy path ran


def test_kernels_stay_off_where_numpy_is_not_libm(monkeypatch):
    """A numpy whose cos/sin/arccos/**3 are not libm's (e.g. SVML builds) keeps the numpy
    path: the kernels' libm calls would not give its bits."""
    monkeypatch.setitem(K._STATE, "loaded", False)
    monkeypatch.setitem(K._STATE, "numba", None)
    monkeypatch.setattr(K, "_numpy_uses_libm", lambda: False)
    assert not K.available() and not K.enabled()
