"""Verdicts decided in one place (hmas.report.verdicts.evaluate) and tolerances able to fail.

1. Crafted rows per verdict kind, each asserting the specific verdict.
2. The meta-test: every counted number row that the experiments declare on a stored quick run
   (``tests/data/verdicts/<experiment>.json``: the ``results.json`` of
   ``hmas reproduce --quick --seed 7`` with the time traces removed) leaves ``reproduced`` when
   ours is perturbed ×3, ×1/3 and, for SE-based bands, by 5 SE away from the thesis.
3. No counted row is decided by a constant: ``ours == thesis`` exactly, or a configured value
   equal to a thesis number (or to a difference of two), must be declared.

Refresh the stored results after a change of an experiment's results format::

    hmas reproduce --quick --seed 7 --out /tmp/q && python tests/test_verdicts.py /tmp/q
"""

from __future__ import annotations

import json
import math
import os
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from hmas.errors import InvalidInputError
from hmas.report.comparison import (
    VERDICTS,
    ClaimTest,
    Comparison,
    Tolerance,
    by_construction,
    claim,
    info,
    not_run,
    number,
    one_sample_test,
    paired_test,
    printed_step,
)
from hmas.report.types import Row
from hmas.report.verdicts import counts, evaluate, is_counted, status

DATA = Path(__file__).parent / "data" / "verdicts"
EXPERIMENTS = ("formation", "localization", "tilting", "landing")

REL5 = Tolerance("relative", 0.05, "test: ±5 %")
ABS = Tolerance("absolute", 0.1, "test: ±0.1")
SE3 = Tolerance("se", 3.0, "test: 3 SE")
PRINTED = Tolerance("printed", 0.01, "test: printed to 0.01")


def _v(row) -> str:
    return evaluate(row).verdict


# --------------------------------------------------------------------------- number rows


def test_relative_band_edges():
    assert _v(number("q", "T", 10.0, 10.49, REL5)) == "reproduced"
    assert _v(number("q", "T", 10.0, 9.51, REL5)) == "reproduced"
    assert _v(number("q", "T", 10.0, 10.51, REL5)) == "differs"
    assert _v(number("q", "T", -10.0, -9.4, REL5)) == "differs"


def test_absolute_band():
    assert _v(number("q", "T", 0.5, 0.59, ABS)) == "reproduced"
    assert _v(number("q", "T", 0.5, 0.39, ABS)) == "differs"


def test_se_band_uses_the_rows_own_standard_error():
    assert _v(number("q", "T", 0.12, 0.26, SE3, se=0.05)) == "reproduced"  # 2.8 SE
    assert _v(number("q", "T", 0.12, 0.28, SE3, se=0.05)) == "differs"  # 3.2 SE
    # the issue's example: 0.388 m against 0.12 m is 5.4 SE at SE 0.05
    assert _v(number("S_a bias", "§3.5.2", 0.12, 0.388, SE3, se=0.05)) == "differs"


def test_se_band_without_standard_error_is_inconclusive_not_reproduced():
    assert _v(number("q", "T", 0.12, 0.12 + 1e-6, SE3)) == "inconclusive"
    assert _v(number("q", "T", 0.12, 0.13, SE3, se=float("nan"))) == "inconclusive"


def test_printed_precision_band_and_its_se_extension():
    assert printed_step("0.12") == 0.01 and printed_step("8.9") == 0.1
    assert printed_step("44") == 1.0 and printed_step("1.5e-3") == pytest.approx(1e-4)
    assert _v(number("q", "T", 0.12, 0.1249, PRINTED)) == "reproduced"
    assert _v(number("q", "T", 0.12, 0.125, PRINTED)) == "reproduced"  # band edge inclusive
    assert _v(number("q", "T", 0.12, 0.1251, PRINTED)) == "differs"
    # with se: value/2 + 2 se
    assert _v(number("q", "T", 0.12, 0.134, PRINTED, se=0.005)) == "reproduced"
    assert _v(number("q", "T", 0.12, 0.136, PRINTED, se=0.005)) == "differs"


@pytest.mark.parametrize("ours", [None, float("nan"), float("inf"), "n/a", True])
def test_missing_or_non_numeric_ours_is_not_run_never_reproduced(ours):
    v = evaluate(number("q", "T", 1.0, ours, REL5))
    assert v.verdict == "not run"
    assert "stored results" in v.reason


def test_numpy_scalars_are_numbers():
    assert _v(number("q", "T", 1.0, np.float32(1.01), REL5)) == "reproduced"
    assert _v(number("q", "T", 1.0, np.int64(2), REL5)) == "differs"


def test_differs_carries_the_declared_reason():
    v = evaluate(number("q", "T", 1.0, 2.0, REL5, reason="the thesis used the printed terms",
                        errata="rotor-model-conservation"))
    assert v.verdict == "differs" and "printed terms" in v.reason


# --------------------------------------------------------------------------- claims


def _claim(test):
    return claim("SA needs less energy", "Table 2.1", "SA < MA", "means", test)


def test_claim_holds_on_a_clear_paired_difference():
    rng = np.random.default_rng(1)
    ma = rng.normal(30, 2, 12)
    sa = ma - 1.0 - rng.uniform(0, 0.5, 12)  # every pair: SA below MA
    t = paired_test(sa, ma, "less")
    assert t.n == 12 and t.p_value < 0.001 and t.p_opposite > 0.99
    assert _v(_claim(t)) == "claim holds"


def test_claim_fails_when_the_opposite_is_significant():
    rng = np.random.default_rng(2)
    ma = rng.normal(30, 2, 12)
    sa = ma + 1.0 + rng.uniform(0, 0.5, 12)
    assert _v(_claim(paired_test(sa, ma, "less"))) == "claim fails"
    assert _v(_claim(paired_test(sa, ma, "less", method="bootstrap"))) == "claim fails"


def test_quick_sizes_are_inconclusive_even_when_every_pair_agrees():
    # N = 3: the smallest one-sided Wilcoxon p is 1/8 > 0.05, so the claim cannot hold
    t = paired_test([1.0, 2.0, 3.0], [2.0, 3.5, 3.2], "less")
    assert t.p_value == pytest.approx(0.125)
    assert _v(_claim(t)) == "inconclusive"


def test_the_issues_example_26_5_vs_28_at_n_8_is_decided_by_the_test_not_the_means():
    # means 26.5 vs 28, but the differences scatter around zero: no claim either way
    sa = np.array([20.0, 33, 25, 31, 22, 30, 24, 27])
    ma = np.array([26.0, 27, 31, 25, 28, 27, 30, 30])
    assert sa.mean() == 26.5 and ma.mean() == 28.0
    assert _v(_claim(paired_test(sa, ma, "less"))) == "inconclusive"


def test_claim_without_test_or_runs_is_not_run():
    assert _v(_claim(None)) == "not run"
    assert _v(_claim(ClaimTest("x", 0, None, None, None, 0.05))) == "not run"
    assert _v(_claim(paired_test([], [], "less"))) == "not run"


def test_claim_with_too_few_differences_is_inconclusive():
    assert _v(_claim(paired_test([1.0, 2.0], [1.0, 2.0], "less"))) == "inconclusive"


def test_claimtest_p_values_decide_exactly_at_alpha():
    held = ClaimTest("t", 10, 1.0, 0.0499, 0.9, 0.05)
    edge = ClaimTest("t", 10, 1.0, 0.05, 0.9, 0.05)
    failed = ClaimTest("t", 10, 1.0, 0.9, 0.01, 0.05)
    assert [_v(_claim(t)) for t in (held, edge, failed)] == \
        ["claim holds", "inconclusive", "claim fails"]


def test_bootstrap_is_reproducible_and_its_ci_matches_its_decision():
    rng = np.random.default_rng(3)
    a = rng.normal(0, 1, 10)
    b = a + rng.normal(0.4, 0.5, 10)
    t1, t2 = paired_test(a, b, method="bootstrap"), paired_test(a, b, method="bootstrap")
    assert t1 == t2
    assert (t1.p_value < t1.alpha) == (t1.ci[1] < 0)


def test_paired_test_drops_non_finite_pairs_and_rejects_bad_input():
    t = paired_test([1.0, np.nan, 2.0, 3.0], [2.0, 1.0, 3.0, 4.0])
    assert t.n == 3 and "1 non-finite pair" in t.detail
    with pytest.raises(InvalidInputError, match="same length"):
        paired_test([1.0, 2.0], [1.0])
    with pytest.raises(InvalidInputError, match="claim"):
        paired_test([1.0], [2.0], claim="smaller")
    with pytest.raises(InvalidInputError, match="method"):
        paired_test([1.0], [2.0], method="t")


def test_one_sample_tests():
    rng = np.random.default_rng(4)
    x = rng.normal(0.14, 0.05, 40)
    assert _v(_claim(one_sample_test(x, 0.0, "greater"))) == "claim holds"
    assert _v(_claim(one_sample_test(x, 0.0, "less"))) == "claim fails"
    assert _v(_claim(one_sample_test(x, 0.14, "equal", margin=0.05))) == "claim holds"
    assert _v(_claim(one_sample_test(x, 0.5, "equal", margin=0.05))) == "claim fails"
    assert _v(_claim(one_sample_test(x[:1], 0.0, "greater"))) == "inconclusive"
    with pytest.raises(InvalidInputError, match="margin"):
        one_sample_test(x, 0.14, "two-sided-equal")


# --------------------------------------------------------------------------- uncounted kinds


def test_uncounted_kinds_pass_through_and_are_never_counted():
    rows = [by_construction("tuned t_s", "Table 2.1", 30.9, 30.9, "SA gain tuned to MA's t_s"),
            info("runs", "", None, 8),
            not_run("NMPCe N = 60", "Table 4.4", 10.0, "acados not installed"),
            number("shown", "T", 1.0, 1.0, REL5, counted=False)]
    assert [_v(r) for r in rows] == ["by construction", "info", "not run", "reproduced"]
    assert not any(is_counted(r) for r in rows)
    c = counts(rows)
    assert (c["by construction"], c["info"], c["not run"], c["uncounted"],
            c["reproduced"]) == (1, 1, 1, 1, 0)


def test_by_construction_counted_flag_is_forced_off():
    r = Comparison("q", "T", 1.0, 1.0, kind="by_construction", counted=True, reason="tuned")
    assert r.counted is False


@pytest.mark.parametrize("make, match", [
    (lambda: Tolerance("x2", 2.0, "factor two"), "kind"),
    (lambda: Tolerance("relative", 1.0, "100 %"), "contains zero"),
    (lambda: Tolerance("absolute", 0.0, "none"), "positive"),
    (lambda: Tolerance("absolute", 1.0, " "), "justification"),
    (lambda: Comparison("q", "T", 1.0, 1.0), "Tolerance"),
    (lambda: number("q", "T", "yes", 1.0, REL5), "finite number"),
    (lambda: number("q", "T", 0.0, 0.01, REL5), "thesis value of 0"),
    (lambda: by_construction("q", "T", 1.0, 1.0, ""), "reason"),
    (lambda: not_run("q", "T", 1.0, ""), "reason"),
    (lambda: number("q", "T", 1.0, 1.0, REL5, errata="Rotor Model"), "errata anchor"),
    (lambda: number("q", "T", 1.0, 1.0, REL5, precision=-1), "precision"),
])
def test_bad_declarations_raise_typed_errors(make, match):
    with pytest.raises(InvalidInputError, match=match):
        make()


def test_errata_anchor_is_normalised():
    for a in ("rotor-model-conservation", "#rotor-model-conservation",
              "errata.md#rotor-model-conservation"):
        r = number("q", "T", 1.0, 1.0, REL5, errata=a)
        assert r.errata == "errata.md#rotor-model-conservation"
        assert r.errata_slug == "rotor-model-conservation"


def test_legacy_rows_pass_through_renamed():
    assert _v(Row("c", "yes", "yes", verdict="holds")) == "claim holds"
    assert _v(Row("c", "yes", "no", verdict="fails")) == "claim fails"
    assert _v(Row("c", 1, 1, verdict="almost")) == "invalid"
    with pytest.raises(InvalidInputError):
        evaluate({"quantity": "q"})


def test_every_verdict_is_reachable():
    rows = [number("a", "T", 1.0, 1.0, REL5), number("b", "T", 1.0, 2.0, REL5),
            _claim(ClaimTest("t", 9, 0.0, 0.001, 0.99, 0.05)),
            _claim(ClaimTest("t", 9, 0.0, 0.99, 0.001, 0.05)),
            _claim(ClaimTest("t", 9, 0.0, 0.3, 0.7, 0.05)),
            by_construction("f", "T", 1, 1, "configured"), not_run("g", "T", 1, "skipped"),
            info("h", "", None, 3)]
    assert tuple(_v(r) for r in rows) == VERDICTS


# --------------------------------------------------------------------------- status


def test_status_is_never_ok_beside_a_failed_claim():
    rows = [number("a", "T", 1.0, 1.0, REL5, exact_match_why="test")] * 19 + \
        [number("b", "T", 1.0, 2.0, REL5, reason="explained")] * 4 + \
        [_claim(ClaimTest("t", 9, 0.0, 0.99, 0.001, 0.05))]
    s = status(counts(rows))
    assert s == "reproduced 19 · differs 4 (explained) · claims failed 1"
    assert "ok" not in s.split(" · ")


def test_status_of_unexplained_and_mixed_differences_and_damage():
    rows = [number("b", "T", 1.0, 2.0, REL5), number("c", "T", 1.0, 2.0, REL5, reason="why")]
    assert status(counts(rows)) == "differs 2 (1 explained)"
    assert status(counts(rows[:1])) == "differs 1 (unexplained)"
    assert status(counts([]), "ok", "results.json is unreadable") == \
        "damaged: results.json is unreadable"
    assert status(counts([]), "failed: boom") == "failed: boom"
    assert status(counts([])) == "no comparison rows"


# --------------------------------------------------------------------------- meta-test


def _strip_traces(o):
    if isinstance(o, dict):
        return {k: _strip_traces(v) for k, v in o.items() if k not in ("trace", "traces")}
    if isinstance(o, list):
        return [_strip_traces(v) for v in o]
    return o


def _results_dir() -> Path:
    return Path(os.environ.get("HMAS_VERDICTS_RESULTS", DATA))


def _declared_rows(name: str, tmp_path: Path) -> tuple[list, dict]:
    from hmas.report.experiments import section as experiment_section
    from hmas.scenarios.registry import available_experiments

    base = _results_dir()
    path = base / name / "results.json" if (base / name).is_dir() else base / f"{name}.json"
    if not path.is_file():
        pytest.fail(f"{name}: no stored quick results at {path} (refresh: see this module's "
                    "docstring)")
    if available_experiments().get(name) != "ok":
        pytest.skip(f"{name}: experiment not available here ({available_experiments()[name]})")
    results = json.loads(path.read_text())
    try:
        section = experiment_section(name, results, tmp_path)
    except Exception as err:  # noqa: BLE001 - say what to do
        pytest.fail(f"{name}: its report function cannot read the stored quick results "
                    f"{path} ({type(err).__name__}: {err}); if the results format changed, "
                    "refresh them (see this module's docstring)")
    return list(section.rows), results


def _split(name, rows):
    new = [r for r in rows if isinstance(r, Comparison)]
    legacy = [r for r in rows if not isinstance(r, Comparison)]
    if not new:
        pytest.skip(f"{name}: not converted yet: its {len(legacy)} rows are legacy "
                    "hmas.report.types.Row (verdict set by the experiment)")
    return new, legacy


def _check(name: str, tmp_path: Path, find, what: str) -> None:
    """Run ``find(rows, results)`` on the experiment's converted rows; skip (after checking
    the converted ones) while legacy rows remain."""
    rows, results = _declared_rows(name, tmp_path)
    new, legacy = _split(name, rows)
    bad = find(new, results)
    assert not bad, f"{name}: {what}:\n" + "\n".join(bad)
    if legacy:
        pytest.skip(f"{name}: converted rows checked; {len(legacy)} legacy rows remain "
                    "(hmas.report.types.Row)")


def _perturbations(row: Comparison) -> list[tuple[str, float]]:
    thesis, ours = float(row.thesis), row.ours
    out = []
    if thesis != 0:
        out += [("thesis ×3", 3 * thesis), ("thesis ×1/3", thesis / 3)]
    if evaluate(row).verdict == "reproduced" and float(ours) != 0 and thesis != 0:
        out += [("ours ×3", 3 * float(ours)), ("ours ×1/3", float(ours) / 3)]
    if row.tolerance.kind == "se" and row.se is not None and math.isfinite(row.se):
        away = 1.0 if float(ours) >= thesis else -1.0
        out += [("thesis + 5 SE", thesis + 5 * row.se),
                ("ours 5 SE away", float(ours) + away * 5 * row.se)]
    return out


def _loose_rows(rows: list, results: dict | None = None) -> list[str]:
    """Counted number rows whose verdict stays ``reproduced`` under a perturbation."""
    bad = []
    for row in rows:
        if not isinstance(row, Comparison) or row.kind != "number" or not row.counted:
            continue
        if row.ours is None or isinstance(row.ours, (bool, str)) \
                or not math.isfinite(float(row.ours)):
            continue  # "not run" already; nothing to perturb
        for what, value in _perturbations(row):
            if evaluate(replace(row, ours=value)).verdict == "reproduced":
                bad.append(f"{row.quantity!r} ({row.source}): {what} = {value:.4g} is still "
                           f"reproduced against {row.thesis} with {row.tolerance.describe(row.se)}")
    return bad


def _config_numbers(results: dict) -> dict[str, float]:
    out: dict[str, float] = {}

    def walk(o, key):
        if isinstance(o, dict):
            for k, v in o.items():
                walk(v, f"{key}.{k}" if key else str(k))
        elif isinstance(o, (int, float)) and not isinstance(o, bool) and math.isfinite(o):
            out[key] = float(o)

    walk(results.get("config") or {}, "")
    return out


def _constant_rows(rows: list, results: dict) -> list[str]:
    """Counted number rows decided by a constant: ``ours == thesis`` exactly, or a thesis value
    (or the difference of two) that the run was configured with; rows that declare
    ``exact_match_why`` are exempt."""
    nums = [r for r in rows if isinstance(r, Comparison) and r.kind == "number" and r.counted
            and not r.exact_match_why]
    bad = [f"{r.quantity!r} ({r.source}): ours == thesis == {r.thesis!r} exactly (declare it "
           "by_construction, or say why in exact_match_why)"
           for r in nums if r.ours is not None and not isinstance(r.ours, (bool, str))
           and float(r.ours) == float(r.thesis)]
    # a configured value that is a thesis number and that ours merely repeats, or a duration
    # configured as the printed t2 - t1 so that t2 agrees whenever t1 does
    def close(a, b, rel):
        return math.isclose(float(a), float(b), rel_tol=rel)

    fin = [r for r in nums if r.ours is not None and not isinstance(r.ours, (bool, str))
           and math.isfinite(float(r.ours))]
    for key, v in _config_numbers(results).items():
        for r in fin:
            if close(r.thesis, v, 2e-3) and close(r.ours, v, 1e-6):
                bad.append(f"{r.quantity!r} ({r.source}): ours {r.ours} repeats the configured "
                           f"{key} = {v:g}, which is the thesis value")
        for r1 in fin:
            for r2 in fin:
                if r1 is not r2 and r1.unit == r2.unit and v != 0 \
                        and close(float(r1.thesis) - float(r2.thesis), v, 2e-3) \
                        and close(float(r1.ours) - float(r2.ours), v, 1e-2):
                    bad.append(f"{r1.quantity!r} - {r2.quantity!r}: both the thesis and our "
                               f"difference are the configured {key} = {v:g}")
    return bad


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_every_counted_number_row_can_fail(name, tmp_path):
    _check(name, tmp_path, _loose_rows, "tolerances that cannot fail")


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_no_counted_row_is_decided_by_a_constant(name, tmp_path):
    _check(name, tmp_path, _constant_rows, "counted rows decided by a constant")


def _untested_claims(rows: list, results: dict | None = None) -> list[str]:
    """Counted claim rows not decided by a test at a conventional level: no test and no
    reason, N = 0 without a reason, or α above 0.1."""
    bad = []
    for r in rows:
        if not isinstance(r, Comparison) or r.kind != "claim" or not r.counted:
            continue
        if (r.test is None or r.test.n == 0) and not r.reason.strip():
            bad.append(f"{r.quantity!r} ({r.source}): no test and no reason why")
        elif r.test is not None and r.test.alpha > 0.1:
            bad.append(f"{r.quantity!r} ({r.source}): α = {r.test.alpha:g} > 0.1")
    return bad


@pytest.mark.parametrize("name", EXPERIMENTS)
def test_counted_claims_are_decided_by_a_test(name, tmp_path):
    _check(name, tmp_path, _untested_claims, "claims not decided by a test")


def test_the_claim_check_names_untested_and_lax_claims():
    rows = [claim("eyeballed", "§2.5", "SA < MA", "26.5 vs 28", None),
            claim("lax", "§2.5", "SA < MA", "x", ClaimTest("t", 8, 1.0, 0.3, 0.7, 0.5)),
            claim("explained", "§2.5", "SA < MA", "x", None, reason="needs repeats >= 2"),
            claim("tested", "§2.5", "SA < MA", "x", ClaimTest("t", 8, 1.0, 0.01, 0.9, 0.05))]
    bad = _untested_claims(rows)
    assert len(bad) == 2 and "'eyeballed'" in bad[0] and "'lax'" in bad[1]


def test_the_constant_detector_names_echoes_and_configured_differences():
    rows = [number("landing duration", "§5.4.4", 5.0, 5.0, REL5),
            number("t_track", "§5.4.4", 17.46, 17.0, REL5, unit="s"),
            number("t_landing", "§5.4.4", 44.19, 17.0 + 26.7 + 0.03, REL5, unit="s"),
            number("hover", "§5.4.4", 2.0, 1.9, REL5, unit="m"),
            number("count", "T", 3.0, 3.0, REL5, exact_match_why="a measured integer count")]
    cfg = {"config": {"tracking_duration": 26.7, "mission": {"hover_z": 1.9, "rect_x": 2.0}}}
    bad = _constant_rows(rows, cfg)
    assert len(bad) == 2, bad
    assert "'landing duration'" in bad[0] and "exactly" in bad[0]
    assert "'t_landing' - 't_track'" in bad[1] and "tracking_duration" in bad[1]
    # a configured number equal to a thesis value is fine when ours is measured
    assert not _constant_rows(rows[1:], {"config": {"tracking_duration": 20.0, "x": 2.0}})
    echo = [number("t_s", "Table 2.1", 30.9, 30.9 * (1 + 1e-8), REL5)]
    assert "repeats the configured target_ts" in _constant_rows(
        echo, {"config": {"target_ts": 30.9}})[0]


def test_the_meta_test_catches_a_band_too_wide():
    wide = number("FL e_p traj 1", "Table 4.4", 0.9, 0.048, Tolerance("relative", 0.95, "x"))
    se_wide = number("bias", "§3.5.2", 0.12, 0.13, Tolerance("se", 6, "x"), se=0.05)
    bad = _loose_rows([wide, se_wide])
    assert any("'FL e_p traj 1'" in b and "thesis ×1/3" in b for b in bad)
    assert any("'bias'" in b and "5 SE" in b for b in bad)
    tight = [number("e_p", "Table 4.4", 1.5, 1.52, Tolerance("printed", 0.1, "one decimal")),
             number("bias", "§3.5.2", 0.12, 0.13, SE3, se=0.02)]
    assert _loose_rows(tight) == []


if __name__ == "__main__":  # refresh tests/data/verdicts from a `hmas reproduce` folder
    src = Path(sys.argv[1])
    DATA.mkdir(parents=True, exist_ok=True)
    for n in EXPERIMENTS:
        f = src / n / "results.json"
        if f.is_file():
            (DATA / f"{n}.json").write_text(json.dumps(_strip_traces(json.loads(f.read_text())),
                                                       indent=0, sort_keys=True) + "\n")
            print(f"wrote {DATA / f'{n}.json'}")
