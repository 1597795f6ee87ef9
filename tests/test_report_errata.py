"""docs/errata.md: stable anchors, evidence that exists, and every anchor a row uses defined."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest

from hmas.report.build import errata_entries

ROOT = Path(__file__).resolve().parents[1]
ERRATA = ROOT / "docs" / "errata.md"
TESTS = Path(__file__).resolve().parent


def _slug(title: str) -> str:  # GitHub's heading anchors, written out independently
    out = []
    for ch in title.strip().lower():
        if ch.isalnum() or ch in "-_":
            out.append(ch)
        elif ch == " ":
            out.append("-")
    return "".join(out)


def _headings() -> list[str]:
    return [ln[3:].strip() for ln in ERRATA.read_text().splitlines() if ln.startswith("## ")]


def _table() -> list[tuple[str, str]]:
    return re.findall(r"^\| \[([a-z0-9-]+)\]\(#([a-z0-9-]+)\) \|", ERRATA.read_text(), re.M)


def test_table_lists_every_entry_once_with_its_anchor():
    slugs = [_slug(h) for h in _headings()]
    table = _table()
    assert all(text == target for text, target in table)
    assert [t for t, _ in table] == slugs
    assert len(set(slugs)) == len(slugs)
    assert all(re.fullmatch(r"[a-z0-9]+(-[a-z0-9]+)*", s) for s in slugs)


def test_the_report_reads_the_same_entries():
    entries = errata_entries(ERRATA)
    assert list(entries) == [_slug(h) for h in _headings()]
    assert "rotor-model-conservation" in entries


def test_every_entry_says_what_the_library_does():
    entries = errata_entries(ERRATA)
    missing = [s for s, (_, body) in entries.items() if "*Library" not in body]
    assert not missing, f"entries without a *Library* paragraph: {missing}"
    no_evidence = [s for s, (_, body) in entries.items()
                   if "*Evidence" not in body and "*Consequence" not in body]
    assert not no_evidence, f"entries without an *Evidence* paragraph: {no_evidence}"


def test_every_entry_names_its_test_or_says_there_is_none():
    entries = errata_entries(ERRATA)
    bare = [s for s, (_, body) in entries.items()
            if "test_" not in body and "no test" not in body.lower()]
    assert not bare, f"entries that neither name a test nor say there is none: {bare}"


def _defined_tests() -> set[str]:
    names = set()
    for p in TESTS.glob("test_*.py"):
        names |= set(re.findall(r"^def (test_\w+)", p.read_text(encoding="utf-8"), re.M))
    return names


def test_every_test_the_errata_names_exists():
    text = ERRATA.read_text()
    named = set(re.findall(r"\b(test_\w+)", text))
    files = set(re.findall(r"tests/(test_\w+\.py)", text))
    assert named and files
    assert not {f for f in files if not (TESTS / f).is_file()}
    named -= {f[:-3] for f in files}
    assert not named - _defined_tests(), f"tests named in errata.md that do not exist: " \
                                          f"{sorted(named - _defined_tests())}"


def test_every_errata_anchor_used_by_a_report_row_exists(tmp_path):
    from test_verdicts import EXPERIMENTS, _declared_rows

    anchors = set(errata_entries(ERRATA))
    used, missing = 0, []
    for name in EXPERIMENTS:
        try:
            rows, _ = _declared_rows(name, tmp_path / name)
        except pytest.skip.Exception:
            continue
        for r in rows:
            slug = getattr(r, "errata_slug", "")
            if slug:
                used += 1
                if slug not in anchors:
                    missing.append(f"{name}: {r.quantity!r} -> errata.md#{slug}")
    assert not missing, "rows link to anchors that docs/errata.md lacks:\n" + "\n".join(missing)
    if not used:
        pytest.skip("no declared row links to docs/errata.md yet")


def _resolve(dotted: str) -> bool:
    import importlib

    parts = dotted.split(".")
    for i in range(len(parts), 0, -1):
        try:
            obj = importlib.import_module(".".join(parts[:i]))
        except ImportError:
            continue
        for name in parts[i:]:
            if not hasattr(obj, name):
                return False
            obj = getattr(obj, name)
        return True
    return False


def test_every_library_name_the_errata_cite_exists():
    names = set(re.findall(r"`(hmas(?:\.\w+)+)", ERRATA.read_text()))
    assert len(names) > 10
    assert not _resolve("hmas.geometry.no_such_function")
    missing = sorted(n for n in names if not _resolve(n))
    assert not missing, f"names in docs/errata.md that the library lacks: {missing}"


def test_the_numbers_errata_derives_are_what_the_arithmetic_gives():
    import numpy as np

    from hmas.estimation.localization import reward_J_closed_form
    from hmas.scenarios.localization import SCENARIOS

    text = ERRATA.read_text()
    # formation-energy-definition: E_s * t_s of the two printed SA rows of Table 2.1
    assert f"({round(1220 * 22.1)} and {round(829 * 30.9)})" in text
    # bearing-noise-variance: J ~ sigma^-6, so the two readings differ by (180/pi)^3
    assert f"(180/π)³ ≈ {(180 / np.pi) ** 3:.1e}".replace("e+05", "e5") in text
    J = reward_J_closed_form(np.zeros(3), np.asarray(SCENARIOS["S_a"]), np.sqrt(np.pi / 180))
    assert "gives `J` of order 1e-3 for S_a" in text and 1e-3 <= J < 1e-2
    # authors-code-parameters: motors at (±0.2, ±0.2, 0) m are 0.283 m from the centre
    assert f"({np.hypot(0.2, 0.2):.3f} m from the centre)" in text


def test_errata_references_in_text_link_to_the_embedded_entries():
    from hmas.report.build import link_errata

    errata = {"bearing-noise-variance": ("t", "b")}
    assert link_errata("σ ([errata](errata.md#bearing-noise-variance))", errata) == \
        "σ ([errata](#errata-bearing-noise-variance))"
    assert link_errata("see docs/errata.md#bearing-noise-variance.", errata) == \
        "see [errata: bearing-noise-variance](#errata-bearing-noise-variance)."
    # an entry the report cannot embed is named, not linked to a file the folder lacks
    assert link_errata("(errata.md#no-such-entry)", errata) == "(`docs/errata.md#no-such-entry`)"
    assert link_errata("[why](errata.md#no-such-entry)", errata) == \
        "why (`docs/errata.md#no-such-entry`)"
    # code spans are left as they are
    assert link_errata("`errata.md#bearing-noise-variance`", errata) == \
        "`errata.md#bearing-noise-variance`"


def test_every_errata_anchor_in_a_report_text_exists(tmp_path):
    """Section texts and row notes or reasons that say ``errata.md#slug`` name an entry of
    docs/errata.md (the report embeds it and links there)."""
    from hmas.report.build import _TEXT_ERRATA
    from hmas.report.experiments import section as experiment_section
    from hmas.report.verdicts import evaluate
    from test_verdicts import EXPERIMENTS, _results_dir

    anchors = set(errata_entries(ERRATA))
    base = _results_dir()
    seen, missing = 0, []
    for name in EXPERIMENTS:
        path = base / name / "results.json" if (base / name).is_dir() else base / f"{name}.json"
        if not path.is_file():
            continue
        try:
            sec = experiment_section(name, json.loads(path.read_text()), tmp_path / name)
        except ImportError:
            continue
        texts = [sec.text or ""] + [f"{evaluate(r).reason or ''} {r.note or ''}"
                                    for r in sec.rows]
        for slug in _TEXT_ERRATA.findall(" ".join(texts)):
            seen += 1
            if slug not in anchors:
                missing.append(f"{name}: errata.md#{slug}")
    assert not missing, "report texts name anchors that docs/errata.md lacks:\n" + \
        "\n".join(missing)
    assert seen >= 2  # the localization and tilting section texts name one each


def test_an_installed_package_carries_the_errata():
    """A report built by a pip-installed hmas (no docs/ beside it) still embeds the entries:
    the package data ``hmas/data/errata.md`` is docs/errata.md (a link in the tree, its
    content in a wheel)."""
    import importlib.resources

    data = importlib.resources.files("hmas") / "data" / "errata.md"
    assert data.read_bytes() == ERRATA.read_bytes()
    entries = errata_entries(Path(str(data)))
    assert entries == errata_entries(ERRATA) and len(entries) > 10
