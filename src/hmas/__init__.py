"""hmas: heterogeneous multi-agent systems that sense each other by bearings.

Layers, lowest first; a package imports only its own layer and those below it (checked by
``tests/test_import_layers.py``): ``geometry`` -> ``rigidity`` / ``models`` -> ``sensing`` ->
``estimation`` / ``control`` -> ``sim`` (the one closed-loop engine) -> ``campaign`` /
``interop`` (Monte Carlo runner and store; plant adapters and bridges) -> ``scenarios`` (the
experiments) -> ``report`` -> ``cli`` / ``bench`` / ``doctor``.
"""

from __future__ import annotations

__version__ = "0.1.0"

__all__ = ["__version__"]
