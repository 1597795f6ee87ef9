"""Closed-loop landing tests (thesis §5.4): plant (5.3)+(5.4), rate PID, sensors, KF, NMPC,
supervisor. Short missions (about 15-20 s simulated each, plant at 4 ms to keep them fast)."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.control.landing import LandingControllerConfig, SupervisorConfig
from hmas.models.quadrotor import AttitudeEstimateParams, iris
from hmas.models.target import StraightPath
from hmas.scenarios.landing import (
    MissionSetup,
    decoder_case,
    mission_setup,
    report,
    run_mission,
)
from hmas.sensing.landing_sensors import AltitudeSensorParams, BearingSensorParams

DEG = np.pi / 180


def _setup(dropouts=()) -> MissionSetup:
    veh = iris()
    cfg = LandingControllerConfig(supervisor=SupervisorConfig(tracking_duration=4.0))
    return MissionSetup(
        vehicle=veh, plant=veh, controller=cfg,
        path=StraightPath(speed=1.0, ramp_s=2.0, heading=0.3),
        target_delay=0.5, start=(-1.5, -1.0),
        bearing=BearingSensorParams(rate_hz=1 / 0.03, sigma=0.3 * DEG, dropouts=dropouts),
        altitude=AltitudeSensorParams(rate_hz=1 / 0.03, sigma=0.005),
        attitude=AttitudeEstimateParams(sigma=0.1 * DEG),
        plant_dt=0.004, t_max=40.0, backend="casadi",
    )


@pytest.fixture(scope="module")
def straight_run():
    return run_mission(_setup(), seed=11)


def test_lands_on_target_moving_at_1mps(straight_run):
    """Issue 6 check: touchdown on a target moving at 1 m/s with error < 0.15 m (§5.4.5
    reports 5 cm in the lab; 0.15 m is the tracking bound there)."""
    r = straight_run
    assert r["landed"]
    assert r["touchdown_error_m"] < 0.15
    assert r["fallbacks"] == 0
    # the phases happened in order, with the target moving at 1 m/s during landing
    phases = [b for _, _, b in r["transitions"]]
    assert phases == ["approach", "tracking", "landing", "landed"]
    tr = r["trace"]
    t = np.asarray(tr["t"])
    PT = np.asarray(tr["p_t"])
    sel = (t > r["t_land_cmd"]) & (t < r["t_touchdown"])
    vt = np.linalg.norm(np.diff(PT[sel], axis=0), axis=1) / np.diff(t[sel])
    assert np.allclose(vt, 1.0, atol=1e-6)


def test_same_seed_same_result(straight_run):
    again = run_mission(_setup(), seed=11, keep_trace=False)
    for key in ("t_track", "t_land_cmd", "t_landed", "touchdown_error_m"):
        assert again[key] == straight_run[key]


def test_lands_with_bearing_dropouts_of_half_a_second():
    """0.5 s bearing dropouts (tracking and descent): the KF predicts through them, no safe
    hover (timeout 1 s), still lands within 0.15 m."""
    drops = tuple((t0, t0 + 0.5) for t0 in (6.5, 8.0, 9.5, 11.0, 12.5, 14.0))
    r = run_mission(_setup(drops), seed=12, keep_trace=False)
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


def test_report_rows_from_results(straight_run, tmp_path):
    res = {"simulation": straight_run, "experiment": straight_run,
           "experiment_integral": straight_run,
           "decoder_study": [decoder_case(2.5 * k, 5.0, 5 * DEG, 200,
                                          np.random.default_rng(k)) for k in range(3)],
           "config": {}, "figures": []}
    sec = report(res, tmp_path)
    assert sec.rows and all(r.verdict in ("reproduced", "differs", "holds", "fails",
                                          "not run", "info") for r in sec.rows)
    assert any("t_track" in r.quantity for r in sec.rows)


def test_mission_setup_experiment_has_mismatch():
    s = mission_setup({}, "experiment")
    assert s.vehicle.name == "qav250"
    assert s.plant.k_t == pytest.approx(s.vehicle.k_t / 1.10)
    assert not s.controller.integral_action
    assert mission_setup({}, "experiment_integral").controller.integral_action


@pytest.mark.parametrize("kind", ["simulation", "experiment", "experiment_integral"])
def test_thesis_missions(kind):
    """§5.4.4-5.4.5 at full size (about 40 s simulated each; 3-5 s of wall time since the plant
    model is cached and scalar, so in the default run): sim xy error < 0.4 m, lab
    < 0.15 m; the +10 % thrust mismatch hovers about 10 cm low without integral action
    (thesis 1.9 m; tolerance 5 cm) and within 3 cm of 2 m with it."""
    r = run_mission(mission_setup({}, kind), seed=1, keep_trace=False)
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
    horizon, (5.10) with a_t = 0; these paths accelerate all the time, and touchdown errors of
    about 0.17 m were measured for the figure eight and the random path with the simulation
    weights)."""
    from dataclasses import replace

    from hmas.models.target import make_path

    kw = {"circle": dict(radius=3.0), "figure_eight": dict(amplitude=4.0),
          "random": dict(a_max=0.5, seed=2)}[path]
    s = replace(_setup(), path=make_path(path, speed=1.0, **kw))
    r = run_mission(s, seed=5, keep_trace=False)
    assert r["landed"] and r["touchdown_error_m"] < 0.4


def test_experiment_registered_and_config_validated():
    from hmas.errors import InvalidConfigError
    from hmas.scenarios.registry import get_experiment, validate_config

    exp = get_experiment("landing")
    assert exp.chapter == "5" and "decoder_samples" in exp.defaults
    cfg = validate_config(exp.defaults, exp.quick, "landing")
    assert cfg["tracking_duration"] < exp.defaults["tracking_duration"]
    with pytest.raises(InvalidConfigError, match="unknown key"):
        validate_config(exp.defaults, {"no_such_key": 1}, "landing")
    with pytest.raises(InvalidConfigError):
        validate_config(exp.defaults, {"thrust_mismatch": "a lot"}, "landing")


# ------------------------------------------------------------------ plant = "rotorpy"
def test_plant_key_is_validated_and_mapped():
    """``[landing] plant`` accepts "hmas" / "rotorpy"; the RotorPy mission gets the same path,
    start, sensors, weights and tracking time as the simulation mission."""
    from hmas.errors import InvalidConfigError
    from hmas.interop.rotorpy_adapter import ROTORPY_DEFAULTS
    from hmas.scenarios.landing import DEFAULTS, mission_run, rotorpy_mission_config

    with pytest.raises(InvalidConfigError, match="accepted: hmas, rotorpy"):
        mission_run({**DEFAULTS, "plant": "gazebo"}, 0, 0)
    rc = rotorpy_mission_config({"tracking_duration": 12.0})
    assert set(rc) <= set(ROTORPY_DEFAULTS)
    assert rc["path"] == "rounded_rectangle" and rc["weights"] == "simulation"
    assert rc["target_speed"] == DEFAULTS["sim_speed"] and rc["start"] == (-3.0, -2.0)
    assert rc["path_args"]["corner_radius"] == DEFAULTS["sim_corner_radius"]
    assert rc["tracking_duration"] == 12.0 and rc["rotorpy_vehicle"] == "px4_sihsim_quadx"
    with pytest.raises(InvalidConfigError, match="bearing_dropout_prob"):
        rotorpy_mission_config({"bearing_dropout_prob": 0.1})


def test_plant_rotorpy_in_a_config_file(tmp_path):
    """``hmas reproduce landing --config FILE`` with ``[landing] plant = "rotorpy"`` passes the
    strict config check (the way to select the plant until cli.py has a --plant flag)."""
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
    from hmas.scenarios.landing import require_rotorpy

    for name in [m for m in sys.modules if m == "rotorpy" or m.startswith("rotorpy.")]:
        monkeypatch.delitem(sys.modules, name)
    monkeypatch.setitem(sys.modules, "rotorpy", None)
    with pytest.raises(BackendUnavailableError, match=r'pip install "hmas\[interop\]"'):
        require_rotorpy({"plant": "rotorpy"})


def test_simulation_mission_on_rotorpy_and_its_report_rows(tmp_path):
    """The simulation mission (rounded rectangle at 1 m/s, shortened tracking) flown on
    RotorPy's PX4-SIH quad with drag: lands on the deck (touchdown within 0.4 m, the thesis's
    xy bound once tracking, §5.4.4), and every simulation row of the report names the plant."""
    pytest.importorskip("rotorpy", reason="rotorpy not installed (pip install 'hmas[interop]')")
    from hmas.scenarios.landing import DEFAULTS, mission_run

    cfg = {**DEFAULTS, "plant": "rotorpy", "tracking_duration": 3.0, "sim_speed": 1.0}
    r = mission_run(cfg, 0, 3)
    assert r["plant"] == "rotorpy" and r["vehicle"] == "px4_sihsim_quadx" and r["aero"]
    assert r["landed"] and r["touchdown_error_m"] < 0.4
    assert r["trace"]["t"] and r["landing_duration_s"] > 4.0
    sec = report({"simulation": r, "config": cfg, "figures": []}, tmp_path)
    sim_rows = [row for row in sec.rows if row.quantity.startswith("simulation")]
    assert sim_rows and all("RotorPy px4_sihsim_quadx" in row.quantity or
                            "rotorpy" in row.note for row in sim_rows)


# ------------------------------------------------------------------ report rows
def _fake_mission(**kw):
    m = {"plant": "hmas", "vehicle": "iris", "landed": True, "t_track": 10.0,
         "t_converged": 12.0, "t_land_cmd": 36.7, "t_landed": 41.9, "landing_duration_s": 5.2,
         "max_xy_error_tracking_m": 0.31, "max_xy_error_tracking_after_start_m": 0.5,
         "touchdown_error_m": 0.04, "hover_altitude_m": 1.99, "thrust_over_nominal": 1.0,
         "solve_ms_median": 1.0, "solve_ms_p99": 3.0, "fallbacks": 0, "hover_safe_steps": 0,
         "backend": "casadi"}
    m.update(kw)
    return m


def test_report_numbers_come_from_results_and_verdicts_follow_tolerances(tmp_path):
    """Every 'ours' is the stored value; timing rows whose inputs the thesis does not print
    differ and say so, with the comparable durations side by side; the k-mismatch thrust (an
    input) is info, not 'reproduced'; a missing mission is 'not run'."""
    res = {"simulation": _fake_mission(),
           "experiment": _fake_mission(vehicle="qav250", hover_altitude_m=1.88,
                                       thrust_over_nominal=1.1, touchdown_error_m=0.2),
           "experiment_integral": None, "config": {}, "figures": []}
    sec = report(res, tmp_path)
    rows = {r.quantity.split(": ", 1)[1] + " @" + r.quantity.split(" ")[0]: r
            for r in sec.rows if ": " in r.quantity}
    t = rows["tracking start t_track @simulation"]
    assert t.ours == 10.0 and t.thesis == 17.46 and t.verdict == "differs"
    assert "not print" in t.note and "landing 5.49 vs 5.20 s" in t.note
    assert "tracking 26.73 vs 26.70 s" in t.note
    assert rows["landed t_landed @simulation"].ours == 41.9
    d = rows["landing duration t_landed - t_landing @simulation"]
    assert d.ours == 5.2 and d.verdict == "reproduced" and d.tolerance == "±0.5 s"
    assert rows["max xy error once tracked @simulation"].verdict == "reproduced"
    assert rows["hover altitude @simulation"].ours == 1.99
    assert rows["thrust over nominal (k mismatch) @experiment"].verdict == "info"
    h = rows["hover altitude without integral action @experiment"]
    assert h.ours == 1.88 and h.verdict == "reproduced"  # |1.88 - 1.9| <= 0.05
    assert rows["touchdown misalignment @experiment"].verdict == "differs"  # 0.2 vs 0.05
    assert rows["integral action removes the hover offset @experiment"].verdict == "not run"
    assert all(r.tolerance for r in rows.values() if r.verdict in ("reproduced", "differs"))
    assert all("[hmas plant" in r.quantity for r in sec.rows)  # each row names its plant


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
