"""Recorded channels of a batched formation run (hmas.sim.systems.formation.simulate_batch):
every world's engine records (α, group α and the command norms, which the batch computes
after the run in blocks) are those of its one-world run, bit for bit."""

from __future__ import annotations

import numpy as np

from hmas.control.formation.sa import FormationCommand
from hmas.sim.systems import formation as fsys
from hmas.sim.systems.formation import BatchCommand, SimSettings


def _runs(seeds, horizon=20.0):
    team = fsys.thesis_team()
    st = SimSettings(horizon=horizon, threshold=np.deg2rad(6.0))
    ctl = fsys.sa_controller(team, 2.0)
    starts, rngs_b, rngs_1 = [], [], []
    for sd in seeds:
        starts.append(fsys.sample_start(team, np.random.default_rng(sd)))
        rngs_b.append(np.random.default_rng(100 + sd))
        rngs_1.append(np.random.default_rng(100 + sd))
    batch = fsys.simulate_batch(team, ctl, starts, rngs_b, st)
    ones = [fsys.simulate(team, ctl, s, r, st) for s, r in zip(starts, rngs_1)]
    return batch, ones


def test_batched_records_equal_the_one_world_records_bit_for_bit():
    """Runs that settle at different times and one that reaches the horizon (longer than
    one block of 64 samples): the same channels, lengths and values."""
    batch, ones = _runs([3, 4, 5, 6])
    steps = sorted(r.steps for r in ones)
    assert len(set(steps)) == 4 and steps[-1] > 2 * 64, steps
    assert [r.t_s is None for r in ones].count(True) == 1
    for b, o in zip(batch, ones):
        rb, ro = b.engine.records, o.engine.records
        assert set(rb) == set(ro) >= {"alpha", "norm", "norm_ground", "norm_aerial"}
        for k in ro:
            assert np.asarray(rb[k]).shape == np.asarray(ro[k]).shape, k
            assert np.array_equal(rb[k], ro[k]), k
        assert (b.E_total, b.E_s_groups, b.t_s) == (o.E_total, o.E_s_groups, o.t_s)


def test_batch_command_norms_are_the_one_world_command_norms():
    rng = np.random.default_rng(0)
    dp3, do3 = rng.standard_normal((2, 3, 5, 7))  # component-first (3, k, n)
    dp, do = dp3.transpose(1, 2, 0), do3.transpose(1, 2, 0)
    cmd = BatchCommand(np.arange(5), dp, do, dp, do, np.zeros((5, 7, 3, 3)))
    ref = [FormationCommand(dp[c].copy(), do[c].copy(), dp[c], do[c]).norm for c in range(5)]
    assert cmd.norms.tolist() == ref


def test_row_sums_are_numpy_flat_sums_bit_for_bit():
    """The batch's one-call row sums equal ``np.sum`` of each row (the one-world probe's
    sums), for the lengths of the pairwise summation's branches and many worlds."""
    from hmas.sim.systems.formation import _row_sums

    rng = np.random.default_rng(7)
    for n in (1, 5, 7, 8, 9, 12, 16, 21, 30, 64, 127, 128, 129, 300):
        for k in (1, 3, 50, 2000):
            a = rng.standard_normal((k, n)) * 10.0 ** rng.uniform(-8, 8, (k, n))
            assert np.array_equal(_row_sums(a), [np.sum(r) for r in a]), (n, k)
    c = rng.standard_normal((3, 40, 7))  # a component-first command, rows (7, 3) per world
    rows = c.transpose(1, 2, 0)  # the one-world command of world r is the C-order rows[r]
    assert np.array_equal(_row_sums(rows), [np.sum(np.ascontiguousarray(r)) for r in rows])
