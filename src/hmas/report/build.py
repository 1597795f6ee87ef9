"""Build ``report.md`` and ``report.html`` from an output folder of ``hmas reproduce``.

Numbers come only from the stored files of each experiment (``results.json`` through the
experiment's presenter, :func:`hmas.report.experiments.section`; ``meta.json`` for seeds,
configuration, versions and campaign wall times; ``status.json`` for skipped/failed
experiments); nothing is typed in here and nothing is rerun. Every row's verdict comes from
:func:`hmas.report.verdicts.evaluate` and each experiment's status from its verdict counts
(:func:`hmas.report.verdicts.status`);
``summary.json`` holds every row and, per experiment, ``{status, counts}``. The HTML page is
self-contained: figures are embedded as data URIs, the style sheet is inline, Markdown in texts
and notes is rendered (links only to anchors inside the page), the errata entries that rows link
to are appended, and there are no scripts, fonts or external links.
"""

from __future__ import annotations

import base64
import html
import json
import math
import re
import traceback
from collections.abc import Mapping
from datetime import datetime, timezone
from pathlib import Path
from typing import Any

import numpy as np

import hmas
from hmas import __version__
from hmas.campaign.store import write_atomic
from hmas.errors import InvalidConfigError
from hmas.report import verdicts as _v
from hmas.report.comparison import Comparison, Section
from hmas.report.experiments import section as experiment_section
from hmas.report.types import Row
from hmas.report.verdicts import Verdict, evaluate
from hmas.scenarios.registry import available_experiments, get_experiment, known_experiments

__all__ = ["build_report", "collect_sections", "ExperimentReport", "collect", "experiments_in",
           "verdict_counts", "render_markdown", "render_html", "summary", "errata_entries",
           "render_inline_html", "status_lines"]

_MIME = {".png": "image/png", ".jpg": "image/jpeg", ".jpeg": "image/jpeg",
         ".gif": "image/gif", ".svg": "image/svg+xml"}

_LEGACY_KEYS = ("reproduced", "differs", "holds", "fails", "inconclusive", "by construction",
                "not run", "info", "invalid")
"""Keys of the per-experiment ``verdicts`` dict of ``summary.json`` (kept for its first
readers, e.g. the terminal line of ``hmas reproduce``; ``counts`` has the verdict names)."""


class ExperimentReport:
    """Everything the report shows about one experiment folder.

    Attributes
    ----------
    name : str
    run_status : str
        From ``status.json`` (``ok``, ``failed: ...``, ``skipped: ...``) or inferred.
    section : Section or None
        From the experiment's ``report`` function (None if skipped / no results).
    meta : dict
        ``meta.json`` (seed, config, versions, wall time, campaigns).
    problem : str
        Why the section is missing or incomplete ("" if none).
    readable : bool
        False when none of the experiment's stored files could be read.
    """

    def __init__(self, name: str, status: str, section: Section | None, meta: dict,
                 problem: str = "", readable: bool = True) -> None:
        self.name = name
        self.run_status = status
        self.section = section
        self.meta = meta
        self.problem = problem
        self.readable = readable
        self.verdicts: list[Verdict] = [evaluate(r) for r in self.rows]

    @property
    def counts(self) -> dict[str, int]:
        """Rows per verdict (:func:`hmas.report.verdicts.counts`)."""
        return _v.counts(self.rows)

    @property
    def status(self) -> str:
        """What happened (:func:`hmas.report.verdicts.status`): the verdict counts, or
        ``damaged: <why>``, or the failed/skipped status; never a bare ``ok``."""
        return _v.status(self.counts, self.run_status, self.problem)

    @property
    def title(self) -> str:
        if self.section is not None and self.section.title:
            return self.section.title
        return str(self.meta.get("title") or self.name)

    @property
    def rows(self) -> list[Comparison | Row]:
        return [] if self.section is None else list(self.section.rows)


def verdict_counts(rows: list[Comparison | Row]) -> dict[str, int]:
    """Rows per verdict (:func:`hmas.report.verdicts.counts`)."""
    return _v.counts(rows)


def _legacy_counts(c: Mapping[str, int]) -> dict[str, int]:
    out = {k: int(c.get(k, 0)) for k in _LEGACY_KEYS}
    out["holds"], out["fails"] = int(c.get("claim holds", 0)), int(c.get("claim fails", 0))
    return out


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
    avail = available_experiments(names)
    reports = []
    for name in names:
        sub = out / name
        meta = _read_json(sub / "meta.json")
        meta = dict(meta) if isinstance(meta, Mapping) else {}
        st = str(status.get(name) or ("ok" if (sub / "results.json").is_file() else "not run"))
        results = _read_json(sub / "results.json")
        section, problem, readable = None, "", True
        if st.startswith("skipped"):
            problem = st
        elif not isinstance(results, Mapping):
            exists = (sub / "results.json").exists()
            what = "unreadable" if exists else "missing"
            problem = f"no stored results ({what} {sub / 'results.json'})"
            if exists and results is not None:
                problem = (f"{sub / 'results.json'} holds a {type(results).__name__}, not an "
                           "object of results")
            if meta.get("error"):
                problem += f"; the experiment raised {meta['error']}"
            readable = bool(meta) or not exists
        elif avail.get(name) != "ok":
            problem = (f"results are stored but the experiment module is unavailable here "
                       f"({avail.get(name, 'not registered')}), so its table cannot be built")
        else:
            try:
                section = experiment_section(name, dict(results), sub)
            except Exception as err:  # noqa: BLE001 - the rest of the report still builds
                problem = f"its report function raised {type(err).__name__}: {err}"
                (sub / "report_error.txt").write_text(traceback.format_exc())
            else:
                if section is None:
                    section = Section(name, get_experiment(name).title,
                                      text="(this experiment has no report yet)")
                elif not isinstance(section, Section):
                    problem = (f"its report function returned {type(section).__name__}, "
                               "not a hmas.report.comparison.Section")
                    section = None
                else:
                    bad = [type(r).__name__ for r in section.rows
                           if not isinstance(r, (Comparison, Row))]
                    if bad:
                        problem = (f"its report function returned rows that are not "
                                   f"Comparison rows ({', '.join(sorted(set(bad)))})")
                        section = None
        reports.append(ExperimentReport(name, st, section, meta, problem, readable))
    return reports


def collect_sections(out: Path) -> tuple[list[Section], dict]:
    """Report sections of every experiment with stored results under ``out`` and their meta
    (kept for callers of the first version)."""
    reps = collect(out)
    return ([r.section for r in reps if r.section is not None],
            {r.name: r.meta for r in reps if r.section is not None})


# --------------------------------------------------------------------------- helpers


def _fmt(v: Any, precision: int | None = None) -> str:
    """A value as shown in the report; reals with ``precision`` decimals when given."""
    if v is None:
        return "–"
    if isinstance(v, bool):
        return "yes" if v else "no"
    if precision is not None and isinstance(v, (int, float)) and not isinstance(v, bool):
        f = float(v)
        return f"{f:.{precision}f}" if math.isfinite(f) else str(f)
    if isinstance(v, float):
        t = f"{v:.4g}"
        if "e" in t and 1e-3 <= abs(v) < 1e6:  # 4 significant digits, no exponent
            t = np.format_float_positional(float(t), trim="-")
        return t
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt(x, precision) for x in v) + "]"
    if hasattr(v, "dtype") and hasattr(v, "tolist"):  # numpy scalars and arrays
        return _fmt(v.tolist(), precision)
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
    return (v if isinstance(v, str) else _fmt(v)).replace("|", "\\|").replace("\n", " ")


# --------------------------------------------------------------------------- errata


def _slug(title: str) -> str:
    """The anchor a Markdown renderer (GitHub's rule) gives a heading."""
    t = re.sub(r"[^\w\- ]", "", title.strip().lower())
    return t.replace(" ", "-")


def _errata_path() -> Path | None:
    # docs/errata.md of the source tree the package runs from (an editable install or a
    # checkout), else the copy an installed package carries (hmas/data/errata.md: a link to
    # docs/errata.md in the tree, the file's content in a wheel); without either, rows name
    # the anchor as text
    root = Path(hmas.__file__).resolve().parent
    for p in (root.parents[1] / "docs" / "errata.md", root / "data" / "errata.md"):
        if p.is_file():
            return p
    return None


def errata_entries(path: Path | None = None) -> dict[str, tuple[str, str]]:
    """The entries of ``docs/errata.md``: anchor -> (title, Markdown body).

    Parameters
    ----------
    path : Path or None
        The errata file (default: ``docs/errata.md`` of the source tree, when present).

    Returns
    -------
    dict
        Empty when the file is not found.
    """
    path = _errata_path() if path is None else Path(path)
    if path is None or not path.is_file():
        return {}
    entries: dict[str, tuple[str, str]] = {}
    title, body = None, []
    for line in path.read_text(encoding="utf-8").splitlines() + ["## "]:
        if line.startswith("## "):
            if title:
                entries[_slug(title)] = (title, "\n".join(body).strip())
            title, body = line[3:].strip(), []
        elif title is not None:
            body.append(line)
    return entries


# --------------------------------------------------------------------------- inline markdown


def _link(m: re.Match) -> str:
    text, url = m.group(1), m.group(2)
    return f"<a href='{url}'>{text}</a>" if url.startswith("#") else f"{text} ({url})"


def render_inline_html(text: Any) -> str:
    """Escape ``text`` for HTML and render its inline Markdown: `` `code` ``, ``**bold**``,
    ``*italic*`` and links (``[t](#anchor)`` as a link inside the page; any other target
    as ``t (url)`` text, so the page stays self-contained)."""
    out = []
    for part in re.split(r"(`[^`\n]+`)", str(text)):
        if len(part) >= 2 and part[0] == part[-1] == "`":
            out.append(f"<code>{html.escape(part[1:-1])}</code>")
            continue
        t = html.escape(part, quote=True)
        t = re.sub(r"\[([^\]\n]+)\]\(([^)\s]+)\)", _link, t)
        t = re.sub(r"\*\*(?=\S)(.+?)(?<=\S)\*\*", r"<b>\1</b>", t)
        t = re.sub(r"(?<![\w*])\*(?=[^\s*])([^*\n]+?)(?<=[^\s*])\*(?![\w*])", r"<i>\1</i>", t)
        out.append(t)
    return "".join(out)


def _blocks_html(text: str) -> str:
    """Paragraphs and ``-`` / ``1.`` lists of a Markdown text as HTML."""
    h = []
    for block in re.split(r"\n\s*\n", str(text).strip()):
        lines = [ln.strip() for ln in block.splitlines() if ln.strip()]
        if not lines:
            continue
        if re.match(r"[-*] ", lines[0]):
            items = _list_items(lines, r"[-*] ")
            h.append("<ul>" + "".join(f"<li>{render_inline_html(i)}</li>" for i in items)
                     + "</ul>")
        elif re.match(r"\d+\. ", lines[0]):
            items = _list_items(lines, r"\d+\. ")
            h.append("<ol>" + "".join(f"<li>{render_inline_html(i)}</li>" for i in items)
                     + "</ol>")
        elif lines[0].startswith("|"):
            h.append(f"<pre>{html.escape(chr(10).join(lines))}</pre>")
        else:
            h.append(f"<p>{render_inline_html(' '.join(lines))}</p>")
    return "".join(h)


def _list_items(lines: list[str], marker: str) -> list[str]:
    items: list[str] = []
    for ln in lines:
        m = re.match(marker, ln)
        if m:
            items.append(ln[m.end():])
        elif items:
            items[-1] += " " + ln
    return items


# --------------------------------------------------------------------------- rows


_ROW_COLS = ("quantity", "source", "thesis", "this run", "unit", "tolerance", "verdict", "why")


def _cells(row: Comparison | Row, v: Verdict) -> dict[str, str]:
    """The shown text of one row (Markdown in ``why``/``quantity``)."""
    prec = row.precision if isinstance(row, Comparison) else None
    ours = _fmt(row.ours, prec)
    if isinstance(row, Comparison):
        if row.se is not None and math.isfinite(row.se):
            ours += f" (SE {_fmt(row.se, None if prec is None else prec + 1)})"
        if row.tolerance is not None:
            tol = row.tolerance.describe(row.se)
        elif row.test is not None:
            tol = f"{row.test.name}, α = {row.test.alpha:g}"
        else:
            tol = "–"
    else:
        tol = str(row.tolerance) or "–"
    verdict = v.verdict if v.verdict != "invalid" else f"invalid verdict {row.verdict!r}"
    if v.verdict in _v.COUNTED_VERDICTS and not _v.is_counted(row, v):
        verdict += " (not counted)"
    why = "; ".join(x for x in (v.reason, row.note) if x)
    return {"quantity": row.quantity, "source": row.source or "–",
            "thesis": _fmt(row.thesis, prec), "ours": ours, "unit": row.unit or "",
            "tolerance": tol, "verdict": verdict, "why": why,
            "cls": "invalid" if v.verdict == "invalid" else v.verdict.replace(" ", "-"),
            "errata": row.errata_slug if isinstance(row, Comparison) else ""}


_TEXT_ERRATA = re.compile(r"(?:docs/)?errata\.md#([a-z0-9][a-z0-9-]*)")
_LINK_ERRATA = re.compile(r"\[([^\]\n]+)\]\((?:docs/)?errata\.md#([a-z0-9][a-z0-9-]*)\)")


def link_errata(text: str, errata: Mapping) -> str:
    """``text`` (Markdown) with its references to ``errata.md#slug`` pointing at the entry
    embedded in the report (``#errata-slug``), or, for a slug that ``errata`` lacks, shown as
    code ``docs/errata.md#slug`` (the results folder holds no ``errata.md`` to link to)."""
    def linked(m: re.Match) -> str:
        label, slug = m.group(1), m.group(2)
        return f"[{label}](#errata-{slug})" if slug in errata else \
            f"{label} (`docs/errata.md#{slug}`)"

    def bare(m: re.Match) -> str:
        slug = m.group(1)
        return f"[errata: {slug}](#errata-{slug})" if slug in errata else \
            f"`docs/errata.md#{slug}`"

    parts = re.split(r"(`[^`\n]+`)", _LINK_ERRATA.sub(linked, str(text)))
    return "".join(x if x.startswith("`") else _TEXT_ERRATA.sub(bare, x) for x in parts)


def _errata_used(reps: list[ExperimentReport]) -> list[str]:
    """The errata slugs the report refers to, in order: the rows' ``errata`` and every
    ``errata.md#slug`` in a section's text or a row's note or verdict reason."""
    seen: list[str] = []

    def add(slug: str) -> None:
        if slug and slug not in seen:
            seen.append(slug)

    for r in reps:
        if r.section is not None and r.section.text:
            for slug in _TEXT_ERRATA.findall(str(r.section.text)):
                add(slug)
        for row, v in zip(r.rows, r.verdicts):
            add(row.errata_slug if isinstance(row, Comparison) else "")
            for slug in _TEXT_ERRATA.findall(f"{v.reason or ''} {row.note or ''}"):
                add(slug)
    return seen


# --------------------------------------------------------------------------- summary table


_CAMP_COLS = ("campaign", "runs", "failed", "computed", "seed", "stream", "backend",
              "wall time", "config hash")
_SUMMARY_KEYS = ("reproduced", "differs", "claim holds", "claim fails", "inconclusive",
                 "not run")
_SUMMARY_COLS = ("experiment", "status", "reproduced", "differs", "claims held",
                 "claims failed", "inconclusive", "not run", "failed runs", "wall time")


def _camp_cells(c: Mapping) -> list[str]:
    w = c.get("wall_time_s")
    return [_fmt(c.get("name")), _fmt(c.get("runs")), _fmt(c.get("failed")),
            _fmt(c.get("computed")), _fmt(c.get("seed")), _fmt(c.get("stream")),
            _fmt(c.get("backend")), f"{w:.2f} s" if isinstance(w, (int, float)) else "–",
            _fmt(c.get("config_hash"))]


def _summary_rows(reps: list[ExperimentReport]) -> list[list[str]]:
    rows = []
    for r in reps:
        c = r.counts
        fr = r.meta.get("failed_runs")
        tr = r.meta.get("total_runs")
        runs = f"{_fmt(fr)} / {_fmt(tr)}" if r.meta and tr else "–"
        rows.append([r.name, r.status] + [str(c[k]) for k in _SUMMARY_KEYS]
                    + [runs, _wall(r.meta)])
    return rows


def _total_cells(reps: list[ExperimentReport]) -> list[str]:
    tot = _v.counts([row for r in reps for row in r.rows])
    return [str(tot[k]) for k in _SUMMARY_KEYS]


def _params(r: ExperimentReport) -> list[tuple[str, Any]]:
    items = _flatten(r.meta.get("config") or {})
    known = {k: _fmt(v) for k, v in items}
    known.update({k: _fmt(v) for k, v in r.meta.items() if k in ("seed", "quick")})
    if r.section is not None and r.section.params:
        # a parameter the section repeats from meta.json's configuration is listed once
        items += [(f"(report) {k}", v) for k, v in _flatten(r.section.params)
                  if known.get(k) != _fmt(v)]
    return items


def _first_errors(camps: list) -> list[tuple[str, str]]:
    out = []
    for c in camps:
        for i, e in (c.get("first_errors") or {}).items():
            out.append((f"{c.get('name')} run {i}", str(e)))
    return out


def _skipped(reps: list[ExperimentReport]) -> list[ExperimentReport]:
    return [r for r in reps if r.run_status.startswith("skipped")]


def _failed(reps: list[ExperimentReport]) -> list[ExperimentReport]:
    return [r for r in reps if r.run_status.startswith("failed")]


# --------------------------------------------------------------------------- markdown


def render_markdown(reps: list[ExperimentReport], out: Path) -> str:
    """The Markdown report (figures linked by relative path)."""
    now = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    errata = errata_entries()
    md = ["# hmas reproduction report", "",
          f"Built {now} by hmas {__version__} from the stored results in `{out}`; "
          "nothing was rerun to build it. Verdicts: a number is *reproduced* within its "
          "stated tolerance, a claim *holds* or *fails* by a paired test at the stated α, "
          "*inconclusive* when too few runs decide; *by construction*, *info* and "
          "*not run* rows are shown, never counted.", "", "## Summary", ""]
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
        if _skipped(reps):
            md += ["Skipped:", ""] + [f"- **{r.name}**: {r.run_status[len('skipped: '):]}"
                                      for r in _skipped(reps)] + [""]
        if _failed(reps):
            md += ["Failed:", ""] + [f"- **{r.name}**: {r.run_status[len('failed: '):]}"
                                     for r in _failed(reps)] + [""]
    for r in reps:
        if r.run_status.startswith("skipped"):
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
            md += [link_errata(s.text, errata), ""]
        if s is not None and s.rows:
            md.append("| " + " | ".join(_ROW_COLS) + " |")
            md.append("|" + "---|" * len(_ROW_COLS))
            for row, v in zip(s.rows, r.verdicts):
                c = _cells(row, v)
                why = link_errata(c["why"], errata)
                if c["errata"]:
                    ref = (f"[errata: {c['errata']}](#errata-{c['errata']})"
                           if c["errata"] in errata else f"errata: `docs/errata.md#{c['errata']}`")
                    why = f"{why}; {ref}" if why else ref
                md.append("| " + " | ".join(_md_cell(x) for x in (
                    c["quantity"], c["source"], c["thesis"], c["ours"], c["unit"],
                    c["tolerance"], c["verdict"], why)) + " |")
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
    used = [slug for slug in _errata_used(reps) if slug in errata]
    if used:
        md += ["## Errata referenced by this report", "",
               "From `docs/errata.md` of the hmas repository.", ""]
        for slug in used:
            title, body = errata[slug]
            md += [f"### Errata: {title}", "", body, ""]
    return "\n".join(md) + "\n"


# --------------------------------------------------------------------------- html


_CSS = (
    "body{font-family:sans-serif;max-width:1150px;margin:auto;padding:1em;color:#222}"
    "table{border-collapse:collapse;margin:0.6em 0}td,th{border:1px solid #999;"
    "padding:3px 6px;font-size:90%;vertical-align:top}th{background:#eee}"
    ".reproduced,.claim-holds{background:#cfc}.differs,.claim-fails{background:#fcc}"
    ".inconclusive{background:#ffd}.by-construction{background:#eee;color:#555}"
    ".not-run{background:#eee}.info{background:#eef}.invalid{background:#f9c}"
    ".st-damaged,.st-failed{color:#b00;font-weight:bold}.st-skipped{color:#777}"
    ".problem{border-left:4px solid #b00;padding:0.3em 0.8em;background:#fee}"
    "figure{display:inline-block;margin:0.5em}img{max-width:100%}"
    "figcaption{font-size:85%;color:#555}.meta{color:#444}"
    "code{background:#f4f4f4;padding:0 2px}"
)


def _esc(v: Any) -> str:
    return html.escape(_fmt(v), quote=True)


def _st_class(status: str) -> str:
    head = status.split(":", 1)[0].strip()
    if head in ("damaged", "failed", "skipped"):
        return "st-" + head
    return "st-failed" if "claims failed" in status else "st-ran"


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


def _rows_html(r: ExperimentReport, errata: Mapping) -> str:
    h = ["<table class='results'><tr>" + "".join(f"<th>{c}</th>" for c in _ROW_COLS)
         + "</tr>"]
    for row, v in zip(r.rows, r.verdicts):
        c = _cells(row, v)
        why = render_inline_html(link_errata(c["why"], errata))
        if c["errata"]:
            slug = html.escape(c["errata"])
            ref = (f"<a href='#errata-{slug}'>errata: {slug}</a>" if c["errata"] in errata
                   else f"errata: <code>docs/errata.md#{slug}</code>")
            why = f"{why}; {ref}" if why else ref
        h.append("<tr>" + f"<td>{render_inline_html(c['quantity'])}</td>" + "".join(
            f"<td>{html.escape(c[k])}</td>" for k in ("source", "thesis", "ours", "unit",
                                                     "tolerance"))
            + f"<td class='{html.escape(c['cls'])}'>{html.escape(c['verdict'])}</td>"
            f"<td>{why}</td></tr>")
    h.append("</table>")
    return "".join(h)


def render_html(reps: list[ExperimentReport], out: Path) -> str:
    """The self-contained HTML report (figures as data URIs, inline CSS, no scripts)."""
    now = datetime.now(timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    errata = errata_entries()
    h = ["<!DOCTYPE html><html lang='en'><head><meta charset='utf-8'>",
         "<title>hmas reproduction report</title>", f"<style>{_CSS}</style></head><body>",
         "<h1>hmas reproduction report</h1>",
         f"<p class='meta'>Built {html.escape(now)} by hmas {html.escape(__version__)} from the "
         f"stored results in <code>{html.escape(str(out))}</code>; nothing was rerun. "
         "Verdicts: a number is <i>reproduced</i> within its stated tolerance, a claim "
         "<i>holds</i> or <i>fails</i> by a paired test at the stated α, <i>inconclusive</i> "
         "when too few runs decide; <i>by construction</i>, <i>info</i> and <i>not run</i> "
         "rows are shown, never counted.</p>",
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
        if _skipped(reps):
            h.append("<p>Skipped:</p><ul class='skipped'>" + "".join(
                f"<li><b>{html.escape(r.name)}</b>: "
                f"{html.escape(r.run_status[len('skipped: '):])}</li>"
                for r in _skipped(reps)) + "</ul>")
    h.append("</section>")
    for r in reps:
        if r.run_status.startswith("skipped"):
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
            h.append(_blocks_html(link_errata(s.text, errata)))
        if s is not None and s.rows:
            h.append(_rows_html(r, errata))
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
    used = [slug for slug in _errata_used(reps) if slug in errata]
    if used:
        h.append("<section id='errata'><h2>Errata referenced by this report</h2>"
                 "<p class='meta'>From <code>docs/errata.md</code> of the hmas repository.</p>")
        for slug in used:
            title, body = errata[slug]
            h.append(f"<section id='errata-{html.escape(slug)}'><h3>{html.escape(title)}</h3>"
                     f"{_blocks_html(body)}</section>")
        h.append("</section>")
    h.append("</body></html>")
    return "\n".join(h)


# --------------------------------------------------------------------------- summary.json


def summary(reps: list[ExperimentReport]) -> dict:
    """Machine-readable summary, written to ``summary.json`` by :func:`build_report`.

    Returns
    -------
    dict
        ``experiments``: per experiment ``{status, counts, run_status, problem, verdicts,
        failed_runs, total_runs, wall_time_s}`` (``counts`` by verdict name, see
        :func:`hmas.report.verdicts.counts`; ``verdicts`` the same counts under the first
        version's keys ``holds``/``fails``); ``rows``: every row as
        :func:`hmas.report.verdicts.row_record`; ``counts`` and ``total`` (first-version
        keys): the totals.
    """
    exps = {}
    rows = []
    all_rows = []
    for r in reps:
        c = r.counts
        exps[r.name] = {"status": r.status, "counts": c, "run_status": r.run_status,
                        "problem": r.problem, "verdicts": _legacy_counts(c),
                        "failed_runs": r.meta.get("failed_runs"),
                        "total_runs": r.meta.get("total_runs"),
                        "wall_time_s": r.meta.get("wall_time_s")}
        rows += [_v.row_record(r.name, row) for row in r.rows]
        all_rows += r.rows
    tot = _v.counts(all_rows)
    return {"experiments": exps, "rows": rows, "counts": tot, "total": _legacy_counts(tot)}


def status_lines(out: Path, names: list[str] | None = None) -> list[str]:
    """One terminal line per experiment, ``"<name>: <status>"``, from ``out/summary.json``
    (written by :func:`build_report`); the status is the one of the report (verdict counts,
    ``damaged: ...``, ``failed: ...``), never a bare ``ok`` beside a failed claim.

    Parameters
    ----------
    out : Path
        The results folder.
    names : list of str or None
        Experiments to list, in this order (default: all in ``summary.json``). A name missing
        from the summary is listed as ``"<name>: no report (summary.json lacks it)"``.

    Raises
    ------
    InvalidConfigError
        If ``summary.json`` is missing or unreadable.
    """
    summ = _read_json(Path(out) / "summary.json")
    exps = summ.get("experiments") if isinstance(summ, Mapping) else None
    if not isinstance(exps, Mapping):
        raise InvalidConfigError(f"{Path(out) / 'summary.json'} is missing or unreadable; "
                                 f"run hmas report {out}")
    lines = []
    for name in (list(exps) if names is None else names):
        e = exps.get(name)
        st = e.get("status") if isinstance(e, Mapping) else None
        lines.append(f"{name}: {st}" if st else f"{name}: no report (summary.json lacks it)")
    return lines


def build_report(out: Path) -> tuple[Path, Path]:
    """Write ``out/report.md``, ``out/report.html`` and ``out/summary.json`` from stored
    results; return the paths of the first two.

    Raises
    ------
    InvalidConfigError
        If ``out`` is not a folder, or if it holds experiment files of which none can be read
        (``status.json`` and every ``results.json`` / ``meta.json`` unreadable); a folder
        with some readable results gets a report whose unreadable experiments are marked
        ``damaged``.
    """
    out = Path(out).resolve()
    reps = collect(out)
    if reps and not any(r.readable for r in reps) \
            and not isinstance(_read_json(out / "status.json"), Mapping):
        raise InvalidConfigError(
            f"nothing in {out} can be read: status.json and the results of "
            f"{', '.join(r.name for r in reps)} are missing or damaged; rerun hmas reproduce")
    md_path = out / "report.md"
    html_path = out / "report.html"
    for path, text in ((md_path, render_markdown(reps, out)), (html_path, render_html(reps, out)),
                       (out / "summary.json", json.dumps(summary(reps), indent=2))):
        write_atomic(path, text)
    return md_path, html_path
