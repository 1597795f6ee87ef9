"""Public API for your own seekers: SeekerTeam and the active-sensing loop on the engine."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.errors import DegenerateGeometryError, InvalidConfigError, InvalidInputError
from hmas.estimation.localization import localize, localize_batch
from hmas.geometry import isotropic_cov, perturb_bearings
from hmas.sim import Event, Probe
from hmas.sim.systems.active_sensing import (
    ActiveSensingParams,
    SeekerTeam,
    build_active_sensing,
    run_active_sensing,
)

SIGMA = np.deg2rad(1.0)
FOUR = np.array([[-12.0, 2.0, 1.0], [3.0, 14.0, -1.0], [10.0, -9.0, 2.0], [0.5, 1.0, 13.0]])
TARGET = np.array([1.0, -0.5, 0.3])


def test_measure_and_localize_are_the_estimator_on_the_same_draws():
    team = SeekerTeam(FOUR, sigma=SIGMA)
    b = team.measure(TARGET, np.random.default_rng(5))
    ref = perturb_bearings(team.bearings_to(TARGET), isotropic_cov(SIGMA),
                           np.random.default_rng(5))
    np.testing.assert_array_equal(b, ref)
    fix = team.localize(b)
    np.testing.assert_array_equal(fix.estimate, localize(FOUR, b, sigma=SIGMA).estimate)
    # 4 well-spread seekers at ~15 m, σ = 1°: the fix is within a few covariance sigmas
    err = fix.estimate - TARGET
    assert float(err @ np.linalg.solve(fix.covariance, err)) < 25.0  # chi²(3) 99.99 % ≈ 21


def test_monte_carlo_statistics_match_a_direct_batch():
    team = SeekerTeam(FOUR, sigma=SIGMA)
    st = team.monte_carlo(TARGET, np.random.default_rng(2), 300)
    B = perturb_bearings(np.broadcast_to(team.bearings_to(TARGET), (300, 4, 3)),
                         isotropic_cov(SIGMA), np.random.default_rng(2))
    E = localize_batch(FOUR, B, sigma=SIGMA).estimate
    np.testing.assert_array_equal(st["estimates"], E)
    np.testing.assert_allclose(st["empirical_mean"], E.mean(axis=0), rtol=0, atol=1e-15)
    np.testing.assert_allclose(st["empirical_cov"], np.cov(E.T), rtol=1e-12)
    assert sum(st["iterations_histogram"]) == 300 == st["converged"]
    # the empirical mean lies within 4 of its own standard errors of the target (unbiased
    # geometry; 4 SE: a false alarm once in ~16000 components)
    assert np.all(np.abs(st["empirical_mean"] - TARGET) < 4 * st["empirical_mean_se"])


def test_anisotropic_team_uses_its_covariance():
    C = np.diag([1.0, 2.0, 0.5]) * SIGMA**2
    team = SeekerTeam(FOUR, cov=C)
    assert team.covariances.shape == (4, 3, 3)
    st = team.monte_carlo(TARGET, np.random.default_rng(0), 50)
    assert st["J_closed_form"] is None  # (3.24) needs one σ
    np.testing.assert_allclose(team.information(TARGET), np.linalg.inv(st["theoretical_cov"]))


@pytest.mark.parametrize("kwargs, err", [
    ({"seekers": [[0.0, 0, 0]], "sigma": SIGMA}, InvalidInputError),  # one seeker
    ({"seekers": [[0.0, 0], [1.0, 1]], "sigma": SIGMA}, InvalidInputError),  # 2-D
    ({"seekers": [[np.nan, 0, 0], [1.0, 0, 0]], "sigma": SIGMA}, InvalidInputError),
    ({"seekers": FOUR}, InvalidInputError),  # no noise
    ({"seekers": FOUR, "sigma": -1.0}, InvalidInputError),
])
def test_bad_team_is_a_typed_error(kwargs, err):
    with pytest.raises(err):
        SeekerTeam(**kwargs)


def test_monte_carlo_needs_two_runs_and_two_usable_trials():
    team = SeekerTeam(FOUR, sigma=SIGMA)
    with pytest.raises(InvalidInputError, match="runs"):
        team.monte_carlo(TARGET, np.random.default_rng(0), 1)
    with pytest.raises(DegenerateGeometryError):  # target on a seeker: no trial localizes
        team.monte_carlo(FOUR[0], np.random.default_rng(0), 5)


def test_loop_is_built_from_engine_parts_and_steps_p_plus_T_u():
    p = ActiveSensingParams(duration=0.5)
    # a user's own probe and event ride along: the command and the state; a stop at 0.3 s
    sim = SeekerTeam(FOUR, sigma=SIGMA).build(
        TARGET, np.random.default_rng(1), p,
        probes=[Probe(lambda t, x, s: {"u": s["velocity"], "x": x})],
        events=[Event("late", lambda t, x, s: t >= 0.3 - 1e-9)])
    assert [s.name for s, _ in sim.stages] == ["positions", "bearings", "estimate"]
    assert [c.name for c, _ in sim.controllers] == ["velocity"]
    out = sim.run(p.duration, final_sample=True)
    assert out.stop_reason == "late" and out.steps == 3
    x, u = out.records["x"], out.records["u"]
    np.testing.assert_array_equal(x[1:], x[:-1] + p.period * u[:-1])


def test_result_has_K_plus_1_samples_at_k_T_and_records_its_noise():
    p = ActiveSensingParams(duration=1.0)
    r = SeekerTeam(FOUR, sigma=SIGMA).active_sensing(TARGET, np.random.default_rng(3), p, 3)
    assert r.t.shape == (11,) and r.seekers.shape == (11, 4, 3)
    np.testing.assert_array_equal(r.t, np.arange(11) * 0.1)
    assert r.motion_distance_change.shape == (10, 4) and r.stop_reason == "timeout"
    assert r.seed == 3 and r.noise_cov.shape == (4, 3, 3)
    tr = r.traces(max_samples=4)
    assert tr["index"].tolist() == [0, 3, 7, 10] and len(tr["covariance"]) == 4
    s = r.summary(TARGET)
    assert len(s["final_bearing_pairwise_deg"]) == 6 and s["J_final"] == r.J_true[-1]


def test_same_seed_same_loop_other_seed_other_loop():
    p = ActiveSensingParams(duration=1.0)
    a, b, c = (run_active_sensing(FOUR, TARGET, np.random.default_rng(s), sigma=SIGMA, params=p)
               for s in (4, 4, 5))
    np.testing.assert_array_equal(a.seekers, b.seekers)
    assert not np.array_equal(a.seekers, c.seekers)


@pytest.mark.parametrize("args, err, text", [
    ((FOUR, TARGET, 0), InvalidInputError, "Generator"),
    ((FOUR[:1], TARGET, np.random.default_rng(0)), InvalidInputError, "n >= 2"),
    ((FOUR, [0.0, 1.0], np.random.default_rng(0)), InvalidInputError, "target"),
    ((FOUR, [np.inf, 0, 0], np.random.default_rng(0)), InvalidInputError, "target"),
])
def test_bad_loop_input_is_a_typed_error_before_simulating(args, err, text):
    with pytest.raises(err, match=text):
        build_active_sensing(*args, sigma=SIGMA)


@pytest.mark.parametrize("kw, text", [
    ({"duration": 0.05}, "duration"), ({"max_iter": 0}, "max_iter"),
    ({"reward": "logdet"}, "accepted"), ({"noise_model": "gauss"}, "accepted"),
])
def test_bad_params_are_config_errors(kw, text):
    with pytest.raises(InvalidConfigError, match=text):
        ActiveSensingParams(**kw)


def test_the_docs_use_it_for_your_own_seekers_snippet_runs():
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "localization.md").read_text()
    code = re.findall(r"```python\n(.*?)```", text, re.S)[0]
    ns: dict = {}
    exec(compile(code, "docs/localization.md", "exec"), ns)  # noqa: S102 - our own docs
    assert ns["fix"].converged and ns["run"].J_true[-1] > ns["run"].J_true[0]
    assert "SeekerTeam" in code and "hmas.scenarios" not in code
