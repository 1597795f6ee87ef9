"""What an experiment hands to the report (legacy module).

:class:`Section` now lives in :mod:`hmas.report.comparison` (re-exported here), with the
declared :class:`~hmas.report.comparison.Comparison` rows. :class:`Row`, whose verdict is
set by the experiment itself, is still accepted by the report while the experiments convert;
its ``holds``/``fails`` are shown as ``claim holds``/``claim fails``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

from hmas.report.comparison import Section

__all__ = ["Row", "Section", "VERDICTS"]

VERDICTS = ("reproduced", "differs", "holds", "fails", "not run", "info")
"""``reproduced``/``differs``: a number within / outside its stated tolerance;
``holds``/``fails``: a qualitative claim; ``not run``: skipped (say why in ``note``);
``info``: a number of ours without a thesis counterpart."""


@dataclass
class Row:
    """Legacy: one line of a thesis-vs-this-run table with the verdict set by the experiment
    (use :class:`hmas.report.comparison.Comparison`). ``ours`` must come from stored results."""

    quantity: str
    thesis: Any
    ours: Any
    unit: str = ""
    tolerance: str = ""
    verdict: str = "info"
    note: str = ""
    source: str = ""  # e.g. "Table 2.1", "Fig. 3.2"
