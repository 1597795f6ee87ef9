"""Figures of the ``formation`` experiment: Fig. 2.6 (trajectories), Fig. 2.7 (ECDFs), α(t);
the caller chooses the matplotlib backend."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hmas.campaign import derive_seed
from hmas.campaign.store import to_jsonable
from hmas.control.formation.metrics import ecdf
from hmas.scenarios.formation.config import FormationConfig
from hmas.scenarios.formation.run import run_config, simulate_run, team_of
from hmas.scenarios.plots import XYZ, ecdf_step, pyplot, save
from hmas.sim.systems.formation_runs import trace

__all__ = ["figures"]


def figures(c: FormationConfig, results: dict, out: Path) -> list[Path]:
    """Write the three figures and ``traces.json`` (run 0 of each controller, at most 200
    samples, for ``hmas media``) into ``out``; returns the figure files."""
    seed, tests = results["seed"], results["tests"]
    plt, k_sa = pyplot(), tests["same_effort"]["SA"]["gain"]
    team = team_of(run_config(c, "SA", k_sa)["scenario"])
    gains = {"SA": k_sa, "MA": 1.0}
    sims = {w: simulate_run(run_config(c, w, g), derive_seed(seed, 0, 0), record=True)[0]
            for w, g in gains.items()}
    fig = plt.figure(figsize=(11, 5))
    traces: dict = {"edges": team.graph.edges.tolist(), "ugv_graph": c.ugv_graph,
                    "reference": team.desired.positions.tolist(), "kinds": list(team.kinds)}
    for k, (which, res) in enumerate(sims.items()):
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        P = res.positions
        for i in range(team.n):
            ax.plot(*P[:, i].T, lw=1, color="black" if team.planar[i] else "tab:blue")
        ax.scatter(*P[0].T, color="grey", s=15)
        ax.scatter(*P[-1].T, color="black", s=15)
        ts = "unsettled" if res.t_s is None else f"t_s = {res.t_s:.1f} s"
        gain = f" k_c = {k_sa:.3g}" if which == "SA" else ""
        ax.set(title=f"({'ab'[k]}) {which}{gain}, {ts}", **XYZ)
        traces[which] = trace(res, 200)
    (out / "traces.json").write_text(json.dumps(to_jsonable(traces)))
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
    for i in range(int(c.figure_runs)):
        for which, col in (("SA", "tab:blue"), ("MA", "tab:red")):
            res = sims[which] if i == 0 else simulate_run(run_config(c, which, gains[which]),
                                                          derive_seed(seed, i, 0))[0]
            ax.semilogy(res.time, np.degrees(res.alpha), color=col, lw=1,
                        label=which if i == 0 else None)
    ax.axhline(c.threshold_deg, color="k", ls=":", label="ᾱ")
    ax.set(xlabel="t [s]", ylabel="α(t) [deg]",
           title="mean bearing error (2.30), same-effort gains")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    paths.append(save(fig, out / "alpha_runs.png", layout=True))
    return paths
