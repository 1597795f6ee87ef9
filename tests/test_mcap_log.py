"""MCAP logs: written with hmas.interop.mcap_log, read back with the mcap reader."""

import json

import numpy as np
import pytest

pytest.importorskip("mcap", reason="the 'mcap' package (extra hmas[interop]) is not installed")
from mcap.reader import make_reader  # noqa: E402

from hmas.errors import InvalidInputError  # noqa: E402
from hmas.geometry import quat_from_axis_angle, quat_rotate  # noqa: E402
from hmas.interop.mcap_log import (  # noqa: E402
    McapLogger,
    arrow_orientation,
    log_formation_run,
    log_landing_run,
    log_tilting_run,
)


def read_all(path):
    with open(path, "rb") as f:
        reader = make_reader(f)
        summary = reader.get_summary()
        msgs = [(ch.topic, sch.name, m.log_time, json.loads(m.data))
                for sch, ch, m in reader.iter_messages(log_time_order=False)]
    return summary, msgs


def test_generic_logger_channels_counts_timestamps(tmp_path):
    path = tmp_path / "run.mcap"
    ts = np.arange(10) * 0.01
    with McapLogger(path) as log:
        for t in ts:
            log.log_pose("/uav/pose", t, [t, 0, 1], quat_from_axis_angle([0, 0, 1], t),
                         child_frame_id="uav")
            log.log_vector("/uav/rates", t, [0.1, 0.2, 0.3], frame_id="uav")
            log.log_scalar("/uav/altitude", t, 1.0 + t)
            log.log_bearings("/uav/bearings", t, [0, 0, 0], [[1, 0, 0], [0, 0, -1]])
        log.log_record("/command", 0.05, thrust_n=14.7, body_rates=np.zeros(3), phase="track",
                       bad=float("nan"))
    summary, msgs = read_all(path)
    topics = {ch.topic: summary.schemas[ch.schema_id].name for ch in summary.channels.values()}
    assert topics == {"/uav/pose": "foxglove.PoseInFrame", "/tf": "foxglove.FrameTransform",
                      "/uav/rates": "hmas.Vector3Stamped", "/uav/altitude": "hmas.Scalar",
                      "/uav/bearings": "foxglove.SceneUpdate", "/command": "hmas.Record"}
    counts = {cid: n for cid, n in summary.statistics.channel_message_counts.items()}
    by_topic = {summary.channels[c].topic: n for c, n in counts.items()}
    assert by_topic == {"/uav/pose": 10, "/tf": 10, "/uav/rates": 10, "/uav/altitude": 10,
                        "/uav/bearings": 10, "/command": 1}
    # true timestamps, in nanoseconds, and the same in the message header
    pose_times = [lt for tp, _, lt, _ in msgs if tp == "/uav/pose"]
    assert pose_times == [round(t * 1e9) for t in ts]
    last = [m for tp, _, _, m in msgs if tp == "/uav/pose"][-1]
    assert last["timestamp"] == {"sec": 0, "nsec": 90_000_000}
    # scalar-last quaternion in the file
    assert np.isclose(last["pose"]["orientation"]["w"], np.cos(0.045))
    rec = [m for tp, _, _, m in msgs if tp == "/command"][0]
    assert rec["thrust_n"] == 14.7 and rec["phase"] == "track" and rec["bad"] is None
    arrows = [m for tp, _, _, m in msgs if tp == "/uav/bearings"][0]["entities"][0]["arrows"]
    assert len(arrows) == 2


def test_arrow_orientation_maps_x_onto_direction():
    rng = np.random.default_rng(0)
    for d in [*rng.normal(size=(20, 3)), [-1.0, 0, 0], [1.0, 0, 0]]:
        q = arrow_orientation(d)
        assert np.allclose(quat_rotate(q, [1.0, 0, 0]), np.asarray(d) / np.linalg.norm(d))


def test_landing_helper(tmp_path):
    T = 50
    t = np.linspace(0, 4.9, T)
    p = np.c_[t, 0 * t, 2 - 0.3 * t]
    q = np.tile([1.0, 0, 0, 0], (T, 1))
    pt = np.c_[t + 0.1, 0 * t, 0 * t]
    b = pt - p
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    b[10] = np.nan  # a lost bearing: skipped
    phase = ["track"] * 25 + ["land"] * 25
    counts = log_landing_run(tmp_path / "land.mcap", t, p, q, pt, bearings_body=b,
                             altitude=p[:, 2], thrust_n=np.full(T, 14.7),
                             body_rates=np.zeros((T, 3)), phase=phase)
    assert counts["/uav/pose"] == T and counts["/uav/bearing"] == T - 1
    assert counts["/mission"] == 2 and counts["/command"] == T
    summary, msgs = read_all(tmp_path / "land.mcap")
    assert summary.statistics.message_count == sum(counts.values())
    assert summary.statistics.message_end_time == round(4.9 * 1e9)


def test_formation_and_tilting_helpers(tmp_path):
    T, n = 5, 3
    t = np.arange(T) * 0.1
    P = np.random.default_rng(1).normal(size=(T, n, 3))
    c = log_formation_run(tmp_path / "f.mcap", t, P, yaws=np.zeros((T, n)),
                          edges=[(0, 1), (1, 2)], references=P[-1])
    assert c["/agent0/pose"] == T and c["/bearings"] == T and c["/tf"] == T * n
    c = log_tilting_run(tmp_path / "t.mcap", t, P[:, 0], np.tile([1.0, 0, 0, 0], (T, 1)),
                        p_ref=P[:, 1], commands=np.ones((T, 6)))
    assert c["/uav/pose"] == T and c["/command"] == T
    with pytest.raises(InvalidInputError, match="edge"):
        log_formation_run(tmp_path / "g.mcap", t, P, edges=[(0, 5)])


def test_bad_input_is_typed(tmp_path):
    with McapLogger(tmp_path / "x.mcap") as log:
        with pytest.raises(InvalidInputError, match="3 components"):
            log.log_pose("/a", 0.0, [1, 2])
        with pytest.raises(InvalidInputError, match="finite"):
            log.log_scalar("/s", 0.0, float("nan"))
        with pytest.raises(InvalidInputError, match="timestamp"):
            log.log_scalar("/s", -1.0, 1.0)
        log.log_scalar("/s", 0.0, 1.0)
        with pytest.raises(InvalidInputError, match="schema"):
            log.log_vector("/s", 0.0, [1, 2, 3])
        # NaN/inf and non-numbers in a pose, transform or vector (JSON has no NaN)
        nan = float("nan")
        with pytest.raises(InvalidInputError, match="p must be finite"):
            log.log_pose("/p", 0.0, [nan, 0, 0])
        with pytest.raises(InvalidInputError, match="q must be finite"):
            log.log_pose("/p", 0.0, [0, 0, 0], [1, 0, float("inf"), 0])
        with pytest.raises(InvalidInputError, match="non-zero quaternion"):
            log.log_transform(0.0, "world", "uav", [0, 0, 0], [0, 0, 0, 0])
        with pytest.raises(InvalidInputError, match="v must be finite"):
            log.log_vector("/v", 0.0, [0, nan, 0])
        with pytest.raises(InvalidInputError, match="3 numbers"):
            log.log_vector("/v", 0.0, "abc")
        log.log_vector("/v", 0.0, [0, 1, 0])  # the logger still works after refusing


def test_hmas_media_writes_mcap_and_gif_from_stored_landing_results(tmp_path):
    """The trace layout of hmas.scenarios.landing.run_mission (phase stored as an index)."""
    from hmas.cli import main

    T = 8
    t = np.linspace(0, 0.7, T)
    p = np.c_[t, 0 * t, 2 - t]
    pt = np.c_[t + 0.1, 0 * t, 0 * t]
    trace = {"t": t.tolist(), "p": p.tolist(), "p_t": pt.tolist(),
             "p_r_hat": (p - pt).tolist(), "f_z": [14.7] * T, "w_d": [[0, 0, 0]] * T,
             "w": [[0, 0, 0]] * T, "phase": [2] * 4 + [3] * 4, "solve_ms": [1.0] * T}
    d = tmp_path / "run" / "landing"
    d.mkdir(parents=True)
    (d / "results.json").write_text(json.dumps({"simulation": {"landed": True,
                                                               "trace": trace},
                                                "experiment": None}))
    assert main(["media", str(tmp_path / "run"), "--gif-only"]) == 0
    assert (d / "landing_simulation.gif").exists()
    summary, msgs = read_all(d / "landing_simulation.mcap")
    counts = {summary.channels[c].topic: n
              for c, n in summary.statistics.channel_message_counts.items()}
    assert counts["/uav/pose"] == T and counts["/estimate/target"] == T
    assert counts["/mission"] == 2  # tracking -> landing
    est = [m for tp, _, _, m in msgs if tp == "/estimate/target"][0]
    pos = est["entities"][0]["spheres"][0]["pose"]["position"]
    assert np.isclose(pos["x"], pt[0, 0])  # p - p_r_hat = the platform


def test_tilting_media_from_stored_traces(tmp_path):
    from hmas.interop.results_media import tilting_media

    t = np.linspace(0, 1, 6)
    traces = {"table_4_4/NMPC/1": {"t": t.tolist(), "xy": np.c_[np.cos(t), np.sin(t)].tolist(),
                                   "e_p_cm": [1.0] * 6},
              "table_4_4/FL/1": {"t": t.tolist()}}  # no xy: skipped
    out = tilting_media(traces, tmp_path, formats=("gif",))
    assert [p.name for p in out] == ["tilting_table_4_4_NMPC_1.gif"]
