"""Comparison rows of the ``localization`` experiment, declared from stored results only (each
row states its tolerance and why; the verdict is :func:`hmas.report.verdicts.evaluate`'s)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmas.report import comparison as cmp
from hmas.report.comparison import ClaimTest, Section, Tolerance
from hmas.scenarios.reference import thesis_values

__all__ = ["THESIS", "rows", "section"]

_REF = thesis_values("localization")
THESIS = _REF["scenarios"]
"""θ_M, J, c_Σ of S_a, S_b, S_c as printed in Fig. 3.2 (text of §3.5.1-3.5.2)."""
_T = _REF["other"]
_QTY = {"theta_M": ("θ_M (3.26)", "rad"), "J": ("J = det Σ⁻¹ (3.24) at p_t", "1/m⁶"),
        "cond": ("c_Σ at p_t", "")}
_WHY = {("S_c", "theta_M"): "the reconstructed positions give 1.50 rad; the printed 1.47 does "
                            "not follow from the J and c_Σ of the same figure",
        ("S_b", "J"): "printed to two digits as 18e3; the positions give 18.6e3"}
_POS = "seeker-positions-reconstructed"
_PRINTED = "printed-versus-computed-localization-values"
_ACTIVE = "Fig. 3.4, §3.5.3"


def _scenario_rows(name: str, r: dict, N: int) -> list:
    th, src, k, bias = THESIS[name], f"Fig. 3.2{name[-1]}", f"scenarios.{name}", _T["bias_x"]
    out = [cmp.printed(f"{name} {label}", src, th[q], r[q], unit=unit, key=f"{k}.{q}",
                       errata=_PRINTED if (name, q) in _WHY else _POS,
                       reason=_WHY.get((name, q), "")) for q, (label, unit) in _QTY.items()]
    m, se = np.asarray(r["empirical_mean"]), np.asarray(r["empirical_mean_se"])
    t = {key: ClaimTest.from_dict(d) for key, d in r.get("tests", {}).items()}
    if name == "S_a":
        band = 2 * se[0]
        resolved = band <= 0.5 * float(bias)
        out += [cmp.claim("S_a estimate biased along +x (mean x > 0)", "§3.5.2, Fig. 3.2a",
                          f"biased: mean ({bias}, 0, 0) m", f"mean x = {m[0]:.3g} m, SE "
                          f"{se[0]:.2g}", t.get("bias_x"), unit="m", key=f"{k}.tests.bias_x"),
                cmp.number("S_a bias along x", "§3.5.2, Fig. 3.2a", float(bias), float(m[0]),
                           Tolerance("se", 2.0, f"2 SE of our mean at N = {N}; the thesis' N "
                                     "is not printed"), unit="m", se=float(se[0]),
                           counted=bool(resolved), key=f"{k}.empirical_mean[0]",
                           errata="localization-bias-and-iteration-count",
                           note="" if resolved else f"shown only: at N = {N} the band "
                           f"±{band:.2g} m is wider than ±50 % of the printed {bias} m (needs "
                           f"2 SE <= {0.5 * float(bias):g} m)", reason="the printed value is "
                           "one Monte Carlo mean at an unstated N; at N = 20000 the bias comes "
                           "out larger (see the errata entry)"),
                cmp.info("S_a empirical mean (3.27)", "Fig. 3.2a", f"({bias}, 0, 0)",
                         np.round(m, 4).tolist(), unit="m", key=f"{k}.empirical_mean",
                         note=f"SE {np.round(se, 4).tolist()}; S_a is not symmetric in y, a "
                              "small y bias shows at large N")]
    else:
        out += [cmp.number(f"{name} empirical mean {axis} (unbiased)", src, 0.0, float(m[c]),
                           Tolerance("printed", 0.01, f"printed 0 beside S_a's {bias} m (two "
                                     "decimals)"), unit="m", se=float(se[c]),
                           key=f"{k}.empirical_mean[{c}]") for c, axis in enumerate("xyz")]
    over = [("over_at_estimates", "averaged over the trial estimates",
             r["trace_theoretical_at_estimates"])]
    if name == "S_a":
        over.append(("over_at_target", "at the true target", r["trace_theoretical"]))
    out += [cmp.claim(f"{name} (3.19) {where} over-approximates (3.27): tr(3.27)/tr(3.19) < 1",
                      "§3.5.1, Fig. 3.2", "over-approximates", round(r["trace_empirical"] / tr, 4),
                      t.get(key), key=f"{k}.tests.{key}", errata="covariance-over-approximation",
                      note=f"tr(3.27) = {r['trace_empirical']:.4g} m², tr(3.19) = {tr:.4g} m²")
            for key, where, tr in over]
    out.append(cmp.info(f"{name} mean iterations of Algorithm 1", "Fig. 3.3", "",
                        r["mean_iterations"], key=f"{k}.mean_iterations", precision=2))
    if r["failed"]:
        out.append(cmp.info(f"{name} failed / unconverged trials", "", 0, len(r["failed"]),
                            note=str(list(r["failed"].values())[:3])))
    return out


def _active_rows(a: dict) -> list:
    k = "active_sensing."
    return [
        cmp.info("active sensing: J(0) at p_t (S_a)", _ACTIVE, THESIS["S_a"]["J"], a["J_initial"],
                 unit="1/m⁶", note="the S_a row of Fig. 3.2", key=k + "J_initial"),
        cmp.printed("active sensing: steady J at p_t", _ACTIVE, _T["J_final"], a["J_final"],
                    unit="1/m⁶", key=k + "J_final", note=f"mean J at the estimate over the "
                    f"last 5 s: {a['J_estimate_final_mean_5s']:.4g}"),
        cmp.info("active sensing: time to reach steady J", _ACTIVE, _T["steady_time"],
                 a["time_to_95pct_J"], unit="s", key=k + "time_to_95pct_J",
                 note=f"first t with J ≥ 95 % of its final value; 99 %: "
                      f"{a['time_to_99pct_J']:.3g} s. The thesis states no criterion for "
                      "'steady' and our value depends on the fraction chosen: not compared"),
        cmp.printed("active sensing: final c_Σ at p_t", _ACTIVE, _T["cond_final"],
                    a["cond_final"], key=k + "cond_final", note="one run (no standard error)"),
        cmp.info("active sensing: final pairwise bearing angles (nearly orthogonal)", "Fig. 3.5",
                 "almost orthogonal", np.round(a["final_bearing_pairwise_deg"], 1).tolist(),
                 unit="deg", key=k + "final_bearing_pairwise_deg",
                 note=f"θ_M at t_end {a['theta_M_final']:.4g} rad (π/2 for orthogonal bearings)"),
        cmp.by_construction(
            "active sensing: no seeker's distance to the estimate decreases", "§3.5.3",
            "holds", a["min_distance_change"],
            "the velocity is tangential to the estimated bearing, so a step of length T|u| "
            "changes the distance by sqrt(d² + T²|u|²) - d >= 0 whatever the run",
            unit="m", key=k + "min_distance_change",
            note=f"w.r.t. the next (noisy) estimate the distance changes by down to "
                 f"{a['min_distance_change_to_new_estimate']:.3g} m"),
    ]


def rows(results: dict) -> list:
    """Every comparison row of the stored ``results`` (``results.json`` content)."""
    sc, its_th = results["scenarios"], _T["max_iterations"]
    out = [r for name in THESIS for r in _scenario_rows(name, sc[name], results["trials"])]
    its = [sc[n]["max_iterations"] for n in THESIS]
    if any(i is None for i in its):
        out.append(cmp.not_run("largest iteration count of Algorithm 1", "Fig. 3.3",
                               int(its_th), "a scenario has no converged trial"))
    else:
        out.append(cmp.number(
            "largest iteration count of Algorithm 1 (all trials, S_a-S_c)", "Fig. 3.3",
            float(its_th), float(max(its)), Tolerance("absolute", 0.5, "an integer count: "
                                                      "exactly"),
            key="scenarios.*.max_iterations", errata="localization-bias-and-iteration-count",
            exact_match_why="the count of this run's trials, not a configured value",
            reason="every update counted, the last one included; a few S_a trials need 5 at "
                   "large N", note=f"per scenario: {its}"))
    if results.get("active_sensing"):
        out += _active_rows(results["active_sensing"])
    out.append(cmp.info("validation wall time (3 scenarios, batched)", "", "",
                        results["validation_wall_time_s"], unit="s", note="machine dependent"))
    return out


def section(results: dict, out: Path) -> Section:
    """The chapter-3 section, from ``results.json`` only."""
    N, sd = results["trials"], results["config"]["sigma_deg"]
    rad = "π/180" if sd == 1 else f"{sd:g}π/180"
    return Section(
        "localization", "Ch. 3: bearing-only target localization and active sensing",
        rows=rows(results), figures=[out / f for f in results.get("figures", [])],
        text=f"N = {N} trials per scenario, σ = {sd:g}° (Σ_v̄ = ({rad})² I, "
             "[errata](errata.md#bearing-noise-variance)), target at the origin, seed "
             f"{results['seed']}. Theoretical covariance (3.19) reported both at the true "
             "target and averaged over the trial estimates. Iterations: "
             f"{results['iteration_convention']}. Claims: one-sample t-tests at "
             f"α = {results.get('alpha', 0.05):g}.",
        params={"trials": N, "seed": results["seed"]})
