"""Figures of the ``landing`` experiment from stored results (cf. Figs. 5.3-5.9); the caller
chooses the matplotlib backend."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmas.report.plots import XYZ, pyplot, save, vlines
from hmas.scenarios.landing.config import MISSIONS

__all__ = ["figures"]

# fixed margins (figure fractions) fitted once to these figures' labels, legends and titles:
# a figure saved with them is drawn once, where a layout engine or the ``bbox_inches="tight"``
# crop first runs a measuring pass over every artist (matplotlib's ``print_figure``)
_TRACE = {"left": 0.1, "right": 0.98, "bottom": 0.09, "top": 0.94, "hspace": 0.12}
_DECODER = {"left": 0.07, "right": 0.98, "bottom": 0.04, "top": 0.92, "wspace": 0.3,
            "hspace": 0.3}


def _mission_figures(kind: str, r: dict, out: Path, plt) -> list[Path]:
    tr, times = r["trace"], [r.get(k) for k in ("t_track", "t_land_cmd", "t_landed")]
    t, P, PT, W = (np.asarray(tr[k]) for k in ("t", "p", "p_t", "w_d"))
    fig = plt.figure(figsize=(6, 5))  # Fig. 5.4: trajectories
    ax = fig.add_subplot(projection="3d")
    fig.subplots_adjust(left=0.0, right=0.94, bottom=0.03, top=0.92)
    ax.plot(*PT.T, "C1", label="target $p_t$")
    ax.plot(*P.T, "C0", label="UAV $p$")
    for i in (0, *(min(int(np.searchsorted(t, r[k])), len(t) - 1)
                   for k in ("t_track", "t_land_cmd") if r.get(k) is not None)):
        ax.scatter(*P[i], c="k", s=60 if i == 0 else 15)
    ax.scatter(*P[-1], marker="*", c="C0", s=80)
    ax.scatter(*PT[-1], marker="*", c="C1", s=80)
    ax.set(**XYZ, title=f"{kind}: trajectories (cf. Fig. 5.4)")
    ax.legend()
    figs = [save(fig, out / f"fig5_4_{kind}.png")]
    # Fig. 5.5: positions
    fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True, gridspec_kw=_TRACE)
    for i, c in enumerate("rgb"):
        axs[0].plot(t, P[:, i], c, label=f"$p_{'xyz'[i]}$")
        axs[0].plot(t, PT[:, i], c + "--", lw=0.8)
        axs[1].plot(t, P[:, i] - PT[:, i], c, label=f"$p_{{r,{'xyz'[i]}}}$")
    vlines(axs, times, color="k", lw=0.6, ls=":")
    axs[0].set(ylabel="absolute [m] (dashed: target)", title=f"{kind}: positions (cf. Fig. "
               "5.5 / 5.8)")
    axs[1].set(ylabel="relative $p - p_t$ [m]", xlabel="t [s]")
    for a in axs:
        a.legend(loc="upper left", ncol=3)
    figs.append(save(fig, out / f"fig5_5_{kind}.png"))
    # Fig. 5.6: NMPC outputs
    fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True, gridspec_kw=_TRACE)
    axs[0].plot(t, tr["f_z"], "k")
    if r.get("hover_thrust_n"):
        axs[0].axhline(r["hover_thrust_n"], color="k", ls="--", lw=0.8)
    for i, c in enumerate("rgb"):
        axs[1].plot(t, W[:, i], c, lw=0.8, label=f"$\\omega_{{d,{'xyz'[i]}}}$")
    vlines(axs, times, color="k", lw=0.6, ls=":")
    axs[0].set(ylabel="$f_z$ [N]", title=f"{kind}: NMPC outputs (cf. Fig. 5.6 / 5.9)")
    axs[1].set(ylabel="body-rate set-points [rad/s]", xlabel="t [s]")
    axs[1].legend(ncol=3)
    figs.append(save(fig, out / f"fig5_6_{kind}.png"))
    return figs


def figures(results: dict, out: Path) -> list[Path]:
    """Figs. 5.4-5.6 of every mission with a trace and Fig. 5.3 of the decoder study, written
    under ``out`` from the stored ``results``; returns their paths."""
    plt, figs = pyplot(), []
    for kind in MISSIONS:
        if (results.get(kind) or {}).get("trace"):
            figs += _mission_figures(kind, results[kind], out, plt)
    ds = results.get("decoder_study") or []
    if ds:
        fig, axs = plt.subplots(3, 3, figsize=(10, 9), gridspec_kw=_DECODER)
        for a, case in zip(axs.flat, ds):
            pts = np.asarray(case["points"])
            a.scatter(pts[:, 0], pts[:, 1], s=2, alpha=0.5)
            a.plot(0, 0, "r+")
            a.set_title(f"p_x = {case['p_x']:.1f} m, K²={case['normality_k2']:.0f}", fontsize=9)
            a.set_aspect("equal", adjustable="datalim")
        fig.suptitle("Decoded target position $p'_t$ (cf. Fig. 5.3), σ_b = 5°")
        figs.append(save(fig, out / "fig5_3_decoder.png"))
    return figs
