"""The CLI error contract, as a new user meets it: every bad input gives one clear line on
stderr (``hmas: error: ...``; argparse usage errors: the usage, then one error line) and exit
code 2, never a traceback, and nothing is written for a rejected command."""

import json

import pytest

from hmas.cli import main


def _one_error_line(capsys) -> str:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("hmas: error: "), err
    return err


def _usage_error(capsys, argv) -> str:
    with pytest.raises(SystemExit) as exc:
        main(argv)
    assert exc.value.code == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.startswith("usage: hmas")
    last = err.strip().splitlines()[-1]
    assert last.startswith("hmas") and ": error: " in last, err
    return last


# ----------------------------------------------------------------------------- rigidity

def _framework(tmp_path, positions, name="fw.json"):
    f = tmp_path / name
    f.write_text(json.dumps({
        "edges": [[0, 1], [1, 2], [2, 0]],
        "agents": [{"kind": "point3", "position": p} for p in positions]}))
    return f


def test_rigidity_huge_coordinates_are_rejected_not_a_traceback(tmp_path, capsys):
    # 1e308 used to overflow the coincidence test and end in an IndexError traceback (exit 1)
    f = _framework(tmp_path, [[1e308, 0, 0], [-1e308, 0, 0], [0, 1, 0]])
    assert main(["rigidity", str(f)]) == 2
    err = _one_error_line(capsys)
    assert "accepted: |coordinate| <=" in err


def test_rigidity_ordinary_coordinates_still_work(tmp_path, capsys):
    f = _framework(tmp_path, [[0, 0, 0], [1, 0, 0], [0, 1, 0]])
    assert main(["rigidity", str(f)]) == 0
    assert "verdict:" in capsys.readouterr().out


def test_rigidity_on_a_directory_says_so(tmp_path, capsys):
    assert main(["rigidity", str(tmp_path)]) == 2
    assert "is a directory" in _one_error_line(capsys)


@pytest.mark.parametrize("text, expected", [
    ("{", "malformed JSON"),
    ("[1, 2]", "top level must be an object"),
    ('{"agents": []}', "'agents' must be a list"),
])
def test_rigidity_bad_files(tmp_path, capsys, text, expected):
    f = tmp_path / "bad.json"
    f.write_text(text)
    assert main(["rigidity", str(f)]) == 2
    assert expected in _one_error_line(capsys)


def test_rigidity_bad_method_is_a_usage_error(capsys):
    assert "invalid choice" in _usage_error(capsys, ["rigidity", "--method", "nope", "fig2_2a"])


# ----------------------------------------------------------------------------- bare commands

def test_bare_hmas_is_a_usage_error(capsys):
    assert "required: COMMAND" in _usage_error(capsys, [])


def test_bare_mavlink_is_a_usage_error(capsys):
    pytest.importorskip("pymavlink")
    assert "required: SUBCOMMAND" in _usage_error(capsys, ["mavlink"])


# ----------------------------------------------------------------------------- reproduce

@pytest.mark.parametrize("toml, expected", [
    ("[landing]\ntracking_duration = nan\n", "expected a finite number"),
    ("[landing]\ntracking_duration = -5.0\n", "tracking_duration: must be > 0.0"),
    ("[landing]\nsim_start = [1, \"a\"]\n", "expected a list of finite numbers"),
    ("[landing]\nsim_start = [1.0, 2.0, 3.0]\n", "sim_start: expected 2 values, got 3"),
    ("[landing]\nplant = \"gazebo\"\n", "accepted: 'hmas', 'rotorpy'"),
    ("[landing]\nbearing_dropout_prob = 1.5\n", "bearing_dropout_prob: must be <= 1.0"),
    ("[landing]\nnosuch = 1\n", "unknown key 'nosuch'"),
    ("[nosuch]\nx = 1\n", "unknown table [nosuch]"),
    ("[landing\n", "malformed TOML"),
])
def test_reproduce_bad_config_exits_2_before_creating_anything(tmp_path, capsys, toml, expected):
    # before the Experiment.check hook, NaN / negative / wrong-length values were accepted and
    # the campaign runs failed one by one (exit 1, folder and report written)
    cfg = tmp_path / "c.toml"
    cfg.write_text(toml)
    out = tmp_path / "out"
    assert main(["reproduce", "landing", "--quick", "--no-progress", "--out", str(out),
                 "--config", str(cfg)]) == 2
    assert expected in _one_error_line(capsys)
    assert not out.exists()


def test_reproduce_missing_config_file(tmp_path, capsys):
    assert main(["reproduce", "landing", "--config", str(tmp_path / "none.toml"),
                 "--out", str(tmp_path / "o")]) == 2
    assert "file not found" in _one_error_line(capsys)


def test_landing_defaults_and_quick_pass_the_value_checks():
    from hmas.scenarios.landing import DEFAULTS, QUICK, check_config

    check_config(dict(DEFAULTS))
    check_config({**DEFAULTS, **QUICK})


def test_registry_rejects_non_finite_floats_for_every_experiment():
    from hmas.errors import InvalidConfigError
    from hmas.scenarios.registry import validate_config

    with pytest.raises(InvalidConfigError, match="finite"):
        validate_config({"x": 1.0}, {"x": float("inf")}, "[toy]")
    with pytest.raises(InvalidConfigError, match="finite"):
        validate_config({"v": [0.0, 1.0]}, {"v": [0.0, float("nan")]}, "[toy]")
    assert validate_config({"v": [0.0, 1.0]}, {"v": [2, 3.5]}, "[toy]") == {"v": [2, 3.5]}
    assert validate_config({"names": ["a"]}, {"names": ["b", "c"]}, "[toy]")["names"] == \
        ["b", "c"]


# ----------------------------------------------------------------------------- report, media

def test_report_on_an_empty_folder_is_an_error_and_writes_nothing(tmp_path, capsys):
    # it used to write an empty report.html/report.md/summary.json into any folder, exit 0
    assert main(["report", str(tmp_path)]) == 2
    assert "holds no results of hmas reproduce" in _one_error_line(capsys)
    assert list(tmp_path.iterdir()) == []


def test_report_on_a_file_or_missing_folder(tmp_path, capsys):
    f = tmp_path / "x.json"
    f.write_text("{}")
    assert main(["report", str(f)]) == 2
    assert "is not a folder" in _one_error_line(capsys)
    assert main(["report", str(tmp_path / "nope")]) == 2
    assert "no such results folder" in _one_error_line(capsys)


def test_media_on_an_empty_folder_is_an_error(tmp_path, capsys):
    pytest.importorskip("hmas.interop.results_media")
    assert main(["media", str(tmp_path)]) == 2
    assert "holds no results of hmas reproduce" in _one_error_line(capsys)


# ----------------------------------------------------------------------------- bench, mavlink

def test_bench_unknown_name_lists_the_accepted_ones(capsys):
    assert main(["bench", "--quick", "--only", "nosuch"]) == 2
    err = _one_error_line(capsys)
    assert "unknown benchmark(s) ['nosuch']; accepted:" in err and "rigidity_sparse_n10" in err


def test_mavlink_land_bad_connection_string(capsys):
    pytest.importorskip("pymavlink")
    assert main(["mavlink", "land", "--connection", "nonsense"]) == 2
    err = _one_error_line(capsys)
    assert "malformed connection string 'nonsense'; accepted: udpin:HOST:PORT" in err


def test_mavlink_land_port_out_of_range(capsys):
    pytest.importorskip("pymavlink")
    assert main(["mavlink", "land", "--connection", "udpin:127.0.0.1:99999"]) == 2
    assert "out of range 1..65535" in _one_error_line(capsys)


# ----------------------------------------------------------------------------- output paths

def test_bench_json_path_is_checked_before_measuring(tmp_path, capsys):
    # a directory or a missing folder used to end in a traceback after all the measurements
    assert main(["bench", "--quick", "--only", "rigidity_sparse_n10", "--json",
                 str(tmp_path)]) == 2
    assert "is a directory" in _one_error_line(capsys)
    assert main(["bench", "--quick", "--only", "rigidity_sparse_n10", "--json",
                 str(tmp_path / "no" / "b.json")]) == 2
    assert "does not exist" in _one_error_line(capsys)


def test_reproduce_out_that_is_a_file(tmp_path, capsys):
    f = tmp_path / "afile"
    f.write_text("x")
    assert main(["reproduce", "landing", "--quick", "--out", str(f)]) == 2
    assert "is a file" in _one_error_line(capsys)


@pytest.mark.parametrize("cmd", [["land", "--connection", "udpin:127.0.0.1:14999"],
                                 ["sim", "--connection", "udpout:127.0.0.1:14999"]])
@pytest.mark.parametrize("flag", ["--summary", "--log-mcap"])
def test_mavlink_output_paths_are_checked_before_the_run(tmp_path, capsys, cmd, flag):
    pytest.importorskip("pymavlink")
    assert main(["mavlink", *cmd, flag, str(tmp_path)]) == 2
    assert "is a directory" in _one_error_line(capsys)


def test_rigidity_two_coordinates_only_for_planar_agents(tmp_path, capsys):
    # a 3D agent given [x, y] used to be put at z = 0 silently
    f = _framework(tmp_path, [[0, 0], [1, 0, 0], [0, 1, 5]])
    assert main(["rigidity", str(f)]) == 2
    assert "has 2 coordinates but the agent (point3) moves along z" in _one_error_line(capsys)
    g = tmp_path / "planar.json"
    g.write_text(json.dumps({"edges": [[0, 1], [1, 2], [2, 0]], "agents": [
        {"kind": "point2", "position": p} for p in ([0, 0], [1, 0], [0, 1])]}))
    assert main(["rigidity", str(g)]) == 0


def test_reproduce_absurd_worker_count_and_retry_without_resume(tmp_path, capsys):
    out = tmp_path / "o"
    assert main(["reproduce", "landing", "--quick", "--out", str(out), "--workers", "99999"]) == 2
    assert "local processes is too many" in _one_error_line(capsys)
    assert main(["reproduce", "landing", "--quick", "--out", str(out), "--retry-failed"]) == 2
    assert "needs resume" in _one_error_line(capsys)
    assert not out.exists()


@pytest.mark.parametrize("argv, expected", [
    (["land", "--connection", "udpin:127.0.0.1:14998", "--rate", "0"], "rate must be"),
    (["land", "--connection", "udpin:127.0.0.1:14998", "--duration", "-5"], "--duration must"),
    (["sim", "--connection", "udpout:127.0.0.1:14997", "--start", "0", "0", "nan"],
     "must be finite"),
    (["sim", "--connection", "udpout:127.0.0.1:14997", "--seed", "-1"], "seed must be"),
    (["sim", "--connection", "udpout:127.0.0.1:14997", "--target-speed", "-1"],
     "path speed must be"),
])
def test_mavlink_bad_numbers_fail_before_connecting(capsys, argv, expected):
    # --rate 0 was a ZeroDivisionError traceback, --start nan and --seed -1 ValueError
    # tracebacks, --duration -5 waited for a heartbeat first
    pytest.importorskip("pymavlink")
    assert main(["mavlink", *argv]) == 2
    assert expected in _one_error_line(capsys)
