"""Experiment "landing_outdoor" (issue 14, beyond chapter 5): a Monte Carlo study of the
outdoor landing on the hmas plant and on RotorPy with drag, over wind x platform path and
speed x vehicle, with sensor, platform and parameter faults and the thesis conditions as the
reference row.

Parts: :mod:`.config`, :mod:`.cells` (the grid, the fault windows, the mission of one run),
:mod:`.run` (per-run function, per-cell summary, ``results.json``), :mod:`.figures`,
:mod:`.rows` (issue 14's targets as claims). One mission of your own:
:meth:`hmas.sim.systems.landing.LandingMission.outdoor`.
"""

from hmas.scenarios.config import from_mapping, to_dict
from hmas.scenarios.landing_outdoor.config import QUICK, OutdoorConfig
from hmas.scenarios.landing_outdoor.rows import report
from hmas.scenarios.landing_outdoor.run import compute, one_run, run_experiment
from hmas.scenarios.registry import Experiment, register

__all__ = ["QUICK", "DEFAULTS", "OutdoorConfig", "compute", "one_run", "run_experiment",
           "report"]

DEFAULTS = to_dict(OutdoorConfig())
"""Default ``[landing_outdoor]`` table (the issue's full study)."""

register(Experiment(
    name="landing_outdoor",
    title="Beyond Ch. 5: landing outdoors (wind, drag, fast platforms, faults)",
    run=run_experiment,
    report=report,
    defaults=DEFAULTS,
    quick=QUICK,
    chapter="5",
    check=lambda c: from_mapping(OutdoorConfig, c, "landing_outdoor"),
))
