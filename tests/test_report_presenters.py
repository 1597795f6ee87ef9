"""The presentation layer (:mod:`hmas.report.experiments`): ``hmas reproduce`` draws an
experiment's figures from its stored results after ``run`` returned, rewrites ``results.json``
with their names, keeps the results when a figure raises, and the report takes the section
from the presenter (or from ``Experiment.report`` without one)."""

from __future__ import annotations

import errno
import json
import sys
import types
from pathlib import Path

import pytest

from hmas.campaign import CampaignOptions
from hmas.cli.reproduce import reproduce
from hmas.errors import InvalidConfigError
from hmas.report import experiments as pres
from hmas.report.comparison import Section, info
from hmas.scenarios.registry import Experiment, register, unregister, write_results

SERIAL = CampaignOptions(backend="serial", progress=False)
NAME = "toy_presented"


def _run(ctx) -> dict:
    results = {"value": 0.1 + 0.2, "seed": ctx.seed, "figures": []}
    (ctx.out / "traces.json").write_text(json.dumps({"y": [1.0, 3.0, 2.0]}))
    return write_results(ctx.out, results, indent=1)


def _figures(results: dict, out: Path) -> list[Path]:
    if results.get("seed") == 13:
        raise RuntimeError("toy figure broke")
    if results.get("seed") == 17:
        raise OSError(errno.ENOSPC, "No space left on device")
    y = json.loads((out / "traces.json").read_text())["y"]  # stored traces only
    path = out / "toy_curve.txt"
    path.write_text(f"{results['value']!r} {y}")
    return [path]


def _section(results: dict, out: Path) -> Section:
    return Section(NAME, "Presented toy", [info("value", "", None, results["value"])],
                   [out / f for f in results["figures"]], "drawn by the presenter")


@pytest.fixture()
def presented(monkeypatch):
    mod = types.ModuleType("toy_presenter_module")
    mod.figures, mod.section = _figures, _section
    monkeypatch.setitem(sys.modules, mod.__name__, mod)
    monkeypatch.setitem(pres.PRESENTER_MODULES, NAME, mod.__name__)
    register(Experiment(NAME, "Presented toy", _run, None, defaults={"runs": 1},
                        results_indent=1))
    yield NAME
    unregister(NAME)


def test_reproduce_draws_from_the_stored_results_and_fills_figures(tmp_path, presented):
    out, status = reproduce([presented], out=tmp_path / "o", seed=2, options=SERIAL)
    assert status == {presented: "ok"}
    sub = out / presented
    text = (sub / "results.json").read_text()
    assert json.loads(text) == {"value": 0.1 + 0.2, "seed": 2, "figures": ["toy_curve.txt"]}
    assert text.startswith('{\n "value"')  # the experiment's indent is kept
    assert (sub / "toy_curve.txt").read_text() == "0.30000000000000004 [1.0, 3.0, 2.0]"
    md = (out / "report.md").read_text()
    assert "## Presented toy" in md and "drawn by the presenter" in md
    assert not (sub / "figure_error.txt").exists()


def test_a_figure_that_raises_keeps_the_results_and_fails_the_experiment(tmp_path, presented):
    out, status = reproduce([presented], out=tmp_path / "o", seed=13, options=SERIAL)
    assert status[presented].startswith("failed: figures: RuntimeError: toy figure broke")
    sub = out / presented
    assert json.loads((sub / "results.json").read_text()) == {
        "value": 0.1 + 0.2, "seed": 13, "figures": []}
    assert "toy figure broke" in (sub / "figure_error.txt").read_text()
    assert json.loads((sub / "meta.json").read_text())["figure_error"].startswith("figures:")
    assert "## Presented toy" in (out / "report.md").read_text()  # the rows still build
    out, status = reproduce([presented], out=out, seed=2, options=SERIAL)  # fixed: cleared
    assert status == {presented: "ok"} and not (sub / "figure_error.txt").exists()


def test_an_output_fault_while_drawing_keeps_the_new_results_beside_their_meta(tmp_path,
                                                                              presented):
    out, _ = reproduce([presented], out=tmp_path / "o", seed=2, options=SERIAL)
    with pytest.raises(InvalidConfigError, match="while drawing the figures"):
        reproduce([presented], out=out, seed=17, options=SERIAL)
    sub = out / presented
    assert json.loads((sub / "results.json").read_text())["seed"] == 17
    assert json.loads((sub / "meta.json").read_text())["seed"] == 17  # not the seed-2 meta
    assert json.loads((sub / "config.json").read_text())["seed"] == 17
    assert not [p.name for p in sub.iterdir() if p.name.endswith(".prev")]
    assert json.loads((out / "status.json").read_text())[presented].startswith("failed: ")


def test_without_a_presenter_the_registry_entry_reports(tmp_path):
    def report(results, out):
        return Section("toy_plain", "Plain toy", [info("n", "", None, results["n"])])

    register(Experiment("toy_plain", "Plain toy", lambda ctx: {"n": 3}, report))
    try:
        assert pres.presenter("toy_plain") is None
        assert pres.draw_figures("toy_plain", tmp_path) is None
        assert pres.section("toy_plain", {"n": 3}, tmp_path).rows[0].ours == 3
    finally:
        unregister("toy_plain")


def test_write_results_is_atomic_and_keeps_the_old_file_on_failure(tmp_path):
    write_results(tmp_path, {"a": 1})
    with pytest.raises(TypeError):
        write_results(tmp_path, {"a": object()})
    assert json.loads((tmp_path / "results.json").read_text()) == {"a": 1}
    assert [p.name for p in tmp_path.iterdir()] == ["results.json"]  # no temporary left


def test_landing_rows_state_the_stored_touchdown_rule_and_the_contact_speed(tmp_path):
    pytest.importorskip("casadi")
    from hmas.report.experiments.landing import section

    def rows(config):
        ms = [{"landing_duration_s": 5.3, "contact_vz_mps": -0.1, "landed": True},
              {"landing_duration_s": 5.2, "contact_vz_mps": -0.3, "landed": True}]
        sec = section({"simulation": ms[0], "repeats": {"simulation": ms[1:]},
                       "config": config, "figures": []}, tmp_path)
        return {r.quantity.split(": ", 1)[-1]: r for r in sec.rows}

    old = rows({})  # stored before the setting existed: landed with the cut
    assert "relative altitude < 1.5 cm" in old["landing duration t_landed - t_landing"].reason
    new = rows({"touchdown_rule": "thrust", "sim_altitude_sigma": 0.02})
    assert ("descent to 6 cm below the deck, cut after 0.5 s below 6 cm"
            in new["landing duration t_landed - t_landing"].reason)
    contact = new["|v_z| at the first ground contact"]
    assert contact.kind == "info" and contact.ours == 0.2  # mean of |v_z| over both missions


def test_every_experiment_has_a_presenter_and_the_scenarios_draw_nothing():
    """Issue 12: figures and rows live in the report layer; no module of hmas.scenarios imports
    matplotlib or keeps a figures/rows module."""
    import re

    import hmas
    from hmas.scenarios.registry import EXPERIMENT_MODULES

    assert list(pres.PRESENTER_MODULES) == list(EXPERIMENT_MODULES)
    scen = Path(hmas.__file__).parent / "scenarios"
    drawing = [p.relative_to(scen).as_posix() for p in sorted(scen.rglob("*.py"))
               if p.name in ("figures.py", "rows.py")
               or re.search(r"^\s*(import|from)\s+matplotlib", p.read_text(encoding="utf-8"), re.M)]
    assert drawing == []
    for name, module in pres.PRESENTER_MODULES.items():
        assert module == f"hmas.report.experiments.{name}"
        assert (scen.parent / "report" / "experiments" / name / "__init__.py").is_file()
