"""The localization comparison rows: declared kinds, specific verdicts on crafted results, and
tolerances that can fail (issue 13)."""

from __future__ import annotations

import copy

import pytest

from hmas.report.experiments.localization.rows import rows
from hmas.report.verdicts import evaluate
from hmas.scenarios.config import from_mapping
from hmas.scenarios.localization import LocalizationConfig, compute


@pytest.fixture(scope="module")
def results():
    cfg = from_mapping(LocalizationConfig, {"runs": 200, "active_sensing": {"duration": 30.0}},
                       "test")
    return compute(cfg, 7)[0]


def _row(rs, quantity):
    hit = [r for r in rs if r.quantity.startswith(quantity)]
    assert len(hit) == 1, [r.quantity for r in rs]
    return hit[0]


def _verdict(res, quantity):
    return evaluate(_row(rows(res), quantity)).verdict


def test_fig_3_2_numbers_at_printed_precision(results):
    rs = rows(results)
    # J of S_a printed 0.755e3: the reconstructed positions give 755.19 (step 1, ±0.5)
    assert evaluate(_row(rs, "S_a J")).verdict == "reproduced"
    # S_b J printed 18e3 (two digits, ±500): the positions give 18.6e3 -> differs, explained
    r = _row(rs, "S_b J")
    assert evaluate(r).verdict == "differs" and r.errata.endswith(
        "printed-versus-computed-localization-values")
    # S_c θ_M printed 1.47, the positions give 1.50: differs with its errata entry
    r = _row(rs, "S_c θ_M")
    assert evaluate(r).verdict == "differs" and "1.50" in r.reason
    assert _row(rs, "S_a c_Σ").tolerance.kind == "printed"


def test_distance_row_is_by_construction_and_never_counted(results):
    r = _row(rows(results), "active sensing: no seeker's distance")
    assert r.kind == "by_construction" and not r.counted
    assert evaluate(r).verdict == "by construction"


def test_bias_claim_is_decided_by_its_test(results):
    # quick N = 200, seed 7: mean x 0.159 m with SE 0.109 -> p ≈ 0.07: inconclusive, not "holds"
    assert _verdict(results, "S_a estimate biased") == "inconclusive"
    res = copy.deepcopy(results)
    t = res["scenarios"]["S_a"]["tests"]["bias_x"]
    t.update(p_value=0.001, p_opposite=0.999)
    assert _verdict(res, "S_a estimate biased") == "claim holds"
    t.update(p_value=0.999, p_opposite=0.001)
    assert _verdict(res, "S_a estimate biased") == "claim fails"
    del res["scenarios"]["S_a"]["tests"]["bias_x"]
    assert _verdict(res, "S_a estimate biased") == "not run"


def test_bias_size_counted_only_when_the_band_resolves_it(results):
    r = _row(rows(results), "S_a bias along x")
    assert not r.counted and "shown only" in r.note  # 2 SE = 0.22 m > 0.06 m at N = 200
    res = copy.deepcopy(results)
    res["scenarios"]["S_a"]["empirical_mean_se"][0] = 0.02  # as at N ≈ 6000
    res["scenarios"]["S_a"]["empirical_mean"][0] = 0.14
    r = _row(rows(res), "S_a bias along x")
    assert r.counted and evaluate(r).verdict == "reproduced"  # |0.14 - 0.12| <= 0.04
    res["scenarios"]["S_a"]["empirical_mean"][0] = 0.0  # no bias at all: cannot pass
    assert evaluate(_row(rows(res), "S_a bias along x")).verdict == "differs"


def test_over_approximation_claim_can_tell_a_ratio_of_one_apart(results):
    res = copy.deepcopy(results)
    t = res["scenarios"]["S_b"]["tests"]["over_at_estimates"]
    assert t["n"] == 200 and t["name"].startswith("one-sample t-test")
    t.update(p_value=0.5, p_opposite=0.5)
    assert _verdict(res, "S_b (3.19) averaged") == "inconclusive"
    t.update(p_value=0.01, p_opposite=0.99)
    assert _verdict(res, "S_b (3.19) averaged") == "claim holds"


@pytest.mark.parametrize("factor", [3.0, 1 / 3])
def test_every_counted_number_row_leaves_reproduced_when_ours_is_scaled(results, factor):
    for r in rows(results):
        if r.kind != "number" or not r.counted or float(r.thesis) == 0.0:
            continue
        bad = type(r)(**{**r.__dict__, "ours": float(r.ours) * factor})
        assert evaluate(bad).verdict != "reproduced", r.quantity


def test_every_se_row_leaves_reproduced_5_se_away(results):
    n = 0
    for r in rows(results):
        if r.kind == "number" and r.counted and r.se is not None:
            bad = type(r)(**{**r.__dict__, "ours": float(r.ours) + 5 * r.se})
            assert evaluate(bad).verdict != "reproduced", r.quantity
            n += 1
    assert n == 6  # the S_b and S_c mean components


def test_report_text_states_the_configured_noise(results, tmp_path):
    from hmas.report.experiments.localization import section

    assert "σ = 1° (Σ_v̄ = (π/180)² I" in section(results, tmp_path).text
    res = copy.deepcopy(results)
    res["config"]["sigma_deg"] = 2.5
    assert "σ = 2.5° (Σ_v̄ = (2.5π/180)² I" in section(res, tmp_path).text


def test_a_lost_figure_stays_listed_so_the_report_says_it_is_missing(results, tmp_path):
    from hmas.report.experiments.localization import section

    names = list(results.get("figures", [])) or ["localization.png"]
    res = {**results, "figures": names}  # tmp_path holds none of them
    assert [p.name for p in section(res, tmp_path).figures] == names

