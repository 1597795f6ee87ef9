"""Experiment "landing_outdoor" (issue 14, beyond chapter 5): a Monte Carlo study of the
outdoor landing on the hmas plant and on RotorPy with drag, over wind x platform path and
speed x vehicle, with sensor, platform and parameter faults and the thesis conditions as the
reference row.

Parts: :mod:`.config`, :mod:`.cells` (the grid, the fault windows, the mission of one run),
:mod:`.run` (per-run function, per-cell summary, ``results.json``), :mod:`.figures`,
:mod:`.rows` (issue 14's targets as claims). One mission of your own:
:meth:`hmas.sim.systems.landing.LandingMission.outdoor`.
"""

from hmas.scenarios.landing_outdoor.config import QUICK, OutdoorConfig
from hmas.scenarios.landing_outdoor.rows import report
from hmas.scenarios.landing_outdoor.run import compute, one_run, run_experiment
from hmas.scenarios.registry import register_config

__all__ = ["QUICK", "DEFAULTS", "OutdoorConfig", "compute", "one_run", "run_experiment",
           "report"]

EXPERIMENT = register_config(
    "landing_outdoor", "Beyond Ch. 5: landing outdoors (wind, drag, fast platforms, faults)",
    OutdoorConfig, run=run_experiment, report=report, quick=QUICK, chapter="5")
DEFAULTS = EXPERIMENT.defaults
"""Default ``[landing_outdoor]`` table (the issue's full study)."""
