"""Experiment "localization_moving" (issue 17): bearing-only EKF tracking of a moving target
(constant velocity, bounded manoeuvres), with and without active sensing.

Parts: :mod:`.config`, :mod:`.run`; its figures and comparison rows are
:mod:`hmas.report.experiments.localization_moving`'s. For your own seekers use
:func:`hmas.sim.systems.tracking.run_tracking`.
"""

from hmas.scenarios.localization_moving.config import QUICK, MovingConfig
from hmas.scenarios.localization_moving.run import compute, one_run
from hmas.scenarios.registry import register_config

__all__ = ["QUICK", "DEFAULTS", "MovingConfig", "compute", "one_run", "run_experiment"]

EXPERIMENT = register_config(
    "localization_moving", "Beyond Ch. 3: bearing-only tracking of a moving target",
    MovingConfig, compute=compute, indent=1, report=None, quick=QUICK, chapter="3")
DEFAULTS = EXPERIMENT.defaults
"""Default ``[localization_moving]`` table."""
run_experiment = EXPERIMENT.run
"""``run_experiment(ctx) -> results``: the registry entry's ``run``
(:func:`hmas.scenarios.registry.config_run` of :func:`compute`: check ``ctx.config``, compute,
write ``results.json``; ``hmas reproduce`` then draws the figures)."""
