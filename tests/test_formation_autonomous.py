"""Experiment ``formation_autonomous``: SA fed by bearing-only self-localization."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.errors import InvalidConfigError, NotRigidError
from hmas.scenarios.config import to_dict
from hmas.scenarios.formation_autonomous import AutonomousConfig, check
from hmas.scenarios.formation_autonomous.rows import rows
from hmas.scenarios.formation_autonomous.run import check_localizable, run_one
from hmas.scenarios.registry import EXPERIMENT_MODULES, get_experiment


def _config(mode: str, sigma: float) -> dict:
    c = to_dict(AutonomousConfig())
    scen = {k: c[k] for k in ("horizon", "dt", "threshold_deg", "k_c", "init_half_width",
                              "yaw0_deg", "min_separation", "iterations", "anchors")}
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
    res = {"metrics": {"1": {"true": t, "estimated": m}}}
    out = rows(res)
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
