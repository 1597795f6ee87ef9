"""Figures of the ``formation`` experiment: Fig. 2.6 (trajectories), Fig. 2.7 (ECDFs), α(t).

``matplotlib.pyplot`` is imported inside the functions; the backend is the caller's choice.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hmas.campaign import derive_seed
from hmas.control.formation.metrics import ecdf
from hmas.scenarios.formation.config import FormationConfig
from hmas.scenarios.formation.run import run_config, simulate_run, team_of

__all__ = ["figures", "jsonable"]


def jsonable(x):
    """``x`` with numpy scalars/arrays as plain JSON values (non-finite floats as None)."""
    if isinstance(x, dict):
        return {str(k): jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return jsonable(x.tolist())
    return x


def _trajectories(out: Path, c: FormationConfig, seed: int, k_sa: float) -> dict:
    import matplotlib.pyplot as plt

    fig = plt.figure(figsize=(11, 5))
    sims = {}
    for k, (which, gain) in enumerate((("SA", k_sa), ("MA", 1.0))):
        res, _ = simulate_run(run_config(c, which, gain), derive_seed(seed, 0, 0), record=True)
        sims[which] = res
        team = team_of(run_config(c, which, gain)["scenario"])
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        P = res.positions
        for i in range(P.shape[1]):
            ax.plot(P[:, i, 0], P[:, i, 1], P[:, i, 2], lw=1,
                    color="black" if team.planar[i] else "tab:blue")
        ax.scatter(*P[0].T, color="grey", s=15)
        ax.scatter(*P[-1].T, color="black", s=15)
        ts = "unsettled" if res.t_s is None else f"t_s = {res.t_s:.1f} s"
        ax.set_title(f"({'ab'[k]}) {which}" + (f" k_c = {gain:.3g}" if which == "SA" else "")
                     + f", {ts}")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
    fig.tight_layout()
    fig.savefig(out / "fig2_6_trajectories.png", dpi=110)
    plt.close(fig)
    # at most 200 evenly spread samples (first and last kept), for animations / logs
    traces: dict = {}
    for which, res in sims.items():
        T = len(res.time)
        sl = np.unique(np.round(np.linspace(0, T - 1, min(T, 200))).astype(int))
        traces[which] = {"t": res.time[sl].tolist(), "positions": res.positions[sl].tolist(),
                         "quaternions": res.quaternions[sl].tolist(),
                         "alpha_deg": np.degrees(res.alpha[sl]).tolist(), "t_s": res.t_s}
    team = team_of(run_config(c, "SA", 1.0)["scenario"])
    traces.update(edges=team.graph.edges.tolist(), ugv_graph=c.ugv_graph,
                  reference=team.desired.positions.tolist(), kinds=list(team.kinds))
    (out / "traces.json").write_text(json.dumps(jsonable(traces)))
    return sims


def _ecdfs(out: Path, tests: dict) -> None:
    import matplotlib.pyplot as plt

    shown = [k for k in ("same_effort", "same_settling", "same_effort_squared") if k in tests]
    fig, axes = plt.subplots(len(shown), 2, figsize=(11, 4 * len(shown)), squeeze=False)
    for r, test in enumerate(shown):
        t = tests[test]
        ekey = "E2_s" if test == "same_effort_squared" else "E_s"
        elab = "quadratic effort E2_s = ∫‖δ‖²dt" if ekey == "E2_s" else "energy E_s"
        for col, (key, lab) in enumerate((("t_s", "settling time t_s [s]"), (ekey, elab))):
            ax = axes[r, col]
            for data, name, style in (
                    (t["SA"][key], "SA", dict(color="tab:blue")),
                    (t["MA"][key], "MA", dict(color="tab:red")),
                    (t["MA"].get(f"{key}_uav_all", []), "MA: UAVs", dict(color="gold", ls="--")),
                    (t["MA"].get(f"{key}_ugv_all", []), "MA: UGVs",
                     dict(color="purple", ls="--"))):
                x, F = ecdf(data)
                if len(x):
                    ax.step(np.r_[0.0, x], np.r_[0.0, F], where="post", label=name, **style)
            ax.set_xlabel(lab)
            ax.set_ylabel("ECDF")
            ax.set_title(f"{test.replace('_', ' ')} (matched {t['matched']})")
            ax.grid(alpha=0.3)
            ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    fig.savefig(out / "fig2_7_ecdf.png", dpi=110)
    plt.close(fig)


def _alpha_runs(out: Path, c: FormationConfig, seed: int, k_sa: float, sims: dict) -> None:
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i in range(int(c.figure_runs)):
        for which, gain, col in (("SA", k_sa, "tab:blue"), ("MA", 1.0, "tab:red")):
            res = sims[which] if i == 0 else simulate_run(run_config(c, which, gain),
                                                          derive_seed(seed, i, 0))[0]
            ax.semilogy(res.time, np.degrees(res.alpha), color=col, lw=1,
                        label=which if i == 0 else None)
    ax.axhline(c.threshold_deg, color="k", ls=":", label="ᾱ")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("α(t) [deg]")
    ax.set_title("mean bearing error (2.30), same-effort gains")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    fig.savefig(out / "alpha_runs.png", dpi=110)
    plt.close(fig)


def figures(out: Path, c: FormationConfig, seed: int, tests: dict) -> list[str]:
    """Write the three figures (and ``traces.json``) into ``out``; their file names."""
    k_sa = tests["same_effort"]["SA"]["gain"]
    sims = _trajectories(out, c, seed, k_sa)
    _ecdfs(out, tests)
    _alpha_runs(out, c, seed, k_sa, sims)
    return ["fig2_6_trajectories.png", "fig2_7_ecdf.png", "alpha_runs.png"]
