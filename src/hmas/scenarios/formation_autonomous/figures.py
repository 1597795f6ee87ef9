"""Figure of ``formation_autonomous``: α(t) and the localization error of one paired run."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmas.campaign import derive_seed

__all__ = ["figures", "scale_figure"]


def figures(out: Path, scenario: dict, sigma_deg: float, seed: int) -> list[str]:
    """Write ``alpha.png`` (run 0 of both modes at noise ``sigma_deg``) into ``out``."""
    import matplotlib.pyplot as plt

    from hmas.scenarios.formation_autonomous.run import simulate_one

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(9, 3.4))
    s0 = derive_seed(seed, 0, 0)
    for mode in ("true", "estimated"):
        res, loc = simulate_one({"mode": mode, "sigma_deg": sigma_deg, "scenario": scenario},
                                s0)
        t = np.arange(len(res.alpha)) * scenario["dt"]
        ax.semilogy(t, np.degrees(np.maximum(res.alpha, 1e-12)), label=f"SA, {mode} distances")
        if loc is not None:
            ax2.semilogy(np.arange(len(loc.errors)) * scenario["dt"], loc.errors)
    ax.axhline(scenario["threshold_deg"], color="k", lw=0.6, ls="--")
    ax.set(xlabel="t [s]", ylabel="α [deg]", title=f"σ = {sigma_deg:g}°")
    ax.legend()
    ax2.set(xlabel="t [s]", ylabel="max ‖p̂ - p‖ [m]", title="self-localization error")
    fig.tight_layout()
    fig.savefig(out / "alpha.png", dpi=110)
    plt.close(fig)
    return ["alpha.png"]


def scale_figure(out: Path, study: dict, sigma_deg: float) -> list[str]:
    """Write ``scale.png``: final scale error and settling time of every run of the
    team-size study (bearing-only SA vs SA with a few distances), from stored metrics."""
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(9, 3.4))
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
    fig.tight_layout()
    fig.savefig(out / "scale.png", dpi=110)
    plt.close(fig)
    return ["scale.png"]
