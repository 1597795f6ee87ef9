"""Presenter of ``localization_moving`` (:mod:`hmas.report.experiments`): RMSE and NEES over
time (:mod:`.figures`) and the info rows and paired claims of the tracking study (:mod:`.rows`)."""

from hmas.report.experiments.localization_moving.figures import figures
from hmas.report.experiments.localization_moving.rows import rows, section

__all__ = ["figures", "rows", "section"]
