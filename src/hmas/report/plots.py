"""Plot helpers shared by the presenters' figures (:mod:`hmas.report.experiments`).
``matplotlib.pyplot`` is imported inside the functions only: the backend is the caller's choice
(none is selected here)."""

from __future__ import annotations

from pathlib import Path

import numpy as np

__all__ = ["XYZ", "pyplot", "save", "ecdf_step", "legend_once", "vlines"]

XYZ = {"xlabel": "x [m]", "ylabel": "y [m]", "zlabel": "z [m]"}
"""Axis labels of a 3-D position plot (``ax.set(**XYZ)``)."""


def pyplot():
    """``matplotlib.pyplot``, imported on first use (the caller chose the backend)."""
    import matplotlib.pyplot as plt

    return plt


def save(fig, path: Path, dpi: int = 110, tight: bool = False, layout: bool = False) -> Path:
    """Write ``fig`` to ``path`` at ``dpi`` and close it; ``layout`` runs ``tight_layout``
    first, ``tight`` crops to the drawn area (``bbox_inches="tight"``). Returns ``path``."""
    if layout:
        fig.tight_layout()
    fig.savefig(path, dpi=dpi, **({"bbox_inches": "tight"} if tight else {}))
    pyplot().close(fig)
    return path


def ecdf_step(ax, x: np.ndarray, F: np.ndarray, **style) -> None:
    """The empirical CDF ``F`` at the sorted samples ``x`` (shape (n,)) as a step from 0;
    nothing is drawn for an empty sample."""
    if len(x):
        ax.step(np.r_[0.0, x], np.r_[0.0, F], where="post", **style)


def legend_once(axes) -> dict:
    """``{label: handle}`` of every labelled artist of ``axes``, each label once (the first
    axis that has it wins, in the order of ``axes``)."""
    out: dict = {}
    for ax in axes:
        for h, lab in zip(*ax.get_legend_handles_labels()):
            out.setdefault(lab, h)
    return out


def vlines(axes, times, **style) -> None:
    """A vertical line at every time of ``times`` that is not None [s], on each of ``axes``."""
    for t in times:
        if t is not None:
            for ax in axes:
                ax.axvline(t, **style)
