"""Experiment ``formation_autonomous``: SA fed by bearing-only self-localization."""

from __future__ import annotations

import json

import numpy as np
import pytest

from hmas.errors import InvalidConfigError, NotRigidError
from hmas.report.experiments.formation_autonomous.rows import rows
from hmas.scenarios.config import to_dict
from hmas.scenarios.formation_autonomous import SCENARIO_KEYS, AutonomousConfig, check
from hmas.scenarios.formation_autonomous.run import check_localizable, run_one
from hmas.scenarios.registry import EXPERIMENT_MODULES, get_experiment
from mpl_agg import agg_backend  # noqa: F401  (Agg for this module)


def _config(mode: str, sigma: float) -> dict:
    c = to_dict(AutonomousConfig())
    scen = {k: c[k] for k in SCENARIO_KEYS}
    scen["horizon"] = 40.0
    return {"mode": mode, "sigma_deg": sigma, "scenario": scen}


def test_registered_and_config_checked():
    assert EXPERIMENT_MODULES["formation_autonomous"] == "hmas.scenarios.formation_autonomous"
    assert get_experiment("formation_autonomous").name == "formation_autonomous"
    with pytest.raises(InvalidConfigError, match="anchors"):
        check({"anchors": [3]})
    with pytest.raises(InvalidConfigError, match="sigma_deg"):
        check({"sigma_deg": [-1.0]})
    assert check_localizable(check({}))["infinitesimally_rigid"]


def test_noiseless_self_localized_sa_matches_true_state_sa():
    seed = 12345
    tru = run_one(_config("true", 0.0), 0, seed)
    est = run_one(_config("estimated", 0.0), 0, seed)
    assert tru["t_s"] is not None and est["t_s"] is not None
    # the warm-started estimator tracks the moving team: at settling it lags by about a
    # millimetre without noise (0.2 m with 1 deg of noise)
    assert est["loc_error_end"] < 5e-3
    assert abs(est["t_s"] - tru["t_s"]) <= 0.2 * tru["t_s"]
    assert est == run_one(_config("estimated", 0.0), 0, seed)  # same seed, same run


def test_rows_from_results():
    m = [{"t_s": 10.0 + k, "E_s": 5.0 + 0.1 * k, "alpha_end_deg": 1.0, "loc_error_end": 0.1}
         for k in range(6)]
    t = [{"t_s": 9.0 + k, "E_s": 5.0, "alpha_end_deg": 1.0, "loc_error_end": None}
         for k in range(6)]
    bd = [{"t_s": 8.0 + k, "E_s": 5.0, "alpha_end_deg": 1.0, "scale_error": 0.1 + 0.01 * k}
          for k in range(6)]
    for k, r in enumerate(t):
        r["scale_error"] = 0.3 + 0.02 * k
    res = {"metrics": {"1": {"true": t, "estimated": m, "bearing_distance": bd}}}
    out = rows(res)
    scale = [r for r in out if "scale error of SA" in r.quantity]
    assert len(scale) == 1 and scale[0].test.p_value < 0.05
    assert all(not r.counted for r in out)
    kinds = {r.kind for r in out}
    assert kinds <= {"info", "claim"}
    tests = [r for r in out if r.kind == "claim"]
    assert tests and tests[0].test.p_value is not None


def test_unlocalizable_anchors_are_refused():
    from hmas.estimation.network_localization import localizability, problem_from_positions

    p = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0], [0, 0, 1]])
    with pytest.raises(NotRigidError):
        localizability(problem_from_positions(p, [(0, 1), (1, 2), (2, 3)], [0, 3]), p)


def test_generalized_sa_is_the_gradient_of_the_mixed_matrix():
    from hmas.control.formation.generalized import GeneralizedSAController
    from hmas.control.formation.sa import SAController, SAParams
    from hmas.rigidity import MixedSensing, distances, load_framework, mixed_rigidity_matrix
    from hmas.rigidity.matrix import bearings, command_offsets

    des = load_framework("formation_sec2_5")
    rng = np.random.default_rng(0)
    planar = np.array([[1.0, 1.0, 0.0]] * 4 + [[1.0, 1.0, 1.0]] * 3)
    cur = des.with_configuration(des.positions + 0.3 * rng.standard_normal((7, 3)) * planar)
    ctl = GeneralizedSAController(des, [0, 5], SAParams(2.0), k_d=0.7)
    e = des.graph.edges
    R = cur.rotations
    rel = np.einsum("kji,kjl->kil", R[e[:, 0]], R[e[:, 1]])
    d = np.linalg.norm(cur.positions[e[:, 1]] - cur.positions[e[:, 0]], axis=1)
    cmd = ctl.command(bearings(cur), d, rel)
    fw = cur.with_sensing(MixedSensing(7, e[[0, 5]], np.zeros((0, 3))))
    M, rows = mixed_rigidity_matrix(fw, dense=True)
    want = 2.0 * (M[rows["bearing"]].T @ bearings(des).ravel()
                  - 0.7 * M[rows["distance"]].T @ np.log(distances(fw) / ctl.d_star))
    op, oo = command_offsets(cur)
    got = np.zeros(cur.c)
    for a, act in enumerate(cur.actuation):
        got[op[a]:op[a] + act.c_p] = cmd.delta_p[a, :act.c_p]
        got[oo[a]:oo[a] + act.c_o] = cmd.delta_o[a, :act.c_o]
    np.testing.assert_allclose(got, want, atol=1e-12)
    # k_d = 0 is the SA law
    sa = GeneralizedSAController(des, [0, 5], SAParams(2.0), k_d=0.0).command(
        bearings(cur), d, rel)
    plain = SAController.from_framework(des, SAParams(2.0), False)
    np.testing.assert_array_equal(sa.delta_p, plain.command(bearings(cur), d, rel).delta_p)
    assert np.abs(sa.delta_p - cmd.delta_p).max() > 1e-3


def test_team_of_20_is_rigid_and_starts_are_valid():
    from hmas.rigidity import analyze
    from hmas.scenarios.formation_autonomous.run import (
        DISTANCE_EDGES,
        distance_edges_of,
        perturbed_start,
        team_of,
    )

    t20 = team_of(20)
    rep = analyze(t20.desired)
    assert t20.n == 20 and rep.infinitesimally_rigid and t20.graph.m == 94
    assert distance_edges_of(team_of(7)) == DISTANCE_EDGES
    st = perturbed_start(t20, np.random.default_rng(1), (0.6, 1.5), 2.5, 30.0)
    assert np.all(st.positions[t20.planar, 2] == 0.0)
    assert np.allclose(np.linalg.norm(st.quaternions, axis=1), 1.0)
    with pytest.raises(InvalidConfigError, match=r"accepted: \[7, 20\]"):
        team_of(8)
    with pytest.raises(InvalidConfigError, match="scale_teams"):
        check({"scale_teams": [7, 12]})
    with pytest.raises(InvalidConfigError, match="start_scale"):
        check({"start_scale": [1.5, 0.6]})


def test_scale_study_run_is_fixed_time_and_deterministic():
    c = to_dict(AutonomousConfig())
    scen = {k: c[k] for k in ("dt", "threshold_deg", "k_c", "yaw0_deg", "init_perturbation",
                              "start_scale")}
    scen.update(scale_horizon=3.0, k_d=c["scale_k_d"])
    cfg = {"mode": "bearing_distance", "sigma_deg": 1.0, "scenario": scen, "team": 20,
           "start": "perturbed"}
    a = run_one(cfg, 0, 7)
    assert a == run_one(cfg, 0, 7)
    b = run_one({**cfg, "mode": "true"}, 0, 7)
    # same start and noise, runs not stopped at settling: both ran the same time
    assert a["E_total"] > 0 and b["E_total"] > 0 and a["scale_error"] != b["scale_error"]


def test_scale_rows_from_results():
    from hmas.report.experiments.formation_autonomous.rows import scale_rows

    bo = [{"t_s": 6.0 + k, "E_s": 5.0, "scale_error": 0.3 + 0.02 * k} for k in range(6)]
    bd = [{"t_s": 6.0 + k, "E_s": 5.1, "scale_error": 0.1 + 0.01 * k} for k in range(6)]
    bd[0]["t_s"] = None
    out = scale_rows({"7": {"true": bo, "bearing_distance": bd},
                      "20": {"true": bo, "bearing_distance": bd}})
    scale = [r for r in out if "scale error of SA" in r.quantity]
    assert len(scale) == 2 and all(r.test.p_value < 0.05 for r in scale)
    assert all(not r.counted for r in out)
    fails = [r.ours for r in out if "did not settle" in r.quantity]
    assert fails == ["1 / 6", "0 / 6", "1 / 6", "0 / 6"]


def test_figures_are_drawn_from_the_stored_files_only(tmp_path):
    from hmas.report.experiments.formation_autonomous import figures

    alpha = [0.5 * 0.8 ** k for k in range(30)]
    traces = {"seed": 1, "sigma_deg": 2.0, "true": {"alpha": alpha, "loc_error_m": None},
              "estimated": {"alpha": alpha[::-1], "loc_error_m": [0.1] * 30}}
    (tmp_path / "traces.json").write_text(json.dumps(traces))
    runs = [{"t_s": 5.0, "scale_error": 0.1}, None, {"t_s": None, "scale_error": 0.2}]
    results = {"config": {"dt": 0.05, "threshold_deg": 1.0, "scale_sigma_deg": 1.0},
               "scale_study": {"7": {"true": runs, "bearing_distance": runs}}}
    files = figures(results, tmp_path)
    assert [f.name for f in files] == ["alpha.png", "scale.png"]
    assert all(f.stat().st_size > 0 for f in files)
    (tmp_path / "traces.json").unlink()  # nothing is re-run: without the traces, no figure
    with pytest.raises(FileNotFoundError):
        figures(results, tmp_path)
