"""`hmas media` on formation and localization output folders (issue 9).

The folders are built in the tests from the experiments' own trace writers on tiny runs: a
2 s formation run of each controller (``formation.run.simulate_run`` with the experiment's
defaults, recorded) and a 3 s active-sensing run from S_a (``localization.active_traces``).
"""

from __future__ import annotations

import json

import numpy as np
import pytest
from PIL import Image

pytest.importorskip("mcap", reason="the 'mcap' package (extra hmas[interop]) is not installed")
from mcap.reader import make_reader  # noqa: E402

from hmas.campaign.store import to_jsonable  # noqa: E402
from hmas.errors import InvalidInputError  # noqa: E402
from hmas.interop.results_media import (  # noqa: E402
    formation_media,
    localization_media,
    write_media,
)
from hmas.scenarios import formation as F  # noqa: E402
from hmas.scenarios import localization as L  # noqa: E402
from hmas.scenarios.formation.run import simulate_run  # noqa: E402
from hmas.sim.systems.active_sensing import ActiveSensingParams, run_active_sensing  # noqa: E402
from hmas.sim.systems.formation import thesis_team  # noqa: E402


def _gif_frames(path) -> int:
    with Image.open(path) as im:
        return im.n_frames


def _read_mcap(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        msgs = [(ch.topic, sch.name, m.log_time, json.loads(m.data))
                for sch, ch, m in reader.iter_messages(log_time_order=False)]
    return msgs


def _formation_traces(T_extra: int = 0) -> dict:
    cfg = F.FormationConfig(horizon=2.0)
    traces = {}
    for which, gain in (("SA", 2.0), ("MA", 1.0)):
        res, _ = simulate_run(F.run_config(cfg, which, gain), 11, record=True)
        traces[which] = {"t": res.time.tolist(), "positions": res.positions.tolist(),
                         "quaternions": res.quaternions.tolist(),
                         "alpha_deg": np.degrees(res.alpha).tolist(), "t_s": res.t_s}
    fw = thesis_team().desired
    traces["edges"] = fw.graph.edges.tolist()
    traces["reference"] = fw.positions.tolist()
    traces["kinds"] = ["ugv"] * 4 + ["uav"] * 3
    return traces


@pytest.fixture(scope="module")
def results_dir(tmp_path_factory):
    root = tmp_path_factory.mktemp("reproduce")
    (root / "formation").mkdir()
    (root / "formation" / "results.json").write_text(json.dumps({"runs": 1}))
    (root / "formation" / "traces.json").write_text(json.dumps(_formation_traces()))
    (root / "localization").mkdir()
    (root / "localization" / "results.json").write_text(json.dumps({"trials": 1}))
    sigma = float(np.deg2rad(1.0))
    act = run_active_sensing(np.asarray(L.SCENARIOS["S_a"]), np.zeros(3),
                             np.random.default_rng(3), sigma=sigma,
                             params=ActiveSensingParams(duration=3.0), seed=3)
    tr = L.active_traces(act, sigma, max_samples=20)
    (root / "localization" / "traces.json").write_text(json.dumps(to_jsonable(tr)))
    written = write_media(root, formats=("gif",))
    return root, written


def test_localization_traces_are_decimated():
    sigma = float(np.deg2rad(1.0))
    act = run_active_sensing(np.asarray(L.SCENARIOS["S_a"]), np.zeros(3),
                             np.random.default_rng(0), sigma=sigma,
                             params=ActiveSensingParams(duration=30.0), seed=0)
    tr = L.active_traces(act, sigma)  # 301 samples -> at most 200, first and last kept
    assert len(tr["t"]) == 200 and tr["index"][0] == 0 and tr["index"][-1] == len(act.t) - 1
    assert tr["seekers"].shape == (200, 3, 3) and tr["estimates"].shape == (200, 3)
    # the stored covariance is (3.19) at the estimate: its inverse has det = J at the estimate
    k = 57
    J = np.linalg.det(np.linalg.inv(tr["covariance"][k]))
    assert J == pytest.approx(tr["J_estimate"][k], rel=1e-6)


def test_localization_experiment_writes_traces(tmp_path):
    """``run`` of the localization experiment (small config) stores the decimated
    active-sensing series next to results.json, and write_media turns it into media."""
    from hmas.campaign import CampaignOptions
    from hmas.scenarios.registry import ExperimentContext, get_experiment, validate_config

    exp = get_experiment("localization")
    cfg = validate_config(exp.defaults, {"runs": 50, "active_sensing": {
        "gain": 0.002, "period": 0.1, "duration": 2.0, "reward": "det"}}, "test")
    out_dir = tmp_path / "localization"
    out_dir.mkdir()
    ctx = ExperimentContext(out=out_dir, config=cfg, seed=1, quick=True,
                            campaign=CampaignOptions(backend="serial", progress=False))
    res = exp.run(ctx)
    tr = json.loads((out_dir / "traces.json").read_text())
    assert len(tr["t"]) == 21  # 2 s at T = 0.1 s
    np.testing.assert_allclose(tr["J_true"], res["active_sensing"]["series"]["J_true"])
    out = write_media(tmp_path, animation=False)
    assert out == [out_dir / "localization_active.mcap"]


def test_write_media_formation_files(results_dir):
    root, written = results_dir
    d = root / "formation"
    for name in ("formation_SA.gif", "formation_MA.gif", "formation.mcap"):
        assert d / name in written
    # 2 s at dt = 0.05: 41 samples, all kept (at most 200)
    assert _gif_frames(d / "formation_SA.gif") == 41
    msgs = _read_mcap(d / "formation.mcap")
    topics = {t for t, *_ in msgs}
    for run in ("sa", "ma"):
        for i in range(7):
            assert f"/{run}/agent{i}/pose" in topics
        assert {f"/{run}/bearings", f"/{run}/reference", f"/{run}/alpha_deg"} <= topics
    poses = [m for m in msgs if m[0] == "/ma/agent4/pose"]
    assert len(poses) == 41
    times = sorted(m[2] for m in poses)
    assert times[0] == 0 and times[-1] == pytest.approx(2e9, abs=1e3)
    # the pose of the UAV at the last frame is the stored one (quaternion wxyz -> xyzw)
    tr = json.loads((d / "traces.json").read_text())
    last = max(poses, key=lambda m: m[2])[3]["pose"]
    np.testing.assert_allclose([last["position"][k] for k in "xyz"],
                               tr["MA"]["positions"][-1][4], atol=1e-12)
    q = tr["MA"]["quaternions"][-1][4]
    np.testing.assert_allclose([last["orientation"][k] for k in "wxyz"], q, atol=1e-12)
    alpha = [m[3]["value"] for m in msgs if m[0] == "/sa/alpha_deg"]
    assert alpha[0] == pytest.approx(tr["SA"]["alpha_deg"][0])
    arrows = [m for m in msgs if m[0] == "/sa/bearings"][0][3]["entities"][0]["arrows"]
    assert len(arrows) == len(tr["edges"])


def test_write_media_localization_files(results_dir):
    root, written = results_dir
    d = root / "localization"
    assert d / "localization_active.gif" in written and d / "localization_active.mcap" in written
    tr = json.loads((d / "traces.json").read_text())
    assert _gif_frames(d / "localization_active.gif") == len(tr["t"]) == 20
    msgs = _read_mcap(d / "localization_active.mcap")
    topics = {t for t, *_ in msgs}
    assert {"/seeker0/pose", "/seeker1/pose", "/seeker2/pose", "/seekers/bearings", "/target",
            "/estimate", "/estimate/covariance", "/reward/J_true", "/reward/J_estimate"} <= topics
    J = [m[3]["value"] for m in sorted(msgs, key=lambda m: m[2]) if m[0] == "/reward/J_true"]
    np.testing.assert_allclose(J, tr["J_true"], rtol=1e-12)
    times = sorted(m[2] for m in msgs if m[0] == "/seeker0/pose")
    np.testing.assert_allclose(np.array(times) / 1e9, tr["t"], atol=1e-9)


def test_formation_media_decimates(results_dir, tmp_path):
    root, _ = results_dir
    tr = json.loads((root / "formation" / "traces.json").read_text())
    out = formation_media(tr, tmp_path, animation=False, max_frames=10)
    msgs = _read_mcap(out[0])
    assert sum(m[0] == "/sa/agent0/pose" for m in msgs) == 10
    gifs = formation_media({"SA": tr["SA"], "kinds": tr["kinds"]}, tmp_path, mcap=False,
                           formats=("gif",), gif_frames=7)
    assert [p.name for p in gifs] == ["formation_SA.gif"] and _gif_frames(gifs[0]) == 7


def test_formation_reference_aligned_to_final_pose(tmp_path):
    """The crosses of the animation are x* moved by the best similarity onto the final
    positions: for a run ending at a rotated, scaled, shifted copy of x* they coincide."""
    from hmas.interop.results_media import _aligned_reference

    ref = thesis_team().desired.positions
    c, s = np.cos(0.7), np.sin(0.7)
    Rz = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]])
    final = 1.7 * ref @ Rz.T + [3.0, -2.0, 0.0]
    np.testing.assert_allclose(_aligned_reference(ref, final), final, atol=1e-12)


def test_bad_traces_raise_typed_errors(tmp_path):
    with pytest.raises(InvalidInputError, match="positions"):
        formation_media({"SA": {"t": [0.0, 1.0], "positions": np.zeros((3, 7, 3)).tolist()}},
                        tmp_path)
    with pytest.raises(InvalidInputError, match="seekers"):
        localization_media({"t": [0.0]}, tmp_path)
    assert formation_media({}, tmp_path) == []
    (tmp_path / "formation").mkdir()
    (tmp_path / "formation" / "results.json").write_text("{}")
    (tmp_path / "formation" / "traces.json").write_text("{not json")
    with pytest.raises(InvalidInputError, match="cannot read"):
        write_media(tmp_path)
