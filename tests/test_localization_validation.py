"""Monte Carlo validation of §3.5.1-3.5.2 (Fig. 3.2, Fig. 3.3) and the experiment plumbing."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hmas.bench.bench_localization import benchmark_data, scipy_localize
from hmas.campaign.runner import CampaignOptions
from hmas.estimation.localization import localize_batch
from hmas.report.experiments import draw_figures
from hmas.report.experiments.localization import section
from hmas.scenarios.localization import DEFAULTS, QUICK, run_experiment, run_validation
from hmas.scenarios.registry import ExperimentContext, validate_config

SIGMA = np.pi / 180.0
SEED = 2024  # the default seed of `hmas reproduce`
N = 1000  # thesis N


@pytest.fixture(scope="module")
def val():
    return run_validation(N, SEED, SIGMA)


def test_theoretical_over_approximates_empirical(val):
    # Fig. 3.2 / §3.5.1: "the theoretical covariance over-approximates the empirical one".
    # Comparison: traces. Where (3.19) is evaluated matters (REFERENCE, S_a):
    #  * averaged over the trial estimates (what we report as theoretical_cov_at_estimates) it
    #    lies above the empirical trace (REFERENCE: 2.74 vs 2.65 m², N = 20000);
    #  * at the true target it lies about 6 % below (2.49 vs 2.65 m²).
    a = val["S_a"]
    assert a["trace_theoretical_at_estimates"] > a["trace_empirical"]
    assert a["trace_theoretical"] < a["trace_empirical"]
    # also eigenvalue by eigenvalue (largest = depth direction) for the averaged version
    assert a["eig_theoretical_at_estimates"][-1] > a["eig_empirical"][-1]
    # S_b and S_c agree within 1 % (REFERENCE); at N = 1000 the empirical trace has a relative
    # standard error of ~4.5 %, so the claim is checked as "not below by more than 2 SE"
    # (strict over-approximation is not resolvable at this N)
    for name in ("S_b", "S_c"):
        r = val[name]
        assert r["trace_theoretical_at_estimates"] >= r["trace_empirical"] \
            - 2 * r["trace_empirical_se"]
        assert abs(r["trace_theoretical"] - r["trace_empirical"]) <= 2 * r["trace_empirical_se"]


def test_gap_shrinks_as_seekers_spread(val):
    # §3.5.1: the difference between the two covariances reduces when the seekers are spread
    rel = {k: abs(v["trace_theoretical_at_estimates"] / v["trace_empirical"] - 1)
           for k, v in val.items() if k.startswith("S_")}
    assert rel["S_a"] > rel["S_c"]


def test_bias_along_x_for_S_a_only(val):
    # §3.5.2: S_a's mean is biased along x (0.12 m printed; REFERENCE 0.14 m at N = 20000);
    # S_b, S_c unbiased. Criterion: |mean_k| compared with its standard error at N = 1000
    # (SE_x ≈ 0.05 m for S_a): S_a's x bias above 2 SE and the mean within 15° of +x (S_a is
    # not symmetric in y: at N = 20000 a small y bias of ≈ -0.013 m is significant, so "zero
    # y, z components" would be the wrong test); S_b, S_c every component within 3 SE.
    a = val["S_a"]
    m, se = np.asarray(a["empirical_mean"]), np.asarray(a["empirical_mean_se"])
    assert m[0] > 2 * se[0]
    assert np.degrees(np.arctan2(np.linalg.norm(m[1:]), m[0])) < 15.0
    assert 0.0 < m[0] < 0.3
    for name in ("S_b", "S_c"):
        r = val[name]
        assert np.all(np.abs(r["empirical_mean"]) < 3 * np.asarray(r["empirical_mean_se"]))


def test_iteration_counts_small(val):
    # Fig. 3.3: at most 4 iterations in all trials. Convention: every update counted, the last
    # one (below ε) included. REFERENCE: with N = 20000 a few S_a trials need 5, so 5 is
    # accepted for S_a; S_b and S_c need at most 4.
    assert val["S_a"]["max_iterations"] <= 5
    assert val["S_b"]["max_iterations"] <= 4
    assert val["S_c"]["max_iterations"] <= 4
    for name in ("S_a", "S_b", "S_c"):
        assert sum(val[name]["iterations_histogram"]) == N
        assert val[name]["converged"] == N
        assert not val[name]["failed"]


def test_validation_is_reproducible():
    a = run_validation(50, 7, SIGMA)
    b = run_validation(50, 7, SIGMA)
    c = run_validation(50, 8, SIGMA)
    np.testing.assert_array_equal(a["S_b"]["_estimates"], b["S_b"]["_estimates"])
    assert not np.array_equal(a["S_b"]["_estimates"], c["S_b"]["_estimates"])


def test_batched_path_matches_scipy_least_squares():
    # the benchmark baseline solves the same problem (3.11): same estimates to ~ eps
    P, B = benchmark_data(40)
    ref = scipy_localize(P, B, SIGMA)
    R = localize_batch(P, B, sigma=SIGMA)
    np.testing.assert_allclose(R.estimate, ref, atol=1e-4)


def test_experiment_quick_run_writes_results_and_report(tmp_path):
    cfg = validate_config(DEFAULTS, QUICK, "quick")
    cfg = validate_config(cfg, {"runs": 100, "active_sensing": {"duration": 5.0}}, "test")
    ctx = ExperimentContext(out=tmp_path, config=cfg, seed=3, quick=True,
                            campaign=CampaignOptions())
    res = run_experiment(ctx)
    assert res["figures"] == [] and not list(tmp_path.glob("*.png"))  # run draws nothing
    names = draw_figures("localization", tmp_path)  # from the stored files
    stored = json.loads((tmp_path / "results.json").read_text())
    assert stored["figures"] == names and {**stored, "figures": []} == res
    assert stored["trials"] == 100 and stored["seed"] == 3
    for name in ("S_a", "S_b", "S_c"):
        s = stored["scenarios"][name]
        for key in ("J", "cond", "theta_M", "max_iterations", "iterations_histogram"):
            assert key in s
        assert np.asarray(s["empirical_mean"]).shape == (3,)
        assert np.asarray(s["empirical_cov"]).shape == (3, 3)
        assert np.asarray(s["theoretical_cov"]).shape == (3, 3)
    a = stored["active_sensing"]
    for key in ("J_initial", "J_final", "cond_final", "time_to_95pct_J", "min_distance_change"):
        assert key in a
    for f in ("fig3_2_ellipsoids.png", "fig3_3_iterations.png", "fig3_4_reward.png",
              "fig3_5_trajectories.png"):
        assert (tmp_path / f).is_file()
    assert stored["config"]["runs"] == 100
    sec = section(stored, tmp_path)
    assert sec.rows and len(sec.figures) == 4
    # the report is built from stored results only: same rows from the returned dict
    assert [r.ours for r in section(res, tmp_path).rows] == [r.ours for r in sec.rows]


def test_reference_numbers_at_N_20000():
    # REFERENCE ch. 3 (N = 20000, S_a): tr (3.19) at p_t 2.49 m² < empirical 2.65 m² < mean of
    # (3.19) at the estimates 2.74 m²; x bias ≈ 0.14 m; a few trials need 5 iterations.
    # Cheap (~0.5 s batched), so it runs by default.
    a = run_validation(20000, SEED, SIGMA)["S_a"]
    assert a["trace_theoretical"] == pytest.approx(2.49, abs=0.005)  # deterministic, 3 digits
    assert a["trace_theoretical"] < a["trace_empirical"] < a["trace_theoretical_at_estimates"]
    # Monte Carlo numbers: within 3 standard errors at N = 20000 (SE_tr ≈ 0.027 m² for Gaussian
    # data, SE_x ≈ 0.0115 m). We observe a systematic ~2 % excess over REFERENCE (bias ≈ 0.16,
    # trace ≈ 2.71 over seeds 0-4), i.e. about 2 SE: reported in the experiment notes.
    assert a["trace_empirical"] == pytest.approx(2.65, abs=3 * a["trace_empirical_se"])
    assert a["trace_theoretical_at_estimates"] == pytest.approx(2.74, abs=0.06)
    assert a["empirical_mean"][0] == pytest.approx(0.14, abs=3 * a["empirical_mean_se"][0])
    assert a["max_iterations"] == 5
    assert 0 < a["iterations_histogram"][5] < 50
