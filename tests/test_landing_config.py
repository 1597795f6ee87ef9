"""Early, typed validation of the ``landing`` configuration (one dialect,
:class:`hmas.scenarios.landing.LandingConfig`, checked by :mod:`hmas.scenarios.config`).

Every bad value in a ``--config`` file stops ``hmas reproduce landing`` with exit code 2 and one
line on stderr naming the key and what is accepted, before anything is created or run; the
defaults and the ``--quick`` configuration pass. These are the rejections the former
hand-written ``check_config`` made, plus the settings added since (repeats, stop_delay, steps
that must divide Ts).
"""

import pytest

from hmas.cli import main
from hmas.errors import InvalidConfigError

LANDING_BAD = [
    ({"plant_dt": 0.0}, "plant_dt", "0"),
    ({"plant_dt": 0.05}, "plant_dt", "0.05"),  # > Ts = 0.03 s
    ({"plant_dt": 0.004}, "plant_dt", "0.004"),  # does not divide Ts
    ({"rotorpy_dt": 0.007}, "rotorpy_dt", "0.007"),
    ({"tracking_duration": 0.0}, "tracking_duration", "0"),
    ({"tracking_duration": -5.0}, "tracking_duration", "-5"),
    ({"sim_speed": 0.0}, "sim_speed", "0"),
    ({"exp_corner_radius": -0.5}, "exp_corner_radius", "-0.5"),
    ({"thrust_mismatch": 0.0}, "thrust_mismatch", "0"),
    ({"target_delay": -1.0}, "target_delay", "-1"),
    ({"stop_delay": -0.5}, "stop_delay", "-0.5"),
    ({"attitude_sigma_deg": -1.0}, "attitude_sigma_deg", "-1"),
    ({"sim_altitude_sigma": -0.01}, "sim_altitude_sigma", "-0.01"),
    ({"k_integral": -0.1}, "k_integral", "-0.1"),
    ({"sim_start": [1.0, 2.0, 3.0]}, "sim_start", "3"),
    ({"attitude_bias_deg": [0.0, 1.0]}, "attitude_bias_deg", "2"),
    ({"bearing_dropout_prob": 1.0}, "bearing_dropout_prob", "1.0"),
    ({"bearing_dropout_prob": -0.1}, "bearing_dropout_prob", "-0.1"),
    ({"camera_fov_half_angle_deg": 180.0}, "camera_fov_half_angle_deg", "180"),
    ({"decoder_cases": 0}, "decoder_cases", "0"),
    ({"decoder_samples": 10}, "decoder_samples", "10"),
    ({"repeats": 0}, "repeats", "0"),
    ({"plant": "gazebo"}, "plant", "'gazebo'"),
    ({"rotorpy_vehicle": "x500"}, "rotorpy_vehicle", "'x500'"),
    ({"rotorpy_k_w": 0.0}, "rotorpy_k_w", "0"),
    ({"decoder_samples": 2.5}, "decoder_samples", "float"),
    ({"nosuch": 1}, "nosuch", "unknown key"),
]


def _toml(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, str):
        return f'"{v}"'
    return repr(v)


@pytest.mark.parametrize("over, key, text", [pytest.param(o, k, t, id=f"{k}-{t}")
                                             for o, k, t in LANDING_BAD])
def test_bad_value_exits_2_with_one_line_naming_the_key(tmp_path, capsys, monkeypatch, over,
                                                       key, text):
    monkeypatch.chdir(tmp_path)
    cfg = tmp_path / "bad.toml"
    cfg.write_text("[landing]\n" + "".join(f"{k} = {_toml(v)}\n" for k, v in over.items()))
    out = tmp_path / "out"
    assert main(["reproduce", "landing", "--config", str(cfg), "--out", str(out)]) == 2
    err = capsys.readouterr().err
    assert "Traceback" not in err and err.count("\n") == 1, err
    assert key in err and text in err, err
    assert any(w in err for w in ("accepted", "expected", "must be", "unknown key")), err
    assert sorted(p.name for p in tmp_path.iterdir()) == ["bad.toml"]


@pytest.mark.parametrize("quick", [False, True])
def test_defaults_and_quick_config_pass(quick):
    from hmas.cli.reproduce import experiment_config
    from hmas.scenarios.landing import QUICK, LandingConfig, config_of
    from hmas.scenarios.registry import get_experiment

    cfg = experiment_config(get_experiment("landing"), quick=quick)
    assert isinstance(config_of(cfg), LandingConfig)
    assert cfg["tracking_duration"] == (QUICK["tracking_duration"] if quick else 20.0)


def test_check_is_the_registry_entry_check():
    from hmas.scenarios.landing import DEFAULTS, check_config
    from hmas.scenarios.registry import get_experiment

    assert get_experiment("landing").check is check_config
    check_config(dict(DEFAULTS))
    with pytest.raises(InvalidConfigError, match="repeats"):
        check_config({**DEFAULTS, "repeats": 0})
