"""hmas.bench.versus: the statistics on synthetic samples and the argument errors.

The comparison itself (minutes of subprocesses) is never run here.
"""

from __future__ import annotations

import subprocess
from pathlib import Path

import numpy as np
import pytest

from hmas.bench.versus import compare, export_revision, format_versus, run_versus
from hmas.errors import HmasError, InvalidInputError

REPO = Path(__file__).resolve().parents[1]


def test_compare_detects_a_clear_slowdown_under_drift():
    rng = np.random.default_rng(1)
    drift = 1.0 + 0.3 * np.sin(np.arange(8))          # +-30 % machine drift, shared by a pair
    old = 10.0 * drift * rng.uniform(0.97, 1.03, 8)
    new = 13.0 * drift * rng.uniform(0.97, 1.03, 8)   # 30 % slower
    c = compare(old, new, np.random.default_rng(0))
    assert c.ratio == pytest.approx(np.median(new) / np.median(old))
    assert c.ci_low > 1.0 and c.verdict == "slower"
    assert c.n_old_slower == 0


def test_compare_detects_a_speedup_and_is_seeded():
    old = [10.0, 10.5, 9.8, 10.2, 10.1]
    new = [7.0, 7.3, 6.9, 7.1, 7.2]
    a = compare(old, new, np.random.default_rng(3))
    b = compare(old, new, np.random.default_rng(3))
    assert a == b
    assert a.verdict == "faster" and a.ci_high < 1.0
    assert a.p_value == pytest.approx(2 / 252)   # exact U test, 5 vs 5, complete separation
    assert a.n_old_slower == 5


def test_compare_equal_distributions_show_no_difference():
    rng = np.random.default_rng(5)
    x = rng.normal(10.0, 1.0, 12)
    y = rng.normal(10.0, 1.0, 12)
    c = compare(x, y, np.random.default_rng(0))
    assert c.ci_low < 1.0 < c.ci_high
    assert c.verdict == "no difference shown"
    assert c.p_value > 0.05


def test_compare_gives_no_verdict_below_three_pairs():
    c = compare([1.0, 1.1], [2.0, 2.1], np.random.default_rng(0))
    assert c.verdict.startswith("too few pairs") and c.ratio == pytest.approx(2.05 / 1.05)


def test_compare_three_pairs_cannot_reach_p_below_one_tenth():
    c = compare([1.0, 1.1, 1.2], [2.0, 2.1, 2.2], np.random.default_rng(0))
    assert c.p_value == pytest.approx(0.1)


@pytest.mark.parametrize("old,new,kw", [
    ([], [], {}),
    ([1.0, 2.0], [1.0], {}),
    ([1.0, -2.0], [1.0, 2.0], {}),
    ([1.0, np.nan], [1.0, 2.0], {}),
    ([1.0, 2.0], [1.0, 2.0], {"level": 1.5}),
    ([1.0, 2.0], [1.0, 2.0], {"n_boot": 10}),
])
def test_compare_rejects_bad_samples(old, new, kw):
    with pytest.raises(InvalidInputError):
        compare(old, new, np.random.default_rng(0), **kw)


@pytest.mark.parametrize("rev", ["no-such-revision-xyz", "", "--all", "0" * 40])
def test_bad_revision_is_a_typed_error(tmp_path, rev):
    with pytest.raises(HmasError, match="revision|commit"):
        export_revision(REPO, rev, tmp_path)
    assert list(tmp_path.iterdir()) == []


def test_run_versus_rejects_bad_arguments_before_running_anything():
    with pytest.raises(InvalidInputError, match="repeats"):
        run_versus("HEAD", repeats=0)
    with pytest.raises(InvalidInputError, match="experiments"):
        run_versus("HEAD", experiments=["formation", "formation"])
    with pytest.raises(InvalidInputError, match="not a commit"):
        run_versus("no-such-revision-xyz", experiments=["localization"], repeats=1)


def test_export_revision_writes_the_commit_tree(tmp_path):
    sha = export_revision(REPO, "HEAD", tmp_path)
    head = subprocess.run(["git", "-C", str(REPO), "rev-parse", "HEAD"], capture_output=True,
                          text=True, check=True).stdout.strip()
    assert sha == head
    assert (tmp_path / "src" / "hmas" / "__init__.py").is_file()


def test_format_versus_marks_per_run_rows():
    c = compare([10.0, 11.0, 12.0], [13.0, 14.0, 15.0], np.random.default_rng(0))
    from dataclasses import asdict
    res = {"old_commit": "a" * 40, "new_commit": "b" * 40, "repeats": 3, "seed": 7,
           "loadavg_before": [1.0, 1.0, 1.0], "loadavg_after": [1.5, 1.0, 1.0], "cpu_count": 2,
           "experiments": {"tilting": {**asdict(c), "per_run": True, "runs_old": 10,
                                       "runs_new": 13}}}
    table = format_versus(res)
    assert "s/run (10 vs 13 runs)" in table and "| tilting |" in table
    assert f"{c.ratio:.3f}" in table and "CPU time" not in table
    res["cpu"] = res["experiments"]
    assert format_versus(res).count("| tilting |") == 2
