"""``hmas reproduce`` / ``hmas report`` with toy experiments registered by the test."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

import campaign_toys as toys
from hmas.campaign import CampaignOptions
from hmas.cli import main
from hmas.cli.reproduce import load_config_file, reproduce, resolve_names
from hmas.errors import InvalidConfigError
from hmas.scenarios.registry import EXPERIMENT_MODULES, get_experiment, unregister

SERIAL = CampaignOptions(backend="serial", progress=False)


@pytest.fixture()
def toy():
    toys.register_toy()
    toys.register_boom()
    yield toys.TOY_NAME
    unregister(toys.TOY_NAME)
    unregister("toy_boom")


def _quiet(*args: str) -> list[str]:
    return [*args, "--backend", "serial", "--no-progress"]


def test_reproduce_runs_and_reports(tmp_path, toy):
    out, status = reproduce([toy], out=tmp_path / "o", quick=True, seed=3, options=SERIAL)
    assert status == {toy: "ok"}
    sub = out / toy
    results = json.loads((sub / "results.json").read_text())
    meta = json.loads((sub / "meta.json").read_text())
    assert results["n_ok"] == 12  # the quick size
    assert meta["seed"] == 3 and meta["quick"] is True and meta["config"]["runs"] == 12
    assert meta["campaigns"][0]["name"] == "toy/main" and meta["failed_runs"] == 0
    assert meta["versions"]["numpy"]
    assert json.loads((out / "status.json").read_text()) == {toy: "ok"}
    md = (out / "report.md").read_text()
    assert "## Toy experiment" in md
    status_row = next(ln for ln in md.splitlines() if ln.startswith("| toy | "))
    assert "reproduced 1" in status_row and "| 1 | 0 | 1 | 0 | 0 |" in status_row
    assert f"{results['mean_x']:.4g}" in md  # the number comes from results.json
    assert "toy/main" in md and "Parameters" in md
    summ = json.loads((out / "summary.json").read_text())
    assert summ["experiments"][toy]["verdicts"]["reproduced"] == 1
    assert summ["total"]["holds"] == 1 and summ["experiments"][toy]["failed_runs"] == 0


def test_cli_exit_codes_and_output(tmp_path, toy, capsys):
    d = tmp_path / "c"
    assert main(_quiet("reproduce", toy, "--out", str(d), "--runs", "5")) == 0
    text = capsys.readouterr().out
    line = next(ln for ln in text.splitlines() if ln.startswith("toy: "))
    assert line == "toy: reproduced 1 · claims held 1 · info 1", line
    assert f"results: {d.resolve()}" in text
    assert json.loads((d / toy / "meta.json").read_text())["config"]["runs"] == 5


def test_failed_runs_make_the_exit_code_nonzero(tmp_path, toy, capsys):
    cfg = tmp_path / "f.toml"
    cfg.write_text("[toy]\nruns = 10\nfail = [1, 3]\n")
    d = tmp_path / "f"
    assert main(_quiet("reproduce", toy, "--out", str(d), "--config", str(cfg))) == 1
    assert "toy: failed: 2 of 10 runs failed" in capsys.readouterr().out
    assert json.loads((d / toy / "results.json").read_text())["n_ok"] == 8
    md = (d / "report.md").read_text()
    assert "failed: 2 of 10 runs failed" in md and "| 2 / 10 |" in md
    assert "toy/main run 1`: ValueError: toy failure of run 1" in md


def test_an_experiment_that_raises_does_not_stop_the_others(tmp_path, toy):
    out, status = reproduce(["toy_boom", toy], out=tmp_path / "b", quick=True, options=SERIAL)
    assert status["toy_boom"].startswith("failed: RuntimeError: toy experiment exploded")
    assert status[toy] == "ok"
    assert "exploded" in (out / "toy_boom" / "error.txt").read_text()
    md = (out / "report.md").read_text()
    assert "toy_boom" in md and "no stored results" in md and "## Toy experiment" in md


@pytest.mark.parametrize("toml, words", [
    ("[toy]\nrnus = 3\n", ["rnus", "accepted", "runs"]),
    ("[toy]\nruns = 'many'\n", ["[toy].runs", "expected int", "str"]),
    ("[toy]\nmu = true\n", ["[toy].mu", "expected float"]),
    ("[toy.noise]\nsgima = 2.0\n", ["[toy].noise", "sgima", "sigma"]),
    ("[toy]\nnoise = 3\n", ["[toy].noise", "expected dict"]),
    ("[tyo]\nruns = 3\n", ["[tyo]", "unknown table"]),
    ("toy = 3\n", ["[toy]", "must be a table"]),
    ("[toy\n", ["malformed TOML"]),
])
def test_config_errors_name_the_key(tmp_path, toy, capsys, toml, words):
    cfg = tmp_path / "bad.toml"
    cfg.write_text(toml)
    d = tmp_path / "never"
    assert main(_quiet("reproduce", toy, "--out", str(d), "--config", str(cfg))) == 2
    err = capsys.readouterr().err
    assert err.startswith("hmas: error:") and err.count("\n") == 1
    for w in words:
        assert w in err
    assert not d.exists()  # validated before anything ran


def test_config_file_sets_nested_values(tmp_path, toy):
    cfg = tmp_path / "ok.toml"
    cfg.write_text("[toy]\nruns = 4\nmu = 1\n[toy.noise]\nsigma = 0.5\n")
    assert load_config_file(cfg) == {"toy": {"runs": 4, "mu": 1, "noise": {"sigma": 0.5}}}
    out, _ = reproduce([toy], out=tmp_path / "n", config_file=cfg, options=SERIAL)
    meta = json.loads((out / toy / "meta.json").read_text())
    assert meta["config"]["noise"] == {"sigma": 0.5} and meta["config"]["mu"] == 1.0


def test_overrides_apply_over_the_config_file_and_are_validated(tmp_path, toy):
    cfg = tmp_path / "ok.toml"
    cfg.write_text("[toy]\nruns = 4\nmu = 1\n")
    out, _ = reproduce([toy], out=tmp_path / "o", config_file=cfg, options=SERIAL,
                       overrides={toy: {"mu": 2.5}})
    meta = json.loads((out / toy / "meta.json").read_text())
    assert meta["config"]["mu"] == 2.5 and meta["config"]["runs"] == 4
    with pytest.raises(InvalidConfigError, match="sgima"):
        reproduce([toy], out=tmp_path / "p", options=SERIAL, overrides={toy: {"sgima": 1.0}})


def test_plant_flag_accepts_only_known_plants(capsys):
    with pytest.raises(SystemExit) as exc:  # argparse rejects it before anything runs
        main(_quiet("reproduce", "landing", "--plant", "gazebo"))
    assert exc.value.code == 2 and "invalid choice" in capsys.readouterr().err


def test_resume_needs_out_and_unknown_names_are_errors(toy, capsys):
    assert main(_quiet("reproduce", toy, "--resume")) == 2
    assert "--resume needs --out" in capsys.readouterr().err
    assert main(_quiet("reproduce", toy, "--workers", "0")) == 2
    assert "workers must be an integer >= 1" in capsys.readouterr().err
    assert main(["reproduce", toy, "--backend", "process", "--address", "tcp://x:1"]) == 2
    assert "only used with the dask backend" in capsys.readouterr().err
    with pytest.raises(InvalidConfigError, match="accepted: formation, localization"):
        resolve_names(["formaton"])
    names = resolve_names(["all", toy])
    assert names[:len(EXPERIMENT_MODULES)] == list(EXPERIMENT_MODULES)
    assert toy in names and len(set(names)) == len(names)


def test_thesis_names_the_four_chapter_experiments_in_order():
    assert resolve_names(["landing_outdoor", "thesis", "landing"]) == [
        "landing_outdoor", "formation", "localization", "tilting", "landing"]
    chapters = {n: get_experiment(n).chapter for n in resolve_names(["thesis"])}
    assert sorted(chapters.values()) == ["2", "3", "4", "5"]


def test_resume_through_reproduce_reuses_stored_runs(tmp_path, toy):
    d = tmp_path / "r"
    reproduce([toy], out=d, options=SERIAL)
    first = json.loads((d / toy / "results.json").read_text())
    reproduce([toy], out=d, options=CampaignOptions(backend="serial", resume=True,
                                                    progress=False))
    meta = json.loads((d / toy / "meta.json").read_text())
    assert meta["campaigns"][0]["computed"] == 0
    assert json.loads((d / toy / "results.json").read_text())["mean_x"] == first["mean_x"]


def test_report_rebuilds_from_stored_results(tmp_path, toy, capsys):
    d = tmp_path / "rep"
    reproduce([toy], out=d, quick=True, options=SERIAL)
    before = (d / "report.md").read_text().splitlines()[3:]  # after the "Built ..." line
    (d / "report.md").unlink()
    (d / "report.html").unlink()
    assert main(["report", str(d)]) == 0
    assert "report.html" in capsys.readouterr().out
    assert (d / "report.md").read_text().splitlines()[3:] == before
    assert (d / "report.html").is_file()
    assert main(["report", str(tmp_path / "nope")]) == 2


def test_default_out_dir_is_timestamped(tmp_path, toy, monkeypatch, capsys):
    monkeypatch.chdir(tmp_path)
    assert main(_quiet("reproduce", toy, "--quick")) == 0
    dirs = list((tmp_path / "hmas-results").iterdir())
    assert len(dirs) == 1 and dirs[0].name[:8].isdigit()
    assert str(dirs[0].resolve()) in capsys.readouterr().out
    assert Path(dirs[0] / "report.html").is_file()


def test_asking_for_one_experiment_imports_only_its_modules():
    """A run of one experiment does not pay for importing the others (nor scipy.stats)."""
    import subprocess
    import sys

    code = ("import sys; from hmas.scenarios.registry import available_experiments; "
            "a = available_experiments(['tilting']); "
            "print(a, 'hmas.scenarios.landing' in sys.modules, 'scipy.stats' in sys.modules)")
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                         check=True).stdout.split()
    assert out == ["{'tilting':", "'ok'}", "False", "False"]
