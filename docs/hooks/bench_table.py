"""MkDocs hook: render ``docs/bench/latest.json`` into ``bench.md`` at build time.

The page holds the marker ``<!-- bench-table -->``; this hook replaces it with the machine
line and one table row per benchmark, so no number on the page is typed by hand. The JSON is
what ``hmas bench --json docs/bench/latest.json`` writes. A missing or unreadable file is a
build error (``mkdocs build --strict`` then fails), never a silent empty table.
"""

from __future__ import annotations

import json
from pathlib import Path

MARKER = "<!-- bench-table -->"
SOURCE = Path("bench") / "latest.json"


def _fmt(value) -> str:
    if value is None:
        return ""
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, (int, float)):
        return f"{value:.4g}"
    return str(value)


def render(data: dict) -> str:
    """Markdown for the bench page from the parsed ``latest.json``."""
    m = data.get("machine", {})
    lines = [
        "Machine: " + ", ".join(f"{k} {v}" for k, v in m.items()) + ".",
        f"Quick run: {'yes' if data.get('quick') else 'no'}.",
        "",
        "| benchmark | what | median | p10 | p90 | unit | samples | baseline "
        "| baseline median | ratio | target | meets target |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for b in data.get("benchmarks", []):
        desc = str(b.get("description", "")).replace("|", "\\|")
        cells = [f"`{b.get('name')}`", desc] + [
            _fmt(b.get(k)) for k in ("median", "p10", "p90", "unit", "samples", "baseline",
                                     "baseline_median", "ratio", "target", "meets_target")]
        lines.append("| " + " | ".join(cells) + " |")
    errors = data.get("import_errors") or {}
    if errors:
        lines += ["", "Benchmarks that could not be imported:", ""]
        lines += [f"- `{k}`: {v}" for k, v in errors.items()]
    return "\n".join(lines)


def on_page_markdown(markdown: str, page, config, files):  # noqa: ARG001 - mkdocs hook API
    if MARKER not in markdown:
        return markdown
    path = Path(config["docs_dir"]) / SOURCE
    data = json.loads(path.read_text(encoding="utf-8"))
    return markdown.replace(MARKER, render(data))
