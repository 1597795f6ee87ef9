"""``python -m hmas.bench.table``: the README's benchmark table generated from a bench JSON."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from hmas.bench import table
from hmas.errors import InvalidConfigError

REPORT = {
    "machine": {"cpu": "Test CPU", "cores": 2, "python": "3.11.7", "numpy": "2.4.6"},
    "quick": False,
    "date_utc": "2026-12-17 12:00",
    "benchmarks": [
        {"name": "fast_one", "unit": "s", "median": 0.5, "baseline": "slow_one",
         "baseline_median": 5.0, "ratio": 10.0, "target": 1.0, "higher_is_better": False,
         "meets_target": True, "target_ratio": 8.0, "meets_target_ratio": True,
         "peak_mem_mb": 12.25, "rss_growth_mb": 30.5},
        {"name": "short_one", "unit": "x", "median": 1.6, "baseline": None,
         "baseline_median": None, "ratio": None, "target": 1.9, "higher_is_better": True,
         "meets_target": False, "target_ratio": None, "meets_target_ratio": None},
        {"name": "ratio_short", "unit": "s", "median": 0.9, "baseline": "slow_one",
         "baseline_median": 5.0, "ratio": 5.556, "target": 1.0, "meets_target": True,
         "target_ratio": 8.0, "meets_target_ratio": False},
        {"name": "slow_one", "unit": "s", "median": 5.0, "target": None,
         "meets_target": None},
        {"name": "gone", "unit": "s", "skipped": "needs a unicorn"},
    ],
    "import_errors": {},
}


def test_render_has_targets_verdicts_memory_and_the_short_rows():
    md = table.render_markdown(REPORT)
    rows = {line.split("|")[1].strip(): [c.strip() for c in line.split("|")[2:-1]]
            for line in md.splitlines() if line.startswith("| `")}
    assert rows["`fast_one`"] == ["0.5", "s", "5", "10", "<= 1 s; ratio >= 8", "yes", "30.5",
                                  "12.25"]
    assert rows["`short_one`"][4:6] == [">= 1.9 x", "no (median)"]
    assert rows["`ratio_short`"][5] == "no (ratio)"
    assert rows["`slow_one`"][4:6] == ["", ""]
    assert rows["`gone`"][0] == "skipped: needs a unicorn" and rows["`gone`"][5] == "skipped"
    assert "Short of target in this run: `short_one`, `ratio_short`." in md
    assert "on 2026-12-17 12:00 (UTC)" in md and "Test CPU" in md
    # a JSON written before higher_is_better was recorded: inferred from the verdict
    old = {k: v for k, v in REPORT["benchmarks"][1].items() if k != "higher_is_better"}
    assert table.target_text(old) == ">= 1.9 x"


def test_rewrite_replaces_only_the_marked_region(tmp_path: Path):
    src = tmp_path / "bench.json"
    src.write_text(json.dumps(REPORT))
    readme = tmp_path / "README.md"
    readme.write_text(f"# T\n\nbefore\n{table.BEGIN}\nold table | 1 |\n{table.END}\nafter\n")
    assert table.main([str(src), str(readme)]) == 0
    text = readme.read_text()
    assert text.startswith("# T\n\nbefore\n" + table.BEGIN + "\n") and text.endswith(
        table.END + "\nafter\n")
    assert "old table" not in text and "| `fast_one` | 0.5 |" in text
    again = readme.read_text()
    table.main([str(src), str(readme)])
    assert readme.read_text() == again  # idempotent


def test_files_without_markers_and_bad_json_are_refused(tmp_path: Path):
    src = tmp_path / "bench.json"
    src.write_text(json.dumps(REPORT))
    plain = tmp_path / "plain.md"
    plain.write_text("no markers\n")
    with pytest.raises(InvalidConfigError, match="marker|hold the line"):
        table.rewrite_files(src, [plain])
    assert plain.read_text() == "no markers\n"
    bad = tmp_path / "bad.json"
    bad.write_text("{}")
    with pytest.raises(InvalidConfigError, match="benchmarks"):
        table.rewrite_files(bad, [plain])
    assert table.main([str(bad), str(plain)]) == 2


def test_readme_holds_the_markers():
    readme = Path(__file__).resolve().parents[1] / "README.md"
    text = readme.read_text(encoding="utf-8")
    assert text.count(table.BEGIN) == 1 and text.count(table.END) == 1
