"""Figures of the tilting experiment (Figs. 4.3-4.6, Table 4.4 per variant, §4.2.1), drawn
from stored results and traces only; the caller chooses the matplotlib backend."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from hmas.report.experiments.tilting.rows import THESIS_4_4, _tables
from hmas.report.plots import legend_once, pyplot, save

__all__ = ["figures"]


def _error_panel(ax, series) -> None:
    """Position-error traces ``(label, trace, style, colour, diverged)``; the y range covers
    the tracked runs, a diverged run is drawn until it stopped and marked × at the top."""
    top = max([max(tr["e_p_cm"]) for _, tr, _, _, d in series if not d and tr["e_p_cm"]]
              or [200.0]) * 1.15
    for label, tr, ls, col, div in series:
        t, e = np.asarray(tr["t"]), np.asarray(tr["e_p_cm"])
        ax.plot(t, np.minimum(e, top * 1.5), ls, color=col, lw=1.1, label=label)
        if div:
            ax.plot([t[-1]], [0.97 * top], "x", color=col, ms=7, mew=2, clip_on=False)
    ax.set_ylim(0.0, top)
    ax.grid(alpha=0.3)


def figures(results: dict, out: Path) -> list[Path]:
    """Write every figure of the stored ``results`` and ``out / "traces.json"`` under ``out``;
    returns their paths."""
    traces = json.loads((out / "traces.json").read_text())
    from hmas.control.tilting.trajectory import TRAJECTORIES, trajectory
    from hmas.models.tilting.params import get_params

    plt, figs, p = pyplot(), [], get_params(results["params"])
    tabs = dict(_tables(results))
    order = list(tabs)
    xy = trajectory(2).position(np.linspace(0, 4 * math.pi, 2000))
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(xy[:, 0], xy[:, 1], lw=1.2)
    ax.plot([0], [0], "ko", ms=4, label="start (rest)")
    ax.set(xlabel="x [m]", ylabel="y [m]", title="Fig. 4.3: reference path, a_x = 3 m, "
           "a_y = 1.5 m")
    ax.axis("equal")
    ax.legend(loc="upper right", fontsize=8)
    figs.append(save(fig, out / "fig4_3_reference.png", tight=True))

    def cell(table, col, key, v=order[0]):
        return tabs[v].get(table, {}).get(col, {}).get(key, {})

    panels = [t for t in range(1, 7) if any(f"table_4_4/{c}/{t}" in traces for c in ("NMPC", "FL"))]
    if panels:
        ncol = min(3, len(panels))
        nrow = math.ceil(len(panels) / ncol)
        fig, axs = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 2.6 * nrow), sharex=True,
                                squeeze=False)
        for ax, tid in zip(axs.flat, panels):
            series = []
            names = [("NMPC", order[0], "-", "C0"), ("FL", order[0], "--", "C3")]
            names += [("NMPC", v, ":", "C2") for v in order[1:]]
            names += [(c.split("/")[1], order[0], "-.", f"C{i + 4}") for i, c in
                      enumerate(sorted(k for k in traces if k.startswith("table_4_4/NMPC_N")
                                       and k.endswith(f"/{tid}")))]
            for col, v, ls, colour in names:
                key = f"table_4_4/{col}/{tid}"
                tr = traces.get(key if v == order[0] else f"variants/{v}/{key}")
                if tr:
                    lab = (f"NMPCe N={col[6:]}" if col.startswith("NMPC_N") else col) + f" [{v}]"
                    series.append((lab, tr, ls, colour,
                                   bool(cell("table_4_4", col, str(tid), v).get("diverged"))))
            _error_panel(ax, series)
            ax.set_title(f"trajectory {tid} (a_x = {TRAJECTORIES[tid][0]:g} m, a_y = "
                         f"{TRAJECTORIES[tid][1]:g} m)", fontsize=9)
        for ax in axs.flat[len(panels):]:
            ax.set_visible(False)
        for ax in axs[-1]:
            ax.set_xlabel("t [s]")
        for ax in axs[:, 0]:
            ax.set_ylabel("‖e_p‖ [cm]")
        leg = legend_once(axs.flat[:len(panels)])
        fig.legend(list(leg.values()), list(leg), loc="lower center", ncol=5, fontsize=8,
                   bbox_to_anchor=(0.5, -0.02))
        fig.suptitle("Fig. 4.4: position error (× = diverged, run stopped; axis clipped at the "
                     "tracked runs' peak)", fontsize=10)
        fig.tight_layout(rect=(0, 0.05, 1, 0.97 if nrow > 1 else 0.93))
        figs.append(save(fig, out / "fig4_4_position_error.png", tight=True))
    key = next((t for t in (4, 3, 2, 1) if f"table_4_4/NMPC/{t}" in traces), None)
    if key is not None:
        tr = traces[f"table_4_4/NMPC/{key}"]
        fig, axs = plt.subplots(2, 1, figsize=(6.5, 5), sharex=True)
        a, w = np.asarray(tr["alpha"]), np.abs(np.asarray(tr["w_rpm"]))
        for i in range(4):
            axs[0].plot(tr["t"], a[:, i], lw=0.8, label=f"α{i + 1}")
            axs[1].plot(tr["t"], w[:, i], lw=0.8, label=f"|w{i + 1}|")
        for y in (-p.alpha_max, p.alpha_max):
            axs[0].axhline(y, color="k", ls=":", lw=0.8)
        for y in (p.w_max, p.w_min):
            axs[1].axhline(y * 60 / (2 * math.pi), color="k", ls=":", lw=0.8)
        axs[0].set(ylabel="tilt α [rad]", title=f"Fig. 4.5: NMPC on trajectory {key}, limits "
                   "dotted")
        axs[1].set(ylabel="|w| [rpm]", xlabel="t [s]")
        axs[0].legend(fontsize=7, ncol=4)
        figs.append(save(fig, out / "fig4_5_tilt_spin.png", tight=True))
    t45 = results.get("table_4_5", {})
    pars = [q for q in ("k_m", "m_b") if any(k.startswith(q) for c in t45.values() for k in c)]
    if pars:
        fig, axs = plt.subplots(len(pars), 2, figsize=(11, 2.9 * len(pars)), sharex=True,
                                squeeze=False)
        pcts = sorted({float(k.split("+")[1]) for c in t45.values() for k in c})
        for r, par in enumerate(pars):
            for c, ctrl in enumerate(("NMPC", "FL")):
                series = [(f"{par} +{pct:g} %", traces[f"table_4_5/{ctrl}/{par}+{pct:g}"], "-",
                           plt.get_cmap("viridis")(0.85 * i / max(1, len(pcts) - 1)),
                           bool(cell("table_4_5", ctrl, f"{par}+{pct:g}").get("diverged")))
                          for i, pct in enumerate(pcts)
                          if f"table_4_5/{ctrl}/{par}+{pct:g}" in traces]
                _error_panel(axs[r, c], series)
                div = [s[0].split(" ")[1] for s in series if s[4]]
                axs[r, c].set_title(f"{ctrl}, plant {par} mismatch; diverged: "
                                    f"{', '.join(div) + ' %' if div else 'none'}", fontsize=9)
                if c == 1:
                    axs[r, c].legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
            axs[r, 0].set_ylabel("‖e_p‖ [cm]")
        for ax in axs[-1]:
            ax.set_xlabel("t [s]")
        fig.suptitle(f"Fig. 4.6: trajectory 2 with plant parameter mismatch [{order[0]}] "
                     "(× = diverged)", fontsize=10)
        fig.tight_layout(rect=(0, 0, 1, 0.95))
        figs.append(save(fig, out / "fig4_6_mismatch.png", tight=True))
    figs += _variant_figure(list(tabs.items()), out, plt)
    al = results.get("allocation")
    if al:
        rows = [al["tilting_quad"]] + list(al["hexarotor"].values())
        names = ["tilting quad"] + [f"hex γ={g}°" for g in al["hexarotor"]]
        fig, axs = plt.subplots(1, 3, figsize=(11, 3.2))
        xs = np.arange(len(names))

        def vals(k):
            return [np.nan if r.get(k) is None else r[k] for r in rows]

        axs[0].bar(xs, vals("max_lateral_accel"), color="C0")
        axs[0].set_title("max lateral accel, level [m/s²]\n(agility)", fontsize=9)
        axs[1].bar(xs - 0.2, vals("hover_thrust_ratio"), 0.4, label="level hover")
        axs[1].bar(xs + 0.2, vals("tilted_hover_thrust_ratio"), 0.4,
                   label=f"hover rolled {al['phi_deg']:.0f}°")
        axs[1].axhline(1.0, color="k", lw=0.6)
        axs[1].set_title("total thrust / weight (1 = no waste)\nmissing bar = infeasible",
                         fontsize=9)
        axs[1].legend(fontsize=7)
        axs[2].bar(xs, vals("sigma_min"), color="C2")
        axs[2].set_title("σ_min(F w_max²) at fixed tilt\n(0 = under-actuated)", fontsize=9)
        for a_ in axs:
            a_.set_xticks(xs)
            a_.set_xticklabels(names, rotation=45, ha="right", fontsize=7)
        fig.suptitle("§4.2.1: tilting quadrotor (optimal tilts, (4.26)) vs fixed-tilt "
                     "hexarotors", fontsize=10, y=1.1)
        figs.append(save(fig, out / "allocation_comparison.png", tight=True))
    return figs


def _variant_figure(tabs: list, out: Path, plt) -> list[Path]:
    """Table 4.4 (black bars) vs each variant ``(name, table)`` of ``tabs`` (markers), log
    axes; '-' = not tracked."""
    cats = [c for c in [("NMPC", t) for t in range(1, 6)] + [("FL", 1), ("FL", 2)]
            if any(str(c[1]) in tab["table_4_4"].get(c[0], {}) for _, tab in tabs)]
    if not cats:
        return []
    fig, axs = plt.subplots(1, 2, figsize=(11, 3.4))
    xs = np.arange(len(cats))
    for j, (q, unit, k) in enumerate((("ê_p", "cm", "e_p_cm"), ("ê_θ", "mrad", "e_theta_mrad"))):
        ax = axs[j]
        th = [float(THESIS_4_4[c][t][j]) if THESIS_4_4[c][t] else np.nan for c, t in cats]
        ax.hlines(th, xs - 0.35, xs + 0.35, color="k", lw=2.5, label="thesis (Table 4.4)")
        for i, (v, tab) in enumerate(tabs):
            dx = (i - (len(tabs) - 1) / 2) * 0.2
            for x_, (c, t) in zip(xs, cats):
                ce = tab["table_4_4"].get(c, {}).get(str(t))
                if ce is not None and ce.get(k) is None:
                    ax.annotate("-", (x_ + dx, 0.02), xycoords=("data", "axes fraction"),
                                ha="center", color=f"C{i}", fontsize=12, weight="bold")
                elif ce is not None:
                    ax.plot(x_ + dx, ce[k], "osD^"[i % 4], color=f"C{i}", ms=7,
                            label=f"ours [{v}]")
        ax.set_yscale("log")
        ax.set_xticks(xs)
        ax.set_xticklabels([f"{c}\ntraj {t}" for c, t in cats], fontsize=8)
        ax.set(ylabel=f"{q} [{unit}]", xlim=(-0.6, len(cats) - 0.4))
        ax.grid(axis="y", alpha=0.3, which="both")
    keep = legend_once([axs[0]])
    axs[0].legend(keep.values(), keep.keys(), fontsize=7, loc="upper left")
    fig.suptitle("Table 4.4 (black) vs this run per accurate-model variant; '-' = not tracked",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    return [save(fig, out / "table_4_4_variants.png", tight=True)]
