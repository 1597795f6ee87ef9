"""The outdoor landing study ``hmas reproduce landing_outdoor`` (issue 14): configuration
checks, the cells and fault windows, the issue's results schema from a tiny run, the target
claims on crafted cells (they must be able to fail), platform acceleration spikes, a short
RotorPy landing in wind, and the full study (slow)."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest

from hmas.campaign import CampaignOptions
from hmas.errors import InvalidConfigError
from hmas.models.target import SpikedPath, make_path, spike_offset
from hmas.report.experiments import draw_figures, section
from hmas.report.experiments.landing_outdoor.rows import (
    cells_table,
    count_test,
    rate_test,
    target_rows,
)
from hmas.report.verdicts import evaluate
from hmas.scenarios.landing_outdoor.cells import (
    PHASE_OFFSET_S,
    fault_cells,
    fault_names,
    fault_settings,
    nominal_cells,
    phase_times,
)
from hmas.scenarios.registry import (
    EXPERIMENT_MODULES,
    ExperimentContext,
    get_experiment,
    validate_config,
)
from mpl_agg import agg_backend  # noqa: F401  (Agg for this module)

SERIAL = CampaignOptions(backend="serial", progress=False)
SCHEMA = {"plant", "vehicle", "wind_mps", "gust_mps", "path", "platform_speed_mps", "fault",
          "runs", "success_rate", "touchdown_error_m_mean", "touchdown_speed_mps_max",
          "time_to_land_s_mean", "outcomes"}
TINY = {"runs": 2, "plants": ["hmas"], "vehicles": ["iris"], "winds_mps": [0.0],
        "line_speeds_mps": [1.0], "circle_speeds_mps": [], "faults": ["spike_landing"],
        "fault_wind_mps": 0.0, "tracking_duration_s": 2.0, "reference": False,
        "t_max_s": 40.0}


def _cfg(over: dict) -> dict:
    exp = get_experiment("landing_outdoor")
    cfg = validate_config(exp.defaults, over, "landing_outdoor")
    exp.check(cfg)
    return cfg


# ------------------------------------------------------------------ configuration
def test_registered_and_defaults_are_the_issue_size():
    assert EXPERIMENT_MODULES["landing_outdoor"] == "hmas.scenarios.landing_outdoor"
    d = get_experiment("landing_outdoor").defaults
    assert d["runs"] >= 20 and d["plants"] == ["hmas", "rotorpy"]
    assert d["winds_mps"] == [0.0, 2.0, 4.0] and d["line_speeds_mps"] == [1.0, 2.0, 3.0]
    assert d["bearing_sigma_deg"] == 1.0 and d["altitude_sigma_m"] == 0.02
    cells = nominal_cells(d)
    # crazyflie and hummingbird on both plants, iris on hmas only; 3 winds x 5 paths
    assert len(cells) == 5 * 3 * 5
    assert not any(c["plant"] == "rotorpy" and c["vehicle"] == "iris" for c in cells)


@pytest.mark.parametrize("over, match", [
    ({"runs": 1}, "runs"),
    ({"plants": ["gazebo"]}, "plants"),
    ({"vehicles": ["x500"]}, "vehicles"),
    ({"winds_mps": [2.0, float("nan")]}, "finite"),
    ({"winds_mps": [-1.0]}, "winds_mps"),
    ({"faults": ["meteor"]}, "faults"),
    ({"plant_dt": 0.007}, "divides"),
    ({"plants": ["rotorpy"], "vehicles": ["iris"]}, "iris"),
    ({"tracking_duration_s": 80.0}, "tracking_duration_s"),
    ({"vehicles": []}, "empty"),
    ({"gust_fraction": 2.0}, "gust_fraction"),
    ({"unknown": 1}, "unknown key"),
])
def test_bad_configuration_is_a_typed_error(over, match):
    with pytest.raises(InvalidConfigError, match=match):
        _cfg(over)


# ------------------------------------------------------------------ cells and faults
def test_fault_cells_and_their_condition_is_in_the_grid():
    c = _cfg({"winds_mps": [0.0], "line_speeds_mps": [3.0], "circle_speeds_mps": [],
              "plants": ["hmas"], "vehicles": ["iris"], "dropout_durations_s": [0.5, 5.0]})
    names = fault_names(c)
    assert "bearing_dropout_takeoff_0.5s" in names and "bearing_dropout_landing_5s" in names
    assert len(names) == 4 * 2 + 12
    fc = fault_cells(c)
    assert {x["fault"] for x in fc} == set(names)
    nom = nominal_cells(c)  # the fault condition (2 m/s wind, line 1 m/s) is added
    assert any(x["wind_mps"] == 2.0 and x["platform_speed_mps"] == 1.0 for x in nom)
    assert all(x["gust_mps"] == pytest.approx(0.25 * x["wind_mps"]) for x in nom + fc)


def test_timed_faults_start_in_their_phase_of_the_fault_free_run():
    s = _cfg({})
    times = phase_times({"transitions": [[3.5, "takeoff", "approach"],
                                         [5.1, "approach", "tracking"],
                                         [13.1, "tracking", "landing"]]})
    assert times == {"takeoff": 0.0, "approach": 3.5, "tracking": 5.1, "landing": 13.1}
    kw, info = fault_settings("bearing_dropout_landing_5s", s, times, 1.0)
    t0 = 13.1 + PHASE_OFFSET_S["landing"]
    assert kw["bearing_dropouts"] == ((t0, t0 + 5.0),) and info["fault_planned_phase"] == \
        "landing"
    kw, _ = fault_settings("nan_altitude", s, times, 1.0)
    assert math.isnan(kw["altitude_corrupt"][0][2])
    kw, _ = fault_settings("outlier_bearing", s, times, 1.0)
    assert kw["bearing_corrupt"][0][2] == pytest.approx(math.radians(20.0))
    kw, info = fault_settings("spike_tracking", s, times, 1.0)  # path time: platform start
    assert kw["spikes"][0][0] == pytest.approx(5.1 + 2.0 - (5.1 + 1.0))
    kw, _ = fault_settings("mass_minus", s, None, 1.0)
    assert kw["mass"] == pytest.approx(0.8) and kw["thrust"] == 1.0
    # a phase the fault-free run never reached: the fault is not applied, and says so
    kw, info = fault_settings("altitude_dropout_landing", s, {**times, "landing": None}, 1.0)
    assert kw["altitude_dropouts"] == () and info["fault_applied"] is False


def test_acceleration_spike_is_a_doublet_and_leaves_plain_paths_unchanged():
    base = make_path("straight", speed=1.0, ramp_s=2.0)
    assert make_path("straight", speed=1.0, ramp_s=2.0) == base  # no spikes: the plain path
    sp = make_path("straight", speed=1.0, ramp_s=2.0, spikes=((3.0, 0.25, 0.0, 4.0),))
    assert isinstance(sp, SpikedPath) and sp.speed == 1.0
    b5, s5 = base.with_start(5.0), sp.with_start(5.0)
    for t in (4.0, 7.9):  # before the spike: identical
        assert np.array_equal(b5.state(t)[0], s5.state(t)[0])
    dp, dv, da = spike_offset(3.25, ((3.0, 0.25, 0.0, 4.0),))
    assert dv[1] == pytest.approx(1.0) and da[1] == 4.0
    p_end = s5.state(5.0 + 10.0)[0] - b5.state(15.0)[0]
    assert p_end[1] == pytest.approx(4.0 * 0.25**2) and s5.state(15.0)[1][1] == 0.0
    t, h = 8.4, 1e-6  # the velocity is the derivative of the position
    fd = (s5.state(t + h)[0] - s5.state(t - h)[0]) / (2 * h)
    assert np.allclose(fd, s5.state(t)[1], atol=1e-6)
    with pytest.raises(InvalidConfigError):
        make_path("straight", spikes=((1.0, 0.0, 1.0, 0.0),))
    with pytest.raises(InvalidConfigError):
        make_path("straight", spikes=((1.0, 0.5, float("nan"), 0.0),))


# ------------------------------------------------------------------ claims
def _crafted(success: int, runs: int, wind: float, speed: float, fault: str = "none",
             crashed: int = 0, hard: int = 0, untyped: int = 0, plant: str = "hmas") -> dict:
    return {"plant": plant, "vehicle": "iris", "wind_mps": wind, "gust_mps": 0.0,
            "path": "straight", "platform_speed_mps": speed, "fault": fault,
            "reference": False, "runs": runs, "successes": success,
            "outcomes": {"landed": success, "aborted": runs - success - crashed - untyped,
                         "crashed": crashed, "timeout": 0},
            "untyped": untyped, "hard_touchdowns": hard, "fov_exits": 0, "fov_recoveries": 0}


def _verdicts(cells: list, runs: int = 20) -> dict:
    res = {"cells": cells, "skipped": [],
           "config": {"runs": runs, "plants": ["hmas"], "camera_fov_half_angle_deg": 0.0}}
    return {r.quantity: (evaluate(r).verdict, r.counted) for r in target_rows(res)}


def test_target_claims_hold_fail_or_stay_inconclusive_on_crafted_cells():
    good = [_crafted(100, 100, w, s) for w in (0.0, 2.0) for s in (1.0, 2.0)] + \
           [_crafted(95, 100, 4.0, 1.0), _crafted(95, 100, 0.0, 3.0)]
    v = _verdicts(good)
    assert v["hmas plant: success rate up to 2 m/s wind and 2 m/s platforms"] == \
        ("claim holds", True)
    assert v["hmas plant: success rate at 4 m/s wind or 3 m/s platforms"][0] == "claim holds"
    assert v["touchdowns faster than 1 m/s"][0] == "claim holds"
    # 85 % at <= 2 m/s, 60 % at 4 m/s: both rate claims fail; a hard touchdown, a crash in a
    # fault cell and an untyped mission fail the count claims
    bad = [_crafted(85, 100, w, s) for w in (0.0, 2.0) for s in (1.0, 2.0)] + \
          [_crafted(60, 100, 4.0, 1.0, hard=1), _crafted(18, 20, 2.0, 1.0, "mass_plus",
                                                          crashed=1, untyped=1)]
    v = _verdicts(bad)
    assert v["hmas plant: success rate up to 2 m/s wind and 2 m/s platforms"][0] == \
        "claim fails"
    assert v["hmas plant: success rate at 4 m/s wind or 3 m/s platforms"][0] == "claim fails"
    assert v["touchdowns faster than 1 m/s"][0] == "claim fails"
    assert v["missions without a typed outcome"][0] == "claim fails"
    assert v["fault cells: missions ending crashed, timeout or untyped"][0] == "claim fails"
    # 20 of 20 is not enough evidence for > 95 % (0.95^20 = 0.36): inconclusive, not holds
    v = _verdicts([_crafted(20, 20, 0.0, 1.0)], runs=2)
    assert v["hmas plant: success rate up to 2 m/s wind and 2 m/s platforms"] == \
        ("inconclusive", False)  # and fewer than 20 seeds a cell: not counted


def test_cells_table_prints_every_cell_from_its_counts():
    a = _crafted(17, 20, 2.0, 1.0)
    b = _crafted(5, 20, 2.0, 1.0, "bearing_dropout_landing_5s", crashed=2)
    for c, err, vz in ((a, 0.05, 0.31), (b, None, None)):
        c.update(touchdown_error_m_mean=err, touchdown_speed_mps_max=vz,
                 tracking_error_m_mean=0.1, abort_reasons={"approach timeout 12.0 s": 3})
    lines = cells_table({"cells": [a, b]}).splitlines()
    assert len(lines) == 4 and lines[1].count("---") == 11
    assert "| hmas | iris | 2 | line 1 | none | 17/20 | 17 / 3 / 0 / 0 | 0.050 | 0.31 |" \
        in lines[2]
    assert "| bearing_dropout_landing_5s | 5/20 | 5 / 13 / 2 / 0 | – | – |" in lines[3]
    assert lines[3].endswith("approach timeout 12.0 s (3) |")


def test_rate_and_count_tests():
    t = rate_test(240, 240, 0.95)
    assert t.p_value == pytest.approx(0.95**240) and t.ci[0] > 0.95
    assert rate_test(0, 0, 0.95) is None
    t = count_test(0, 300)
    assert t.p_value == 0.0 and t.ci[1] < 0.013  # rate bound from 300 clean runs
    assert count_test(2, 300).p_opposite == 0.0


# ------------------------------------------------------------------ a tiny study
def test_tiny_study_writes_the_issue_schema(tmp_path):
    exp = get_experiment("landing_outdoor")
    cfg = _cfg(TINY)
    out = tmp_path / "landing_outdoor"
    out.mkdir()
    r = exp.run(ExperimentContext(out, cfg, 3, True, SERIAL))
    assert r["figures"] == []  # the run draws nothing; the presenter does, from the files
    names = draw_figures("landing_outdoor", out, exp.results_indent)
    stored = json.loads((out / "results.json").read_text())
    assert stored["figures"] == names == ["landing_outdoor_heatmap.png",
                                          "landing_outdoor_outcomes.png"]
    assert stored["cells"] == r["cells"] and stored["failed_runs"] == 0
    assert len(stored["cells"]) == 2
    for c in stored["cells"]:
        assert SCHEMA <= set(c)
        assert set(c["outcomes"]) == {"landed", "aborted", "crashed", "timeout"}
        assert sum(c["outcomes"].values()) + c["untyped"] == c["runs"] == 2
        assert len(c["seeds"]) == 2
    nom, spk = stored["cells"]
    assert nom["fault"] == "none" and spk["fault"] == "spike_landing"
    assert nom["seeds"] == spk["seeds"]  # common random numbers across cells
    runs = stored["runs"]["landing_outdoor/hmas/iris/wind0/straight1/spike_landing"]
    assert any(m["fault_applied"] for m in runs)
    for m, n in zip(runs, stored["runs"]["landing_outdoor/hmas/iris/wind0/straight1/none"]):
        if m["fault_applied"]:  # placed in its phase; identical to the fault-free run before
            assert m["fault_phase"] == "landing"
            assert m["phase_times"] == n["phase_times"]
    for f in stored["figures"]:
        assert (out / f).stat().st_size > 0
    sec = section("landing_outdoor", stored, out)
    assert len(sec.figures) == 2
    (out / stored["figures"][0]).unlink()
    assert len(section("landing_outdoor", stored, out).figures) == 2  # listed: missing
    assert any(row.kind == "claim" and not row.counted for row in sec.rows)  # 2 seeds a cell


# ------------------------------------------------------------------ RotorPy in wind
def test_short_rotorpy_landing_in_wind_ends_typed():
    """One crazyflie landing on RotorPy with drag, 2 m/s side wind and gusts, platform on a
    line at 1 m/s: a typed outcome, no touchdown faster than 1 m/s (about 20-60 s)."""
    pytest.importorskip("rotorpy")
    from hmas.scenarios.landing_outdoor.cells import MISSION_KEYS
    from hmas.scenarios.landing_outdoor.run import one_run

    c = _cfg({})
    cell = next(x for x in nominal_cells(c) if x["plant"] == "rotorpy"
                and x["vehicle"] == "crazyflie" and x["wind_mps"] == 2.0
                and x["path"] == "straight" and x["platform_speed_mps"] == 1.0)
    m = one_run({"cell": cell, "settings": {k: c[k] for k in MISSION_KEYS}}, 0, 5)
    assert m["plant"] == "rotorpy" and m["outcome_kind"] in ("landed", "aborted"), m["outcome"]
    assert m["contact_vz_mps"] is None or abs(m["contact_vz_mps"]) <= 1.0


# ------------------------------------------------------------------ the full study
@pytest.mark.slow
def test_full_study_meets_the_issue_targets(tmp_path):
    """The default (issue-size) study, every cell at 20 seeds: many hours on 2 cores.
    Every counted target claim must hold."""
    exp = get_experiment("landing_outdoor")
    cfg = _cfg({})
    out = tmp_path / "landing_outdoor"
    out.mkdir()
    r = exp.run(ExperimentContext(out, cfg, 1, False, CampaignOptions(progress=False)))
    assert not r["skipped"], r["skipped"]
    verdicts = {row.quantity: evaluate(row).verdict
                for row in section("landing_outdoor", r, out).rows
                if row.kind == "claim"}
    assert verdicts and all(v == "claim holds" for v in verdicts.values()), verdicts


def test_a_camera_cell_starts_inside_the_camera_footprint():
    """With a camera the start is pulled in along the default direction to half the footprint
    radius at the 2 m tracking altitude; without one (or a camera wide enough) the mission's
    default start stays, so the camera-free cells are unchanged."""
    import math

    from hmas.scenarios.landing_outdoor.cells import camera_start

    assert camera_start(0.0) is None
    assert camera_start(70.0) is None  # 0.5 * 2 * tan 70° = 2.7 m > 1.8 m: the default
    x, y = camera_start(30.0)
    assert math.hypot(x, y) == pytest.approx(0.5 * 2.0 * math.tan(math.radians(30.0)))
    assert y / x == pytest.approx(-1.0 / -1.5)


# the configurations of the 20-seed runs docs/landing_outdoor.md publishes (hn, rn, hg, rg,
# cam60, cam30): they load as `hmas reproduce landing_outdoor --config` loads them, and give
# the cell counts the page states
_PUBLISHED = {"hn": (45, 0), "rn": (30, 0), "hg": (3, 60), "rg": (2, 40), "cam60": (6, 0),
              "cam30": (6, 0)}


@pytest.mark.parametrize("name", sorted(_PUBLISHED))
def test_the_published_study_configs_load_and_give_their_cells(name):
    from pathlib import Path

    from hmas.cli.reproduce import experiment_config
    from hmas.rigidity.io import read_structured_file

    path = Path(__file__).resolve().parents[1] / "docs" / "landing_outdoor_configs" / \
        f"{name}.toml"
    user = read_structured_file(path)["landing_outdoor"]
    cfg = experiment_config(get_experiment("landing_outdoor"), False, None, user)
    assert cfg["runs"] == 20
    assert (len(nominal_cells(cfg)), len(fault_cells(cfg))) == _PUBLISHED[name]
