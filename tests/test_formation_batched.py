"""Batched formation runs (hmas.sim.systems.formation.simulate_batch and the formation
scenario's run_one.batch): every world equals its one-world run (same seeds) to 1e-12."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.control.formation.sa import FormationCommand
from hmas.errors import InvalidInputError
from hmas.models.kinematics import selection_arrays
from hmas.rigidity.graph import SensingGraph
from hmas.scenarios.formation import FormationConfig, run_config, run_one
from hmas.scenarios.formation.run import run_batch, team_of
from hmas.sim.systems.formation import (
    SimSettings,
    run_closed_loop,
    run_closed_loop_batch,
    simulate_batch,
)
from hmas.sim.systems.formation_runs import PairedRuns

SEEDS = [11, 12, 13, 14]


def _close(a, b, what):
    if a is None or b is None or isinstance(a, bool):
        assert a == b, what
    else:
        assert abs(a - b) <= 1e-12 * max(1.0, abs(a)), (what, a, b)


def _config(which, horizon, threshold_deg):
    c = FormationConfig()
    cfg = run_config(c, which, c.k_c_init if which == "SA" else 1.0)
    cfg["scenario"] |= {"horizon": horizon, "threshold_deg": threshold_deg}
    return cfg


@pytest.mark.parametrize("which,horizon,threshold", [("SA", 20.0, 0.75), ("MA", 16.0, 3.0)])
def test_batch_entry_point_equals_run_one(which, horizon, threshold):
    """SA (one vectorised controller) and MA (a controller per world): the metrics of the
    batched chunk equal those of run_one seed by seed; the worlds settle at different times
    and some reach the horizon unsettled."""
    cfg = _config(which, horizon, threshold)
    items = [(i, sd) for i, sd in enumerate(SEEDS)]
    batch = run_batch(cfg, items)
    assert run_one.batch is run_batch
    ones = [run_one(cfg, i, sd) for i, sd in items]
    for one, bat in zip(ones, batch):
        assert set(one) == set(bat)
        for k in one:
            _close(one[k], bat[k], k)
        assert repr(one) == repr(bat)  # in fact the same bits (same arithmetic per row)
    t_s = [m["t_s"] for m in ones]
    assert None in t_s and len({t for t in t_s if t is not None}) >= 2, t_s


class _Rammer:
    """A stub controller on three point agents: agent 0 flies at agent ``target`` with the
    speed that puts it exactly on it after ``n_hit`` steps (a collision), or stays still."""

    def __init__(self, n_hit, dt):
        self.graph = SensingGraph.from_edges(3, [(i, j) for i in range(3) for j in range(3)
                                                 if i != j])
        self.sel = selection_arrays(["point3"] * 3)
        self.n_hit, self.dt = n_hit, dt

    def reset(self):
        pass

    def step(self, b, d, rel, p, q, dt):
        v = np.zeros((3, 3))
        if self.n_hit:
            v[0] = (np.array([1.0, 0.0, 0.0]) - np.array([-1.0, 0.0, 0.0])) / (self.n_hit * dt)
        return FormationCommand(v.copy(), np.zeros((3, 3)), v, np.zeros((3, 3)))


def test_collisions_at_different_times_match_the_one_world_path():
    """Worlds whose agent 0 hits agent 1 after 12 or 30 steps stop with collided = True at
    that step, the third reaches the horizon; every metric equals the one-world run."""
    dt = 0.05
    p0 = np.array([[-1.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]])
    q0 = np.tile([1.0, 0.0, 0.0, 0.0], (3, 1))
    b_star = np.array([[1.0, 0, 0], [0, 1.0, 0], [-1.0, 0, 0], [0, 1.0, 0], [0, -1.0, 0],
                       [1.0, 0, 0]])
    st = SimSettings(dt=dt, horizon=3.0, sigma=0.01)
    hits = [12, 30, 0]
    ctls = [_Rammer(h, dt) for h in hits]
    g = ctls[0].graph
    batch = run_closed_loop_batch(ctls, np.stack([p0] * 3), np.stack([q0] * 3), g, b_star,
                                  [np.random.default_rng(s) for s in range(3)], st)
    for h, ctl, s, bat in zip(hits, ctls, range(3), batch):
        one = run_closed_loop(ctl, p0, q0, g, b_star, np.random.default_rng(s), st)
        assert one.collided == bat.collided == (h > 0)
        assert one.steps == bat.steps and one.engine.stop_reason == bat.engine.stop_reason
        for k in ("E_total", "E2_total"):
            _close(getattr(one, k), getattr(bat, k), k)
        np.testing.assert_allclose(bat.alpha, one.alpha, rtol=0, atol=1e-12)
        np.testing.assert_array_equal(bat.final_positions, one.final_positions)
    assert [b.steps for b in batch] == [11, 29, 60]


def test_batch_rejects_a_shared_stateful_controller_and_bad_rngs():
    cfg = _config("MA", 5.0, 3.0)
    s = cfg["scenario"]
    pr = PairedRuns(**s)
    team = team_of(s)
    ma = pr.controller("MA", 1.0)
    st = [pr.streams(sd)[0] for sd in (1, 2)]
    rngs = [np.random.default_rng(1), np.random.default_rng(2)]
    with pytest.raises(InvalidInputError):
        simulate_batch(team, ma, st, rngs)
    with pytest.raises(InvalidInputError):
        simulate_batch(team, [ma, ma], st, rngs)
    with pytest.raises(InvalidInputError):
        simulate_batch(team, pr.controller("SA", 1.0), st, rngs[:1])


def test_batch_result_does_not_depend_on_the_chunk():
    """A world's metrics are the same bit for bit whether it runs alone or with others (the
    campaign's chunking never changes stored results)."""
    cfg = _config("SA", 6.0, 3.0)
    items = [(0, 21), (1, 22), (2, 23)]
    together = run_batch(cfg, items)
    alone = [run_batch(cfg, [it])[0] for it in items]
    reordered = run_batch(cfg, items[::-1])[::-1]
    assert [repr(m) for m in together] == [repr(m) for m in alone] == \
        [repr(m) for m in reordered]


def test_campaign_chunks_go_through_the_batch_entry_point(tmp_path, monkeypatch):
    """run_campaign with the formation run function calls run_one.batch once per chunk and
    stores the metrics of run_one (the chunk size changes nothing)."""
    from hmas.campaign import CampaignOptions, derive_seed, run_campaign

    cfg = _config("SA", 6.0, 3.0)
    calls = []

    def spy(config, items):
        calls.append(len(items))
        return run_batch(config, items)

    monkeypatch.setattr(run_one, "batch", spy)
    res = run_campaign("t/formation", run_one, cfg, 5, 3, tmp_path / "c.db",
                       CampaignOptions(backend="serial", progress=False, chunk_size=3))
    assert calls == [3, 2]
    ref = [run_one(cfg, i, derive_seed(3, i, 0)) for i in range(5)]
    for one, stored in zip(ref, res.metrics):
        for k in one:
            _close(one[k], stored[k], k)


def test_sum_rows_is_numpy_sum_bit_for_bit():
    """The vectorised per-world sum replays numpy's flat summation order exactly."""
    from hmas.models.kinematics import sum_rows

    rng = np.random.default_rng(0)
    for n in [1, 3, 7, 8, 9, 12, 21, 30, 64, 127, 128, 129, 300]:
        a = rng.standard_normal((50, n)) * 10.0 ** rng.uniform(-6, 6, (50, n))
        ref = np.array([np.sum(x) for x in a])
        assert np.array_equal(sum_rows(a), ref), n
    b = rng.standard_normal((20, 7, 3)) ** 2
    assert np.array_equal(sum_rows(b), np.array([np.sum(x) for x in b]))


def _bits(a):
    return np.ascontiguousarray(a).view(np.int64)


def test_component_first_helpers_equal_their_one_world_twins_bit_for_bit():
    """dot3 / matvec3 / matTvec3 / matTmat3 / cross3 / rotations3 / sinc / step_poses3 give
    the bits of the einsum / row-major functions the one-world loop uses (signed zeros,
    tiny and huge magnitudes included)."""
    from hmas.models.kinematics import (
        cross,
        cross3,
        dot3,
        matTmat3,
        matTvec3,
        matvec3,
        rotations,
        rotations3,
        sinc,
        step_poses,
        step_poses3,
    )

    rng = np.random.default_rng(5)
    K = 20000
    a = rng.standard_normal((K, 3)) * 10.0 ** rng.uniform(-8, 8, (K, 3))
    b = rng.standard_normal((K, 3)) * 10.0 ** rng.uniform(-8, 8, (K, 3))
    a[:50] = rng.choice([0.0, -0.0, 1.0], (50, 3))
    M = rng.standard_normal((K, 3, 3)) * 10.0 ** rng.uniform(-4, 4, (K, 3, 3))
    N = rng.standard_normal((K, 3, 3))
    a3, b3 = a.T.copy(), b.T.copy()
    M3, N3 = M.transpose(1, 2, 0).copy(), N.transpose(1, 2, 0).copy()
    assert np.array_equal(_bits(dot3(a3, b3)), _bits(np.einsum("ki,ki->k", a, b)))
    assert np.array_equal(_bits(matvec3(M3, a3).T), _bits(np.einsum("nij,nj->ni", M, a)))
    assert np.array_equal(_bits(matTvec3(M3, a3).T), _bits(np.einsum("nji,nj->ni", M, a)))
    assert np.array_equal(_bits(matTmat3(M3, N3).transpose(2, 0, 1)),
                          _bits(np.einsum("kji,kjl->kil", M, N)))
    assert np.array_equal(_bits(cross3(a3, b3).T), _bits(cross(a, b)))
    q = rng.standard_normal((K, 4))
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    q[:40] = rng.choice([0.0, -0.0, 1.0, -1.0], (40, 4))
    assert np.array_equal(_bits(rotations3(q.T.copy()).transpose(2, 0, 1)),
                          _bits(rotations(q)))
    x = np.concatenate([[0.0, -0.0], rng.uniform(-3, 3, 1000)])
    assert np.array_equal(_bits(sinc(x)), _bits(np.sinc(x)))
    n = 300
    p = rng.uniform(-5, 5, (n, 3))
    q = q[100:100 + n].copy()
    v = rng.standard_normal((n, 3))
    w = rng.standard_normal((n, 3)) * 10.0 ** rng.uniform(-6, 1, (n, 1))  # small angles too
    planar = rng.random(n) < 0.3
    R = rotations(q)
    p1, q1 = step_poses(p, q, v, w, 0.05, planar, R)
    p3, q3 = step_poses3(p.T.copy(), q.T.copy(), v.T.copy(), w.T.copy(), 0.05, planar,
                         R.transpose(1, 2, 0).copy())
    assert np.array_equal(_bits(p3.T), _bits(p1)) and np.array_equal(_bits(q3.T), _bits(q1))


def test_noise_blocks_serve_the_step_by_step_draws_and_restore_the_generators():
    """NoiseBlocks gives each world the normals of its own step-by-step calls and, after
    finish(), leaves each generator where the step-by-step calls would have."""
    from hmas.control.formation.common import NoiseBlocks

    m, steps = 5, [3, 70, 129]
    rngs = [np.random.default_rng(s) for s in range(3)]
    ref = [np.random.default_rng(s) for s in range(3)]
    nb = NoiseBlocks(rngs, (m, 3), block=64)
    for k in range(max(steps)):
        idx = np.array([b for b in range(3) if k < steps[b]])
        z = nb.draw3(idx)
        assert z.shape == (3, len(idx), m)
        for c, b in enumerate(idx):
            assert np.array_equal(z[:, c].T, ref[b].standard_normal((m, 3)))
    nb.finish()
    for r, rr in zip(rngs, ref):
        assert r.bit_generator.state == rr.bit_generator.state
        assert r.standard_normal() == rr.standard_normal()
    with pytest.raises(InvalidInputError):
        NoiseBlocks(rngs, (m,))


def test_batch_leaves_each_generator_as_the_one_world_run():
    """After a batched run each world's noise generator is in the state its one-world run
    leaves (the draws of a block beyond the world's stop are undone)."""
    cfg = _config("SA", 6.0, 3.0)
    s = cfg["scenario"]
    pr = PairedRuns(**s)
    team = team_of(s)
    ctl = pr.controller("SA", float(cfg["gain"]))
    streams = [pr.streams(sd) for sd in (31, 32)]
    ones = [pr.streams(sd) for sd in (31, 32)]
    from hmas.sim.systems.formation import simulate

    simulate_batch(team, ctl, [st for st, _ in streams], [r for _, r in streams], pr.settings())
    for st, r in ones:
        simulate(team, ctl, st, r, pr.settings())
    for (_, rb), (_, ro) in zip(streams, ones):
        assert rb.bit_generator.state == ro.bit_generator.state


def test_a_subclass_with_its_own_step_batch_is_not_run_with_the_plain_sa_law():
    """A controller derived from SAController that overrides step_batch (e.g. one whose law
    has no batched form and raises) is served by its own step_batch in the batched loop."""
    from hmas.control.formation.sa import SAController
    from hmas.errors import InvalidConfigError

    class NoBatch(SAController):
        def step_batch(self, *args, **kwargs):
            raise InvalidConfigError("no batched step")

    cfg = _config("SA", 2.0, 3.0)
    s = cfg["scenario"]
    pr = PairedRuns(**s)
    team = team_of(s)
    base = pr.controller("SA", 1.0)
    ctl = NoBatch(base.graph, team.desired.actuation, base.b_star, base.params)
    st, r = pr.streams(5)
    with pytest.raises(InvalidConfigError):
        simulate_batch(team, ctl, [st], [r], pr.settings())
