"""Figures of the ``localization_distributed`` experiment, from its stored ``results.json``.

``matplotlib.pyplot`` is imported inside :func:`figures` only; the backend is the caller's.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmas.report.plots import XYZ, pyplot, save

__all__ = ["figures"]

_MARK = {"complete": "o", "path": "s", "ring": "^", "knn": "v", "random_geometric": "D"}


def figures(results: dict, out: Path) -> list[Path]:
    """Error vs algebraic connectivity and vs consensus rounds, J(t)/c_Σ(t) centralized vs
    distributed, final geometry, from the stored ``results``; PNG files written in ``out``."""
    plt, files = pyplot(), []
    fig, ax = plt.subplots(figsize=(7, 4.5))
    floor = 1e-16
    for c in results["cases"]:
        if c["max_abs_diff_to_centralized_m"] is None:
            continue
        ax.scatter(max(c["algebraic_connectivity"], 1e-3),
                   max(c["max_abs_diff_to_centralized_m"], floor),
                   marker=_MARK.get(c["graph"], "x"), s=40,
                   alpha=0.45 if c.get("partial_sensing") else 1.0,
                   label=f"{c['graph']}, n={c['n_seekers']}" + (
                       f" ({c['team']})" if c["team"] != "shell" else "") + (
                       ", partial sensing" if c.get("partial_sensing") else ""))
    ax.set(xscale="log", yscale="log", xlabel="algebraic connectivity λ₂ of the graph",
           ylabel="max |p̂_i - p̂_centralized| [m]",
           title=f"distributed IWLS, {results['config']['rounds']} consensus rounds per sum")
    ax.legend(fontsize=6, ncol=2)
    files.append(save(fig, out / "distributed_error_vs_connectivity.png", dpi=90))
    st = results.get("rounds_study")
    if st:
        fig, ax = plt.subplots(figsize=(7, 4.5))
        for kind, col in (("ring", "tab:blue"), ("knn", "tab:orange")):
            k = st[kind]
            y = [np.nan if v is None else max(v, floor) for v in k["max_abs_diff_m"]]
            ax.plot(st["rounds"], y, "o-", color=col,
                    label=f"{kind}: max |p̂_i - p̂_c| (λ₂ = {k['algebraic_connectivity']:.3g})")
            ax.plot(st["rounds"], np.maximum(k["bound"], floor), ":", color=col,
                    label=f"{kind}: consensus bound ρ^r (ρ = {k['mixing_rate']:.4g})")
        ax.set(xscale="log", yscale="log", xlabel="consensus rounds per sum r",
               ylabel="[m] / relative", title=f"tolerance against rounds, "
                                               f"n = {st['n_seekers']}")
        ax.legend(fontsize=7)
        files.append(save(fig, out / "distributed_error_vs_rounds.png", dpi=90))
    a = results["active_sensing"]
    s = a["series"]
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    for axx, key, lab in zip(axes, ("J", "cond"), ("J = det Σ⁻¹ at p_t", "c_Σ at p_t")):
        axx.plot(s["t"], s[f"{key}_centralized"], lw=2, label="centralized (§3.4)")
        axx.plot(s["t"], s[f"{key}_distributed"], "--", lw=1.5,
                 label=f"distributed ({a['graph']} graph)")
        axx.set(ylabel=lab, yscale="log" if key == "cond" else "linear")
        axx.legend()
    axes[1].set_xlabel("t [s]")
    fig.suptitle(f"active sensing, {a['n_seekers']} seekers")
    files.append(save(fig, out / "distributed_active_J_cond.png", dpi=90))
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(1, 1, 1, projection="3d")
    for key, style in (("seekers_centralized", "-"), ("seekers_distributed", ":")):
        S = np.asarray(s[key])
        for i in range(S.shape[1]):
            ax.plot(*S[:, i].T, style, lw=1.2)
            ax.scatter(*S[-1, i], marker="^", s=20)
    ax.scatter(0, 0, 0, color="r", marker="*", s=60)
    ax.set(**XYZ)
    ax.set_title("final geometry: centralized (solid), distributed (dotted)", fontsize=9)
    files.append(save(fig, out / "distributed_active_geometry.png", dpi=90))
    return files
