"""Experiment "tilting": cell layout, results shape, report logic, qualitative claims."""

import json

import pytest

pytest.importorskip("casadi")

from hmas.scenarios.registry import validate_config  # noqa: E402
from hmas.scenarios.tilting import DEFAULTS, QUICK, THESIS_4_4, cells, report  # noqa: E402


def test_default_cells_cover_tables_4_4_and_4_5():
    cl = cells(dict(DEFAULTS))
    # 6 NMPC + 6 FL + NMPC N=50 and N=60 on id 6 + 2 controllers x 8 mismatches
    assert len(cl) == 6 + 6 + 2 + 16
    cols = {(c["table"], c["column"]) for c in cl}
    assert ("table_4_4", "NMPC_N50") in cols and ("table_4_4", "NMPC_N60") in cols
    keys = {c["key"] for c in cl if c["table"] == "table_4_5"}
    assert keys == {f"{p}+{k}" for p in ("m_b", "k_m") for k in (5, 10, 15, 20)}
    assert all(c["traj"] == 2 for c in cl if c["table"] == "table_4_5")


def test_quick_config_is_valid():
    cfg = validate_config(DEFAULTS, QUICK, "tilting")
    assert len(cells(cfg)) <= 10


def _cell(ep, et, div=False, nmpc=True):
    c = {"e_p_cm": None if div else ep, "e_theta_mrad": None if div else et, "diverged": div,
         "diverged_reason": "x" if div else ""}
    if nmpc:
        c.update({"solve_ms_median": 2.0, "solve_ms_p99": 3.0, "fallbacks": 0})
    return c


def test_report_verdicts_from_stored_results(tmp_path):
    res = {"params": "authors_code", "backend": "casadi", "variant": "physical",
           "duration_s": 20.0, "window_s": [5, 20], "divergence": "d",
           "table_4_4": {"NMPC": {"1": _cell(1.6, 30.0), "6": _cell(0, 0, True)},
                         "FL": {"1": _cell(0.9, 7.0, nmpc=False),
                                "6": _cell(1.0, 1.0, nmpc=False)}},
           "table_4_5": {"NMPC": {"k_m+20": _cell(5.0, 50.0)},
                         "FL": {"k_m+20": _cell(0, 0, True, nmpc=False)}},
           "figures": []}
    sec = report(json.loads(json.dumps(res)), tmp_path)
    by = {r.quantity: r for r in sec.rows}
    assert by["NMPC traj 1 ê_p"].verdict == "reproduced"  # 1.6 vs 1.5 cm
    assert by["NMPC traj 1 ê_θ"].verdict == "differs"  # 30 vs 7.9 mrad: > x2
    assert by["NMPC traj 6 tracked?"].verdict == "reproduced"  # '-' and diverged
    assert by["FL traj 6 tracked?"].verdict == "differs"  # '-' but tracked
    assert by["NMPC traj 2 ê_p"].verdict == "not run"
    assert by["NMPC stable under k_m mismatch where FL fails"].verdict == "holds"
    assert by["NMPC tracks more trajectories than FL"].verdict == "fails"  # 1 vs 2 of 2
    assert THESIS_4_4["NMPC"][6] is None


@pytest.mark.slow
def test_quick_run_reproduces_the_qualitative_claims(tmp_path):
    """§4.4.5 / Tables 4.4-4.5 on the --quick configuration (about 2 minutes on 2 cores):
    NMPC tracks more trajectories than FL, FL loses trajectory 3, and the NMPC stays
    stable under +20 % k_m where FL diverges."""
    from hmas.campaign import CampaignOptions
    from hmas.scenarios.registry import ExperimentContext
    from hmas.scenarios.tilting import run

    cfg = validate_config(DEFAULTS, QUICK, "tilting")
    ctx = ExperimentContext(out=tmp_path, config=cfg, seed=1, quick=True,
                            campaign=CampaignOptions(workers=2, progress=False))
    res = run(ctx)
    stored = json.loads((tmp_path / "results.json").read_text())
    assert stored["params"] == "authors_code" and stored["backend"] in ("casadi", "acados")
    for col in ("NMPC", "FL"):
        for cell in stored["table_4_4"][col].values():
            assert {"e_p_cm", "e_theta_mrad", "diverged"} <= set(cell)
    nm = stored["table_4_4"]["NMPC"]
    assert {"solve_ms_median", "solve_ms_p99", "fallbacks"} <= set(nm["1"])
    verdicts = {r.quantity: r.verdict for r in report(res, tmp_path).rows}
    assert verdicts["NMPC tracks more trajectories than FL"] == "holds"
    assert verdicts["FL loses every trajectory beyond id 2"] == "holds"
    assert verdicts["NMPC stable under k_m mismatch where FL fails"] == "holds"
