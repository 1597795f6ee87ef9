"""The ``formation`` experiment (§2.5): formation file, seeding, tuning, golden regression.

Regenerate the golden file (after an intended change of the numerics) with
``python tests/test_formation_scenario.py --regen``.
"""

from __future__ import annotations

import json
import math
import sys
from pathlib import Path

import numpy as np
import pytest

from hmas.campaign import CampaignOptions, run_campaign
from hmas.control.formation.tuning import tune_gain, tune_in_stages
from hmas.report.comparison import Section
from hmas.report.experiments import draw_figures
from hmas.report.experiments.formation import section
from hmas.report.verdicts import VERDICTS, evaluate
from hmas.rigidity import load_framework
from hmas.scenarios.config import to_dict
from hmas.scenarios.formation import FormationConfig, run, run_config, run_one
from hmas.scenarios.registry import ExperimentContext, get_experiment, validate_config
from hmas.sim.systems.formation import sample_start, thesis_edges, thesis_team

DEFAULTS = to_dict(FormationConfig())

GOLDEN = Path(__file__).parent / "golden" / "formation_quick.json"
GOLDEN_SEED = 7
GOLDEN_RUNS = 3


def _cfg(controller: str, gain: float, **over) -> dict:
    return run_config({**DEFAULTS, **over}, controller, gain)


def _team(**over):
    c = {**DEFAULTS, **over}
    return thesis_team(c["ugv_side"], c["uav_radius"], c["uav_height"], c["ugv_graph"])


def test_bundled_framework_file_matches_scenario():
    """data/frameworks/formation_sec2_5.toml is the scenario's desired formation."""
    f = load_framework("formation_sec2_5")
    s = thesis_team().desired
    assert f.n == s.n == 7
    assert set(map(tuple, f.graph.edges.tolist())) == set(map(tuple, s.graph.edges.tolist()))
    np.testing.assert_allclose(f.positions, s.positions, atol=1e-12)
    np.testing.assert_allclose(f.quaternions, s.quaternions, atol=1e-12)
    assert [a.kind for a in f.actuation] == [a.kind for a in s.actuation]
    assert [a.kind for a in s.actuation] == ["ugv"] * 4 + ["uav"] * 3


def test_graphs_are_rigid():
    """G (heterogeneous), G_G in SE(2) and G_A in R3xS3 are IBR at x* (checked in code)."""
    rep = _team().check_rigid()
    for k in ("G", "ground", "aerial"):
        assert rep[k]["infinitesimally_rigid"], k
    assert rep["G"]["trivial_dim"] == 4  # x, y translation, z rotation, scaling
    assert rep["aerial"]["trivial_dim"] == 7


@pytest.mark.parametrize("ugv_graph", ["complete", "ring_diagonal", "minimal"])
def test_ugv_graph_choices_are_rigid(ugv_graph):
    """Every offered G_G is IBR in SE(2) (and G with it); "minimal" has the fewest edges an
    IBR 4-agent SE(2) framework can have: 3·4 − 4 = 8 (one angle per directed edge)."""
    rep = _team(ugv_graph=ugv_graph).check_rigid()
    assert all(rep[k]["infinitesimally_rigid"] for k in ("G", "ground", "aerial"))
    m = len(thesis_edges(ugv_graph)["ugv"])
    assert m == {"complete": 12, "ring_diagonal": 10, "minimal": 8}[ugv_graph]


def test_initial_state_distribution():
    rng = np.random.default_rng(0)
    team = thesis_team()
    for _ in range(20):
        st = sample_start(team, rng, 6.0, 30.0, 0.3)
        p, q = st.positions, st.quaternions
        assert np.all(p[:, 2] == 0.0) and np.all(np.abs(p[:, :2]) <= 6.0)
        d = np.linalg.norm(p[:, None] - p[None], axis=-1) + 1e9 * np.eye(7)
        assert d.min() >= 0.3
        yaw = 2 * np.arctan2(q[:, 3], q[:, 0])
        assert np.all(np.abs(yaw) <= math.radians(30.0) + 1e-12)
        np.testing.assert_allclose(q[:, 1:3], 0.0)


def test_run_is_seeded_and_reproducible():
    cfg = _cfg("SA", 4.0, horizon=60.0)
    a = run_one(cfg, 0, 123)
    b = run_one(cfg, 0, 123)
    assert a == b
    c = run_one(cfg, 0, 124)
    assert c != a
    assert a["t_s"] is not None and a["E_s"] > 0


def test_effort_norm_is_gain_invariant_and_squared_effort_is_linear():
    """The energy-vs-gain study of the module docstring, on one noiseless run at a fine
    step (dt = 0.01 s): E_s = ∫‖δ‖dt is the length of the command path, which a gain only
    re-times (equal within 2 % for k_c = 1 and 3; the residual is the step's discretisation
    and the threshold crossing), while E2_s = ∫‖δ‖²dt grows like k_c (ratio 3 within 5 %)."""
    out = {}
    for k in (1.0, 3.0):
        cfg = _cfg("SA", k, horizon=200.0, dt=0.01, sigma_deg=0.0)
        out[k] = run_one(cfg, 0, 99)
    assert out[3.0]["E_s"] == pytest.approx(out[1.0]["E_s"], rel=0.02)
    assert out[3.0]["E2_s"] / out[1.0]["E2_s"] == pytest.approx(3.0, rel=0.05)
    assert out[3.0]["t_s"] == pytest.approx(out[1.0]["t_s"] / 3.0, rel=0.05)


def test_tune_gain_on_known_monotone_laws():
    """t_s ∝ 1/k (a decreasing quantity) and a flat, increasing energy law."""
    t = tune_gain(lambda k: 60.0 / k, 25.0, 1.0, 0.1, 20.0, 0.03, 8, slope_guess=-1.0)
    assert t["converged"] and abs(t["gain"] - 2.4) < 0.1
    e = tune_gain(lambda k: 25.0 * k**0.05, 26.0, 2.0, 0.1, 20.0, 0.005, 8, slope_guess=0.05)
    assert e["converged"] and abs(25.0 * e["gain"] ** 0.05 / 26.0 - 1) <= 0.005
    # unreachable target: stops at the bound, reports the mismatch
    u = tune_gain(lambda k: 25.0 * k**0.05, 100.0, 2.0, 0.1, 20.0, 0.03, 8, slope_guess=0.05)
    assert not u["converged"] and u["gain"] == pytest.approx(20.0)
    # "no settled run" (None) at high gain counts as too large an effort
    n = tune_gain(lambda k: None if k > 5 else 25.0 * k**0.1, 27.0, 8.0, 0.1, 20.0, 0.02, 10,
                  slope_guess=0.05)
    assert n["converged"] and n["gain"] < 5


def test_tune_in_stages_starts_each_stage_from_the_last_gain():
    """A coarse stage (batch of 10: biased by +10 %), then a refinement on 100 runs."""
    calls = []

    def evaluate(k, runs):
        calls.append((k, runs))
        return 60.0 / k * (1.1 if runs == 10 else 1.0)

    t = tune_in_stages(evaluate, [(10, 25.0, 8), (100, 25.0, 5)], 1.0, 0.1, 20.0, 0.01, -1.0)
    assert [s["runs"] for s in t["stages"]] == [10, 100] and t["converged"]
    first = t["stages"][0]["gain"]
    assert calls[len(t["stages"][0]["history"])] == (first, 100)  # stage 2 starts there
    assert abs(first - 2.64) < 0.03 and abs(t["gain"] - 2.4) < 0.03


def _golden_metrics(folder: Path) -> dict:
    out = {}
    for which, gain in (("SA", 2.0), ("MA", 1.0)):
        res = run_campaign(f"golden/{which}", run_one, _cfg(which, gain, horizon=150.0),
                           GOLDEN_RUNS, GOLDEN_SEED, folder / "golden.db",
                           CampaignOptions(backend="serial", progress=False))
        out[which] = res.metrics
    return out


def test_golden_regression(tmp_path):
    """Seeded short campaign (3 SA runs at k_c = 2, 3 MA runs) vs tests/golden.

    Tolerances: settling times within one control period (0.05 s) and step counts within one
    (a last-bit difference of libm/BLAS can at most move a threshold crossing by one sample);
    energies within 0.2 % relative (one sample of ‖δ‖ dt near settling is ~1e-4 of E_s)."""
    want = json.loads(GOLDEN.read_text())
    got = _golden_metrics(tmp_path)
    for which in ("SA", "MA"):
        for g, w in zip(got[which], want[which]):
            for key in ("t_s", "t_s_uav", "t_s_ugv"):
                assert (g[key] is None) == (w[key] is None), (which, key)
                if w[key] is not None:
                    assert abs(g[key] - w[key]) <= 0.05 + 1e-9, (which, key, g[key], w[key])
            for key in ("E_s", "E_total", "E2_s", "E2_total"):
                assert g[key] == pytest.approx(w[key], rel=2e-3), (which, key)
            assert abs(g["steps"] - w["steps"]) <= 1


def test_experiment_end_to_end_small(tmp_path):
    """`run`, then the presenter's figures and section at a tiny size: results.json shaped as
    the issue asks, figures drawn from the stored files, rows with valid verdicts."""
    exp = get_experiment("formation")
    cfg = validate_config(exp.defaults, {"runs": 3, "n_cal": 0, "horizon": 100.0,
                                         "max_iter": 3, "figure_runs": 1}, "test")
    ctx = ExperimentContext(out=tmp_path, config=cfg, seed=5, quick=True,
                            campaign=CampaignOptions(backend="serial", progress=False))
    assert run(ctx)["figures"] == []  # run draws nothing
    names = draw_figures("formation", tmp_path)
    stored = json.loads((tmp_path / "results.json").read_text())
    assert stored["figures"] == names == ["fig2_6_trajectories.png", "fig2_7_ecdf.png",
                                          "alpha_runs.png"]
    assert stored["runs"] == 3 and stored["seed"] == 5
    assert all(r["infinitesimally_rigid"] for r in stored["rigidity"].values())
    for test, key in (("same_effort", "E_s"), ("same_settling", "t_s")):
        t = stored["tests"][test]
        assert t["matched"] == key and isinstance(t["mismatch"], float)
        for ctl in ("SA", "MA"):
            for k in ("t_s_mean", "t_s_median", "E_s_mean", "E_s_median", "unsettled",
                      "gain"):
                assert k in t[ctl], (test, ctl, k)
        assert "t_s_mean_uav" in t["MA"] and "t_s_mean_ugv" in t["MA"]
    for f in names:
        assert (tmp_path / f).stat().st_size > 1000
    traces = json.loads((tmp_path / "traces.json").read_text())
    assert np.asarray(traces["SA"]["positions"]).shape[1:] == (7, 3)
    assert 1 < len(traces["MA"]["t"]) <= 200  # decimated for hmas media
    sec = section(stored, tmp_path)
    assert isinstance(sec, Section) and len(sec.rows) >= 10
    assert all(evaluate(r).verdict in VERDICTS for r in sec.rows)
    claims = [r for r in sec.rows if r.kind == "claim"]
    assert len(claims) == 5  # the three of §2.5.2 + two with the quadratic effort
    assert [r.counted for r in claims] == [True, True, True, False, False]
    sq = stored["tests"]["same_effort_squared"]
    assert sq["matched"] == "E2_s" and "E2_s_mean" in sq["SA"]


def test_bad_config_rejected():
    from hmas.errors import InvalidConfigError

    exp = get_experiment("formation")
    with pytest.raises(InvalidConfigError):
        validate_config(exp.defaults, {"k_c": 1.0}, "test")
    with pytest.raises(InvalidConfigError):
        run_one(_cfg("XX", 1.0), 0, 1)
    with pytest.raises(InvalidConfigError, match="ugv_graph"):
        thesis_edges("ring")


if __name__ == "__main__" and "--regen" in sys.argv:
    import tempfile

    GOLDEN.parent.mkdir(exist_ok=True)
    with tempfile.TemporaryDirectory() as tmp:
        GOLDEN.write_text(json.dumps({"seed": GOLDEN_SEED, "runs": GOLDEN_RUNS,
                                      **_golden_metrics(Path(tmp))}, indent=1))
    print(f"wrote {GOLDEN}")


@pytest.mark.slow
def test_full_size_claims(tmp_path):
    """Thesis size (N = 100, Table 2.1): the two SA-vs-MA claims of §2.5.2 hold and the
    matched quantity is within 3 %. (Minutes on 2 cores; run with -m slow.)"""
    exp = get_experiment("formation")
    ctx = ExperimentContext(out=tmp_path, config=dict(exp.defaults), seed=2024, quick=False,
                            campaign=CampaignOptions(workers=2, progress=False))
    res = run(ctx)
    se, ss = res["tests"]["same_effort"], res["tests"]["same_settling"]
    assert se["SA"]["t_s_mean"] < se["MA"]["t_s_mean"]
    assert ss["SA"]["E_s_mean"] < ss["MA"]["E_s_mean"]
    assert abs(se["mismatch"]) <= 0.03 and abs(ss["mismatch"]) <= 0.03
    # supplementary quadratic effort: both claims hold with it too, and it is matched
    sq = res["tests"]["same_effort_squared"]
    assert abs(sq["mismatch"]) <= 0.03 and sq["SA"]["t_s_mean"] < sq["MA"]["t_s_mean"]
    assert ss["SA"]["E2_s_mean"] < ss["MA"]["E2_s_mean"]
