"""Figures of the ``localization_moving`` experiment, from its stored ``results.json`` (pyplot
imported inside :func:`figures`; the backend is the caller's)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmas.report.plots import pyplot, save
from hmas.scenarios.localization_moving.config import CASES

__all__ = ["figures"]


def _label(motion: str, active: bool) -> str:
    return f"{motion.replace('_', ' ')}, {'active sensing' if active else 'follow only'}"


def figures(results: dict, out: Path) -> list[Path]:
    """RMSE over time and run-averaged NEES with its band, from the stored ``results``; PNG
    files written in ``out`` (none when ``results`` has no cases)."""
    if not results["cases"]:
        return []
    plt = pyplot()
    s = results["series"]
    t = np.asarray(s["t"])
    fig, ax = plt.subplots(figsize=(7, 4))
    for motion, active in CASES:
        ax.plot(t, s[f"{motion}/{int(active)}"]["rmse_m"], "-" if active else "--",
                label=_label(motion, active))
    ax.set(xlabel="t [s]", ylabel="RMSE of the position [m]", yscale="log",
           title=f"bearing-only EKF tracking, {results['cases'][0]['runs']} runs")
    ax.legend(fontsize=8)
    files = [save(fig, out / "moving_rmse.png", dpi=90)]
    fig, axes = plt.subplots(1, 2, figsize=(11, 4), sharey=True)
    lo, hi = results["cases"][0]["nees_band"]
    for ax, motion in zip(axes, ("constant_velocity", "maneuvering")):
        for active in (False, True):
            ax.plot(t, s[f"{motion}/{int(active)}"]["nees_mean"], "-" if active else "--",
                    label=_label(motion, active))
        ax.axhspan(lo, hi, color="g", alpha=0.15,
                   label=f"{100 * (1 - results['alpha']):.0f} % band of the run average")
        ax.axhline(6, color="k", lw=0.5)
        ax.set(xlabel="t [s]", yscale="log", title=motion.replace("_", " "))
        ax.legend(fontsize=7)
    axes[0].set_ylabel("NEES (6 dof), average over runs")
    return files + [save(fig, out / "moving_nees.png", dpi=90)]
