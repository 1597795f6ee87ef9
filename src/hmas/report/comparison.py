"""Declared comparison rows (:class:`Comparison`, :class:`Section`, :class:`Tolerance` and the
row builders); the presenters of :mod:`hmas.report.experiments` import them from here.

For now the definitions are :mod:`hmas.scenarios.comparison`'s, re-exported: that module moves
here once no experiment below the report layer declares rows any more.
"""

from hmas.scenarios.comparison import (
    KINDS,
    TOLERANCE_KINDS,
    UNCOUNTED_KINDS,
    VERDICTS,
    ClaimTest,
    Comparison,
    Section,
    Tolerance,
    by_construction,
    claim,
    info,
    not_run,
    number,
    one_sample_test,
    paired_test,
    printed,
    printed_step,
)

__all__ = ["VERDICTS", "KINDS", "TOLERANCE_KINDS", "UNCOUNTED_KINDS", "Tolerance", "ClaimTest",
           "Comparison", "Section", "paired_test", "one_sample_test", "printed_step", "number",
           "printed", "claim", "by_construction", "info", "not_run"]
