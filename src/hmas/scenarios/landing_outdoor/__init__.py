"""Experiment "landing_outdoor" (issue 14, beyond chapter 5): a Monte Carlo study of the
outdoor landing on the hmas plant and on RotorPy with drag, over wind x platform path and
speed x vehicle, with sensor, platform and parameter faults and the thesis conditions as the
reference row.

Parts: :mod:`.config`, :mod:`.cells` (the grid, the fault windows, the mission of one run),
:mod:`.run` (per-run function, per-cell summary, ``results.json``); its figures and
comparison rows (issue 14's targets as claims) are
:mod:`hmas.report.experiments.landing_outdoor`'s. One mission of your own:
:meth:`hmas.sim.systems.landing.LandingMission.outdoor`.
"""

from hmas.scenarios.landing_outdoor.config import QUICK, OutdoorConfig
from hmas.scenarios.landing_outdoor.run import compute, one_run
from hmas.scenarios.registry import register_config

__all__ = ["QUICK", "DEFAULTS", "OutdoorConfig", "compute", "one_run", "run_experiment"]

EXPERIMENT = register_config(
    "landing_outdoor", "Beyond Ch. 5: landing outdoors (wind, drag, fast platforms, faults)",
    OutdoorConfig, compute=compute, indent=1, report=None, quick=QUICK, chapter="5")
DEFAULTS = EXPERIMENT.defaults
"""Default ``[landing_outdoor]`` table (the issue's full study)."""
run_experiment = EXPERIMENT.run
"""``run_experiment(ctx) -> results``: the registry entry's ``run``
(:func:`hmas.scenarios.registry.config_run` of :func:`compute`: check ``ctx.config``, compute,
write ``results.json``; ``hmas reproduce`` then draws the figures)."""
