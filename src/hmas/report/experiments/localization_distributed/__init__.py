"""Presenter of ``localization_distributed`` (:mod:`hmas.report.experiments`): the error
against connectivity and rounds, active sensing centralized vs distributed (:mod:`.figures`),
and the rows against this project's centralized results (:mod:`.rows`)."""

from hmas.report.experiments.localization_distributed.figures import figures
from hmas.report.experiments.localization_distributed.rows import rows, section

__all__ = ["figures", "rows", "section"]
