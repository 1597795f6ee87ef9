"""The issue-17 experiments (localization_distributed, localization_moving): registered, run
end to end on tiny configurations through the campaign runner, results schema of the issue,
figures and report sections by the presenters from the stored results, same seed -> same
results, bad config -> typed."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hmas.campaign import CampaignOptions
from hmas.errors import InvalidConfigError
from hmas.report.comparison import Section
from hmas.report.experiments import draw_figures, section
from hmas.scenarios.registry import ExperimentContext, get_experiment, validate_config
from mpl_agg import agg_backend  # noqa: F401  (Agg for this module)

SERIAL = CampaignOptions(backend="serial", progress=False)

TINY = {
    "localization_distributed": {"runs": 2, "n_seekers": [8], "graphs": ["ring", "complete"],
                                 "active_duration": 1.0},
    "localization_moving": {"runs": 3, "duration": 1.5, "burn_in_s": 0.5},
}


def _run(name: str, out, seed: int = 3) -> dict:
    exp = get_experiment(name)
    cfg = validate_config(exp.defaults, TINY[name], name)
    exp.check(cfg)
    d = out / name
    d.mkdir(parents=True, exist_ok=True)
    r = exp.run(ExperimentContext(d, cfg, seed, True, SERIAL))
    assert r["figures"] == []  # the run draws nothing; the presenter does, from the files
    r["figures"] = draw_figures(name, d, exp.results_indent)
    return r


def test_distributed_experiment_schema_report_and_reproducibility(tmp_path):
    r = _run("localization_distributed", tmp_path / "a")
    stored = json.loads((tmp_path / "a" / "localization_distributed" / "results.json")
                        .read_text())
    assert stored["seed"] == 3 and stored["failed_runs"] == 0
    keys = {"graph", "n_seekers", "algebraic_connectivity", "rounds", "messages",
            "max_abs_diff_to_centralized_m", "rmse_m"}
    assert len(stored["cases"]) == 3 * 2 + 2 + 2  # S_x x 2 graphs, 8 seekers x 2, partial x 2
    for c in stored["cases"]:
        assert keys <= set(c)
        if c["graph"] == "complete":  # one Metropolis round is the exact average
            assert c["max_abs_diff_to_centralized_m"] <= 1e-10
            assert c["rmse_m"] == pytest.approx(c["rmse_centralized_m"], abs=1e-10)
    part = [c for c in stored["cases"] if c["partial_sensing"]]
    assert [c["graph"] for c in part] == ["ring", "complete"]
    assert all(2 <= c["seeing_mean"] <= 8 for c in part)
    ring = next(c for c in stored["cases"] if c["graph"] == "ring")
    comp = next(c for c in stored["cases"] if c["graph"] == "complete" and c["n_seekers"] == 8)
    assert ring["algebraic_connectivity"] < comp["algebraic_connectivity"]
    st = stored["rounds_study"]  # tolerance against rounds: enough rounds reach centralized
    for kind in ("ring", "knn"):
        diffs = st[kind]["max_abs_diff_m"]
        assert diffs[-1] <= 1e-8 < diffs[0] and st[kind]["status"][-1] == "ok"
    for f in stored["figures"]:
        assert (tmp_path / "a" / "localization_distributed" / f).stat().st_size > 0
    assert stored["figures"] == r["figures"] and len(r["figures"]) == 4
    sec = section("localization_distributed", stored, tmp_path / "a" / "localization_distributed")
    assert isinstance(sec, Section) and len(sec.figures) == 4
    (tmp_path / "a" / "localization_distributed" / stored["figures"][0]).unlink()
    lost = section("localization_distributed", stored, tmp_path / "a" / "localization_distributed")
    assert len(lost.figures) == 4  # a lost figure stays listed: the report says it is missing
    assert any(row.kind == "number" for row in sec.rows)
    assert r["cases"] == stored["cases"]
    from hmas.scenarios.localization_distributed import trial

    cfg = validate_config(get_experiment("localization_distributed").defaults,
                          TINY["localization_distributed"], "x")
    assert trial(cfg, 7, 11) == trial(cfg, 7, 11)  # same seed, same run
    assert trial(cfg, 7, 11) != trial(cfg, 7, 12)


def test_moving_experiment_schema_report_and_reproducibility(tmp_path):
    r = _run("localization_moving", tmp_path / "a")
    stored = json.loads((tmp_path / "a" / "localization_moving" / "results.json").read_text())
    assert [(c["target_motion"], c["active_sensing"]) for c in stored["cases"]] == [
        ("constant_velocity", False), ("constant_velocity", True), ("maneuvering", False),
        ("maneuvering", True)]
    for c in stored["cases"]:
        assert {"rmse_m", "nees_mean", "nees_band", "track_loss_rate"} <= set(c)
        lo, hi = c["nees_band"]
        assert 0 < lo < 6 < hi and 0 <= c["track_loss_rate"] <= 1 and c["rmse_m"] > 0
    assert stored["figures"] == r["figures"] == ["moving_rmse.png", "moving_nees.png"]
    sec = section("localization_moving", stored, tmp_path / "a" / "localization_moving")
    assert len(sec.figures) == 2 and any(row.kind == "claim" for row in sec.rows)
    (tmp_path / "a" / "localization_moving" / stored["figures"][0]).unlink()
    assert len(section("localization_moving", stored,
                       tmp_path / "a" / "localization_moving").figures) == 2  # listed: missing
    assert r["cases"] == stored["cases"]
    from hmas.scenarios.localization_moving import one_run

    cfg = validate_config(get_experiment("localization_moving").defaults,
                          {"duration": 0.5}, "x")
    a, b = one_run(cfg, 0, 5), one_run(cfg, 0, 5)
    assert a == b and a["seed"] == 5
    assert np.asarray(a["maneuvering/1"]["error_m"]).shape == (6,)


@pytest.mark.parametrize("name, bad, match", [
    ("localization_distributed", {"graphs": ["star"]}, "each item one of"),
    ("localization_distributed", {"rounds": 0}, "rounds"),
    ("localization_moving", {"velocity": [1.0, 2.0]}, "expected 3 values"),
    ("localization_moving", {"runs": 1}, "runs"),
])
def test_bad_configuration_is_a_typed_error(name, bad, match):
    exp = get_experiment(name)
    with pytest.raises(InvalidConfigError, match=match):
        exp.check(validate_config(exp.defaults, bad, name))
