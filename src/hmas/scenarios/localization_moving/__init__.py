"""Experiment "localization_moving" (issue 17): bearing-only EKF tracking of a moving target
(constant velocity, bounded manoeuvres), with and without active sensing.

Parts: :mod:`.config`, :mod:`.run`, :mod:`.figures`, :mod:`.rows`. For your own seekers use
:func:`hmas.sim.systems.tracking.run_tracking`.
"""

from hmas.scenarios.localization_moving.config import QUICK, MovingConfig
from hmas.scenarios.localization_moving.figures import figures
from hmas.scenarios.localization_moving.rows import report
from hmas.scenarios.localization_moving.run import compute, one_run
from hmas.scenarios.registry import register_config

__all__ = ["QUICK", "DEFAULTS", "MovingConfig", "compute", "one_run", "run_experiment",
           "report"]

EXPERIMENT = register_config(
    "localization_moving", "Beyond Ch. 3: bearing-only tracking of a moving target",
    MovingConfig, compute=compute, figures=figures, indent=1, report=report, quick=QUICK,
    chapter="3")
DEFAULTS = EXPERIMENT.defaults
"""Default ``[localization_moving]`` table."""
run_experiment = EXPERIMENT.run
"""``run_experiment(ctx) -> results``: the registry entry's ``run``
(:func:`hmas.scenarios.registry.config_run` of :func:`compute`: check ``ctx.config``, compute,
draw, write ``results.json``)."""
