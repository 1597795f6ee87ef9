"""Closed-loop landing tests (thesis §5.4) through the public mission object
(:class:`hmas.sim.systems.landing.LandingMission` on the engine): plant (5.3)+(5.4), rate PID,
sensors, KF, NMPC, supervisor, ground contact. Short missions (about 15-20 s simulated each,
plant at 5 ms to keep them fast)."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.control.landing import LandingControllerConfig, SupervisorConfig
from hmas.estimation.landing import decoder_case
from hmas.models.quadrotor import AttitudeEstimateParams, iris
from hmas.models.target import StraightPath
from hmas.report.experiments.landing import section as report
from hmas.report.verdicts import evaluate
from hmas.sensing.landing_sensors import AltitudeSensorParams, BearingSensorParams
from hmas.sim.systems.landing import LandingMission

pytest.importorskip("casadi")

DEG = np.pi / 180


def _mission(dropouts=(), **kw) -> LandingMission:
    cfg = LandingControllerConfig(supervisor=SupervisorConfig(tracking_duration=4.0))
    return LandingMission(
        vehicle=iris(), controller=cfg, path=StraightPath(speed=1.0, ramp_s=2.0, heading=0.3),
        target_delay=0.5, start=(-1.5, -1.0),
        bearing=BearingSensorParams(rate_hz=1 / 0.03, sigma=0.3 * DEG, dropouts=dropouts),
        altitude=AltitudeSensorParams(rate_hz=1 / 0.03, sigma=0.005),
        attitude=AttitudeEstimateParams(sigma=0.1 * DEG),
        plant_dt=0.005, t_max=40.0, backend="casadi", **kw)


@pytest.fixture(scope="module")
def straight_run():
    return _mission().run(seed=11)


def test_lands_on_target_moving_at_1mps(straight_run):
    """Issue 6 check: touchdown on a target moving at 1 m/s with error < 0.15 m (§5.4.5
    reports 5 cm in the lab; 0.15 m is the tracking bound there)."""
    r = straight_run.metrics
    assert r["landed"]
    assert r["touchdown_error_m"] < 0.15
    assert r["fallbacks"] == 0
    phases = [b for _, _, b in r["transitions"]]
    assert phases == ["approach", "tracking", "landing", "landed"]
    rec = straight_run.records
    t, PT = rec["t"], rec["p_t"]
    sel = (t > r["t_land_cmd"]) & (t < r["t_touchdown"])
    vt = np.linalg.norm(np.diff(PT[sel], axis=0), axis=1) / np.diff(t[sel])
    assert np.allclose(vt, 1.0, atol=1e-6)


def test_engine_events_phase_names_and_stop_delay(straight_run):
    """One stop rule: the run ends stop_delay (0.5 s) after the supervisor's 'landed', as an
    engine event; the phase is stored by name; the touchdown is the contact rule's."""
    sim = straight_run.sim
    t_landed = straight_run.metrics["t_landed"]
    assert sim.stop_reason == "landed"
    assert sim.event_time("landed") == pytest.approx(t_landed)
    assert sim.t == pytest.approx(t_landed + 0.5, abs=0.005 + 1e-9)
    assert sim.event_time("touchdown") == straight_run.metrics["t_touchdown"]
    assert set(straight_run.records["phase"]) == {"takeoff", "approach", "tracking",
                                                  "landing", "landed"}
    assert straight_run.trace(2)["phase"][0] == "takeoff"
    # after the touchdown the vehicle rests on the moving platform, keeping its offset
    r = _mission(stop_delay=2.0).run(seed=11)
    assert r.sim.t == pytest.approx(t_landed + 2.0, abs=0.005 + 1e-9)
    p, pt = r.records["p"][-1], r.records["p_t"][-1]
    assert p[2] == 0.0
    assert np.linalg.norm(p[:2] - pt[:2]) == pytest.approx(r.metrics["touchdown_error_m"],
                                                           abs=1e-9)


def test_same_seed_same_result(straight_run):
    again = _mission().run(seed=11).metrics
    for key in ("t_track", "t_land_cmd", "t_landed", "touchdown_error_m", "seed"):
        assert again[key] == straight_run.metrics[key]


def test_lands_with_bearing_dropouts_of_half_a_second():
    """0.5 s bearing dropouts (tracking and descent): the KF predicts through them, no safe
    hover (timeout 1 s), still lands within 0.4 m."""
    drops = tuple((t0, t0 + 0.5) for t0 in (6.5, 8.0, 9.5, 11.0, 12.5, 14.0))
    r = _mission(drops).run(seed=12).metrics
    assert r["dropouts"] >= 4 * 16
    assert r["t_land_cmd"] < 12.5 < r["t_touchdown"]  # at least one dropout while descending
    assert r["hover_safe_steps"] == 0
    assert r["landed"] and r["touchdown_error_m"] < 0.4


def test_decoder_study_spread_grows():
    """Fig. 5.3 (reduced to 300 samples, 3 distances): spread grows with distance; the
    vertical case is close to Gaussian (K² small), the far one is not."""
    rng = np.random.default_rng(0)
    cases = [decoder_case(px, 5.0, 5 * DEG, 300, rng) for px in (0.0, 10.0, 20.0)]
    s = [c["spread_m"] for c in cases]
    assert s[0] < s[1] < s[2]
    # vertical: std ≈ p_z σ = 0.44 m per axis (small-angle), 300 samples -> ~5 % error
    assert cases[0]["std_x"] == pytest.approx(5.0 * np.tan(5 * DEG), rel=0.15)
    assert cases[2]["normality_k2"] > 10 * cases[0]["normality_k2"]


def test_presets_experiment_has_mismatch_and_integral():
    m = LandingMission.thesis_experiment()
    assert m.vehicle.name == "qav250"
    assert m.plant_vehicle.k_t == pytest.approx(m.vehicle.k_t / 1.10)
    assert not m.controller.integral_action
    assert LandingMission.thesis_experiment(integral=True).controller.integral_action
    s = LandingMission.thesis_simulation()
    assert s.vehicle.name == "iris" and s.plant_vehicle is None
    assert s.controller.supervisor.tracking_duration == 20.0


def test_bad_mission_settings_are_typed_errors():
    from hmas.errors import InvalidConfigError

    with pytest.raises(InvalidConfigError, match="plant_dt"):
        _mission().with_(plant_dt=0.05)
    with pytest.raises(InvalidConfigError, match="stop_delay"):
        _mission(stop_delay=-1.0)
    with pytest.raises(InvalidConfigError, match="accepted: simulation, experiment"):
        LandingMission.preset("gazebo")


@pytest.mark.parametrize("kind", ["simulation", pytest.param("experiment", marks=pytest.mark.slow),
                                  pytest.param("experiment_integral", marks=pytest.mark.slow)])
def test_thesis_missions(kind):
    """§5.4.4-5.4.5 at full size (about 35 s simulated each): sim xy error < 0.4 m, lab
    < 0.15 m; the +10 % thrust mismatch hovers about 10 cm low without integral action
    (thesis 1.9 m, read to one decimal: ±0.05 m) and within 3 cm of 2 m with it."""
    from hmas.scenarios.landing import DEFAULTS, config_of, mission_for

    r = mission_for(config_of(DEFAULTS), kind).run(seed=1).metrics
    assert r["landed"]
    if kind == "simulation":
        assert r["max_xy_error_tracking_m"] < 0.4
        assert abs(r["hover_altitude_m"] - 2.0) < 0.03
    else:
        assert r["max_xy_error_tracking_m"] < 0.15
        assert abs(r["thrust_over_nominal"] - 1.10) < 0.02
        target = 1.9 if kind == "experiment" else 2.0
        assert abs(r["hover_altitude_m"] - target) < (0.05 if kind == "experiment" else 0.03)


@pytest.mark.slow
@pytest.mark.parametrize("path", ["circle", "figure_eight", "random"])
def test_robustness_paths(path):
    """Other target paths (issue 6 robustness runs): still lands, within the 0.4 m that §5.4.4
    reports while the target accelerates (the NMPC assumes a constant target velocity over its
    horizon, (5.10) with a_t = 0)."""
    from hmas.models.target import make_path

    kw = {"circle": dict(radius=3.0), "figure_eight": dict(amplitude=4.0),
          "random": dict(a_max=0.5, seed=2)}[path]
    r = _mission().with_(path=make_path(path, speed=1.0, **kw)).run(seed=5).metrics
    assert r["landed"] and r["touchdown_error_m"] < 0.4


def test_experiment_registered_and_config_validated():
    from hmas.errors import InvalidConfigError
    from hmas.scenarios.registry import get_experiment, validate_config

    exp = get_experiment("landing")
    assert exp.chapter == "5" and "decoder_samples" in exp.defaults
    cfg = validate_config(exp.defaults, exp.quick, "landing")
    assert cfg["tracking_duration"] < exp.defaults["tracking_duration"]
    exp.check(cfg)
    with pytest.raises(InvalidConfigError, match="unknown key"):
        exp.check({**cfg, "no_such_key": 1})
    with pytest.raises(InvalidConfigError, match="thrust_mismatch"):
        exp.check({**cfg, "thrust_mismatch": "a lot"})


# ------------------------------------------------------------------ plant = "rotorpy"
def test_plant_key_is_validated():
    from hmas.errors import InvalidConfigError
    from hmas.scenarios.landing import DEFAULTS, mission_run

    with pytest.raises(InvalidConfigError, match="'hmas', 'rotorpy'"):
        mission_run({**DEFAULTS, "plant": "gazebo"}, 0, 0)
    with pytest.raises(InvalidConfigError, match="rotorpy_vehicle"):
        mission_run({**DEFAULTS, "rotorpy_vehicle": "x500"}, 0, 0)


def test_plant_rotorpy_in_a_config_file(tmp_path):
    """``hmas reproduce landing --config FILE`` with ``[landing] plant = "rotorpy"`` passes the
    strict config check."""
    from hmas.cli.reproduce import experiment_config, load_config_file
    from hmas.scenarios.registry import get_experiment

    f = tmp_path / "rp.toml"
    f.write_text('[landing]\nplant = "rotorpy"\nrotorpy_vehicle = "hummingbird"\n')
    user = load_config_file(f)
    cfg = experiment_config(get_experiment("landing"), True, None, user["landing"])
    assert cfg["plant"] == "rotorpy" and cfg["rotorpy_vehicle"] == "hummingbird"


def test_plant_rotorpy_without_rotorpy_says_how_to_install(monkeypatch):
    """RotorPy missing (simulated by hiding the module): a typed error with the install
    command, raised before any campaign run."""
    import sys

    from hmas.errors import BackendUnavailableError
    from hmas.scenarios.landing import DEFAULTS, config_of, require_rotorpy

    for name in [m for m in sys.modules if m == "rotorpy" or m.startswith("rotorpy.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rotorpy", None)
    with pytest.raises(BackendUnavailableError, match=r'pip install "hmas\[interop\]"'):
        require_rotorpy(config_of({**DEFAULTS, "plant": "rotorpy"}))


@pytest.mark.slow
def test_simulation_mission_on_rotorpy_and_its_report_rows(tmp_path):
    """The simulation mission (rounded rectangle at 1 m/s, shortened tracking) flown on
    RotorPy's PX4-SIH quad with drag, through the same LandingMission loop: lands on the deck
    (touchdown within 0.4 m, the thesis's xy bound once tracking, §5.4.4), and every
    simulation row of the report names the plant."""
    pytest.importorskip("rotorpy", reason="rotorpy not installed (pip install 'hmas[interop]')")
    from hmas.scenarios.landing import DEFAULTS, mission_run

    cfg = {**DEFAULTS, "plant": "rotorpy", "tracking_duration": 3.0, "sim_speed": 1.0}
    r = mission_run(cfg, 0, 3)
    assert r["plant"] == "rotorpy" and r["vehicle"] == "px4_sihsim_quadx" and r["aero"]
    assert r["landed"] and r["touchdown_error_m"] < 0.4
    assert r["trace"]["t"] and r["landing_duration_s"] > 4.0
    assert r["trace"]["phase"][-1] == "landed"
    sec = report({"simulation": r, "config": cfg, "figures": []}, tmp_path)
    sim_rows = [row for row in sec.rows if row.quantity.startswith("simulation")]
    assert sim_rows and all("RotorPy px4_sihsim_quadx" in row.quantity for row in sim_rows)


# ------------------------------------------------------------------ report rows
def _fake_mission(**kw):
    m = {"plant": "hmas", "vehicle": "iris", "landed": True, "t_track": 10.0,
         "t_converged": 12.0, "t_land_cmd": 32.0, "t_landed": 37.2, "landing_duration_s": 5.2,
         "max_xy_error_tracking_m": 0.31, "max_xy_error_tracking_after_start_m": 0.5,
         "touchdown_error_m": 0.04, "hover_altitude_m": 1.99, "thrust_over_nominal": 1.0,
         "solve_ms_median": 1.0, "solve_ms_p99": 3.0, "fallbacks": 0, "hover_safe_steps": 0,
         "backend": "casadi"}
    m.update(kw)
    return m


def _rows(sec):
    return {r.quantity: (r, evaluate(r).verdict) for r in sec.rows}


def _find(rows, text):
    hits = [v for q, v in rows.items() if text in q]
    assert len(hits) == 1, (text, list(rows))
    return hits[0]


def test_report_rows_from_stored_results_and_their_verdicts(tmp_path):
    """Every 'ours' is the stored value; the phase times are compared at the printed precision
    and differ for the stated reason (unprinted mission settings, errata link); the landing
    duration (the configured 5 s profile) and the k-mismatch thrust (an input) are by
    construction; claims on one mission are inconclusive; a missing mission is not run."""
    res = {"simulation": _fake_mission(),
           "experiment": _fake_mission(vehicle="qav250", hover_altitude_m=1.88,
                                       thrust_over_nominal=1.1, touchdown_error_m=0.2),
           "experiment_integral": None, "config": {}, "figures": []}
    rows = _rows(report(res, tmp_path))
    row, v = _find(rows, "tracking start t_track")
    assert row.ours == 10.0 and row.thesis == 17.46 and v == "differs"
    assert "not print" in row.reason and row.errata == "errata.md#landing-mission-not-printed"
    row, v = _find(rows, "landing command t_landing")
    assert row.ours == 32.0 and v == "differs" and "tracking_duration (20 s" in row.reason
    assert _find(rows, "landed t_landed")[0].ours == 37.2
    row, v = _find(rows, "landing duration")
    assert row.ours == 5.2 and v == "by construction"
    assert _find(rows, "simulation [hmas plant, iris-like]: max xy error once")[1] == "inconclusive"
    assert _find(rows, "simulation [hmas plant, iris-like]: lands on")[1] == "inconclusive"
    row, v = _find(rows, "simulation [hmas plant, iris-like]: hover altitude")
    assert row.ours == 1.99 and v == "reproduced"
    assert _find(rows, "thrust over nominal (k mismatch)")[1] == "by construction"
    row, v = _find(rows, "hover altitude without integral action")
    assert row.ours == 1.88 and v == "reproduced"  # printed 1.9 -> ±0.05
    row, v = _find(rows, "touchdown misalignment")
    assert row.ours == 0.2 and v == "differs"  # printed 0.05 -> ±0.005
    assert _find(rows, "integral action reduces")[1] == "not run"
    assert all("[hmas plant" in q or q.startswith("decoder") for q in rows)


def test_report_claims_are_tested_over_repeats(tmp_path):
    """With repeats, 'lands' is a binomial test, the bounds one-sample t-tests, the integral
    action a paired Wilcoxon test; numbers are means with their standard error."""
    sims = [_fake_mission(max_xy_error_tracking_m=v) for v in (0.30, 0.31, 0.29, 0.32, 0.30)]
    lab = [_fake_mission(vehicle="qav250", hover_altitude_m=h, max_xy_error_tracking_m=0.05)
           for h in (1.89, 1.90, 1.88, 1.91, 1.89)]
    labi = [_fake_mission(vehicle="qav250", hover_altitude_m=h) for h in
            (1.999, 2.002, 2.001, 1.998, 2.0)]
    res = {"simulation": sims[0], "experiment": lab[0], "experiment_integral": labi[0],
           "repeats": {"simulation": sims[1:], "experiment": lab[1:],
                       "experiment_integral": labi[1:]}, "config": {}, "figures": []}
    rows = _rows(report(res, tmp_path))
    row, v = _find(rows, "simulation [hmas plant, iris-like]: lands on")
    assert v == "claim holds" and row.test.n == 5
    row, v = _find(rows, "simulation [hmas plant, iris-like]: max xy error once")
    assert v == "claim holds" and row.test.n == 5
    row, v = _find(rows, "integral action reduces")
    assert v == "claim holds" and row.test.n == 5
    row, _ = _find(rows, "hover altitude without integral action")
    assert row.ours == pytest.approx(1.894) and row.se == pytest.approx(
        np.std([1.89, 1.90, 1.88, 1.91, 1.89], ddof=1) / np.sqrt(5))


def test_report_decoder_claims_are_tests(tmp_path):
    ds = [decoder_case(2.5 * k, 5.0, 5 * DEG, 300, np.random.default_rng(k)) for k in range(9)]
    rows = _rows(report({"decoder_study": ds, "config": {}, "figures": []}, tmp_path))
    row, v = _find(rows, "spread grows")
    assert v == "claim holds" and row.test.n == 9
    row, v = _find(rows, "not Gaussian")
    assert v == "claim holds" and row.test.p_value == ds[-1]["normality_p"]


@pytest.mark.slow
def test_reproduce_landing_on_rotorpy_through_a_config_file(tmp_path):
    """``hmas reproduce landing --quick --config FILE`` with ``[landing] plant = "rotorpy"``
    (about 25 s): the simulation mission comes from RotorPy, the others from this library."""
    pytest.importorskip("rotorpy", reason="rotorpy not installed (pip install 'hmas[interop]')")
    import json

    from hmas.campaign import CampaignOptions
    from hmas.cli.reproduce import reproduce

    f = tmp_path / "rp.toml"
    f.write_text('[landing]\nplant = "rotorpy"\n')
    out, status = reproduce(["landing"], out=tmp_path / "out", quick=True, config_file=f,
                            options=CampaignOptions(workers=1, progress=False))
    assert status["landing"] == "ok"
    res = json.loads((out / "landing" / "results.json").read_text())
    assert res["simulation"]["plant"] == "rotorpy" and res["simulation"]["landed"]
    assert res["experiment"]["plant"] == "hmas"
    assert "RotorPy" in (out / "report.md").read_text()


def test_docs_snippet_runs():
    """The first code block of docs/landing.md ("land your own vehicle") runs as printed."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "landing.md").read_text("utf-8")
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    ns: dict = {}
    exec(compile(code, "docs/landing.md", "exec"), ns)
    res = ns["result"]
    assert res.metrics["landed"] and res.sim.stop_reason == "landed"
    assert res.records["p"].shape[1] == 3
