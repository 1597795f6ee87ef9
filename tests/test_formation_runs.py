"""hmas.sim.systems.formation_runs: paired seeded runs of the §2.5 team from flat settings."""

import dataclasses

import numpy as np
import pytest

from hmas.errors import InvalidConfigError
from hmas.scenarios.formation import FormationConfig, run_config
from hmas.sim.systems.formation_runs import PairedRuns, trace


def _runs(**kw) -> PairedRuns:
    return PairedRuns(**run_config(FormationConfig(**kw), "SA", 1.0)["scenario"])


def test_fields_are_the_experiment_settings_of_one_run():
    names = [f.name for f in dataclasses.fields(PairedRuns)]
    assert set(names) <= set(vars(FormationConfig()))
    with pytest.raises(TypeError):
        PairedRuns(horizon=1.0)  # every setting is required: no second set of defaults


def test_one_seed_gives_one_start_and_one_noise_stream_whatever_the_controller():
    pr = _runs(horizon=2.0)
    (s1, g1), (s2, g2) = pr.streams(11), pr.streams(11)
    assert np.array_equal(s1.positions, s2.positions)
    assert np.array_equal(s1.quaternions, s2.quaternions)
    assert g1.normal() == g2.normal()
    assert not np.array_equal(pr.streams(12)[0].positions, s1.positions)
    ugv = pr.team().agent_groups()["ground"]
    assert np.all(s1.positions[ugv, 2] == 0.0)  # UGVs start on the ground plane
    sa, st_sa = pr.run("SA", 2.0, 11)
    ma, st_ma = pr.run("MA", 1.0, 11)
    assert np.array_equal(st_sa.positions, st_ma.positions)
    assert sa.alpha[0] == ma.alpha[0]  # α on the true bearings: same start, same α(0)
    with pytest.raises(InvalidConfigError, match="accepted: SA, MA"):
        pr.controller("PID", 1.0)


@pytest.mark.parametrize("which,gain", [("SA", 2.0), ("MA", 1.0)])
def test_batch_equals_one_run_per_seed_bit_for_bit(which, gain):
    pr = _runs(horizon=2.0)
    batch = pr.run_batch(which, gain, [3, 4])
    for (res, start), seed in zip(batch, (3, 4)):
        one, st = pr.run(which, gain, seed)
        assert np.array_equal(start.positions, st.positions)
        assert np.array_equal(res.alpha, one.alpha) and res.E_s == one.E_s
    assert pr.run_batch(which, gain, []) == []


def test_trace_thins_a_recorded_run_keeping_both_ends():
    res, _ = _runs(horizon=2.0).run("SA", 2.0, 5, record=True)
    tr = trace(res, 10)
    k = len(tr["t"])
    assert 2 <= k <= 10 and tr["t"][0] == res.time[0] and tr["t"][-1] == res.time[-1]
    assert tr["positions"].shape == (k, 7, 3) and tr["quaternions"].shape == (k, 7, 4)
    assert tr["alpha_deg"][-1] == pytest.approx(np.degrees(res.alpha[-1]))
    full = trace(res, 10**6)
    assert len(full["t"]) == len(res.time)
