"""hmas: heterogeneous multi-agent systems that sense each other by bearings.

Layers (imports point one way): ``geometry`` -> ``rigidity`` -> ``models`` / ``sensing`` ->
``estimation`` / ``control`` -> ``sim`` -> ``scenarios`` -> ``campaign`` -> ``report``;
``interop`` bridges to other tools and ``cli`` is the command line.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
