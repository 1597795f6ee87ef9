"""Presenter of ``formation_autonomous`` (:mod:`hmas.report.experiments`): α(t) of a paired
run and the team-size study (:mod:`.figures`), the info rows and paired tests against the
true-state SA (:mod:`.rows`)."""

from hmas.report.experiments.formation_autonomous.figures import figures
from hmas.report.experiments.formation_autonomous.rows import rows, scale_rows, section

__all__ = ["figures", "rows", "scale_rows", "section"]
