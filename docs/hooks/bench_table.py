"""MkDocs hook: render ``docs/bench/latest.json`` into ``bench.md`` at build time.

The page holds the marker ``<!-- bench-table -->``; this hook replaces it with the table that
:func:`hmas.bench.table.render_markdown` makes of the JSON (the same renderer writes the
README's table), so no number on the page is typed by hand. The JSON is what
``hmas bench --json docs/bench/latest.json`` writes. A missing or unreadable file is a build
error (``mkdocs build --strict`` then fails), never a silent empty table.
"""

from __future__ import annotations

import json
from pathlib import Path

from hmas.bench.table import render_markdown

MARKER = "<!-- bench-table -->"
SOURCE = Path("bench") / "latest.json"


def on_page_markdown(markdown: str, page, config, files):  # noqa: ARG001 - mkdocs hook API
    if MARKER not in markdown:
        return markdown
    path = Path(config["docs_dir"]) / SOURCE
    data = json.loads(path.read_text(encoding="utf-8"))
    return markdown.replace(MARKER, render_markdown(data))
