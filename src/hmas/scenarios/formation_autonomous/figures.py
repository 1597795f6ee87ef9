"""Figure of ``formation_autonomous``: α(t) and the localization error of one paired run."""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmas.campaign import derive_seed

__all__ = ["figures"]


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
