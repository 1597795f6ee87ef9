"""Comparison rows of the ``formation`` experiment, declared from the stored results.

No verdict is decided here (:func:`hmas.report.verdicts.evaluate` does). What is counted:

* the two scale-free ratios of Table 2.1, within two standard errors of our own ratio (delta
  method on the paired runs; the printed precision of the thesis numbers is far smaller);
* the claims of §2.5.2, each by a paired test on the per-seed metrics at α = 0.05 (SA and MA
  runs of one index share their start and noise): at equal effort SA settles faster
  (Wilcoxon on ``t_s``, unsettled runs at the horizon), at equal settling SA needs less
  energy (Wilcoxon on ``E_s``, unsettled runs dropped), and in MA the UAVs settle about ten
  times faster than the UGVs (equivalence test (TOST) of the per-run ``log(t_UGV / t_UAV)``
  with ``log 10 ± log 2``: "about ten" read as within a factor two of ten).

Shown, never counted: the absolute Table 2.1 values (they depend on sizes, gains, control
period and start spread the thesis does not print), the tuned quantities (the tuner's own
target: by construction), the supplementary quadratic-effort rows, unsettled counts.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hmas.scenarios.comparison import (
    Comparison,
    Section,
    Tolerance,
    by_construction,
    claim,
    info,
    number,
    one_sample_test,
    paired_test,
)

__all__ = ["THESIS", "ALPHA", "report", "rows", "ratio_se"]

THESIS = {  # Table 2.1 (averages over N = 100 runs)
    "same_effort": {"SA": {"t_s": 22.1, "E_s": 1220.0}, "MA": {"t_s": 32.6, "E_s": 1212.0}},
    "same_settling": {"SA": {"t_s": 30.9, "E_s": 829.0}},
}
ALPHA = 0.05
"""Significance level of every claim."""

_SETUP = "formation-setup-not-printed"
_SE_TOL = Tolerance("se", 2.0, "two standard errors of our ratio of means (delta method on "
                    "the paired runs); the thesis prints 3 significant digits, far finer")


def _arr(v) -> np.ndarray:
    return np.array([np.nan if x is None else x for x in v], dtype=float)


def ratio_se(a, b) -> tuple[float | None, float | None]:
    """Ratio of means ``mean(a) / mean(b)`` and its delta-method standard error, on the pairs
    where both are finite (None when fewer than two such pairs)."""
    a, b = _arr(a), _arr(b)
    ok = np.isfinite(a) & np.isfinite(b)
    n = int(ok.sum())
    if n < 2:
        return None, None
    a, b = a[ok], b[ok]
    ma, mb = a.mean(), b.mean()
    r = ma / mb
    C = np.cov(a, b, ddof=1)
    var = (C[0, 0] / ma**2 + C[1, 1] / mb**2 - 2 * C[0, 1] / (ma * mb)) * r**2 / n
    return float(r), float(math.sqrt(max(var, 0.0)))


def _censored(v, horizon: float) -> np.ndarray:
    """Settling times with unsettled runs (None/NaN) at the horizon (a lower bound)."""
    x = _arr(v)
    return np.where(np.isfinite(x), x, horizon)


def _mean(x) -> str:
    return "–" if x is None else f"{x:.3g}"


def _tuned(name: str, test: dict, tuning: dict, tol: float, key: str) -> Comparison:
    mis = test["mismatch"]
    hist = [h for st in tuning.get("stages", []) for h in st["history"] if h[1] is not None]
    steps = ", ".join(f"{k:.3g}->{v:.3g}" for k, v in hist[:8])
    met = mis is not None and abs(mis) <= tol
    return by_construction(
        f"{name}: mean {key} mismatch SA vs MA", "§2.5.2", "0 (matched)",
        None if mis is None else f"{100 * mis:+.1f} %",
        f"SA k_c tuned to {test['SA']['gain']:.4g} so that its mean {key} equals MA's within "
        f"match_tol = {100 * tol:g} % (k_c -> mean {key}: {steps})",
        note="" if met else f"the tuning did not reach {100 * tol:g} %: the test's premise "
        "(equal " + key + ") holds only approximately", key=f"tests.{name}.mismatch")


def rows(results: dict) -> list[Comparison]:
    """The declared rows (module docstring) of one stored ``results.json``."""
    cfg = results["config"]
    tests, tuning = results["tests"], results.get("tuning", {})
    se, ss = tests["same_effort"], tests["same_settling"]
    th = THESIS
    tol = float(cfg["match_tol"])
    horizon = float(cfg["horizon"])
    out: list[Comparison] = []
    absnote = ("depends on sizes, gains, control period and start spread that the thesis "
               "does not print; shown, compared only through the ratios below")
    for q, thv, ours, unit, err in (
            ("same effort: SA mean t_s", th["same_effort"]["SA"]["t_s"], se["SA"]["t_s_mean"],
             "s", _SETUP),
            ("same effort: MA mean t_s", th["same_effort"]["MA"]["t_s"], se["MA"]["t_s_mean"],
             "s", _SETUP),
            ("same effort: SA mean E_s", th["same_effort"]["SA"]["E_s"], se["SA"]["E_s_mean"],
             "", "formation-energy-definition"),
            ("same effort: MA mean E_s", th["same_effort"]["MA"]["E_s"], se["MA"]["E_s_mean"],
             "", "formation-energy-definition"),
            ("same settling: SA mean E_s", th["same_settling"]["SA"]["E_s"],
             ss["SA"]["E_s_mean"], "", "formation-energy-definition")):
        out.append(info(q, "Table 2.1", thv, ours, unit=unit, note=absnote, errata=err,
                        precision=3))
    out.append(by_construction(
        "same settling: SA mean t_s", "Table 2.1", th["same_settling"]["SA"]["t_s"],
        ss["SA"]["t_s_mean"], "SA k_c tuned so that its mean t_s equals the MA mean "
        f"({_mean(ss['MA']['t_s_mean'])} s here)", unit="s", errata=_SETUP, precision=3))
    for name, t, key in (("same effort", se, "E_s"), ("same settling", ss, "t_s")):
        test = "same_effort" if name == "same effort" else "same_settling"
        out.append(_tuned(name, t, tuning.get(test, {}), tol, key))
    # scale-free ratios of Table 2.1
    r, s_r = ratio_se(se["SA"]["t_s"], se["MA"]["t_s"])
    out.append(number("same effort: t_s(SA) / t_s(MA)", "Table 2.1",
                      round(th["same_effort"]["SA"]["t_s"] / th["same_effort"]["MA"]["t_s"], 3),
                      r, _SE_TOL, se=s_r, errata=_SETUP, precision=3,
                      reason="the ratio depends on the unprinted setup and gains",
                      key="tests.same_effort.{SA,MA}.t_s"))
    r, s_r = ratio_se(ss["SA"]["E_s"], ss["MA"]["E_s"])
    out.append(number("same settling: E_s(SA) / E_s(MA)", "Table 2.1",
                      round(th["same_settling"]["SA"]["E_s"] / th["same_effort"]["MA"]["E_s"],
                            3), r, _SE_TOL, se=s_r, errata="table-2-1-lost-cell", precision=3,
                      note="thesis MA value from the same-effort row (cell lost; our MA gains "
                      "are the same in both tests)",
                      reason="the energy as printed behaves like a quadratic effort "
                      "(errata.md#formation-energy-definition)",
                      key="tests.same_settling.{SA,MA}.E_s"))
    # claims, paired by seed
    a, b = _censored(se["SA"]["t_s"], horizon), _censored(se["MA"]["t_s"], horizon)
    out.append(claim("at equal effort SA settles faster than MA", "Fig. 2.7a, §2.5.2",
                     "SA t_s < MA t_s", f"{_mean(se['SA']['t_s_mean'])} s vs "
                     f"{_mean(se['MA']['t_s_mean'])} s (means)",
                     paired_test(a, b, "less", ALPHA),
                     note="unsettled runs enter at the horizon (a lower bound)",
                     key="tests.same_effort.{SA,MA}.t_s"))
    out.append(claim("at equal settling SA needs less energy than MA", "Fig. 2.7b, §2.5.2",
                     "SA E_s < MA E_s", f"{_mean(ss['SA']['E_s_mean'])} vs "
                     f"{_mean(ss['MA']['E_s_mean'])} (means)",
                     paired_test(ss["SA"]["E_s"], ss["MA"]["E_s"], "less", ALPHA),
                     note="pairs with an unsettled run dropped",
                     key="tests.same_settling.{SA,MA}.E_s"))
    tu, tg = _arr(se["MA"]["t_s_uav_all"]), _arr(se["MA"]["t_s_ugv_all"])
    lr = np.log(tg / tu)
    gm = float(np.exp(np.nanmean(lr))) if np.isfinite(lr).any() else None
    out.append(claim(
        "in MA the UAVs settle about 10x faster than the UGVs", "Fig. 2.7a, §2.5.2",
        "t_UGV / t_UAV ≈ 10", None if gm is None else f"geometric mean ratio {gm:.2g}x",
        one_sample_test(lr, math.log(10.0), "two-sided-equal", ALPHA, margin=math.log(2.0)),
        note="per-run log(t_UGV/t_UAV), equivalence (TOST) with log 10 ± log 2; G_G = "
        f"{cfg.get('ugv_graph', 'complete')} (docs/formation.md: topology study)",
        errata=_SETUP, key="tests.same_effort.MA.t_s_{uav,ugv}_all"))
    sq = tests.get("same_effort_squared")
    if sq is not None:  # supplementary: the quadratic effort E2_s = ∫‖δ‖² dt
        out.append(_tuned("same quadratic effort", sq,
                          tuning.get("same_effort_squared", {}), tol, "E2_s"))
        r, _ = ratio_se(sq["SA"]["t_s"], sq["MA"]["t_s"])
        out.append(info("same quadratic effort: t_s(SA) / t_s(MA)", "Table 2.1 (supplementary)",
                        round(th["same_effort"]["SA"]["t_s"] / th["same_effort"]["MA"]["t_s"],
                              3), r, precision=3, errata="formation-energy-definition",
                        note="effort measured as E2_s = ∫‖δ‖²dt instead of the printed ∫‖δ‖dt"))
        a, b = _censored(sq["SA"]["t_s"], horizon), _censored(sq["MA"]["t_s"], horizon)
        out.append(claim("(quadratic effort) at equal E2_s SA settles faster than MA",
                         "Fig. 2.7a (supplementary)", "SA t_s < MA t_s",
                         f"{_mean(sq['SA']['t_s_mean'])} s vs {_mean(sq['MA']['t_s_mean'])} s",
                         paired_test(a, b, "less", ALPHA), counted=False,
                         note="supplementary reading of the same claim; not counted"))
        out.append(claim("(quadratic effort) at equal settling SA needs less E2_s",
                         "Fig. 2.7b (supplementary)", "SA E2_s < MA E2_s",
                         f"{_mean(ss['SA'].get('E2_s_mean'))} vs "
                         f"{_mean(ss['MA'].get('E2_s_mean'))}",
                         paired_test(ss["SA"]["E2_s"], ss["MA"]["E2_s"], "less", ALPHA),
                         counted=False, note="supplementary reading of the same claim; not "
                         "counted"))
    for name, t in (("same effort", se), ("same settling", ss)):
        for ctl in ("SA", "MA"):
            out.append(info(f"{name}: {ctl} unsettled runs", "", None,
                            f"{t[ctl]['unsettled']} / {results['runs']}",
                            note=f"horizon {horizon:g} s"))
    return out


def report(results: dict, out: Path) -> Section:
    """Table 2.1 and the claims of §2.5.2 beside this run (from stored results only)."""
    cfg = results["config"]
    text = ("SA (2.13) with weights 1/d vs the hierarchical MA baseline on a 4-UGV / 3-UAV "
            f"formation; bearings with exp-map noise σ = {cfg['sigma_deg']}°; α on the true "
            "bearings of G. The SA gain is tuned to match MA's mean effort or settling time, "
            "and SA/MA runs of one index share start and noise, so the claims are paired "
            f"tests at α = {ALPHA:g}. E_s = ∫‖δ‖dt barely depends on the gain for a "
            "gradient-like law (a gain re-times the same command path), while the printed "
            "energies grow with it like a quadratic effort; the supplementary rows use "
            f"E2_s = ∫‖δ‖²dt. UGV graph G_G: {cfg.get('ugv_graph', 'complete')}; the UAV/UGV "
            "speed ratio of MA depends on it and on the unprinted sizes (docs/formation.md).")
    return Section("formation", "Heterogeneous formation control: SA vs MA (§2.5, Table 2.1)",
                   rows(results), [out / f for f in results.get("figures", [])], text,
                   {"runs": results["runs"], "seed": results["seed"]})
