"""Experiment "tilting": cell layout, the ``variants`` key, configuration checks, results shape,
the declared comparison rows (verdicts from :func:`hmas.report.verdicts.evaluate`)."""

import json

import pytest

pytest.importorskip("casadi")

from hmas.errors import InvalidConfigError  # noqa: E402
from hmas.report.experiments import draw_figures  # noqa: E402
from hmas.report.experiments.tilting import THESIS_4_4  # noqa: E402
from hmas.report.experiments.tilting import section as report  # noqa: E402
from hmas.report.verdicts import evaluate  # noqa: E402
from hmas.scenarios.config import from_mapping  # noqa: E402
from hmas.scenarios.registry import validate_config  # noqa: E402
from hmas.scenarios.tilting import DEFAULTS, QUICK, TiltingConfig, cells  # noqa: E402


def _cfg(**kw) -> TiltingConfig:
    return from_mapping(TiltingConfig, kw, "tilting")


def check_config(config: dict) -> None:
    from_mapping(TiltingConfig, config, "tilting")


def test_default_cells_cover_tables_4_4_and_4_5_for_both_variants():
    cl = cells(_cfg())
    # per variant: 6 NMPC + 6 FL + NMPC N=50 and N=60 on id 6 (Table 4.3 weights and the
    # authors' repository weights, and those on the terminal cost only: fidelity question 1)
    # + 2 controllers x 8 mismatches
    per = 6 + 6 + 2 * 3 + 16
    assert len(cl) == 2 * per
    # the primary (library default, physical) variant comes first, then the thesis variant
    assert [c["variant"] for c in cl] == ["physical"] * per + ["thesis"] * per
    for v in ("physical", "thesis"):
        mine = [c for c in cl if c["variant"] == v]
        cols = {(c["table"], c["column"]) for c in mine}
        assert ("table_4_4", "NMPC_N50") in cols and ("table_4_4", "NMPC_N60") in cols
        assert ("table_4_4", "NMPC_N50_authors_repo") in cols
        assert ("table_4_4", "NMPC_N60_terminal_authors_repo") in cols
        keys = {c["key"] for c in mine if c["table"] == "table_4_5"}
        assert keys == {f"{p}+{k}" for p in ("m_b", "k_m") for k in (5, 10, 15, 20)}
        assert all(c["traj"] == 2 for c in mine if c["table"] == "table_4_5")


def test_quick_config_runs_the_thesis_variant_on_the_nmpc_cells():
    cfg = from_mapping(TiltingConfig, validate_config(DEFAULTS, QUICK, "tilting"), "tilting")
    assert cfg.variant_order() == ["physical", "thesis"]
    cl = cells(cfg)
    # 10 physical cells as before, and the thesis variant on the NMPC cells of Table 4.4
    assert sum(c["variant"] == "physical" for c in cl) == 10
    th = [c for c in cl if c["variant"] == "thesis"]
    assert [(c["table"], c["column"], c["key"]) for c in th] == [
        ("table_4_4", "NMPC", "1"), ("table_4_4", "NMPC", "2"), ("table_4_4", "NMPC", "3")]


def test_variant_order_primary_first_without_duplicates():
    assert _cfg(variant="thesis").variant_order() == ["thesis", "physical"]
    assert _cfg(variants=[]).variant_order() == ["physical"]
    assert _cfg(variants=["thesis", "thesis"]).variant_order() == ["physical", "thesis"]


@pytest.mark.parametrize("bad", [["physical", "printed"], ["Physical"], [1]])
def test_unknown_variant_names_raise_a_typed_error_naming_the_accepted_ones(bad):
    from hmas.cli.reproduce import experiment_config
    from hmas.scenarios.registry import get_experiment

    with pytest.raises(InvalidConfigError, match="variants.*one of 'physical', 'thesis'"):
        experiment_config(get_experiment("tilting"), quick=False, user={"variants": bad})
    with pytest.raises(InvalidConfigError, match="variant.*accepted: 'physical', 'thesis'"):
        check_config(dict(DEFAULTS, variant="exact"))
    with pytest.raises(InvalidConfigError, match="variants"):  # a string is not a list
        validate_config(DEFAULTS, {"variants": "thesis"}, "tilting")


def test_other_names_are_checked_too():
    with pytest.raises(InvalidConfigError, match="controllers.*one of 'NMPC', 'FL'"):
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


def _verdicts(sec):
    return {r.quantity: evaluate(r).verdict for r in sec.rows}


def test_report_verdicts_from_stored_results(tmp_path):
    """Crafted results, thesis window (counted rows): printed-precision tolerances."""
    sec = report(_results(), tmp_path)
    v = _verdicts(sec)
    rows = {r.quantity: r for r in sec.rows}
    # 1.6 vs printed 1.5 cm: outside ±0.05 (printed precision), so differs (no ×2 rule)
    assert v["NMPC traj 1 [physical] ê_p"] == "differs"
    assert v["NMPC traj 1 [physical] ê_θ"] == "differs"
    assert v["FL traj 1 [physical] ê_p"] == "reproduced"  # 0.9 vs 0.9
    assert v["FL traj 1 [physical] ê_θ"] == "reproduced"  # 7.0 vs 7.0
    assert v["NMPC traj 6 [physical] tracked"] == "reproduced"  # '-' and diverged
    assert v["FL traj 6 [physical] tracked"] == "differs"  # '-' but tracked
    assert v["NMPC traj 1 [physical] tracked"] == "reproduced"
    assert v["FL traj 2 ê_p, ê_θ"] == "not run"  # no variant ran it: one row
    assert v["FL traj 2, k_m+20% [physical] tracked"] == "reproduced"  # '-' and diverged
    assert v["NMPC traj 2, k_m+20% [physical] ê_p"] == "differs"  # 5.0 vs 8.9
    assert rows["NMPC traj 1 [physical] ê_θ"].errata == "errata.md#rotor-model-conservation"
    assert rows["FL traj 1 [physical] ê_p"].errata == "errata.md#fl-gains-not-printed"
    assert all(r.counted for r in sec.rows if r.kind == "number")
    assert THESIS_4_4["NMPC"][6] is None
    # one variant only: the gap row says why it is not run
    assert v["NMPC ê_θ gap explained by the rotor terms"] == "not run"


def test_rows_of_a_run_outside_the_thesis_window_are_not_counted(tmp_path):
    res = _results()
    res["window_s"] = [4.0, 8.0]
    sec = report(res, tmp_path)
    nums = [r for r in sec.rows if r.kind == "number" and "[physical]" in r.quantity]
    assert nums and not any(r.counted for r in nums)
    assert _verdicts(sec)["NMPC traj 1 [physical] ê_p"] == "differs"  # still shown


def test_report_puts_both_variants_beside_the_thesis_numbers(tmp_path):
    thesis_v = {"table_4_4": {"NMPC": {"1": _cell(1.52, 11.9)}, "FL": {"1": _cell(0.9, 7.5,
                                                                               nmpc=False)}},
                "table_4_5": {"NMPC": {"k_m+20": _cell(5.5, 55.0)},
                              "FL": {"k_m+20": _cell(0, 0, True, nmpc=False)}}}
    sec = report(_results({"thesis": thesis_v}), tmp_path)
    qs = [r.quantity for r in sec.rows]
    rows = {r.quantity: r for r in sec.rows}
    v = _verdicts(sec)
    # the two variants' rows for a cell are adjacent, physical (primary) first
    i = qs.index("NMPC traj 1 [physical] ê_θ")
    assert qs[i + 1:i + 4] == ["NMPC traj 1 [thesis] tracked", "NMPC traj 1 [thesis] ê_p",
                               "NMPC traj 1 [thesis] ê_θ"]
    assert rows["NMPC traj 1 [thesis] ê_θ"].thesis == rows["NMPC traj 1 [physical] ê_θ"].thesis
    assert v["NMPC traj 1 [thesis] ê_p"] == "reproduced"  # 1.52 vs 1.5 ± 0.05
    assert rows["NMPC traj 1 [thesis] ê_θ"].errata == "errata.md#authors-code-parameters"
    # a cell the thesis variant did not run is "not run" for it only
    assert v["NMPC traj 6 [physical] tracked"] == "reproduced"
    assert v["NMPC traj 6 [thesis] ê_p, ê_θ"] == "not run"
    # rotor-term share of the attitude gap: (30 - 11.9) / (30 - 7.9) = 81.9 %
    gap = rows["NMPC traj 1 ê_θ gap to Table 4.4 explained by the rotor terms"]
    assert gap.kind == "info" and gap.ours == round(100 * 18.1 / 22.1) == 82
    assert "library default is **physical**" in sec.text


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
    assert run(ctx)["figures"] == []  # drawn from the stored files afterwards
    draw_figures("tilting", tmp_path, indent=1)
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
    sec = report(st, tmp_path)
    assert _verdicts(sec)["NMPC traj 1 [thesis] tracked"] == "reproduced"
    # a 1 s run is outside the thesis window: its rows are shown, not counted
    assert not any(r.counted for r in sec.rows if "[thesis]" in r.quantity)


@pytest.mark.slow
def test_quick_run_reproduces_the_qualitative_claims(tmp_path):
    """§4.4.5 / Tables 4.4-4.5 on the --quick configuration (about 1-2 minutes on 2 cores):
    NMPC tracks trajectories 1-3, FL loses trajectory 3, and the NMPC stays stable under
    +20 % k_m where FL diverges; the thesis variant explains part of the attitude gap."""
    from hmas.campaign import CampaignOptions
    from hmas.scenarios.registry import ExperimentContext
    from hmas.scenarios.tilting import run

    cfg = validate_config(DEFAULTS, QUICK, "tilting")
    ctx = ExperimentContext(out=tmp_path, config=cfg, seed=1, quick=True,
                            campaign=CampaignOptions(workers=2, progress=False))
    res = run(ctx)
    stored = json.loads((tmp_path / "results.json").read_text())
    assert stored["params"] == "authors_code" and stored["backend"] in ("casadi", "acados")
    assert set(stored["variants"]["thesis"]["table_4_4"]) == {"NMPC"}
    for col in ("NMPC", "FL"):
        for cell in stored["table_4_4"][col].values():
            assert {"e_p_cm", "e_theta_mrad", "diverged"} <= set(cell)
    nm = stored["table_4_4"]["NMPC"]
    assert {"solve_ms_median", "solve_ms_p99", "fallbacks"} <= set(nm["1"])
    sec = report(res, tmp_path)
    v = _verdicts(sec)
    for q in ("NMPC traj 1", "NMPC traj 2", "NMPC traj 3", "FL traj 1", "FL traj 2",
              "FL traj 3", "NMPC traj 2, k_m+20%", "FL traj 2, k_m+20%"):
        assert v[f"{q} [physical] tracked"] == "reproduced", q
    rows = {r.quantity: r for r in sec.rows}
    share = rows["NMPC traj 1 ê_θ gap to Table 4.4 explained by the rotor terms"].ours
    assert 20.0 < share < 100.0  # the rotor terms explain a part of the gap, not all of it
