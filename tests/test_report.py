"""Report building from stored results: summary, verdicts, robustness, self-containment."""

from __future__ import annotations

import json
import re

import pytest

import campaign_toys as toys
from hmas.report import Row, Section
from hmas.report.build import build_report, collect, verdict_counts
from hmas.scenarios.registry import Experiment, register, unregister


def _boom_report(results, out):
    raise KeyError("missing_metric")


def _bad_verdict_report(results, out):
    return Section("badv", "Bad verdicts", rows=[
        Row("q", 1.0, 2.0, verdict="almost"), Row("p", 1.0, 1.0, verdict="reproduced")],
        figures=["nope.png"])


@pytest.fixture()
def registered():
    toys.register_toy()
    register(Experiment("boomrep", "Report raises", lambda ctx: {}, _boom_report))
    register(Experiment("badv", "Bad verdicts", lambda ctx: {}, _bad_verdict_report))
    yield
    for n in ("toy", "boomrep", "badv"):
        unregister(n)


def _folder(tmp_path, name, results, status="ok", meta=None):
    sub = tmp_path / name
    sub.mkdir(parents=True)
    (sub / "results.json").write_text(json.dumps(results))
    (sub / "meta.json").write_text(json.dumps(meta or {"seed": 1, "wall_time_s": 2.5}))
    st = tmp_path / "status.json"
    all_st = json.loads(st.read_text()) if st.is_file() else {}
    all_st[name] = status
    st.write_text(json.dumps(all_st))


def test_verdict_counts():
    rows = [Row("a", 1, 1, verdict="reproduced"), Row("b", 1, 2, verdict="differs"),
            Row("c", 1, 2, verdict="differs"), Row("d", "x", "x", verdict="holds"),
            Row("e", None, 3), Row("f", 1, 1, verdict="bogus")]
    c = verdict_counts(rows)
    assert (c["reproduced"], c["differs"], c["claim holds"], c["claim fails"], c["info"],
            c["invalid"]) == (1, 2, 1, 0, 1, 1)


def test_a_broken_report_function_does_not_break_the_report(tmp_path, registered):
    _folder(tmp_path, "boomrep", {"x": 1})
    _folder(tmp_path, "badv", {"x": 1})
    toy_results = {"mean_x": 0.25, "n_ok": 3, "xs": [0.2, 0.25, 0.3], "figures": [],
                   "config": {"mu": 0.0}}
    _folder(tmp_path, "toy", toy_results, meta={
        "seed": 5, "quick": True, "wall_time_s": 1.0, "config": {"runs": 3, "noise": {"sigma": 1}},
        "campaigns": [{"name": "toy/main", "runs": 3, "failed": 0, "computed": 3, "seed": 5,
                       "stream": 0, "backend": "serial", "wall_time_s": 0.5,
                       "config_hash": "abc123"}],
        "versions": {"hmas": "0.1.0", "numpy": "2"}, "failed_runs": 0, "total_runs": 3})
    st = json.loads((tmp_path / "status.json").read_text())
    st["localization"] = "skipped: not implemented yet"
    (tmp_path / "status.json").write_text(json.dumps(st))
    md_path, html_path = build_report(tmp_path)
    md = md_path.read_text()
    assert "its report function raised KeyError" in md
    assert (tmp_path / "boomrep" / "report_error.txt").is_file()
    assert "invalid verdict 'almost'" in md and "figure missing: nope.png" in md
    assert "- **localization**: not implemented yet" in md
    assert ("| toy | reproduced 1 · claims held 1 · info 1 | 1 | 0 | 1 | 0 | 0 | 0 | 0 / 3 "
            "| 1.0 s |") in md
    assert "| noise.sigma | 1 |" in md and "| toy/main | 3 | 0 | 3 | 5 | 0 | serial |" in md
    assert "0.25" in md  # from results.json
    page = html_path.read_text()
    assert "<section id='summary'>" in page and "<section id='toy'" in page
    assert "<section id='localization'" not in page  # skipped: listed in the summary only
    assert "not implemented yet" in page


def test_html_is_self_contained(tmp_path, registered):
    from hmas.campaign import CampaignOptions
    from hmas.cli.reproduce import reproduce

    out, _ = reproduce(["toy"], out=tmp_path / "o", quick=True,
                       options=CampaignOptions(backend="serial", progress=False))
    page = (out / "report.html").read_text()
    assert "<script" not in page.lower() and "@import" not in page and "@font-face" not in page
    assert not re.search(r"""(src|href)\s*=\s*['"](?!data:|#)""", page)
    imgs = re.findall(r"<img [^>]*src='([^']*)'", page)
    assert len(imgs) == 1 and imgs[0].startswith("data:image/png;base64,")
    assert "toy.png" in (out / "report.md").read_text()


def test_html_escapes_text(tmp_path, registered):
    _folder(tmp_path, "badv", {"x": 1}, status="ok", meta={"seed": "<b>1</b>"})
    page = build_report(tmp_path)[1].read_text()
    assert "<b>1</b>" not in page and "&lt;b&gt;1&lt;/b&gt;" in page


def test_results_of_an_unavailable_experiment_are_flagged(tmp_path):
    _folder(tmp_path, "ghost", {"x": 1})
    reps = collect(tmp_path)
    assert [r.name for r in reps] == ["ghost"]
    assert "experiment module is unavailable" in reps[0].problem
    md = build_report(tmp_path)[0].read_text()
    assert "ghost" in md


def test_empty_folder_report(tmp_path):
    md = build_report(tmp_path)[0].read_text()
    assert "No experiment results found" in md
