"""Presenter of ``landing_outdoor`` (:mod:`hmas.report.experiments`): the success heat map and
the outcome bars (:mod:`.figures`), issue 14's targets as claims and the cell table
(:mod:`.rows`)."""

from hmas.report.experiments.landing_outdoor.figures import figures
from hmas.report.experiments.landing_outdoor.rows import cells_table, rows, section

__all__ = ["cells_table", "figures", "rows", "section"]
