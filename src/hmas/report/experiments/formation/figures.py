"""Figures of the ``formation`` experiment: Fig. 2.6 (trajectories), Fig. 2.7 (ECDFs), α(t),
drawn from the stored ``results.json`` and ``figure_runs.npz``
(:mod:`hmas.scenarios.formation.traces`); the caller chooses the matplotlib backend."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hmas.control.formation.metrics import ecdf
from hmas.report.plots import XYZ, ecdf_step, pyplot, save
from hmas.scenarios.formation.traces import FIGURE_RUNS

__all__ = ["figures"]


def figures(results: dict, out: Path) -> list[Path]:
    """Write the three figures into ``out`` from the stored results and runs; returns the
    figure files."""
    tests, cfg = results["tests"], results["config"]
    plt, k_sa = pyplot(), tests["same_effort"]["SA"]["gain"]
    with np.load(out / FIGURE_RUNS) as z:
        runs = {k: z[k] for k in z.files}
    planar = runs["planar"]
    fig = plt.figure(figsize=(11, 5))
    for k, which in enumerate(("SA", "MA")):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        P, t_s = runs[f"{which}_positions"], float(runs[f"{which}_t_s"])
        for i in range(len(planar)):
            ax.plot(*P[:, i].T, lw=1, color="black" if planar[i] else "tab:blue")
        ax.scatter(*P[0].T, color="grey", s=15)
        ax.scatter(*P[-1].T, color="black", s=15)
        ts = "unsettled" if math.isnan(t_s) else f"t_s = {t_s:.1f} s"
        gain = f" k_c = {k_sa:.3g}" if which == "SA" else ""
        ax.set(title=f"({'ab'[k]}) {which}{gain}, {ts}", **XYZ)
    paths = [save(fig, out / "fig2_6_trajectories.png", layout=True)]
    shown = [k for k in ("same_effort", "same_settling", "same_effort_squared") if k in tests]
    fig, axes = plt.subplots(len(shown), 2, figsize=(11, 4 * len(shown)), squeeze=False)
    for r, test in enumerate(shown):
        t = tests[test]
        ekey = "E2_s" if test == "same_effort_squared" else "E_s"
        for ax, (key, lab) in zip(axes[r], (("t_s", "settling time t_s [s]"),
                                            (ekey, f"effort {ekey}"))):
            for data, name, style in ((t["SA"][key], "SA", dict(color="tab:blue")),
                                      (t["MA"][key], "MA", dict(color="tab:red")),
                                      (t["MA"].get(f"{key}_uav_all", []), "MA: UAVs",
                                       dict(color="gold", ls="--")),
                                      (t["MA"].get(f"{key}_ugv_all", []), "MA: UGVs",
                                       dict(color="purple", ls="--"))):
                ecdf_step(ax, *ecdf(data), label=name, **style)
            ax.set(xlabel=lab, ylabel="ECDF",
                   title=f"{test.replace('_', ' ')} (matched {t['matched']})")
            ax.grid(alpha=0.3)
            ax.legend(loc="lower right", fontsize=8)
    paths.append(save(fig, out / "fig2_7_ecdf.png", layout=True))
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i in range(int(cfg["figure_runs"])):
        for which, col in (("SA", "tab:blue"), ("MA", "tab:red")):
            ax.semilogy(runs[f"{which}_time_{i}"], np.degrees(runs[f"{which}_alpha_{i}"]),
                        color=col, lw=1, label=which if i == 0 else None)
    ax.axhline(cfg["threshold_deg"], color="k", ls=":", label="ᾱ")
    ax.set(xlabel="t [s]", ylabel="α(t) [deg]",
           title="mean bearing error (2.30), same-effort gains")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    paths.append(save(fig, out / "alpha_runs.png", layout=True))
    return paths
