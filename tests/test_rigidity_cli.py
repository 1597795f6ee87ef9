"""``hmas rigidity FILE [--json]``: bundled examples and the error contract (one line, exit 2)."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest

from hmas.cli import main
from hmas.rigidity.io import bundled_frameworks

REQUIRED_KEYS = {"infinitesimally_rigid", "rank", "kernel_dim", "trivial_dim", "n_agents",
                 "n_edges"}

GOOD_TOML = """
name = "triangle"
edges = [[0, 1], [1, 0], [1, 2], [2, 1], [0, 2], [2, 0]]
[[agents]]
name = "u0"
kind = "uav"
position = [0, 0, 0]
[[agents]]
name = "u1"
kind = "uav"
position = [2, 0, 0.5]
quaternion = [1, 0, 0, 0]
[[agents]]
name = "g0"
S_p = [[1, 0], [0, 1], [0, 0]]
S_o = [[0], [0], [1]]
position = [0.5, 1.5, 0]
yaw = 0.4
"""


def _agents_json(agents, edges, **extra):
    return json.dumps({"agents": agents, "edges": edges, **extra})


A3 = [{"kind": "R3", "position": [0, 0, 0]}, {"kind": "R3", "position": [1, 0, 0]},
      {"kind": "R3", "position": [0, 1, 0]}]

MALFORMED = {
    "bad_toml.toml": "agents = [[[",
    "bad_json.json": '{"agents": [',
    "not_utf8.json": b"\xff\xfe{\x00",
    "top_list.json": "[1, 2, 3]",
    "unknown_kind.json": _agents_json([{**A3[0], "kind": "hovercraft"}] + A3[1:], [[0, 1]]),
    "non_unit_quat.json": _agents_json([{**A3[0], "kind": "uav", "quaternion": [1, 1, 0, 0]}]
                                       + A3[1:], [[0, 1], [1, 2]]),
    "coincident.json": _agents_json([A3[0], {**A3[1], "position": [0, 0, 0]}, A3[2]],
                                    [[0, 1], [1, 2]]),
    "disconnected.json": _agents_json(A3 + [{"kind": "R3", "position": [5, 5, 5]}],
                                      [[0, 1], [1, 2]]),
    "unknown_key.json": _agents_json(A3, [[0, 1]], colour="red"),
    "unknown_agent_key.json": _agents_json([{**A3[0], "velocity": [1, 0, 0]}] + A3[1:],
                                           [[0, 1]]),
    "bad_position.json": _agents_json([{**A3[0], "position": ["a", "b", "c"]}] + A3[1:],
                                      [[0, 1]]),
    "nan_position.json": '{"agents": [{"position": [NaN, 0, 0]}, {"position": [1, 0, 0]}],'
                         ' "edges": [[0, 1]]}',
    "bad_yaw.json": _agents_json([{**A3[0], "kind": "ugv", "yaw": "north"}] + A3[1:],
                                 [[0, 1], [1, 2]]),
    "ragged_S_p.json": _agents_json([{"S_p": [[1, 0], [0]], "position": [0, 0, 0]}] + A3[1:],
                                    [[0, 1], [1, 2]]),
    "wide_S_p.json": _agents_json([{"S_p": [[1, 0, 0, 0]] * 3, "position": [0, 0, 0]}]
                                  + A3[1:], [[0, 1]]),
    "edge_out_of_range.json": _agents_json(A3, [[0, 7]]),
    "self_loop.json": _agents_json(A3, [[1, 1]]),
    "duplicate_edge.json": _agents_json(A3, [[0, 1], [0, 1], [1, 2]]),
    "no_edges.json": _agents_json(A3, []),
    "one_agent.json": _agents_json(A3[:1], [[0, 0]]),
    "unknown_name.json": _agents_json([{**a, "name": f"n{k}"} for k, a in enumerate(A3)],
                                      [["n0", "zz"]]),
    "wrong_suffix.yaml": "agents: []",
}


def _write(tmp_path, name, content):
    f = tmp_path / name
    if isinstance(content, bytes):
        f.write_bytes(content)
    else:
        f.write_text(content)
    return f


@pytest.mark.parametrize("name", sorted(bundled_frameworks()))
def test_every_bundled_example_runs_with_json(name, capsys):
    assert main(["rigidity", name, "--json"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert REQUIRED_KEYS <= set(out)
    assert out["kernel_dim"] == out["n_commands"] - out["rank"]
    if name.startswith("fig2_2"):
        # Fig. 2.2: (a)-(c) bearing flexible, (d)-(f) bearing rigid
        assert out["infinitesimally_rigid"] is (name[-1] in "def")
        assert out["n_agents"] == 3


def test_text_summary_and_motions(tmp_path, capsys):
    f = _write(tmp_path, "tri.toml", GOOD_TOML)
    assert main(["rigidity", str(f)]) == 0
    text = capsys.readouterr().out
    assert "RIGID" in text and "rank B_G" in text
    assert main(["rigidity", "fig2_2a"]) == 0
    text = capsys.readouterr().out
    assert "FLEXIBLE" in text
    assert any(f"a{k}.v_" in text.splitlines()[-1] for k in range(3))  # labelled by agent
    assert main(["rigidity", str(f), "--json", "--motions", "--method", "sparse"]) == 0
    out = json.loads(capsys.readouterr().out)
    assert out["method"] == "sparse" and out["n_commands"] == 15
    assert len(out["trivial_basis"]) == out["trivial_dim"]
    assert out["command_labels"][:3] == ["u0.v_x", "u0.v_y", "u0.v_z"]


@pytest.mark.parametrize("name", sorted(MALFORMED))
def test_malformed_file_is_one_line_exit_2(name, tmp_path, capsys):
    f = _write(tmp_path, name, MALFORMED[name])
    code = main(["rigidity", str(f)])
    err = capsys.readouterr().err
    assert code == 2
    assert err.startswith("hmas: error: ") and err.count("\n") == 1, err
    assert "Traceback" not in err


@pytest.mark.parametrize("name,words", [
    ("unknown_kind.json", "accepted kinds"),
    ("non_unit_quat.json", "unit quaternion"),
    ("coincident.json", "same position"),
    ("disconnected.json", "connected"),
    ("unknown_key.json", "accepted"),
    ("bad_toml.toml", "malformed TOML"),
    ("bad_json.json", "malformed JSON"),
])
def test_error_messages_say_what_is_wrong(name, words, tmp_path, capsys):
    main(["rigidity", str(_write(tmp_path, name, MALFORMED[name]))])
    assert words in capsys.readouterr().err


@pytest.mark.parametrize("name", ["bad_toml.toml", "coincident.json"])
def test_subprocess_error_has_no_traceback(name, tmp_path):
    f = _write(tmp_path, name, MALFORMED[name])
    r = subprocess.run([sys.executable, "-m", "hmas", "rigidity", str(f)], capture_output=True,
                       text=True, timeout=120)
    assert r.returncode == 2
    assert r.stdout == ""
    assert len(r.stderr.splitlines()) == 1 and "Traceback" not in r.stderr


def test_subprocess_json_output():
    r = subprocess.run([sys.executable, "-m", "hmas", "rigidity", "fig2_2e", "--json"],
                       capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stderr
    out = json.loads(r.stdout)
    assert out["infinitesimally_rigid"] is True and out["trivial_dim"] == 4
