"""Experiment "localization": thesis §3.5, bearing-only target localization and active sensing.

Parts: :mod:`.config`, :mod:`.run`; its figures and comparison rows are
:mod:`hmas.report.experiments.localization`'s. For your own seekers use
:class:`hmas.sim.systems.active_sensing.SeekerTeam`; this package only reproduces the thesis.
"""

from hmas.scenarios.localization.config import (
    QUICK,
    SCENARIOS,
    STREAM,
    TARGET,
    ActiveSensingSettings,
    LocalizationConfig,
)
from hmas.scenarios.localization.run import (
    active_traces,
    compute,
    run_experiment,
    run_validation,
)
from hmas.scenarios.registry import register_config

__all__ = ["SCENARIOS", "STREAM", "TARGET", "QUICK", "DEFAULTS", "ActiveSensingSettings",
           "LocalizationConfig", "run_validation", "active_traces", "compute",
           "run_experiment"]

EXPERIMENT = register_config(
    "localization", "Ch. 3: bearing-only target localization and active sensing",
    LocalizationConfig, run=run_experiment, report=None, quick=QUICK, chapter="3")
DEFAULTS = EXPERIMENT.defaults
"""Default ``[localization]`` table (the registry defaults)."""
