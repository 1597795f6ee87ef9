"""Experiment "tilting": cell layout, the ``variants`` key, results shape, report logic
(one row per accurate-model variant), qualitative claims."""

import json

import pytest

pytest.importorskip("casadi")

from hmas.errors import InvalidConfigError  # noqa: E402
from hmas.scenarios.registry import validate_config  # noqa: E402
from hmas.scenarios.tilting import (  # noqa: E402
    DEFAULTS,
    QUICK,
    THESIS_4_4,
    cells,
    check_config,
    report,
    variant_order,
)


def test_default_cells_cover_tables_4_4_and_4_5_for_both_variants():
    cl = cells(dict(DEFAULTS))
    # per variant: 6 NMPC + 6 FL + NMPC N=50 and N=60 on id 6 + 2 controllers x 8 mismatches
    per = 6 + 6 + 2 + 16
    assert len(cl) == 2 * per
    # the primary (library default, physical) variant comes first, then the thesis variant
    assert [c["variant"] for c in cl] == ["physical"] * per + ["thesis"] * per
    for v in ("physical", "thesis"):
        mine = [c for c in cl if c["variant"] == v]
        cols = {(c["table"], c["column"]) for c in mine}
        assert ("table_4_4", "NMPC_N50") in cols and ("table_4_4", "NMPC_N60") in cols
        keys = {c["key"] for c in mine if c["table"] == "table_4_5"}
        assert keys == {f"{p}+{k}" for p in ("m_b", "k_m") for k in (5, 10, 15, 20)}
        assert all(c["traj"] == 2 for c in mine if c["table"] == "table_4_5")


def test_quick_config_runs_the_physical_variant_only():
    cfg = validate_config(DEFAULTS, QUICK, "tilting")
    check_config(cfg)
    assert variant_order(cfg) == ["physical"]
    cl = cells(cfg)
    assert len(cl) <= 10 and {c["variant"] for c in cl} == {"physical"}


def test_variant_order_primary_first_without_duplicates():
    cfg = dict(DEFAULTS, variant="thesis")
    assert variant_order(cfg) == ["thesis", "physical"]
    assert variant_order(dict(DEFAULTS, variants=[])) == ["physical"]
    assert variant_order(dict(DEFAULTS, variants=["thesis", "thesis"])) == ["physical", "thesis"]


@pytest.mark.parametrize("bad", [["physical", "printed"], ["Physical"], [1]])
def test_unknown_variant_names_raise_a_typed_error_naming_the_accepted_ones(bad):
    from hmas.cli.reproduce import experiment_config
    from hmas.scenarios.registry import get_experiment

    with pytest.raises(InvalidConfigError, match="variants.*accepted: physical, thesis"):
        experiment_config(get_experiment("tilting"), quick=False, user={"variants": bad})
    with pytest.raises(InvalidConfigError, match="accepted: physical, thesis"):
        check_config(dict(DEFAULTS, variant="exact"))
    with pytest.raises(InvalidConfigError, match="variants"):  # a string is not a list
        validate_config(DEFAULTS, {"variants": "thesis"}, "tilting")


def test_other_names_are_checked_too():
    with pytest.raises(InvalidConfigError, match="controllers.*accepted: NMPC, FL"):
        check_config(dict(DEFAULTS, controllers=["MPC"]))
    with pytest.raises(InvalidConfigError, match="trajectories"):
        check_config(dict(DEFAULTS, trajectories=[7]))
    with pytest.raises(InvalidConfigError, match="mismatch_params"):
        check_config(dict(DEFAULTS, mismatch_params=["k_t"]))


def _cell(ep, et, div=False, nmpc=True):
    c = {"e_p_cm": None if div else ep, "e_theta_mrad": None if div else et, "diverged": div,
         "diverged_reason": "x" if div else ""}
    if nmpc:
        c.update({"solve_ms_median": 2.0, "solve_ms_p99": 3.0, "fallbacks": 0})
    return c


def _results(variants: dict | None = None):
    res = {"params": "authors_code", "backend": "casadi", "variant": "physical",
           "duration_s": 20.0, "window_s": [5, 20], "divergence": "d",
           "table_4_4": {"NMPC": {"1": _cell(1.6, 30.0), "6": _cell(0, 0, True)},
                         "FL": {"1": _cell(0.9, 7.0, nmpc=False),
                                "6": _cell(1.0, 1.0, nmpc=False)}},
           "table_4_5": {"NMPC": {"k_m+20": _cell(5.0, 50.0)},
                         "FL": {"k_m+20": _cell(0, 0, True, nmpc=False)}},
           "figures": []}
    if variants is not None:
        res["variants_run"] = ["physical"] + list(variants)
        res["variants"] = variants
    return json.loads(json.dumps(res))


def test_report_verdicts_from_stored_results(tmp_path):
    # results written before the ``variants`` key existed still report (primary only)
    sec = report(_results(), tmp_path)
    by = {r.quantity: r for r in sec.rows}
    assert by["NMPC traj 1 [physical] ê_p"].verdict == "reproduced"  # 1.6 vs 1.5 cm
    assert by["NMPC traj 1 [physical] ê_θ"].verdict == "differs"  # 30 vs 7.9 mrad: > x2
    assert by["NMPC traj 6 [physical] tracked?"].verdict == "reproduced"  # '-' and diverged
    assert by["FL traj 6 [physical] tracked?"].verdict == "differs"  # '-' but tracked
    assert by["NMPC traj 2 [physical] ê_p"].verdict == "not run"
    assert by["NMPC stable under k_m mismatch where FL fails [physical]"].verdict == "holds"
    assert by["NMPC tracks more trajectories than FL [physical]"].verdict == "fails"  # 1 vs 2
    assert THESIS_4_4["NMPC"][6] is None
    # the variant that was not run is one "not run" row, not a second copy of every cell
    assert by["Tables 4.4-4.5 [thesis]"].verdict == "not run"
    assert not any(q.endswith("[thesis] ê_p") for q in by)
    # 9 compared rows (NMPC 1 x2, NMPC 6, FL 1 x2, FL 6, NMPC k_m+20 x2, FL k_m+20); all but
    # NMPC 1 ê_θ (30 vs 7.9 mrad) and FL 6 (tracked, thesis '-') within tolerance
    assert by["Table 4.4-4.5 numbers within tolerance [physical]"].ours == "7/9"


def test_report_puts_both_variants_beside_the_thesis_numbers(tmp_path):
    thesis_v = {"table_4_4": {"NMPC": {"1": _cell(1.7, 9.0)}, "FL": {"1": _cell(0.9, 7.5,
                                                                              nmpc=False)}},
                "table_4_5": {"NMPC": {"k_m+20": _cell(5.5, 55.0)},
                              "FL": {"k_m+20": _cell(0, 0, True, nmpc=False)}}}
    sec = report(_results({"thesis": thesis_v}), tmp_path)
    qs = [r.quantity for r in sec.rows]
    by = {r.quantity: r for r in sec.rows}
    # the two variants' rows for a cell are adjacent, physical (primary) first
    i = qs.index("NMPC traj 1 [physical] ê_θ")
    assert qs[i + 1:i + 3] == ["NMPC traj 1 [thesis] ê_p", "NMPC traj 1 [thesis] ê_θ"]
    # same thesis number, each variant its own verdict: 30 mrad differs, 9 mrad reproduces
    assert by["NMPC traj 1 [thesis] ê_θ"].thesis == by["NMPC traj 1 [physical] ê_θ"].thesis
    assert by["NMPC traj 1 [physical] ê_θ"].verdict == "differs"
    assert by["NMPC traj 1 [thesis] ê_θ"].verdict == "reproduced"
    assert by["NMPC traj 1 [thesis] ê_θ"].ours == 9.0
    # a cell the thesis variant did not run is "not run" for it only
    assert by["NMPC traj 6 [physical] tracked?"].verdict == "reproduced"
    assert by["NMPC traj 6 [thesis] ê_p"].verdict == "not run"
    assert by["NMPC stable under k_m mismatch where FL fails [thesis]"].verdict == "holds"
    assert "Tables 4.4-4.5 [thesis]" not in by
    # NMPC 1 x2, FL 1 x2, NMPC k_m+20 x2 (5.5 vs 8.9 cm within x2), FL k_m+20 '-': all 7
    assert by["Table 4.4-4.5 numbers within tolerance [thesis]"].ours == "7/7"
    # the text names the default, why, and which variant the published tables used
    assert "library default is **physical**" in sec.text
    assert "**thesis** variant" in sec.text
    assert "Closest to the published tables in this run: **thesis**" in sec.text
    assert sec.params["variants"] == ["physical", "thesis"]


def test_tiny_run_with_both_variants_writes_compatible_results(tmp_path):
    """A 1 s closed loop per cell (trajectory 1; k_m +20 %), both variants, serial: the
    stored shape (``table_4_4`` = primary, ``variants.thesis``), traces and figures."""
    from hmas.campaign import CampaignOptions
    from hmas.scenarios.registry import ExperimentContext
    from hmas.scenarios.tilting import run

    cfg = validate_config(DEFAULTS, {"duration_s": 1.0, "t_start_s": 0.5, "trajectories": [1],
                                     "extended_N": [], "mismatch_pct": [20],
                                     "mismatch_params": ["k_m"], "allocation": False},
                          "tilting")
    ctx = ExperimentContext(out=tmp_path, config=cfg, seed=3, quick=False,
                            campaign=CampaignOptions(backend="serial", progress=False))
    run(ctx)
    st = json.loads((tmp_path / "results.json").read_text())
    assert st["variant"] == "physical" and st["variants_run"] == ["physical", "thesis"]
    assert set(st["variants"]) == {"thesis"}
    for tab in (st, st["variants"]["thesis"]):
        for col in ("NMPC", "FL"):
            assert {"e_p_cm", "e_theta_mrad", "diverged"} <= set(tab["table_4_4"][col]["1"])
            assert set(tab["table_4_5"][col]) == {"k_m+20"}
    # the plant variant matters: same position error to a few %, different attitude error
    a, b = st["table_4_4"]["NMPC"]["1"], st["variants"]["thesis"]["table_4_4"]["NMPC"]["1"]
    assert a["e_theta_mrad"] != b["e_theta_mrad"]
    traces = json.loads((tmp_path / "traces.json").read_text())
    assert "table_4_4/NMPC/1" in traces and "variants/thesis/table_4_4/NMPC/1" in traces
    assert set(st["figures"]) >= {"fig4_4_position_error.png", "fig4_6_mismatch.png",
                                  "table_4_4_variants.png"}
    rows = {r.quantity: r for r in report(st, tmp_path).rows}
    assert rows["NMPC traj 1 [thesis] ê_p"].verdict in ("reproduced", "differs")


@pytest.mark.slow
def test_quick_run_reproduces_the_qualitative_claims(tmp_path):
    """§4.4.5 / Tables 4.4-4.5 on the --quick configuration (about 1-2 minutes on 2 cores):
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
    assert stored["variants"] == {}
    for col in ("NMPC", "FL"):
        for cell in stored["table_4_4"][col].values():
            assert {"e_p_cm", "e_theta_mrad", "diverged"} <= set(cell)
    nm = stored["table_4_4"]["NMPC"]
    assert {"solve_ms_median", "solve_ms_p99", "fallbacks"} <= set(nm["1"])
    verdicts = {r.quantity: r.verdict for r in report(res, tmp_path).rows}
    assert verdicts["NMPC tracks more trajectories than FL [physical]"] == "holds"
    assert verdicts["FL loses every trajectory beyond id 2 [physical]"] == "holds"
    assert verdicts["NMPC stable under k_m mismatch where FL fails [physical]"] == "holds"
