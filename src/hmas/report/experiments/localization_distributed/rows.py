"""Comparison rows of ``localization_distributed``: the thesis gives no numbers here, so the
reference is this project's centralized Algorithm 1 on the same bearings (declared from stored
results only; the verdict is :func:`hmas.report.verdicts.evaluate`'s)."""

from __future__ import annotations

from pathlib import Path

from hmas.report.comparison import Section, Tolerance, info, not_run, number

__all__ = ["rows", "section"]

_REF = "centralized Algorithm 1 (this project)"


def _case_rows(k: int, c: dict) -> list:
    name = (f"{c['team']} " if c["team"] != "shell" else "") + \
        f"n = {c['n_seekers']}, {c['graph']} graph" + (
            f", partial sensing ({c['seeing_mean']:.1f} see on average)"
            if c.get("partial_sensing") else "")
    key = f"cases[{k}]"
    if c["rmse_m"] is None:
        return [not_run(f"{name}: distributed estimate", _REF, "",
                        f"no trial gave an estimate on every seeker (statuses "
                        f"{c['statuses']}: a disconnected graph gives one estimate per "
                        "component)", key=key)]
    out = [info(f"{name}: max |distributed - centralized|", _REF, 0.0,
                c["max_abs_diff_to_centralized_m"], unit="m",
                key=f"{key}.max_abs_diff_to_centralized_m",
                note=f"λ₂ = {c['algebraic_connectivity']:.3g}, {c['rounds']:.0f} rounds, "
                     f"{c['messages']:.0f} messages, {c['iterations']:.1f} iterations per "
                     f"localization; covariance (3.19) relative difference "
                     f"{c['cov_rel_diff_to_centralized']:.2g}; statuses {c['statuses']}")]
    if c["graph"] == "complete":
        out.append(number(
            f"{name}: distributed RMSE", _REF, c["rmse_centralized_m"], c["rmse_m"],
            Tolerance("absolute", 1e-9, "complete graph: one Metropolis round is the exact "
                                        "average (weights 1/n), the estimates agree to "
                                        "rounding"),
            unit="m", key=f"{key}.rmse_m", exact_match_why="the same bearings solved by two "
                                                            "different algorithms"))
    else:
        out.append(number(
            f"{name}: distributed RMSE", _REF, c["rmse_centralized_m"], c["rmse_m"],
            Tolerance("se", 3.0, "3 standard errors of our RMSE over the trials"),
            unit="m", se=c["rmse_se_m"], key=f"{key}.rmse_m",
            reason="a fixed number of consensus rounds on a sparse graph leaves a consensus "
                   "error that grows as λ₂ falls",
            note=f"trials {c['trials_with_estimate']} of {c['trials']}"))
    return out


def rows(results: dict) -> list:
    """Every row of the stored ``results``."""
    out: list = []
    for k, c in enumerate(results["cases"]):
        out += _case_rows(k, c)
    st = results.get("rounds_study")
    if st:
        for kind in ("ring", "knn"):
            k = st[kind]
            out.append(info(
                f"n = {st['n_seekers']}, {kind} graph: max |distributed - centralized| with "
                f"{st['rounds'][-1]} rounds per sum", _REF, 0.0, k["max_abs_diff_m"][-1],
                unit="m", key=f"rounds_study.{kind}.max_abs_diff_m",
                note="rounds " + ", ".join(str(r) for r in st["rounds"]) + " give " + ", ".join(
                    "–" if v is None else f"{v:.2g}" for v in k["max_abs_diff_m"])
                     + f" m; bound ρ^r with ρ = {k['mixing_rate']:.4g}"))
    a = results["active_sensing"]
    src = "centralized active sensing §3.4 (this project)"
    out += [
        info("active sensing: J(0) at p_t", src, "", a["J_initial"], unit="1/m⁶",
             key="active_sensing.J_initial"),
        info("active sensing: final J at p_t, distributed", src, a["J_final_centralized"],
             a["J_final_distributed"], unit="1/m⁶", key="active_sensing.J_final_distributed",
             note="reference column: the centralized run with the same seed (one run each)"),
        info("active sensing: final c_Σ at p_t, distributed", src,
             a["cond_final_centralized"], a["cond_final_distributed"],
             key="active_sensing.cond_final_distributed"),
        info("active sensing: largest gap between the two runs' seekers", src, 0.0,
             a["max_seeker_gap_m"], unit="m", key="active_sensing.max_seeker_gap_m",
             note=f"{a['messages_total']} messages over the run on the {a['graph']} graph; "
                  f"largest disagreement between seekers' estimates "
                  f"{a['max_disagreement_m']:.3g} m"),
        info("Monte Carlo wall time", "", "", results["monte_carlo_wall_time_s"], unit="s",
             note="machine dependent"),
    ]
    return out


def section(results: dict, out: Path) -> Section:
    """The report section, from ``results.json`` only (figures: the files of
    ``results["figures"]`` found in ``out``)."""
    figs = [out / f for f in results.get("figures", [])]  # a missing one is reported as missing
    cfg = results["config"]
    return Section(
        "localization_distributed",
        "Beyond Ch. 3: distributed localization and active sensing on partial graphs",
        rows=rows(results), figures=figs,
        text=f"{results['trials']} trials per case, σ = {cfg['sigma_deg']}°, "
             f"{cfg['rounds']} Metropolis consensus rounds per sum. The thesis assumes a "
             "complete graph and gives no number here: the reference is this project's "
             "centralized Algorithm 1 on the same bearings. See "
             "[localization_beyond](localization_beyond.md).",
        params={"trials": results["trials"], "rounds": cfg["rounds"]})
