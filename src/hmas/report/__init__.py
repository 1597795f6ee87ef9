"""Report: verdicts of the declared comparison rows, figures, the HTML/Markdown report.

Each experiment's presenter (:mod:`hmas.report.experiments`) draws its figures from the stored
results and declares its rows with :mod:`hmas.report.comparison` (``number``, ``claim``,
``by_construction``, ``info``, ``not_run``) in a :class:`Section`; :func:`evaluate` decides every
verdict; :func:`hmas.report.build.build_report` writes ``report.md``, ``report.html`` and
``summary.json``. :class:`Row` (a verdict set by the experiment itself) is the legacy form, still
accepted.
"""

from hmas.report.comparison import VERDICTS, Comparison, Section
from hmas.report.types import Row
from hmas.report.verdicts import Verdict, evaluate

__all__ = ["VERDICTS", "Comparison", "Row", "Section", "Verdict", "evaluate"]
