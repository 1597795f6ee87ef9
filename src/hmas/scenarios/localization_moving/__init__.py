"""Experiment "localization_moving" (issue 17): bearing-only EKF tracking of a moving target
(constant velocity, bounded manoeuvres), with and without active sensing.

Parts: :mod:`.config`, :mod:`.run`, :mod:`.figures`, :mod:`.rows`. For your own seekers use
:func:`hmas.sim.systems.tracking.run_tracking`.
"""

from hmas.scenarios.config import from_mapping, to_dict
from hmas.scenarios.localization_moving.config import QUICK, MovingConfig
from hmas.scenarios.localization_moving.rows import report
from hmas.scenarios.localization_moving.run import compute, one_run, run_experiment
from hmas.scenarios.registry import Experiment, register

__all__ = ["QUICK", "DEFAULTS", "MovingConfig", "compute", "one_run", "run_experiment",
           "report"]

DEFAULTS = to_dict(MovingConfig())
"""Default ``[localization_moving]`` table."""

register(Experiment(
    name="localization_moving",
    title="Beyond Ch. 3: bearing-only tracking of a moving target",
    run=run_experiment,
    report=report,
    defaults=DEFAULTS,
    quick=QUICK,
    chapter="3",
    check=lambda c: from_mapping(MovingConfig, c, "localization_moving"),
))
