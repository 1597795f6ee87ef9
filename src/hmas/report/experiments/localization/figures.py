"""Figures of the ``localization`` experiment (Fig. 3.2-3.5 of the thesis), drawn from the
stored ``results.json`` and ``traces.json``; the caller chooses the matplotlib backend."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from hmas.estimation.localization import covariance_ellipsoid
from hmas.report.plots import XYZ, pyplot, save
from hmas.scenarios.localization.config import SCENARIOS, TARGET

__all__ = ["figures"]


def figures(results: dict, out: Path) -> list[Path]:
    """Fig. 3.2-3.5 as PNG files in the folder ``out`` from the stored results (``scenarios``;
    ``active_sensing.series`` and the last estimate of ``traces.json`` for Fig. 3.4, 3.5,
    skipped without an active-sensing run); the written files."""
    plt, pt, scen = pyplot(), np.asarray(TARGET), results["scenarios"]
    fig = plt.figure(figsize=(15, 5))  # Fig. 3.2: 3σ ellipsoids (3.19) at p_t and (3.27)
    for k, name in enumerate(SCENARIOS):
        r = scen[name]
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        Ct, Ce = np.asarray(r["theoretical_cov"]), np.asarray(r["empirical_cov"])
        half = 3.2 * float(np.sqrt(max(np.linalg.eigvalsh(Ct)[-1], np.linalg.eigvalsh(Ce)[-1])))
        ax.plot_wireframe(*covariance_ellipsoid(Ct, pt, 3.0), color="goldenrod", lw=0.5,
                          label="theoretical (3.19) at p_t")
        ax.plot_wireframe(*covariance_ellipsoid(Ce, np.asarray(r["empirical_mean"]), 3.0),
                          color="tab:blue", lw=0.5, label="empirical (3.27)")
        for p in np.asarray(r["seekers"]):
            b = (pt - p) / np.linalg.norm(pt - p)
            ax.plot(*np.stack([pt - 2 * half * b, pt + 0.3 * half * b]).T, "k-", lw=1)
        ax.set(xlim=(-half, half), ylim=(-half, half), zlim=(-half, half), **XYZ)
        ax.set_title(f"{name}: θ_M={r['theta_M']:.2f} rad, J={r['J']:.3g}, c={r['cond']:.3g}",
                     fontsize=9)
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("Fig. 3.2: 3σ covariance ellipsoids, bearings in black (towards p_t)")
    files = [save(fig, out / "fig3_2_ellipsoids.png", dpi=90)]
    fig, ax = plt.subplots(figsize=(6, 4))  # Fig. 3.3
    for k, name in enumerate(SCENARIOS):
        h = np.asarray(scen[name]["iterations_histogram"])
        ax.bar(np.arange(h.size) + (k - 1) * 0.27, h, width=0.27, label=name)
    ax.set(xlabel="iterations of Algorithm 1 (last update below ε included)", ylabel="trials",
           title="Fig. 3.3: iterations of Algorithm 1")
    ax.legend()
    files.append(save(fig, out / "fig3_3_iterations.png", dpi=90))
    if not results.get("active_sensing"):
        return files
    act = {k: np.asarray(v, dtype=float) for k, v in results["active_sensing"]["series"].items()}
    estimate = np.asarray(json.loads((out / "traces.json").read_text())["estimates"][-1])
    fig, axes = plt.subplots(2, 1, figsize=(7, 6), sharex=True)  # Fig. 3.4
    for a, key, label in zip(axes, ("J", "cond"), ("J = det Σ⁻¹", "c_Σ")):
        a.plot(act["t"], act[f"{key}_estimate"], lw=0.8, alpha=0.7,
               label="at the estimate (controller)")
        a.plot(act["t"], act[f"{key}_true"], lw=1.5, label="at the true target")
        a.set(ylabel=label, yscale="log" if key == "cond" else "linear")
        a.legend()
    axes[1].set_xlabel("t [s]")
    fig.suptitle("Fig. 3.4: estimation reward and condition number")
    files.append(save(fig, out / "fig3_4_reward.png", dpi=90))
    fig = plt.figure(figsize=(11, 5))  # Fig. 3.5
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    a2 = fig.add_subplot(1, 2, 2)
    for i in range(act["seekers"].shape[1]):
        tr = act["seekers"][:, i]
        ax.plot(*tr.T, lw=1.5, label=f"seeker {i}")
        ax.scatter(*tr[0], marker="o", s=15)
        ax.scatter(*tr[-1], marker="^", s=25)
        ax.plot(*np.stack([tr[-1], estimate]).T, "k--", lw=0.6)
        a2.plot(act["t"], act["distance_to_estimate"][:, i], lw=0.8, label=f"{i}: to estimate")
        a2.plot(act["t"], act["distance_to_target"][:, i], "--", lw=1.2, label=f"{i}: to target")
    ax.scatter(*pt, color="r", marker="*", s=60, label="target")
    ax.set(**XYZ)
    ax.set_title("Fig. 3.5: seeker trajectories (final bearings dashed)", fontsize=9)
    a2.set(xlabel="t [s]", ylabel="distance [m]")
    for a in (ax, a2):
        a.legend(fontsize=7)
    files.append(save(fig, out / "fig3_5_trajectories.png", dpi=90, layout=True))
    return files
