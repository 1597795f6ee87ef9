"""Presenter of ``tilting`` (:mod:`hmas.report.experiments`): Figs. 4.3-4.6, Table 4.4 per
variant, §4.2.1 (:mod:`.figures`) and Tables 4.4-4.5 beside this run (:mod:`.rows`)."""

from hmas.report.experiments.tilting.figures import figures
from hmas.report.experiments.tilting.rows import THESIS_4_4, THESIS_4_5, rows, section

__all__ = ["THESIS_4_4", "THESIS_4_5", "figures", "rows", "section"]
