"""Comparison rows of ``landing_outdoor``: issue 14's targets as claims decided on the pooled
cells (declared from stored results only), the thesis conditions as the reference row.

Rate targets ("success >= 95 % ...") are exact one-sided binomial tests of the pooled runs
against the target rate (the claim holds when the one-sided Clopper-Pearson lower bound at
1 - α is above the target, fails when the upper bound is below it, is inconclusive otherwise).
Zero-count targets ("0 touchdowns faster than 1 m/s") are counts over every run of the study:
any occurrence fails them; the detail gives the Clopper-Pearson upper bound of the rate.
With fewer than :data:`~hmas.scenarios.landing_outdoor.config.MIN_RUNS_FOR_TARGETS` seeds a
cell the claims are shown but not counted (the issue states its targets for that size).
"""

from __future__ import annotations

from pathlib import Path

from scipy import stats

from hmas.report.comparison import ClaimTest, Section, claim, info, not_run
from hmas.scenarios.landing_outdoor.config import MIN_RUNS_FOR_TARGETS

__all__ = ["ALPHA", "rate_test", "count_test", "pooled", "target_rows", "rows", "section",
           "cells_table"]

ALPHA = 0.05
"""Level of every claim."""

_SRC = "issue 14 target (beyond §5.4)"


def rate_test(k: int, n: int, p0: float, alpha: float = ALPHA) -> ClaimTest | None:
    """Exact one-sided binomial test of "the success rate is above ``p0``" from ``k`` of
    ``n`` (None if ``n == 0``); ``ci`` the one-sided Clopper-Pearson ``[lower, 1]`` at
    ``1 - alpha``."""
    if n == 0:
        return None
    up = stats.binomtest(int(k), int(n), p0, alternative="greater")
    lo = stats.binomtest(int(k), int(n), p0, alternative="less")
    ci = up.proportion_ci(confidence_level=1 - alpha, method="exact")
    return ClaimTest("exact binomial test (one-sided)", int(n), float(k), float(up.pvalue),
                     float(lo.pvalue), alpha, ci=(float(ci.low), float(ci.high)),
                     detail=f"{k} of {n} = {k / n:.3g}; target > {p0:g}; CI: one-sided "
                            f"Clopper-Pearson at {1 - alpha:g}")


def count_test(count: int, n: int, alpha: float = ALPHA) -> ClaimTest | None:
    """A zero-count target over ``n`` runs: holds (``p_value = 0``) iff ``count == 0``, fails
    (``p_opposite = 0``) otherwise; the observed count is not a sample estimate of it. ``ci``:
    the two-sided Clopper-Pearson interval of the underlying rate at ``1 - alpha``."""
    if n == 0:
        return None
    ci = stats.binomtest(int(count), int(n), 0.5).proportion_ci(confidence_level=1 - alpha,
                                                                 method="exact")
    return ClaimTest("observed count over every run (target 0)", int(n), float(count),
                     0.0 if count == 0 else 1.0, 1.0 if count == 0 else 0.0, alpha,
                     ci=(float(ci.low), float(ci.high)),
                     detail=f"{count} of {n} runs; any occurrence fails the target; CI: "
                            f"the rate's two-sided Clopper-Pearson interval at {1 - alpha:g}")


def _nominal(c: dict) -> bool:
    return c["fault"] == "none" and not c["reference"]


def pooled(cells: list, keep) -> tuple[int, int, int]:
    """``(successes, runs, cells)`` of the cells for which ``keep(cell)`` is true."""
    cs = [c for c in cells if keep(c)]
    return sum(c["successes"] for c in cs), sum(c["runs"] for c in cs), len(cs)


def _rate_row(cells: list, plant: str, what: str, keep, p0: float, counted: bool,
              skipped: list):
    k, n, m = pooled(cells, lambda c: _nominal(c) and c["plant"] == plant and keep(c))
    q = f"{plant} plant: success rate {what}"
    if n == 0:
        why = "no such cell in this run"
        if any(s["plant"] == plant for s in skipped):
            why = next(s["reason"] for s in skipped if s["plant"] == plant)
        return not_run(q, _SRC, f">= {100 * p0:g} %", why)
    return claim(q, _SRC, f">= {100 * p0:g} %", f"{k}/{n} = {k / n:.3g} ({m} cells)",
                 rate_test(k, n, p0), counted=counted,
                 note="" if counted else _QUICK_NOTE)


_QUICK_NOTE = (f"fewer than {MIN_RUNS_FOR_TARGETS} seeds a cell: shown, not counted "
               "(issue 14 states its targets for 20)")


def target_rows(results: dict) -> list:
    """The claim rows of issue 14's targets."""
    cells = results["cells"]
    cfg = results["config"]
    counted = cfg["runs"] >= MIN_RUNS_FOR_TARGETS
    skipped = results.get("skipped", [])
    out = []
    for plant in cfg["plants"]:
        out.append(_rate_row(cells, plant, "up to 2 m/s wind and 2 m/s platforms",
                             lambda c: c["wind_mps"] <= 2.0 and c["platform_speed_mps"] <= 2.0,
                             0.95, counted, skipped))
        out.append(_rate_row(cells, plant, "at 4 m/s wind or 3 m/s platforms",
                             lambda c: c["wind_mps"] >= 4.0 or c["platform_speed_mps"] >= 3.0,
                             0.80, counted, skipped))
    n_all = sum(c["runs"] for c in cells)
    note = "" if counted else _QUICK_NOTE
    untyped = sum(c["untyped"] for c in cells)
    out.append(claim("missions without a typed outcome", _SRC, "0", f"{untyped} of {n_all}",
                     count_test(untyped, n_all), counted=counted, note=note,
                     key="cells[*].untyped"))
    hard = sum(c["hard_touchdowns"] for c in cells)
    out.append(claim("touchdowns faster than 1 m/s", _SRC, "0", f"{hard} of {n_all}",
                     count_test(hard, n_all), counted=counted, note=note,
                     key="cells[*].hard_touchdowns"))
    fc = [c for c in cells if c["fault"] != "none"]
    bad = sum(c["outcomes"]["crashed"] + c["outcomes"]["timeout"] + c["untyped"] for c in fc)
    n_f = sum(c["runs"] for c in fc)
    if n_f:
        out.append(claim("fault cells: missions ending crashed, timeout or untyped", _SRC,
                         "0 (every fault cell ends landed or aborted)", f"{bad} of {n_f}",
                         count_test(bad, n_f), counted=counted, note=note))
    else:
        out.append(not_run("fault cells: missions ending crashed or timeout", _SRC, "0",
                           "no fault cell in this run"))
    return out


def _info_rows(results: dict) -> list:
    out = []
    for k, c in enumerate(results["cells"]):
        if c["reference"]:
            out.append(info("thesis conditions (IRIS, no wind, rounded rectangle 1.2 m/s, "
                            "thesis controller): success rate", "§5.4.4 conditions",
                            "", c["success_rate"], key=f"cells[{k}].success_rate",
                            note=f"{c['successes']}/{c['runs']}; touchdown error mean "
                                 f"{_f(c['touchdown_error_m_mean'])} m, fastest touchdown "
                                 f"{_f(c['touchdown_speed_mps_max'])} m/s; outcomes "
                                 f"{c['outcomes']}"))
    groups: dict[str, list] = {}
    for c in results["cells"]:
        if not c["reference"]:
            label = f"{c['plant']} {c['vehicle']}" if c["fault"] == "none" else c["fault"]
            groups.setdefault(label, []).append(c)
    for label, cs in groups.items():
        k, n, m = pooled(cs, lambda c: True)
        o = {key: sum(c["outcomes"][key] for c in cs) for key in cs[0]["outcomes"]}
        what = "fault-free cells" if cs[0]["fault"] == "none" else "fault cell(s)"
        vz = [c["touchdown_speed_mps_max"] for c in cs if c["touchdown_speed_mps_max"]]
        out.append(info(f"{label}: success rate over its {what}", _SRC, "", k / n if n else None,
                        note=f"{k}/{n} in {m} cells; outcomes {o}; untyped "
                             f"{sum(c['untyped'] for c in cs)}; fastest touchdown "
                             f"{_f(max(vz) if vz else None)} m/s"))
    ex = sum(c["fov_exits"] for c in results["cells"])
    rec = sum(c["fov_recoveries"] for c in results["cells"])
    air = [c for c in results["cells"] if "fov_exits_airborne" in c]  # older results lack it
    n_ex = sum(c["fov_exits_airborne"] for c in air)
    n_lost = sum(c["fov_samples_lost_airborne"] for c in air)
    flight = (f"; in flight (after the first sample in view): {n_ex} exits, {n_lost} samples "
              f"lost" if air else "")
    out.append(info("camera field of view: exits / recoveries over every run", _SRC, "",
                    f"{ex} / {rec}", note=f"half-angle "
                    f"{results['config']['camera_fov_half_angle_deg']:g}° (0: unlimited); "
                    f"counted from the start, on the ground too{flight}"))
    for s in results.get("skipped", [])[:1]:
        out.append(not_run(f"{len(results['skipped'])} cell(s) not run", _SRC, "", s["reason"]))
    out.append(info("study wall time", "", "", results["wall_time_s"], unit="s",
                    note="machine dependent"))
    return out


def _f(v, fmt: str = ".3g") -> str:
    return "–" if v is None else format(v, fmt)


def cells_table(results: dict) -> str:
    """The ``cells`` of a stored ``results.json`` as a Markdown table (the tables of the
    documentation are printed by this function, not typed): one row per cell with its
    successes, outcome counts, touchdown error mean, fastest touchdown, tracking error and
    abort reasons.

    From a shell::

        python -c "import json, sys; from hmas.report.experiments.landing_outdoor \\
        import cells_table; print(cells_table(json.load(open(sys.argv[1]))))" results.json
    """
    head = ("| plant | vehicle | wind [m/s] | platform [m/s] | fault | success | landed / "
            "aborted / crashed / timeout | touchdown error mean [m] | fastest touchdown "
            "[m/s] | tracking error RMS [m] | abort reasons |")
    out = [head, "|" + "---|" * 11]
    for c in results["cells"]:
        o = c["outcomes"]
        if c["reference"]:
            plat, fault = f"rounded rectangle {c['platform_speed_mps']:g}", "thesis conditions"
        else:
            name = "line" if c["path"] == "straight" else c["path"]
            plat, fault = f"{name} {c['platform_speed_mps']:g}", c["fault"]
        why = "; ".join(f"{k} ({v})" for k, v in sorted(c.get("abort_reasons", {}).items()))
        out.append(
            f"| {c['plant']} | {c['vehicle']} | {c['wind_mps']:g} | {plat} | {fault} | "
            f"{c['successes']}/{c['runs']} | {o['landed']} / {o['aborted']} / {o['crashed']} "
            f"/ {o['timeout']} | {_f(c['touchdown_error_m_mean'], '.3f')} | "
            f"{_f(c['touchdown_speed_mps_max'], '.2f')} | "
            f"{_f(c.get('tracking_error_m_mean'), '.2f')} | {why or '–'} |")
    return "\n".join(out)


def rows(results: dict) -> list:
    """Every row of the stored ``results``."""
    if not results["cells"]:
        return [not_run("outdoor landing study", _SRC, "", "no cell ran: "
                        + "; ".join(sorted({s["reason"] for s in results.get("skipped", [])})
                                    or ["empty grid"]))]
    return target_rows(results) + _info_rows(results)


def section(results: dict, out: Path) -> Section:
    """The report section, from ``results.json`` only (figures: the files of
    ``results["figures"]`` found in ``out``)."""
    figs = [out / f for f in results.get("figures", [])]  # a missing one is reported as missing
    cfg = results["config"]
    return Section(
        "landing_outdoor", "Beyond Ch. 5: landing outdoors (wind, drag, fast platforms, "
        "faults)", rows=rows(results), figures=figs,
        text=f"{len(results['cells'])} cells x {cfg['runs']} seeds (run i of every cell shares "
             f"its seed); bearing noise {cfg['bearing_sigma_deg']:g}°, altitude noise "
             f"{100 * cfg['altitude_sigma_m']:g} cm; gusts {cfg['gust_fraction']:g} x the "
             "mean wind. Success: landed within 0.25 m of the platform centre at |v_z| <= "
             "0.5 m/s. See [landing_outdoor](landing_outdoor.md).",
        params={"cells": len(results["cells"]), "runs_per_cell": cfg["runs"]})
