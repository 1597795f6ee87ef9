"""Comparison rows of ``formation``, declared from the stored results (verdicts: one place,
:func:`hmas.report.verdicts.evaluate`). Counted: the two scale-free ratios of Table 2.1 (within
2 SE of our ratio) and the claims of §2.5.2 as paired tests at α = 0.05 on per-seed metrics
(SA/MA runs of one index share start and noise). Shown only: absolute Table 2.1 values (the
setup is not printed), tuned quantities (by construction), supplementary rows, unsettled counts.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hmas.campaign.stats import as_floats, ratio_se
from hmas.report import comparison as cmp
from hmas.report.comparison import Comparison, Section, Tolerance
from hmas.scenarios.formation import THESIS

__all__ = ["ALPHA", "section", "rows"]

ALPHA = 0.05
"""Significance level of every claim."""

_SETUP, _ENERGY = "formation-setup-not-printed", "formation-energy-definition"
_SE_TOL = Tolerance("se", 2.0, "two standard errors of our ratio of means (delta method on "
                    "the paired runs); the thesis prints 3 significant digits, far finer")


def _g(x) -> str:
    return "–" if x is None else f"{x:.3g}"


def _tuned(name: str, t: dict, tuning: dict, tol: float) -> Comparison:
    key, mis = t["matched"], t["mismatch"]
    hist = [h for st in tuning.get("stages", []) for h in st["history"] if h[1] is not None]
    steps = ", ".join(f"{k:.3g}->{v:.3g}" for k, v in hist[:8])
    met = mis is not None and abs(mis) <= tol
    return cmp.by_construction(
        f"{name}: mean {key} mismatch SA vs MA", "§2.5.2", "0 (matched)",
        None if mis is None else f"{100 * mis:+.1f} %",
        f"SA k_c tuned to {t['SA']['gain']:.4g} so that its mean {key} equals MA's within "
        f"match_tol = {100 * tol:g} % (k_c -> mean {key}: {steps})",
        note="" if met else f"the tuning did not reach {100 * tol:g} %: the premise (equal "
        f"{key}) holds only approximately")


def _less(q: str, src: str, t: dict, key: str, horizon: float | None = None,
          counted: bool = True) -> Comparison:
    """The claim SA ``key`` < MA ``key``, paired by seed; with ``horizon`` unsettled runs enter
    at the horizon, otherwise pairs with an unsettled run are dropped."""
    a, b = (as_floats(t[c][key]) for c in ("SA", "MA"))
    if horizon is not None:
        a, b = (np.where(np.isfinite(x), x, horizon) for x in (a, b))
    u, test = " s" if key == "t_s" else "", cmp.paired_test(a, b, "less", ALPHA)
    return cmp.claim(q, src, f"SA {key} < MA {key}", f"{_g(t['SA'][f'{key}_mean'])}{u} vs "
                     f"{_g(t['MA'][f'{key}_mean'])}{u} (means)", test, counted=counted,
                     note="pairs with an unsettled run dropped" if horizon is None else
                     "unsettled runs enter at the horizon (a lower bound)")


def rows(results: dict) -> list[Comparison]:
    """The declared rows (module docstring) of one stored ``results.json``."""
    cfg, tests, tuning = results["config"], results["tests"], results.get("tuning", {})
    se, ss, th = tests["same_effort"], tests["same_settling"], THESIS
    tol, horizon = float(cfg["match_tol"]), float(cfg["horizon"])
    note = ("depends on sizes, gains, control period and start spread that the thesis does not "
            "print; shown, compared only through the ratios")
    out = [cmp.info(f"{test.replace('_', ' ')}: {ctl} mean {k}", "Table 2.1", th[test][ctl][k],
                tests[test][ctl][f"{k}_mean"], unit="s" if k == "t_s" else "", note=note,
                errata=_SETUP if k == "t_s" else _ENERGY)
           for test, ctl, k in (("same_effort", "SA", "t_s"), ("same_effort", "MA", "t_s"),
                                ("same_effort", "SA", "E_s"), ("same_effort", "MA", "E_s"),
                                ("same_settling", "SA", "E_s"))]
    out.append(cmp.by_construction(
        "same settling: SA mean t_s", "Table 2.1", th["same_settling"]["SA"]["t_s"],
        ss["SA"]["t_s_mean"], f"SA k_c tuned so that its mean t_s equals MA's "
        f"({_g(ss['MA']['t_s_mean'])} s here)", unit="s", errata=_SETUP))
    out += [_tuned(n, tests[k], tuning.get(k, {}), tol) for n, k in
            (("same effort", "same_effort"), ("same settling", "same_settling"))]
    thr = round(th["same_effort"]["SA"]["t_s"] / th["same_effort"]["MA"]["t_s"], 3)
    r, s_r = ratio_se(se["SA"]["t_s"], se["MA"]["t_s"])
    out.append(cmp.number("same effort: t_s(SA) / t_s(MA)", "Table 2.1", thr, r, _SE_TOL, se=s_r,
                      errata=_SETUP, precision=3, reason="the ratio depends on the unprinted "
                      "setup and gains", key="tests.same_effort.{SA,MA}.t_s"))
    r, s_r = ratio_se(ss["SA"]["E_s"], ss["MA"]["E_s"])
    out.append(cmp.number(
        "same settling: E_s(SA) / E_s(MA)", "Table 2.1",
        round(th["same_settling"]["SA"]["E_s"] / th["same_effort"]["MA"]["E_s"], 3), r,
        _SE_TOL, se=s_r, errata="table-2-1-lost-cell", precision=3,
        note="thesis MA value from the same-effort row (cell lost; our MA gains are the same "
        "in both tests)", reason=f"the printed energy behaves like a quadratic effort "
        f"(errata.md#{_ENERGY})", key="tests.same_settling.{SA,MA}.E_s"))
    out += [_less("at equal effort SA settles faster than MA", "Fig. 2.7a, §2.5.2", se, "t_s",
                  horizon),
            _less("at equal settling SA needs less energy than MA", "Fig. 2.7b, §2.5.2", ss,
                  "E_s")]
    lr = np.log(as_floats(se["MA"]["t_s_ugv_all"]) / as_floats(se["MA"]["t_s_uav_all"]))
    gm = float(np.exp(np.nanmean(lr))) if np.isfinite(lr).any() else None
    out.append(cmp.claim(
        "in MA the UAVs settle about 10x faster than the UGVs", "Fig. 2.7a, §2.5.2",
        "t_UGV / t_UAV ≈ 10", None if gm is None else f"geometric mean ratio {gm:.2g}x",
        cmp.one_sample_test(lr, math.log(10.0), "two-sided-equal", ALPHA, margin=math.log(2.0)),
        note="per-run log(t_UGV/t_UAV), equivalence (TOST) with log 10 ± log 2; G_G = "
        f"{cfg['ugv_graph']} (docs/formation.md: topology)", errata=_SETUP))
    sq = tests.get("same_effort_squared")
    if sq is not None:  # supplementary readings with E2_s = ∫‖δ‖² dt, not counted
        out.append(_tuned("same quadratic effort", sq, tuning.get("same_effort_squared", {}),
                          tol))
        out.append(cmp.info("same quadratic effort: t_s(SA) / t_s(MA)", "Table 2.1 "
                        "(supplementary)", thr, ratio_se(sq["SA"]["t_s"], sq["MA"]["t_s"])[0],
                        precision=3, errata=_ENERGY, note="effort as E2_s = ∫‖δ‖²dt"))
        out += [_less("(quadratic effort) at equal E2_s SA settles faster than MA",
                      "Fig. 2.7a (supplementary)", sq, "t_s", horizon, counted=False),
                _less("(quadratic effort) at equal settling SA needs less E2_s",
                      "Fig. 2.7b (supplementary)", ss, "E2_s", counted=False)]
    out += [cmp.info(f"{n}: {ctl} unsettled runs", "", None, f"{t[ctl]['unsettled']} / "
                 f"{results['runs']}", note=f"horizon {horizon:g} s")
            for n, t in (("same effort", se), ("same settling", ss)) for ctl in ("SA", "MA")]
    return out


def section(results: dict, out: Path) -> Section:
    """Table 2.1 and the claims of §2.5.2 beside this run (from stored results only)."""
    cfg = results["config"]
    text = ("SA (2.13) vs the hierarchical MA baseline on a 4-UGV / 3-UAV formation, bearing "
            f"noise σ = {cfg['sigma_deg']}°, α on the true bearings of G; SA's gain tuned to "
            f"MA's mean effort or settling time; claims are paired tests at α = {ALPHA:g}. "
            "E_s = ∫‖δ‖dt barely depends on the gain, the printed energies grow with it "
            f"(supplementary rows: E2_s = ∫‖δ‖²dt). G_G: {cfg['ugv_graph']} (docs/formation.md).")
    return Section("formation", "Heterogeneous formation control: SA vs MA (§2.5, Table 2.1)",
                   rows(results), [out / f for f in results.get("figures", [])], text,
                   {"runs": results["runs"], "seed": results["seed"]})
