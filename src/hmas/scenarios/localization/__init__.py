"""Experiment "localization": thesis §3.5, bearing-only target localization and active sensing.

Split by job: :mod:`.config` (the frozen configuration and the thesis setup), :mod:`.run`
(validation Monte Carlo, the active-sensing run on the engine, ``results.json``),
:mod:`.figures` (Fig. 3.2-3.5), :mod:`.rows` (comparison rows declared from stored results).
To localize or actively sense with your own seekers, use
:class:`hmas.sim.systems.active_sensing.SeekerTeam` (this package only reproduces the thesis).
"""

from hmas.scenarios.config import from_mapping, to_dict
from hmas.scenarios.localization.config import (
    QUICK,
    SCENARIOS,
    STREAM,
    TARGET,
    ActiveSensingSettings,
    LocalizationConfig,
)
from hmas.scenarios.localization.rows import report
from hmas.scenarios.localization.run import (
    active_traces,
    compute,
    run_experiment,
    run_validation,
)
from hmas.scenarios.registry import Experiment, register

__all__ = ["SCENARIOS", "STREAM", "TARGET", "QUICK", "DEFAULTS", "ActiveSensingSettings",
           "LocalizationConfig", "run_validation", "active_traces", "compute",
           "run_experiment", "report"]

DEFAULTS = to_dict(LocalizationConfig())
"""Default ``[localization]`` table (the registry defaults)."""

register(Experiment(
    name="localization",
    title="Ch. 3: bearing-only target localization and active sensing",
    run=run_experiment,
    report=report,
    defaults=DEFAULTS,
    quick=QUICK,
    chapter="3",
    check=lambda c: from_mapping(LocalizationConfig, c, "localization"),
))
