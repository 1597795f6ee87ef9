"""What an experiment hands to the report: rows comparing the thesis with this run."""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

__all__ = ["Row", "Section", "VERDICTS"]

VERDICTS = ("reproduced", "differs", "holds", "fails", "not run", "info")
"""``reproduced``/``differs``: a number within / outside its stated tolerance;
``holds``/``fails``: a qualitative claim; ``not run``: skipped (say why in ``note``);
``info``: a number of ours without a thesis counterpart."""


@dataclass
class Row:
    """One line of a thesis-vs-this-run table. ``ours`` must come from stored results."""

    quantity: str
    thesis: Any
    ours: Any
    unit: str = ""
    tolerance: str = ""
    verdict: str = "info"
    note: str = ""
    source: str = ""  # e.g. "Table 2.1", "Fig. 3.2"


@dataclass
class Section:
    """A report section for one experiment."""

    experiment: str
    title: str
    rows: list[Row] = field(default_factory=list)
    figures: list[Path] = field(default_factory=list)
    text: str = ""
    params: dict = field(default_factory=dict)
