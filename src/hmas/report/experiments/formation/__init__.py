"""Presenter of ``formation`` (:mod:`hmas.report.experiments`): Fig. 2.6, 2.7 and α(t)
(:mod:`.figures`) and Table 2.1 / the claims of §2.5.2 beside this run (:mod:`.rows`)."""

from hmas.report.experiments.formation.figures import figures
from hmas.report.experiments.formation.rows import rows, section

__all__ = ["figures", "rows", "section"]
