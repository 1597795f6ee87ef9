"""Comparison rows of the ``localization`` experiment, declared from stored results only (each
row states its tolerance and why; the verdict is :func:`hmas.report.verdicts.evaluate`'s)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmas.scenarios.comparison import (
    ClaimTest,
    Section,
    Tolerance,
    by_construction,
    claim,
    info,
    not_run,
    number,
    printed_step,
)

__all__ = ["THESIS", "rows", "report"]

THESIS = {  # as printed in Fig. 3.2 (text of §3.5.1-3.5.2)
    "S_a": {"theta_M": "0.16", "J": "0.755e3", "cond": "105"},
    "S_b": {"theta_M": "1.05", "J": "18e3", "cond": "3"},
    "S_c": {"theta_M": "1.47", "J": "24e3", "cond": "1.2"},
}
_SRC = {"S_a": "Fig. 3.2a", "S_b": "Fig. 3.2b", "S_c": "Fig. 3.2c"}
_QTY = {"theta_M": ("θ_M (3.26)", "rad"), "J": ("J = det Σ⁻¹ (3.24) at p_t", "1/m⁶"),
        "cond": ("c_Σ at p_t", "")}
_WHY = {("S_c", "theta_M"): "the reconstructed positions give 1.50 rad; the printed 1.47 does "
                            "not follow from the J and c_Σ of the same figure",
        ("S_b", "J"): "printed to two digits as 18e3; the positions give 18.6e3"}
_POS = "seeker-positions-reconstructed"
_PRINTED = "printed-versus-computed-localization-values"


def _printed(text: str) -> Tolerance:
    return Tolerance("printed", printed_step(text), f"printed as {text}")


def _test(d: dict | None) -> ClaimTest | None:
    if not d:
        return None
    d = dict(d)
    if d.get("ci") is not None:
        d["ci"] = tuple(d["ci"])
    return ClaimTest(**d)


def _scenario_rows(name: str, r: dict, N: int) -> list:
    th, src, out = THESIS[name], _SRC[name], []
    k = f"scenarios.{name}"
    for q, (label, unit) in _QTY.items():
        why = _WHY.get((name, q), "")
        out.append(number(f"{name} {label}", src, float(th[q]), r[q], _printed(th[q]),
                          unit=unit, key=f"{k}.{q}", errata=_PRINTED if why else _POS,
                          reason=why))
    m, se = np.asarray(r["empirical_mean"]), np.asarray(r["empirical_mean_se"])
    t = r.get("tests", {})
    if name == "S_a":
        out.append(claim("S_a estimate biased along +x (mean x > 0)", "§3.5.2, Fig. 3.2a",
                         "biased: mean (0.12, 0, 0) m", f"mean x = {m[0]:.3g} m, SE {se[0]:.2g}",
                         _test(t.get("bias_x")), unit="m", key=f"{k}.tests.bias_x"))
        band = 2 * se[0]
        resolved = band <= 0.5 * 0.12
        out.append(number(
            "S_a bias along x", "§3.5.2, Fig. 3.2a", 0.12, float(m[0]),
            Tolerance("se", 2.0, f"2 SE of our mean at N = {N}; the thesis' N is not printed"),
            unit="m", se=float(se[0]), counted=bool(resolved), key=f"{k}.empirical_mean[0]",
            errata="localization-bias-and-iteration-count",
            note="" if resolved else f"shown only: at N = {N} the band ±{band:.2g} m is wider "
                                     "than ±50 % of the printed 0.12 m (needs 2 SE <= 0.06 m)",
            reason="the printed value is one Monte Carlo mean at an unstated N; at N = 20000 "
                   "the bias comes out larger (see the errata entry)"))
        out.append(info("S_a empirical mean (3.27)", "Fig. 3.2a", "(0.12, 0, 0)",
                        np.round(m, 4).tolist(), unit="m", key=f"{k}.empirical_mean",
                        note=f"SE {np.round(se, 4).tolist()}; S_a is not symmetric in y, a "
                             "small y bias shows at large N"))
    else:
        for c, axis in enumerate("xyz"):
            out.append(number(f"{name} empirical mean {axis} (unbiased)", src, 0.0,
                              float(m[c]), Tolerance("printed", 0.01, "printed 0 beside "
                                                     "S_a's 0.12 m (two decimals)"),
                              unit="m", se=float(se[c]), key=f"{k}.empirical_mean[{c}]"))
    over = [("over_at_estimates", "averaged over the trial estimates",
             r["trace_theoretical_at_estimates"])]
    if name == "S_a":
        over.append(("over_at_target", "at the true target", r["trace_theoretical"]))
    for key, where, tr in over:
        out.append(claim(f"{name} (3.19) {where} over-approximates (3.27): "
                         "tr(3.27)/tr(3.19) < 1", "§3.5.1, Fig. 3.2", "over-approximates",
                         round(r["trace_empirical"] / tr, 4), _test(t.get(key)),
                         key=f"{k}.tests.{key}", errata="covariance-over-approximation",
                         note=f"tr(3.27) = {r['trace_empirical']:.4g} m², tr(3.19) = "
                              f"{tr:.4g} m²"))
    out.append(info(f"{name} mean iterations of Algorithm 1", "Fig. 3.3", "",
                    r["mean_iterations"], key=f"{k}.mean_iterations", precision=2))
    if r["failed"]:
        out.append(info(f"{name} failed / unconverged trials", "", 0, len(r["failed"]),
                        note=str(list(r["failed"].values())[:3])))
    return out


def _active_rows(a: dict) -> list:
    src = "Fig. 3.4, §3.5.3"
    return [
        info("active sensing: J(0) at p_t (S_a)", src, "0.755e3", a["J_initial"], unit="1/m⁶",
             note="the S_a row of Fig. 3.2", key="active_sensing.J_initial"),
        number("active sensing: steady J at p_t", src, 23e3, a["J_final"], _printed("23e3"),
               unit="1/m⁶", key="active_sensing.J_final",
               note=f"mean J at the estimate over the last 5 s: "
                    f"{a['J_estimate_final_mean_5s']:.4g}"),
        info("active sensing: time to reach steady J", src, "≈ 15 s", a["time_to_95pct_J"],
             unit="s", key="active_sensing.time_to_95pct_J",
             note=f"first t with J ≥ 95 % of its final value; 99 %: "
                  f"{a['time_to_99pct_J']:.3g} s. The thesis states no criterion for 'steady' "
                  "and our value depends on the fraction chosen: not compared"),
        number("active sensing: final c_Σ at p_t", src, 1.02, a["cond_final"],
               _printed("1.02"), key="active_sensing.cond_final",
               note="one run (no standard error)"),
        info("active sensing: final pairwise bearing angles (nearly orthogonal)", "Fig. 3.5",
             "almost orthogonal", np.round(a["final_bearing_pairwise_deg"], 1).tolist(),
             unit="deg", key="active_sensing.final_bearing_pairwise_deg",
             note=f"θ_M at t_end {a['theta_M_final']:.4g} rad (π/2 for orthogonal bearings)"),
        by_construction(
            "active sensing: no seeker's distance to the estimate decreases", "§3.5.3",
            "holds", a["min_distance_change"],
            "the velocity is tangential to the estimated bearing, so a step of length T|u| "
            "changes the distance by sqrt(d² + T²|u|²) - d >= 0 whatever the run",
            unit="m", key="active_sensing.min_distance_change",
            note=f"w.r.t. the next (noisy) estimate the distance changes by down to "
                 f"{a['min_distance_change_to_new_estimate']:.3g} m"),
    ]


def rows(results: dict) -> list:
    """Every comparison row of the stored ``results`` (``results.json`` content)."""
    N = results["trials"]
    sc = results["scenarios"]
    out: list = []
    for name in THESIS:
        out += _scenario_rows(name, sc[name], N)
    its = [sc[n]["max_iterations"] for n in THESIS]
    if any(i is None for i in its):
        out.append(not_run("largest iteration count of Algorithm 1", "Fig. 3.3", 4,
                           "a scenario has no converged trial"))
    else:
        out.append(number(
            "largest iteration count of Algorithm 1 (all trials, S_a-S_c)", "Fig. 3.3", 4.0,
            float(max(its)), Tolerance("absolute", 0.5, "an integer count: exactly"),
            key="scenarios.*.max_iterations", errata="localization-bias-and-iteration-count",
            exact_match_why="the count of this run's trials, not a configured value",
            reason="every update counted, the last one included; a few S_a trials need 5 at "
                   "large N", note=f"per scenario: {its}"))
    a = results.get("active_sensing")
    if a:
        out += _active_rows(a)
    out.append(info("validation wall time (3 scenarios, batched)", "",
                    "", results["validation_wall_time_s"], unit="s",
                    note="machine dependent"))
    return out


def report(results: dict, out: Path) -> Section:
    """Registry ``report``: the chapter-3 section, from ``results.json`` only."""
    N = results["trials"]
    figs = [out / f for f in results.get("figures", []) if (out / f).is_file()]
    return Section(
        "localization", "Ch. 3: bearing-only target localization and active sensing",
        rows=rows(results), figures=figs,
        text=f"N = {N} trials per scenario, σ = 1° (Σ_v̄ = (π/180)² I, "
             "[errata](errata.md#bearing-noise-variance)), target at the origin, seed "
             f"{results['seed']}. Theoretical covariance (3.19) reported both at the true "
             "target and averaged over the trial estimates. Iterations: "
             f"{results['iteration_convention']}. Claims: one-sample t-tests at "
             f"α = {results.get('alpha', 0.05):g}.",
        params={"trials": N, "seed": results["seed"]})
