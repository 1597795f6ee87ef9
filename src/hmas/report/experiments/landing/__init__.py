"""Presenter of ``landing`` (:mod:`hmas.report.experiments`): Figs. 5.3-5.6 of every mission
(:mod:`.figures`) and §5.4 beside this run (:mod:`.rows`)."""

from hmas.report.experiments.landing.figures import figures
from hmas.report.experiments.landing.rows import THESIS, section

__all__ = ["THESIS", "figures", "section"]
