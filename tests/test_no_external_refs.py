"""Nothing a user of the repository reads points to a file outside the repository.

The library, its documentation, the README and the examples once cited notes that lived beside
the repository during development (``../shared/REFERENCE.md``, ``DESIGN.md``); a user does not
have them. The thesis' errata are in ``docs/errata.md``, the architecture in the README.
"""

from __future__ import annotations

import re
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
SCANNED = [ROOT / "src", ROOT / "docs", ROOT / "examples", ROOT / "README.md"]
SKIP_DIRS = {"__pycache__", ".pytest_cache", ".ruff_cache", ".hypothesis"}
TEXT_SUFFIXES = {".py", ".md", ".toml", ".txt", ".json", ".yaml", ".yml", ".cfg", ".rst", ""}

PATTERNS = {
    "../shared": re.compile(r"\.\./shared\b"),
    "REFERENCE.md": re.compile(r"REFERENCE\.md"),
    "REFERENCE (the development notes)": re.compile(r"\bREFERENCE\b(?!\.md)"),
    "DESIGN.md": re.compile(r"DESIGN\.md"),
    "absolute /work path": re.compile(r"(?<![\w.])/work/"),
}


def _files() -> list[Path]:
    out = []
    for base in SCANNED:
        paths = [base] if base.is_file() else sorted(base.rglob("*"))
        for p in paths:
            if not p.is_file() or SKIP_DIRS & set(p.parts) \
                    or any(part.endswith(".egg-info") for part in p.parts):
                continue
            if p.suffix.lower() in TEXT_SUFFIXES:
                out.append(p)
    return out


def _hits(text: str) -> list[tuple[int, str, str]]:
    found = []
    for n, line in enumerate(text.splitlines(), 1):
        for what, rx in PATTERNS.items():
            if rx.search(line):
                found.append((n, what, line.strip()[:120]))
    return found


def test_the_scan_sees_the_repository():
    files = {p.relative_to(ROOT).as_posix() for p in _files()}
    assert "README.md" in files and "docs/errata.md" in files
    assert "src/hmas/report/comparison.py" in files
    assert any(f.startswith("examples/") for f in files)


@pytest.mark.parametrize("line, what", [
    ("see `../shared/REFERENCE.md`", "../shared"),
    ("as reconstructed in REFERENCE.md", "REFERENCE.md"),
    ("(REFERENCE errata of (5.4))", "REFERENCE (the development notes)"),
    ("see DESIGN.md for the layers", "DESIGN.md"),
    ("data in /work/shared/seed", "absolute /work path"),
])
def test_each_pattern_catches_its_example(line, what):
    assert what in {w for _, w, _ in _hits(line)}


def test_no_pattern_fires_on_ordinary_text():
    assert _hits("see docs/errata.md#rotor-model-conservation; --out /tmp/q; a reference") == []


def test_nothing_refers_to_a_file_outside_the_repository():
    bad = []
    for p in _files():
        try:
            text = p.read_text(encoding="utf-8")
        except UnicodeDecodeError:
            continue
        bad += [f"{p.relative_to(ROOT)}:{n}: {what}: {line}" for n, what, line in _hits(text)]
    assert not bad, ("references to files outside the repository (use docs/errata.md or the "
                     "README's architecture section):\n" + "\n".join(bad))
