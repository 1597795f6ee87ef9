"""Presenter of ``localization`` (:mod:`hmas.report.experiments`): Fig. 3.2-3.5
(:mod:`.figures`) and Fig. 3.2-3.5 / §3.5 beside this run (:mod:`.rows`)."""

from hmas.report.experiments.localization.figures import figures
from hmas.report.experiments.localization.rows import rows, section

__all__ = ["figures", "rows", "section"]
