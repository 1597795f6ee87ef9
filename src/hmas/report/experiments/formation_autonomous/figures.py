"""Figures of ``formation_autonomous`` from its stored files: α(t) and the localization error
of one paired run (``traces.json``), the team-size study (``results.json``)."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hmas.report.plots import pyplot, save

__all__ = ["alpha_figure", "figures", "scale_figure"]


def figures(results: dict, out: Path) -> list[Path]:
    """Write ``alpha.png`` (:func:`alpha_figure`, from ``out / "traces.json"``) and
    ``scale.png`` (:func:`scale_figure`, from the stored ``results``) into ``out``."""
    traces = json.loads((out / "traces.json").read_text())
    c = results["config"]
    return (alpha_figure(out, traces, c["dt"], c["threshold_deg"])
            + scale_figure(out, results["scale_study"], float(c["scale_sigma_deg"])))


def alpha_figure(out: Path, traces: dict, dt: float, threshold_deg: float) -> list[Path]:
    """Write ``alpha.png``: α(t) of the stored run 0 of both modes and the self-localization
    error of the ``estimated`` one (``traces``: the experiment's ``traces.json``; ``dt`` [s],
    ``threshold_deg`` [deg] of the configuration)."""
    fig, (ax, ax2) = pyplot().subplots(1, 2, figsize=(9, 3.4))
    for mode in ("true", "estimated"):
        alpha, err = np.asarray(traces[mode]["alpha"]), traces[mode]["loc_error_m"]
        t = np.arange(len(alpha)) * dt
        ax.semilogy(t, np.degrees(np.maximum(alpha, 1e-12)), label=f"SA, {mode} distances")
        if err is not None:
            ax2.semilogy(np.arange(len(err)) * dt, err)
    ax.axhline(threshold_deg, color="k", lw=0.6, ls="--")
    ax.set(xlabel="t [s]", ylabel="α [deg]", title=f"σ = {traces['sigma_deg']:g}°")
    ax.legend()
    ax2.set(xlabel="t [s]", ylabel="max ‖p̂ - p‖ [m]", title="self-localization error")
    return [save(fig, out / "alpha.png", dpi=110, layout=True)]


def scale_figure(out: Path, study: dict, sigma_deg: float) -> list[Path]:
    """Write ``scale.png``: final scale error and settling time of every run of the
    team-size study (bearing-only SA vs SA with a few distances), from stored metrics."""
    fig, axes = pyplot().subplots(1, 2, figsize=(9, 3.4))
    labels = {"true": "bearing-only SA", "bearing_distance": "bearing + 3 distances"}
    for ax, key, ylab in ((axes[0], "scale_error", "median |d/d* - 1| at the end"),
                          (axes[1], "t_s", "settling time [s]")):
        ticks = []
        for k, (n, by_mode) in enumerate(study.items()):
            for j, (mode, lab) in enumerate(labels.items()):
                v = np.array([np.nan if r is None or r.get(key) is None else r[key]
                              for r in by_mode.get(mode, [])], dtype=float)
                x = 3 * k + j
                ax.plot(np.full(v.size, x), v, "o", ms=3, alpha=0.6, color=f"C{j}",
                        label=lab if k == 0 else None)
                if np.isfinite(v).any():
                    ax.plot([x - 0.3, x + 0.3], [np.nanmedian(v)] * 2, color="k", lw=1.2)
            ticks.append((3 * k + 0.5, f"{n} agents"))
        ax.set_xticks([t for t, _ in ticks], [lab for _, lab in ticks])
        ax.set(ylabel=ylab, title=f"σ = {sigma_deg:g}°, perturbed starts")
    axes[0].set_yscale("log")
    axes[0].legend(fontsize=8)
    return [save(fig, out / "scale.png", dpi=110, layout=True)]
