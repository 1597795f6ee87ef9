"""Early, typed validation of the ``formation`` and ``localization`` configurations.

Every bad value in a ``--config`` file must stop ``hmas reproduce`` with exit code 2 and one
line on stderr naming the key (and what is accepted) before anything is created or run; the
defaults and the ``--quick`` configurations must pass. No thesis number is checked here.
"""

import copy
import subprocess
import sys

import pytest

from hmas.campaign import CampaignOptions
from hmas.cli import main
from hmas.errors import InvalidConfigError
from hmas.scenarios.registry import ExperimentContext, get_experiment


def _toml_value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


def _write_config(path, name: str, table: dict) -> None:
    flat = {k: v for k, v in table.items() if not isinstance(v, dict)}
    lines = [f"[{name}]"] + [f"{k} = {_toml_value(v)}" for k, v in flat.items()]
    for sub, inner in table.items():
        if isinstance(inner, dict):
            lines.append(f"[{name}.{sub}]")
            lines += [f"{k} = {_toml_value(v)}" for k, v in inner.items()]
    path.write_text("\n".join(lines) + "\n")


def _one_error_line(capsys) -> str:
    captured = capsys.readouterr()
    err = captured.err
    assert "Traceback" not in err
    assert err.count("\n") == 1 and err.startswith("hmas: error: "), err
    return err


FORMATION_BAD = [
    # (overrides, key named in the message, text of the bad value)
    ({"runs": -3}, "runs", "-3"),
    ({"runs": 0}, "runs", "0"),
    ({"n_cal": -1}, "n_cal", "-1"),
    ({"max_refine": -1}, "max_refine", "-1"),
    ({"max_iter": 0}, "max_iter", "0"),
    ({"figure_runs": -1}, "figure_runs", "-1"),
    ({"sigma_deg": -1.0}, "sigma_deg", "-1"),
    ({"threshold_deg": 0.0}, "threshold_deg", "0"),
    ({"threshold_deg": 180.0}, "threshold_deg", "180"),
    ({"dt": 0.0}, "dt", "0"),
    ({"dt": -0.05}, "dt", "-0.05"),
    ({"dt": 400.0}, "dt", "400"),  # dt >= horizon (300 s)
    ({"horizon": -10.0}, "horizon", "-10"),
    ({"noise_model": "gauss"}, "noise_model", "'gauss'"),
    ({"sa_scaling": "quadratic"}, "sa_scaling", "'quadratic'"),
    ({"ma_ugv_law": "bogus"}, "ma_ugv_law", "'bogus'"),
    ({"ugv_graph": "star"}, "ugv_graph", "'star'"),
    ({"k_c_min": 5.0, "k_c_max": 1.0}, "k_c_min", "5"),
    ({"k_c_min": 0.0}, "k_c_min", "0"),
    ({"k_c_init": 20.0}, "k_c_init", "20"),
    ({"ugv_side": 0.0}, "ugv_side", "0"),
    ({"uav_radius": -1.0}, "uav_radius", "-1"),
    ({"uav_height": 0.0}, "uav_height", "0"),
    ({"init_half_width": 0.0}, "init_half_width", "0"),
    ({"yaw0_deg": -5.0}, "yaw0_deg", "-5"),
    ({"min_separation": -0.1}, "min_separation", "-0.1"),
    ({"min_separation": 4.0}, "min_separation", "4"),  # > init_half_width / 2 = 3 m
    ({"ma_k_ugv": 0.0}, "ma_k_ugv", "0"),
    ({"ma_k_uav": -2.0}, "ma_k_uav", "-2"),
    ({"ma_kp": -0.1}, "ma_kp", "-0.1"),
    ({"ma_i_limit": -1.0}, "ma_i_limit", "-1"),
    ({"match_tol": 0.0}, "match_tol", "0"),
    ({"match_tol": 1.5}, "match_tol", "1.5"),
    ({"runs": 2.5}, "runs", "float"),  # type check of the registry
    ({"trials": 0}, "trials", "unknown key"),
]

LOCALIZATION_BAD = [
    ({"runs": -3}, "runs", "-3"),
    ({"runs": 0}, "runs", "0"),
    ({"runs": 1}, "runs", "1"),  # the empirical covariance needs N - 1 >= 1
    ({"sigma_deg": -1.0}, "sigma_deg", "-1"),
    ({"sigma_deg": 0.0}, "sigma_deg", "0"),
    ({"sigma_deg": 200.0}, "sigma_deg", "200"),
    ({"eps": 0.0}, "eps", "0"),
    ({"max_iter": 0}, "max_iter", "0"),
    ({"noise_model": "gauss"}, "noise_model", "'gauss'"),
    ({"active_sensing": {"gain": 0.0}}, "gain", "0"),
    ({"active_sensing": {"gain": -0.002}}, "gain", "-0.002"),
    ({"active_sensing": {"period": 0.0}}, "period", "0"),
    ({"active_sensing": {"period": -0.1}}, "period", "-0.1"),
    ({"active_sensing": {"duration": 0.0}}, "duration", "0"),
    ({"active_sensing": {"duration": 0.05}}, "duration", "0.05"),  # < period (0.1 s)
    ({"active_sensing": {"reward": "entropy"}}, "reward", "'entropy'"),
    ({"active_sensing": {"horizon": 3.0}}, "horizon", "unknown key"),
    ({"trials": 0}, "trials", "unknown key"),
]


def _cases(name, bad):
    return [pytest.param(name, over, key, text, id=f"{name}-{key}-{text}")
            for over, key, text in bad]


@pytest.mark.parametrize("name, overrides, key, text", _cases("formation", FORMATION_BAD))
def test_bad_value_exits_2_with_one_line_naming_the_key(tmp_path, capsys, monkeypatch, name,
                                                       overrides, key, text):
    monkeypatch.chdir(tmp_path)  # the default (timestamped) output folder would land here
    cfg = tmp_path / "bad.toml"
    _write_config(cfg, name, overrides)
    out = tmp_path / "out"
    assert main(["reproduce", name, "--config", str(cfg), "--out", str(out)]) == 2
    err = _one_error_line(capsys)
    assert key in err and text in err, err
    # what is accepted ("must be >= 1" for a bound of the formation config dialect)
    assert "accepted" in err or "expected" in err or (
        name == "formation" and "must be" in err), err
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


@pytest.mark.parametrize("name, overrides, key, text", _cases("localization", LOCALIZATION_BAD))
def test_localization_bad_value_exits_2_naming_the_key_and_what_is_accepted(
        tmp_path, capsys, monkeypatch, name, overrides, key, text):
    # localization is checked by hmas.scenarios.config (one dialect), whose range messages
    # read "<key>: must be >= 2 (<doc>), got -3": the bound stated is what is accepted
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "bad.toml"
    _write_config(cfg, name, overrides)
    out = tmp_path / "out"
    assert main(["reproduce", name, "--config", str(cfg), "--out", str(out)]) == 2
    err = _one_error_line(capsys)
    assert f"{key}" in err and text in err, err
    assert any(w in err for w in ("accepted", "expected", "must be")), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


@pytest.mark.parametrize("name, over, key", [
    ("formation", {"runs": -3}, "runs"),
    ("localization", {"active_sensing": {"reward": "entropy"}}, "reward"),
])
def test_bad_value_is_rejected_by_the_check_of_the_registry_entry(name, over, key):
    # the same check as hmas reproduce, without the CLI: experiment_config calls exp.check
    from hmas.cli.reproduce import experiment_config

    with pytest.raises(InvalidConfigError, match=key):
        experiment_config(get_experiment(name), quick=True, user=over)


def test_negative_runs_flag_is_rejected(tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["reproduce", "localization", "--runs", "-3", "--out", str(out)]) == 2
    assert "--runs" in _one_error_line(capsys)
    assert not out.exists()


@pytest.mark.parametrize("name", ["formation", "localization"])
@pytest.mark.parametrize("quick", [False, True])
def test_defaults_and_quick_configs_pass(name, quick):
    from hmas.cli.reproduce import experiment_config

    exp = get_experiment(name)
    assert exp.check is not None
    cfg = experiment_config(exp, quick=quick)  # runs exp.check
    exp.check(copy.deepcopy(cfg))
    assert cfg["runs"] == (exp.quick["runs"] if quick else exp.defaults["runs"])


def test_edge_values_that_are_accepted():
    # inclusive bounds: noise-free bearings, no integral limit, zero yaw spread, n_cal = 0
    from hmas.scenarios import formation, localization

    formation.check({"sigma_deg": 0.0, "ma_i_limit": 0.0, "yaw0_deg": 0.0, "n_cal": 0,
                     "min_separation": 3.0, "k_c_min": 2.0, "k_c_init": 2.0, "k_c_max": 2.0})
    loc = copy.deepcopy(localization.DEFAULTS)
    loc["runs"] = 2
    loc["active_sensing"]["duration"] = loc["active_sensing"]["period"]
    cfg = get_experiment("localization").check(loc)
    assert cfg.runs == 2 and cfg.active.duration == cfg.active.period


@pytest.mark.parametrize("name, over", [
    ("formation", {"dt": 0.0}),
    ("localization", {"sigma_deg": -1.0}),
])
def test_run_checks_its_config_before_doing_anything(tmp_path, name, over):
    # run() called directly (not through hmas reproduce) also rejects the config first
    exp = get_experiment(name)
    cfg = {**copy.deepcopy(dict(exp.defaults)), **over}
    ctx = ExperimentContext(out=tmp_path, config=cfg, seed=1, quick=True,
                            campaign=CampaignOptions(workers=1, backend="serial"))
    with pytest.raises(InvalidConfigError, match=next(iter(over))):
        exp.run(ctx)
    assert list(tmp_path.iterdir()) == []


def test_subprocess_bad_config_exits_2_with_one_line(tmp_path):
    cfg = tmp_path / "bad.toml"
    _write_config(cfg, "formation", {"ugv_graph": "star"})
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "hmas.cli", "reproduce", "formation",
                           "--config", str(cfg), "--out", str(out)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=120)
    assert proc.returncode == 2, proc.stderr
    assert proc.stderr.count("\n") == 1 and proc.stderr.startswith("hmas: error: ")
    assert "ugv_graph" in proc.stderr and "'star'" in proc.stderr
    assert "accepted: 'complete', 'ring_diagonal', 'minimal'" in proc.stderr
    assert not out.exists()
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


# ---------------------------------------------------------------- tilting (one dialect)
TILTING_BAD = [
    ({"variant": "exact"}, "variant", "'exact'"),
    ({"variants": ["physical", "printed"]}, "variants", "'printed'"),
    ({"variant_controllers": ["MPC"]}, "variant_controllers", "'MPC'"),
    ({"controllers": ["MPC"]}, "controllers", "'MPC'"),
    ({"trajectories": [7]}, "trajectories", "7"),
    ({"extended_ids": [0]}, "extended_ids", "0"),
    ({"mismatch_traj": 9}, "mismatch_traj", "9"),
    ({"mismatch_params": ["k_t"]}, "mismatch_params", "'k_t'"),
    ({"N": 0}, "N", "0"),
    ({"extended_N": [0]}, "extended_N", "0"),
    ({"duration_s": 0.0}, "duration_s", "0"),
    ({"t_start_s": 30.0}, "t_start_s", "30"),  # the window must start before the end (20 s)
    ({"fl_period_s": 0.0}, "fl_period_s", "0"),
    ({"backend": "osqp"}, "backend", "'osqp'"),
    ({"nmpc_weights": "mine"}, "nmpc_weights", "'mine'"),
    ({"rotor_feedback": "both"}, "rotor_feedback", "'both'"),
    ({"horizon": 30}, "horizon", "unknown key"),
]


@pytest.mark.parametrize("name, overrides, key, text", _cases("tilting", TILTING_BAD))
def test_tilting_bad_value_exits_2_naming_the_key_and_what_is_accepted(
        tmp_path, capsys, monkeypatch, name, overrides, key, text):
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "bad.toml"
    _write_config(cfg, name, overrides)
    out = tmp_path / "out"
    assert main(["reproduce", name, "--config", str(cfg), "--out", str(out)]) == 2
    err = _one_error_line(capsys)
    assert (f"tilting.{key}" in err or f"'{key}'" in err) and text in err, err
    assert any(w in err for w in ("accepted", "expected", "must be", "one of")), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


@pytest.mark.parametrize("quick", [False, True])
def test_tilting_defaults_and_quick_configs_pass(quick):
    from hmas.cli.reproduce import experiment_config

    exp = get_experiment("tilting")
    cfg = experiment_config(exp, quick=quick)
    assert exp.check(copy.deepcopy(cfg)).duration_s == (8.0 if quick else 20.0)
