"""Figures of the ``landing_outdoor`` study, from its stored ``results.json`` (pyplot imported
inside :func:`figures`; the backend is the caller's)."""

from __future__ import annotations

from collections import defaultdict
from pathlib import Path

import numpy as np

from hmas.report.plots import pyplot, save

__all__ = ["figures", "heatmap_grid", "outcome_groups", "OUTCOME_BARS"]

OUTCOME_BARS = ("success", "landed, not a success", "aborted", "crashed", "timeout", "untyped")
"""Stacked parts of the outcome bars (a success is a ``landed`` outcome within 0.25 m at
``|v_z| <= 0.5`` m/s)."""


def _path_label(cell: dict) -> str:
    name = "line" if cell["path"] == "straight" else cell["path"]
    return f"{name} {cell['platform_speed_mps']:g}"


def heatmap_grid(cells: list) -> dict:
    """``(plant, vehicle) -> (winds, path labels, success (W, P), texts (W, P))`` of the
    fault-free, non-reference cells (NaN where a cell is missing)."""
    out = {}
    groups = defaultdict(list)
    for c in cells:
        if c["fault"] == "none" and not c["reference"]:
            groups[(c["plant"], c["vehicle"])].append(c)
    for key, cs in groups.items():
        winds = sorted({c["wind_mps"] for c in cs})
        paths = sorted({(c["path"] != "straight", c["platform_speed_mps"], _path_label(c))
                        for c in cs})
        labels = [p[2] for p in paths]
        S = np.full((len(winds), len(labels)), np.nan)
        T = [["" for _ in labels] for _ in winds]
        for c in cs:
            i, j = winds.index(c["wind_mps"]), labels.index(_path_label(c))
            if c["success_rate"] is not None:
                S[i, j] = c["success_rate"]
            T[i][j] = f"{c['successes']}/{c['runs']}"
        out[key] = (winds, labels, S, T)
    return out


def outcome_groups(cells: list) -> tuple[list, np.ndarray]:
    """Bar labels and counts ``(G, len(OUTCOME_BARS))``: the reference, the fault-free cells
    pooled per plant and vehicle, then each fault pooled over plants and vehicles."""
    groups: dict[str, np.ndarray] = {}

    def add(label: str, c: dict) -> None:
        o = c["outcomes"]
        row = np.array([c["successes"], o["landed"] - c["successes"], o["aborted"],
                        o["crashed"], o["timeout"], c["untyped"]], float)
        groups[label] = groups.get(label, np.zeros(len(OUTCOME_BARS))) + row

    for c in cells:
        if c["reference"]:
            add("thesis conditions", c)
    for c in cells:
        if c["fault"] == "none" and not c["reference"]:
            add(f"{c['plant']} {c['vehicle']}", c)
    for c in cells:
        if c["fault"] != "none":
            add(c["fault"], c)
    labels = list(groups)
    return labels, np.array([groups[k] for k in labels]).reshape(len(labels), -1)


def figures(results: dict, out: Path) -> list[Path]:
    """The success heat map (wind x platform, one panel per plant and vehicle) and the outcome
    bars, from the stored ``results``; PNG files written in ``out`` (none without cells)."""
    if not results["cells"]:
        return []
    plt, files = pyplot(), []
    grid = heatmap_grid(results["cells"])
    if grid:
        n = len(grid)
        fig, axes = plt.subplots(1, n, figsize=(3.6 * n + 1, 3.4), squeeze=False)
        im = None
        for ax, ((plant, veh), (winds, labels, S, T)) in zip(axes[0], sorted(grid.items())):
            im = ax.imshow(S, vmin=0.0, vmax=1.0, cmap="RdYlGn", origin="lower",
                           aspect="auto")
            for i in range(len(winds)):
                for j in range(len(labels)):
                    ax.text(j, i, T[i][j], ha="center", va="center", fontsize=8)
            ax.set(xticks=range(len(labels)), yticks=range(len(winds)),
                   yticklabels=[f"{w:g}" for w in winds], title=f"{plant} plant, {veh}",
                   xlabel="platform path, speed [m/s]", ylabel="mean wind [m/s]")
            ax.set_xticklabels(labels, rotation=30, ha="right", fontsize=8)
        fig.colorbar(im, ax=axes[0].tolist(), label="success rate")
        files.append(save(fig, out / "landing_outdoor_heatmap.png", dpi=90, tight=True))
    labels, counts = outcome_groups(results["cells"])
    if labels:
        fig, ax = plt.subplots(figsize=(max(6.0, 0.5 * len(labels) + 2), 4))
        bottom = np.zeros(len(labels))
        colors = ("tab:green", "yellowgreen", "tab:orange", "tab:red", "tab:purple", "k")
        for k, (name, col) in enumerate(zip(OUTCOME_BARS, colors)):
            ax.bar(range(len(labels)), counts[:, k], bottom=bottom, color=col, label=name)
            bottom += counts[:, k]
        ax.set_xticks(range(len(labels)))
        ax.set_xticklabels(labels, rotation=60, ha="right", fontsize=7)
        ax.set(ylabel="missions", title="outcomes of the outdoor landing study")
        ax.legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
        files.append(save(fig, out / "landing_outdoor_outcomes.png", dpi=90, tight=True))
    return files
