"""Plot helpers shared by the presenters' figures (:mod:`hmas.report.experiments`).

For now the definitions are :mod:`hmas.scenarios.plots`', re-exported: that module moves here
once no experiment below the report layer draws figures any more.
"""

from hmas.scenarios.plots import XYZ, ecdf_step, legend_once, pyplot, save, vlines

__all__ = ["XYZ", "pyplot", "save", "ecdf_step", "legend_once", "vlines"]
