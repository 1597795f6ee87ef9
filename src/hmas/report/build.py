"""Build ``report.md`` and ``report.html`` from an output folder of ``hmas reproduce``.

Numbers come only from the stored ``results.json`` of each experiment, through the
experiment's ``report`` function; nothing is typed in here.
"""

from __future__ import annotations

import base64
import html
import json
from pathlib import Path

from hmas.errors import InvalidConfigError
from hmas.report.types import Section
from hmas.scenarios.registry import EXPERIMENT_MODULES, available_experiments, get_experiment

__all__ = ["build_report", "collect_sections"]


def collect_sections(out: Path) -> tuple[list[Section], dict]:
    """Report sections of every experiment with stored results under ``out``."""
    out = Path(out)
    if not out.is_dir():
        raise InvalidConfigError(f"no such results folder: {out}")
    avail = available_experiments()
    sections, meta = [], {}
    for name in EXPERIMENT_MODULES:
        res = out / name / "results.json"
        if not res.is_file():
            continue
        if avail[name] != "ok":
            continue
        exp = get_experiment(name)
        results = json.loads(res.read_text())
        m = out / name / "meta.json"
        meta[name] = json.loads(m.read_text()) if m.is_file() else {}
        if exp.report is None:
            sections.append(Section(name, exp.title, text="(this experiment has no report yet)"))
        else:
            sections.append(exp.report(results, out / name))
    return sections, meta


def _fmt(v) -> str:
    if v is None:
        return "–"
    if isinstance(v, float):
        return f"{v:.4g}"
    return str(v)


def build_report(out: Path) -> tuple[Path, Path]:
    """Write ``out/report.md`` and ``out/report.html``; return their paths."""
    out = Path(out)
    sections, meta = collect_sections(out)
    status_file = out / "status.json"
    status = json.loads(status_file.read_text()) if status_file.is_file() else {}
    md = ["# hmas reproduction report", ""]
    if not sections:
        md.append("No experiment results found in this folder.")
    for name, st in status.items():
        if st != "ok":
            md.append(f"- **{name}**: {st}")
    md.append("")
    body = []
    for s in sections:
        mt = meta.get(s.experiment, {})
        md += [f"## {s.title}", ""]
        if mt:
            md.append(f"seed {mt.get('seed')}, quick={mt.get('quick')}, wall time "
                      f"{mt.get('wall_time_s', 0):.1f} s, hmas {mt.get('hmas_version')}")
            md.append("")
        if s.text:
            md += [s.text, ""]
        if s.rows:
            md.append("| quantity | source | thesis | this run | unit | tolerance | verdict "
                      "| note |")
            md.append("|---|---|---|---|---|---|---|---|")
            for r in s.rows:
                md.append(f"| {r.quantity} | {r.source} | {_fmt(r.thesis)} | {_fmt(r.ours)} | "
                          f"{r.unit} | {r.tolerance} | {r.verdict} | {r.note} |")
            md.append("")
        for f in s.figures:
            rel = Path(f).relative_to(out) if Path(f).is_absolute() else Path(f)
            md.append(f"![{rel.name}]({rel})")
        md.append("")
        # html
        h = [f"<section id='{html.escape(s.experiment)}'><h2>{html.escape(s.title)}</h2>"]
        if mt:
            h.append(f"<p class='meta'>seed {mt.get('seed')}, quick={mt.get('quick')}, "
                     f"wall time {mt.get('wall_time_s', 0):.1f} s</p>")
        if s.text:
            h.append(f"<p>{html.escape(s.text)}</p>")
        if s.rows:
            h.append("<table><tr>" + "".join(f"<th>{c}</th>" for c in (
                "quantity", "source", "thesis", "this run", "unit", "tolerance", "verdict",
                "note")) + "</tr>")
            for r in s.rows:
                cls = html.escape(r.verdict.replace(" ", "-"))
                h.append("<tr>" + "".join(f"<td>{html.escape(_fmt(c))}</td>" for c in (
                    r.quantity, r.source, r.thesis, r.ours, r.unit, r.tolerance)) +
                    f"<td class='{cls}'>{html.escape(r.verdict)}</td>"
                    f"<td>{html.escape(r.note)}</td></tr>")
            h.append("</table>")
        for f in s.figures:
            p = Path(f) if Path(f).is_absolute() else out / f
            if p.is_file() and p.suffix.lower() == ".png":
                b64 = base64.b64encode(p.read_bytes()).decode()
                h.append(f"<figure><img alt='{html.escape(p.name)}' "
                         f"src='data:image/png;base64,{b64}'/><figcaption>"
                         f"{html.escape(p.name)}</figcaption></figure>")
        h.append("</section>")
        body.append("\n".join(h))
    md_path = out / "report.md"
    md_path.write_text("\n".join(md))
    css = ("body{font-family:sans-serif;max-width:1100px;margin:auto;padding:1em}"
           "table{border-collapse:collapse;margin:1em 0}td,th{border:1px solid #999;"
           "padding:3px 6px;font-size:90%}.reproduced,.holds{background:#cfc}"
           ".differs,.fails{background:#fcc}img{max-width:100%}")
    not_run = "".join(f"<li>{html.escape(k)}: {html.escape(v)}</li>" for k, v in status.items()
                      if v != "ok")
    page = (f"<!DOCTYPE html><html><head><meta charset='utf-8'><title>hmas report</title>"
            f"<style>{css}</style></head><body><h1>hmas reproduction report</h1>"
            f"<ul>{not_run}</ul>{''.join(body)}</body></html>")
    html_path = out / "report.html"
    html_path.write_text(page)
    return md_path, html_path
