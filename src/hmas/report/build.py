"""Build ``report.md`` and ``report.html`` from an output folder of ``hmas reproduce``.

Numbers come only from the stored files of each experiment (``results.json`` through the
experiment's ``report`` function, ``meta.json`` for seeds, configuration, versions and
campaign wall times, ``status.json`` for skipped/failed experiments); nothing is typed in
here and nothing is rerun. The HTML page is self-contained: figures are embedded as data URIs,
the style sheet is inline, and there are no scripts, fonts or external links.
"""

from __future__ import annotations

import base64
import html
import json
import traceback
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

from hmas import __version__
from hmas.errors import InvalidConfigError
from hmas.report.types import VERDICTS, Row, Section
from hmas.scenarios.registry import available_experiments, get_experiment, known_experiments

__all__ = ["build_report", "collect_sections", "ExperimentReport", "collect", "experiments_in",
           "verdict_counts", "render_markdown", "render_html", "summary"]

_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
         ".gif": "image/gif", ".svg": "image/svg+xml"}

_COUNTED = ("reproduced", "differs", "holds", "fails", "not run", "info")


class ExperimentReport:
    """Everything the report shows about one experiment folder.

    Attributes
    ----------
    name : str
    status : str
        From ``status.json`` (``ok``, ``failed: ...``, ``skipped: ...``) or inferred.
    section : Section or None
        From the experiment's ``report`` function (None if skipped / no results).
    meta : dict
        ``meta.json`` (seed, config, versions, wall time, campaigns).
    problem : str
        Why the section is missing or incomplete ("" if none).
    """

    def __init__(self, name: str, status: str, section: Section | None, meta: dict,
                 problem: str = "") -> None:
        self.name = name
        self.status = status
        self.section = section
        self.meta = meta
        self.problem = problem

    @property
    def title(self) -> str:
        if self.section is not None and self.section.title:
            return self.section.title
        return str(self.meta.get("title") or self.name)

    @property
    def rows(self) -> list[Row]:
        return [] if self.section is None else list(self.section.rows)


def verdict_counts(rows: list[Row]) -> dict[str, int]:
    """Rows per verdict (``invalid`` counts verdicts outside :data:`VERDICTS`)."""
    c = {v: 0 for v in _COUNTED}
    c["invalid"] = 0
    for r in rows:
        if r.verdict in c and r.verdict in VERDICTS:
            c[r.verdict] += 1
        else:
            c["invalid"] += 1
    return c


def _read_json(path: Path) -> Any:
    try:
        return json.loads(path.read_text())
    except (OSError, ValueError):
        return None


def experiments_in(out: Path) -> list[str]:
    """Names of the experiments stored under the results folder ``out`` (from its
    ``status.json`` and its ``<name>/results.json`` / ``<name>/meta.json`` files), thesis
    experiments first; empty for a folder that ``hmas reproduce`` did not write.

    Raises
    ------
    InvalidConfigError
        If ``out`` does not exist or is not a folder.
    """
    out = Path(out).resolve()
    if not out.exists():
        raise InvalidConfigError(f"no such results folder: {out}")
    if not out.is_dir():
        raise InvalidConfigError(f"{out} is not a folder; give the --out folder of hmas reproduce")
    status = _read_json(out / "status.json")
    status = dict(status) if isinstance(status, Mapping) else {}
    names = [n for n in known_experiments() if n in status or (out / n / "results.json").is_file()
             or (out / n / "meta.json").is_file()]
    names += [n for n in status if n not in names]
    names += sorted(p.parent.name for p in out.glob("*/meta.json") if p.parent.name not in names)
    return names


def collect(out: Path) -> list[ExperimentReport]:
    """One :class:`ExperimentReport` per experiment found under ``out`` (status or folder)."""
    out = Path(out).resolve()
    names = experiments_in(out)
    status = _read_json(out / "status.json")
    status = dict(status) if isinstance(status, Mapping) else {}
    avail = available_experiments()
    reports = []
    for name in names:
        sub = out / name
        meta = _read_json(sub / "meta.json")
        meta = dict(meta) if isinstance(meta, Mapping) else {}
        st = str(status.get(name) or ("ok" if (sub / "results.json").is_file() else "not run"))
        results = _read_json(sub / "results.json")
        section, problem = None, ""
        if st.startswith("skipped"):
            problem = st
        elif not isinstance(results, Mapping):
            what = "unreadable" if (sub / "results.json").exists() else "missing"
            problem = f"no stored results ({what} {sub / 'results.json'})"
            if meta.get("error"):
                problem += f"; the experiment raised {meta['error']}"
        elif avail.get(name) != "ok":
            problem = (f"results are stored but the experiment module is unavailable here "
                       f"({avail.get(name, 'not registered')}), so its table cannot be built")
        else:
            exp = get_experiment(name)
            if exp.report is None:
                section = Section(name, exp.title, text="(this experiment has no report yet)")
            else:
                try:
                    section = exp.report(dict(results), sub)
                except Exception as err:  # noqa: BLE001 - the rest of the report still builds
                    problem = f"its report function raised {type(err).__name__}: {err}"
                    (sub / "report_error.txt").write_text(traceback.format_exc())
                else:
                    if not isinstance(section, Section):
                        problem = (f"its report function returned {type(section).__name__}, "
                                   "not a hmas.report.Section")
                        section = None
        reports.append(ExperimentReport(name, st, section, meta, problem))
    return reports


def collect_sections(out: Path) -> tuple[list[Section], dict]:
    """Report sections of every experiment with stored results under ``out`` and their meta
    (kept for callers of the first version)."""
    reps = collect(out)
    return ([r.section for r in reps if r.section is not None],
            {r.name: r.meta for r in reps if r.section is not None})


# --------------------------------------------------------------------------- helpers


def _fmt(v: Any) -> str:
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x) for x in v) + "]"
    return str(v)


def _flatten(d: Mapping, prefix: str = "") -> list[tuple[str, Any]]:
    items: list[tuple[str, Any]] = []
    for k, v in d.items():
        key = f"{prefix}{k}"
        if isinstance(v, Mapping) and v:
            items += _flatten(v, key + ".")
        else:
            items.append((key, v))
    return items


def _figure_path(f: Any, out: Path, sub: Path) -> Path:
    p = Path(f)
    if p.is_absolute() or p.is_file():
        return p
    for base in (sub, out):
        if (base / p).is_file():
            return base / p
    return sub / p


def _rel(p: Path, out: Path) -> str:
    try:
        return str(p.resolve().relative_to(out.resolve()))
    except ValueError:
        return str(p)


def _wall(meta: Mapping) -> str:
    w = meta.get("wall_time_s")
    return f"{w:.1f} s" if isinstance(w, (int, float)) else "–"


def _md_cell(v: Any) -> str:
    return _fmt(v).replace("|", "\\|").replace("\n", " ")


_ROW_COLS = ("quantity", "source", "thesis", "this run", "unit", "tolerance", "verdict", "note")
_CAMP_COLS = ("campaign", "runs", "failed", "computed", "seed", "stream", "backend",
              "wall time", "config hash")


def _camp_cells(c: Mapping) -> list[str]:
    w = c.get("wall_time_s")
    return [_fmt(c.get("name")), _fmt(c.get("runs")), _fmt(c.get("failed")),
            _fmt(c.get("computed")), _fmt(c.get("seed")), _fmt(c.get("stream")),
            _fmt(c.get("backend")), f"{w:.2f} s" if isinstance(w, (int, float)) else "–",
            _fmt(c.get("config_hash"))]


def _summary_rows(reps: list[ExperimentReport]) -> list[list[str]]:
    rows = []
    for r in reps:
        c = verdict_counts(r.rows)
        fr = r.meta.get("failed_runs")
        tr = r.meta.get("total_runs")
        runs = f"{_fmt(fr)} / {_fmt(tr)}" if r.meta and tr else "–"
        rows.append([r.name, r.status] + [str(c[v]) for v in _COUNTED[:5]]
                    + [runs, _wall(r.meta)])
    return rows


def _total_cells(reps: list[ExperimentReport]) -> list[str]:
    tot = verdict_counts([row for r in reps for row in r.rows])
    return [str(tot[v]) for v in _COUNTED[:5]]


_SUMMARY_COLS = ("experiment", "status", "reproduced", "differs", "holds", "fails", "not run",
                 "failed runs", "wall time")


# --------------------------------------------------------------------------- markdown


def render_markdown(reps: list[ExperimentReport], out: Path) -> str:
    """The Markdown report (figures linked by relative path)."""
    now = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    md = ["# hmas reproduction report", "",
          f"Built {now} by hmas {__version__} from the stored results in `{out}`; "
          "nothing was rerun to build it.", "", "## Summary", ""]
    if not reps:
        md += ["No experiment results found in this folder.", ""]
    else:
        md.append("| " + " | ".join(_SUMMARY_COLS) + " |")
        md.append("|" + "---|" * len(_SUMMARY_COLS))
        for row in _summary_rows(reps):
            md.append("| " + " | ".join(_md_cell(c) for c in row) + " |")
        if len(reps) > 1:
            md.append("| **total** | | " + " | ".join(_total_cells(reps)) + " | | |")
        md.append("")
        skipped = [r for r in reps if r.status.startswith("skipped")]
        if skipped:
            md += ["Skipped:", ""] + [f"- **{r.name}**: {r.status[len('skipped: '):]}"
                                      for r in skipped] + [""]
        failed = [r for r in reps if r.status.startswith("failed")]
        if failed:
            md += ["Failed:", ""] + [f"- **{r.name}**: {r.status[len('failed: '):]}"
                                     for r in failed] + [""]
    for r in reps:
        if r.status.startswith("skipped"):
            continue
        sub = out / r.name
        md += [f"## {r.title}", "", f"Experiment `{r.name}`, status **{r.status}**."]
        mt = r.meta
        if mt:
            md.append(f"Seed {mt.get('seed')}, quick={mt.get('quick')}, wall time "
                      f"{_wall(mt)}, hmas {mt.get('hmas_version')}, Python {mt.get('python')}.")
        md.append("")
        if r.problem:
            md += [f"> **Problem:** {r.problem}", ""]
        s = r.section
        if s is not None and s.text:
            md += [s.text, ""]
        if s is not None and s.rows:
            md.append("| " + " | ".join(_ROW_COLS) + " |")
            md.append("|" + "---|" * len(_ROW_COLS))
            for row in s.rows:
                v = row.verdict if row.verdict in VERDICTS else f"invalid verdict {row.verdict!r}"
                md.append("| " + " | ".join(_md_cell(c) for c in (
                    row.quantity, row.source, row.thesis, row.ours, row.unit, row.tolerance, v,
                    row.note)) + " |")
            md.append("")
        if s is not None:
            for f in s.figures:
                p = _figure_path(f, out, sub)
                md.append(f"![{p.name}]({_rel(p, out)})" if p.is_file()
                          else f"*(figure missing: {p.name})*")
            if s.figures:
                md.append("")
        params = _params(r)
        if params:
            md += ["**Parameters**", "", "| parameter | value |", "|---|---|"]
            md += [f"| {_md_cell(k)} | {_md_cell(v)} |" for k, v in params] + [""]
        camps = mt.get("campaigns") or []
        if camps:
            md += ["**Campaigns**", "", "| " + " | ".join(_CAMP_COLS) + " |",
                   "|" + "---|" * len(_CAMP_COLS)]
            md += ["| " + " | ".join(_md_cell(c) for c in _camp_cells(c)) + " |"
                   for c in camps] + [""]
            errs = _first_errors(camps)
            if errs:
                md += ["First errors (full tracebacks in the campaign database):", ""]
                md += [f"- `{_md_cell(k)}`: {_md_cell(v)}" for k, v in errs] + [""]
        vers = mt.get("versions") or {}
        if vers:
            md += ["Versions: " + ", ".join(f"{k} {v}" for k, v in vers.items()
                                            if v is not None), ""]
    return "\n".join(md) + "\n"


def _first_errors(camps: list) -> list[tuple[str, str]]:
    out = []
    for c in camps:
        for i, e in (c.get("first_errors") or {}).items():
            out.append((f"{c.get('name')} run {i}", str(e)))
    return out


def _params(r: ExperimentReport) -> list[tuple[str, Any]]:
    items = _flatten(r.meta.get("config") or {})
    if r.section is not None and r.section.params:
        items += [(f"(report) {k}", v) for k, v in _flatten(r.section.params)]
    return items


# --------------------------------------------------------------------------- html


_CSS = (
    "body{font-family:sans-serif;max-width:1150px;margin:auto;padding:1em;color:#222}"
    "table{border-collapse:collapse;margin:0.6em 0}td,th{border:1px solid #999;"
    "padding:3px 6px;font-size:90%;vertical-align:top}th{background:#eee}"
    ".reproduced,.holds{background:#cfc}.differs,.fails{background:#fcc}"
    ".not-run{background:#eee}.info{background:#eef}.invalid{background:#f9c}"
    ".st-ok{color:#070}.st-failed{color:#b00;font-weight:bold}.st-skipped{color:#777}"
    ".problem{border-left:4px solid #b00;padding:0.3em 0.8em;background:#fee}"
    "figure{display:inline-block;margin:0.5em}img{max-width:100%}"
    "figcaption{font-size:85%;color:#555}.meta{color:#444}"
)


def _esc(v: Any) -> str:
    return html.escape(_fmt(v), quote=True)


def _st_class(status: str) -> str:
    return "st-" + status.split(":", 1)[0].strip().replace(" ", "-")


def _table(cols: tuple[str, ...] | list[str], rows: list[list[str]], cls: str = "") -> str:
    h = [f"<table class='{cls}'><tr>" + "".join(f"<th>{html.escape(c)}</th>" for c in cols)
         + "</tr>"]
    for row in rows:
        h.append("<tr>" + "".join(f"<td>{html.escape(c)}</td>" for c in row) + "</tr>")
    h.append("</table>")
    return "".join(h)


def _img(p: Path) -> str:
    mime = _MIME.get(p.suffix.lower())
    if not p.is_file():
        return f"<p class='problem'>figure missing: {html.escape(p.name)}</p>"
    if mime is None:
        return (f"<p class='problem'>figure {html.escape(p.name)} cannot be embedded "
                f"(accepted: {', '.join(_MIME)})</p>")
    b64 = base64.b64encode(p.read_bytes()).decode("ascii")
    return (f"<figure><img alt='{html.escape(p.name)}' src='data:{mime};base64,{b64}'/>"
            f"<figcaption>{html.escape(p.name)}</figcaption></figure>")


def render_html(reps: list[ExperimentReport], out: Path) -> str:
    """The self-contained HTML report (figures as data URIs, inline CSS, no scripts)."""
    now = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    h = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
         "<title>hmas reproduction report</title>", f"<style>{_CSS}</style></head><body>",
         "<h1>hmas reproduction report</h1>",
         f"<p class='meta'>Built {html.escape(now)} by hmas {html.escape(__version__)} from the "
         f"stored results in <code>{html.escape(str(out))}</code>; nothing was rerun.</p>",
         "<section id='summary'><h2>Summary</h2>"]
    if not reps:
        h.append("<p>No experiment results found in this folder.</p>")
    else:
        h.append("<table class='summary'><tr>" + "".join(
            f"<th>{html.escape(c)}</th>" for c in _SUMMARY_COLS) + "</tr>")
        for r, row in zip(reps, _summary_rows(reps)):
            cells = [f"<td><a href='#{html.escape(r.name)}'>{html.escape(row[0])}</a></td>",
                     f"<td class='{_st_class(r.status)}'>{html.escape(row[1])}</td>"]
            cells += [f"<td>{html.escape(c)}</td>" for c in row[2:]]
            h.append("<tr>" + "".join(cells) + "</tr>")
        if len(reps) > 1:
            h.append("<tr><th>total</th><td></td>" + "".join(
                f"<th>{c}</th>" for c in _total_cells(reps)) + "<td></td><td></td></tr>")
        h.append("</table>")
        skipped = [r for r in reps if r.status.startswith("skipped")]
        if skipped:
            h.append("<p>Skipped:</p><ul class='skipped'>" + "".join(
                f"<li><b>{html.escape(r.name)}</b>: "
                f"{html.escape(r.status[len('skipped: '):])}</li>" for r in skipped) + "</ul>")
    h.append("</section>")
    for r in reps:
        if r.status.startswith("skipped"):
            continue
        sub = out / r.name
        mt = r.meta
        h.append(f"<section id='{html.escape(r.name)}' class='experiment'>"
                 f"<h2>{html.escape(r.title)}</h2>"
                 f"<p class='meta'>Experiment <code>{html.escape(r.name)}</code>, status "
                 f"<span class='{_st_class(r.status)}'>{html.escape(r.status)}</span>.")
        if mt:
            h.append(f" Seed {_esc(mt.get('seed'))}, quick={_esc(mt.get('quick'))}, wall time "
                     f"{html.escape(_wall(mt))}, hmas {_esc(mt.get('hmas_version'))}, Python "
                     f"{_esc(mt.get('python'))}.")
        h.append("</p>")
        if r.problem:
            h.append(f"<p class='problem'>Problem: {html.escape(r.problem)}</p>")
        s = r.section
        if s is not None and s.text:
            h.append(f"<p>{html.escape(s.text)}</p>")
        if s is not None and s.rows:
            h.append("<table class='results'><tr>" + "".join(
                f"<th>{c}</th>" for c in _ROW_COLS) + "</tr>")
            for row in s.rows:
                ok = row.verdict in VERDICTS
                cls = row.verdict.replace(" ", "-") if ok else "invalid"
                v = row.verdict if ok else f"invalid verdict {row.verdict!r}"
                h.append("<tr>" + "".join(f"<td>{_esc(c)}</td>" for c in (
                    row.quantity, row.source, row.thesis, row.ours, row.unit, row.tolerance))
                    + f"<td class='{html.escape(cls)}'>{html.escape(v)}</td>"
                    f"<td>{_esc(row.note)}</td></tr>")
            h.append("</table>")
        if s is not None and s.figures:
            h.append("<div class='figures'>" + "".join(
                _img(_figure_path(f, out, sub)) for f in s.figures) + "</div>")
        params = _params(r)
        if params:
            h.append("<h3>Parameters</h3>" + _table(
                ("parameter", "value"), [[k, _fmt(v)] for k, v in params], "params"))
        camps = mt.get("campaigns") or []
        if camps:
            h.append("<h3>Campaigns</h3>" + _table(
                _CAMP_COLS, [_camp_cells(c) for c in camps], "campaigns"))
            errs = _first_errors(camps)
            if errs:
                h.append("<p>First errors (full tracebacks in the campaign database):</p><ul>"
                         + "".join(f"<li><code>{html.escape(k)}</code>: {html.escape(v)}</li>"
                                   for k, v in errs) + "</ul>")
        vers = mt.get("versions") or {}
        if vers:
            h.append("<p class='meta'>Versions: " + html.escape(", ".join(
                f"{k} {v}" for k, v in vers.items() if v is not None)) + "</p>")
        h.append("</section>")
    h.append("</body></html>")
    return "\n".join(h)


def summary(reps: list[ExperimentReport]) -> dict:
    """Machine-readable summary: per experiment its status, verdict counts, failed runs and
    wall time, plus the totals (written to ``summary.json`` by :func:`build_report`)."""
    exps = {}
    total = {v: 0 for v in (*_COUNTED, "invalid")}
    for r in reps:
        c = verdict_counts(r.rows)
        for k, v in c.items():
            total[k] += v
        exps[r.name] = {"status": r.status, "verdicts": c, "problem": r.problem,
                        "failed_runs": r.meta.get("failed_runs"),
                        "total_runs": r.meta.get("total_runs"),
                        "wall_time_s": r.meta.get("wall_time_s")}
    return {"experiments": exps, "total": total}


def build_report(out: Path) -> tuple[Path, Path]:
    """Write ``out/report.md``, ``out/report.html`` and ``out/summary.json`` from stored
    results; return the paths of the first two."""
    out = Path(out).resolve()
    reps = collect(out)
    md_path = out / "report.md"
    html_path = out / "report.html"
    for path, text in ((md_path, render_markdown(reps, out)), (html_path, render_html(reps, out)),
                       (out / "summary.json", json.dumps(summary(reps), indent=2))):
        tmp = path.with_name(f".{path.name}.tmp")
        tmp.write_text(text, encoding="utf-8")
        tmp.replace(path)
    return md_path, html_path
