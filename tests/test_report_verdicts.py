"""The report built from declared rows: status, summary.json, damaged results, rendering."""

from __future__ import annotations

import json

import pytest

from hmas.cli import main
from hmas.errors import InvalidConfigError
from hmas.report.build import build_report, collect, render_inline_html, status_lines
from hmas.report.comparison import (
    ClaimTest,
    Section,
    Tolerance,
    by_construction,
    claim,
    info,
    not_run,
    number,
)
from hmas.scenarios.registry import Experiment, register, unregister

NAME = "declared"
TOL = Tolerance("printed", 0.1, "printed with one decimal")


def _report(results, out):
    rows = [
        number("e_p trajectory 1", "Table 4.4", 1.5, results["e_p"], TOL, unit="cm",
               precision=2),
        number("theta_M of S_c", "Fig. 3.2", 1.47, 1.50, Tolerance("printed", 0.01, "2 dp"),
               unit="rad", precision=2, reason="the reconstructed seekers give 1.50",
               errata="printed-versus-computed-localization-values"),
        claim("SA needs less energy than MA", "§2.5", "SA < MA", "26.5 vs 28",
              ClaimTest("Wilcoxon signed-rank (paired)", 8, 30.0, 0.9, 0.004, 0.05)),
        by_construction("SA mean t_s (same settling)", "Table 2.1", 30.9, 30.9,
                        "the SA gain is tuned to MA's settling time"),
        not_run("NMPCe N = 60", "Table 4.4", 10.0, "acados not installed"),
        info("runs", "", None, 8),
    ]
    return Section(NAME, "Declared rows", rows=rows,
                   text="Uses the **authors_code** parameters and `variant = \"physical\"`.\n\n"
                        "- first point with *emphasis*\n- second point <script>x</script>",
                   params={"runs": 8, "extra": 3})


@pytest.fixture()
def declared():
    register(Experiment(NAME, "Declared rows", lambda ctx: {}, _report))
    yield
    unregister(NAME)


def _folder(tmp_path, results_text, status="ok", config=None):
    sub = tmp_path / NAME
    sub.mkdir(parents=True, exist_ok=True)
    (sub / "results.json").write_text(results_text)
    (sub / "meta.json").write_text(json.dumps({"seed": 7, "config": config or {"runs": 8}}))
    (tmp_path / "status.json").write_text(json.dumps({NAME: status}))


def test_status_counts_and_summary_rows(tmp_path, declared):
    _folder(tmp_path, json.dumps({"e_p": 1.52}))
    md_path, html_path = build_report(tmp_path)
    summ = json.loads((tmp_path / "summary.json").read_text())
    exp = summ["experiments"][NAME]
    assert exp["status"] == ("reproduced 1 · differs 1 (explained) · claims failed 1 · "
                             "not run 1 · by construction 1 · info 1")
    assert exp["counts"]["claim fails"] == 1 and exp["counts"]["reproduced"] == 1
    rows = summ["rows"]
    assert [r["verdict"] for r in rows] == ["reproduced", "differs", "claim fails",
                                            "by construction", "not run", "info"]
    assert [r["counted"] for r in rows] == [True, True, True, False, False, False]
    keys = {"experiment", "quantity", "source", "thesis", "ours", "unit", "tolerance",
            "verdict", "counted", "reason"}
    assert all(keys <= set(r) for r in rows)
    assert rows[0]["tolerance"] == {"kind": "printed", "value": 0.1,
                                    "why": "printed with one decimal"}
    assert rows[2]["test"]["n"] == 8 and rows[2]["test"]["p_opposite"] == 0.004
    assert "the reconstructed seekers give 1.50" in rows[1]["reason"]
    md = md_path.read_text()
    assert f"| {NAME} | {exp['status']} | 1 | 1 | 0 | 1 | 0 | 1 |" in md
    assert "| ok |" not in md


def test_numbers_are_printed_at_their_precision(tmp_path, declared):
    _folder(tmp_path, json.dumps({"e_p": 1.0}))
    md = build_report(tmp_path)[0].read_text()
    assert "| e_p trajectory 1 | Table 4.4 | 1.50 | 1.00 | cm |" in md
    assert "| 1.47 | 1.50 | rad |" in md


def test_html_renders_markdown_and_links_errata(tmp_path, declared):
    _folder(tmp_path, json.dumps({"e_p": 1.52}))
    page = build_report(tmp_path)[1].read_text()
    assert "<b>authors_code</b>" in page and "**" not in page
    assert "<code>variant = &quot;physical&quot;</code>" in page
    assert "<li>first point with <i>emphasis</i></li>" in page
    assert "<script>" not in page and "&lt;script&gt;" in page
    assert "href='#errata-printed-versus-computed-localization-values'" in page
    assert "<section id='errata-printed-versus-computed-localization-values'>" in page


def test_inline_markdown_keeps_the_page_self_contained():
    assert render_inline_html("[docs](https://x.org/a)") == "docs (https://x.org/a)"
    assert render_inline_html("[up](#summary)") == "<a href='#summary'>up</a>"
    assert render_inline_html("a * b * c") == "a * b * c"
    assert render_inline_html("`**x**`") == "<code>**x**</code>"


def test_parameters_repeated_by_the_section_are_listed_once(tmp_path, declared):
    _folder(tmp_path, json.dumps({"e_p": 1.52}))
    md = build_report(tmp_path)[0].read_text()
    assert md.count("| runs | 8 |") == 1 and "(report) runs" not in md
    assert "| (report) extra | 3 |" in md


def test_damaged_results_say_damaged(tmp_path, declared):
    _folder(tmp_path, "{not json")
    rep = collect(tmp_path)[0]
    assert rep.status.startswith("damaged: no stored results (unreadable ")
    summ_md = build_report(tmp_path)[0].read_text()
    assert "damaged: no stored results" in summ_md
    assert json.loads((tmp_path / "summary.json").read_text())["experiments"][NAME][
        "status"].startswith("damaged:")


def test_results_that_break_the_report_function_are_damaged(tmp_path, declared):
    _folder(tmp_path, json.dumps({"other": 1}))
    rep = collect(tmp_path)[0]
    assert rep.status == "damaged: its report function raised KeyError: 'e_p'"


def test_a_folder_where_nothing_can_be_read_raises_and_the_cli_exits_2(tmp_path, capsys):
    sub = tmp_path / "formation"
    sub.mkdir()
    (sub / "results.json").write_text("\x00garbage")
    (tmp_path / "status.json").write_text("{broken")
    with pytest.raises(InvalidConfigError, match="nothing in .* can be read"):
        build_report(tmp_path)
    assert not (tmp_path / "report.html").exists()
    assert main(["report", str(tmp_path)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "can be read" in err[0]


def test_a_failed_claim_changes_the_status_not_the_run_status(tmp_path, declared):
    _folder(tmp_path, json.dumps({"e_p": 1.52}))
    rep = collect(tmp_path)[0]
    assert rep.run_status == "ok" and "claims failed 1" in rep.status


def test_terminal_lines_carry_the_report_status(tmp_path, declared):
    _folder(tmp_path, json.dumps({"e_p": 1.52}))
    build_report(tmp_path)
    (line,) = status_lines(tmp_path)
    assert line.startswith(f"{NAME}: reproduced 1 · differs 1 (explained) · claims failed 1")
    assert status_lines(tmp_path, ["ghost"]) == ["ghost: no report (summary.json lacks it)"]
    (tmp_path / "summary.json").unlink()
    with pytest.raises(InvalidConfigError, match="summary.json"):
        status_lines(tmp_path)


def test_summary_json_is_strict_json_with_numpy_values(tmp_path):
    import numpy as np

    def rep(results, out):
        return Section("npy", "numpy values", rows=[
            info("vector", "", None, np.array([1.0, np.nan])),
            number("scalar", "T", 1.0, np.float32(1.01), TOL, se=np.float64(0.01))])

    register(Experiment("npy", "numpy values", lambda ctx: {}, rep))
    try:
        sub = tmp_path / "npy"
        sub.mkdir()
        (sub / "results.json").write_text("{}")
        (tmp_path / "status.json").write_text(json.dumps({"npy": "ok"}))
        md = build_report(tmp_path)[0].read_text()
    finally:
        unregister("npy")

    def no_constants(name):
        raise AssertionError(f"non-standard JSON constant {name}")

    summ = json.loads((tmp_path / "summary.json").read_text(), parse_constant=no_constants)
    assert summ["rows"][0]["ours"] == [1.0, None]
    assert summ["rows"][1]["verdict"] == "reproduced" and summ["rows"][1]["se"] == 0.01
    assert "| vector | – | – | [1, nan] |" in md
