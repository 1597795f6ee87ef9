"""The code on the tutorial pages (``docs/tutorials/*.md``) runs as printed.

Every fenced ``python`` block of a page is extracted, the blocks are joined in order into one
script (as a reader pasting them into one file would) and the script runs with this
interpreter in a temporary working directory with ``MPLBACKEND=Agg``; it must exit with 0,
print something and write nothing outside ``hmas-results/``. Sizes on the pages are already
small. A page whose code needs an optional extra skips with the install hint when the extra
is missing; a page that takes more than a few seconds is marked slow. ``text`` / ``bash``
blocks are not run.
"""

from __future__ import annotations

import importlib.util
import os
import re
import subprocess
import sys
from pathlib import Path

import pytest

TUTORIALS = Path(__file__).resolve().parents[1] / "docs" / "tutorials"
TIMEOUT_S = 300

#: page -> (optional modules it needs, slow?)
PAGES = {
    "own_team": ((), False),
    "localize": ((), False),
    "landing": (("casadi",), False),
    "dask_campaign": (("dask", "distributed"), False),
    "px4_bridge": (("pymavlink", "casadi"), True),
}

FENCE = re.compile(r"^```python[^\n]*\n(.*?)^```", re.S | re.M)


def python_blocks(page: str) -> list[str]:
    return FENCE.findall((TUTORIALS / f"{page}.md").read_text(encoding="utf-8"))


def test_every_tutorial_is_covered():
    pages = {p.stem for p in TUTORIALS.glob("*.md")}
    assert pages == set(PAGES), f"tutorial pages without a test or tests without a page: " \
        f"{sorted(pages ^ set(PAGES))}"


@pytest.mark.parametrize("page", sorted(PAGES))
def test_tutorial_has_code(page: str):
    blocks = python_blocks(page)
    assert blocks and all(b.strip() for b in blocks), f"docs/tutorials/{page}.md has no code"


def _params():
    for page, (_, slow) in sorted(PAGES.items()):
        yield pytest.param(page, marks=[pytest.mark.slow] if slow else [], id=page)


@pytest.mark.parametrize("page", list(_params()))
def test_tutorial_runs(page: str, tmp_path: Path):
    needs, _ = PAGES[page]
    for mod in needs:
        if importlib.util.find_spec(mod) is None:
            pytest.skip(f"docs/tutorials/{page}.md needs {mod!r} (pip install 'hmas[all]')")
    script = tmp_path / f"{page}.py"
    script.write_text("\n\n".join(python_blocks(page)), encoding="utf-8")
    proc = subprocess.run([sys.executable, script.name], cwd=tmp_path, capture_output=True,
                          text=True, timeout=TIMEOUT_S, env={**os.environ, "MPLBACKEND": "Agg"})
    assert proc.returncode == 0, (f"the code of docs/tutorials/{page}.md failed "
                                  f"(blocks joined in {script.name}):\n{proc.stderr[-4000:]}")
    assert proc.stdout.strip(), f"docs/tutorials/{page}.md printed nothing"
    leftovers = [p for p in tmp_path.rglob("*") if p.is_file() and p != script
                 and p.relative_to(tmp_path).parts[0] != "hmas-results"]
    assert not leftovers, f"docs/tutorials/{page}.md wrote outside hmas-results/: {leftovers}"
