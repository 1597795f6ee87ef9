"""Experiment "landing" (thesis ch. 5, §5.4): three missions (``simulation``, ``experiment``
with the lab's thrust mismatch, ``experiment_integral``), their ``repeats`` and the decoder
study of Fig. 5.3. Each mission is a :class:`hmas.sim.systems.landing.LandingMission`.
Parts: :mod:`.config`, :mod:`.run` (per-run function, aggregation); its figures and
comparison rows are :mod:`hmas.report.experiments.landing`'s (drawn from ``results.json``).
"""

from hmas.scenarios.landing.config import MISSIONS, PLANTS, QUICK, LandingConfig
from hmas.scenarios.landing.run import (
    compute,
    config_of,
    mission_for,
    mission_run,
    require_rotorpy,
    run_kind,
)
from hmas.scenarios.registry import register_config

__all__ = ["DEFAULTS", "QUICK", "MISSIONS", "PLANTS", "LandingConfig", "check_config",
           "compute", "config_of", "mission_for", "mission_run", "require_rotorpy", "run",
           "run_kind"]


EXPERIMENT = register_config(
    "landing", "Bearing-based landing on a moving platform (thesis ch. 5)", LandingConfig,
    compute=compute, indent=1, report=None, quick=QUICK, chapter="5")
check_config = EXPERIMENT.check
"""``check_config(config) -> LandingConfig``: the registry entry's check of a ``[landing]`` table
(:func:`hmas.scenarios.config.from_mapping` of :class:`LandingConfig`); raises
:class:`~hmas.errors.InvalidConfigError`."""
DEFAULTS = EXPERIMENT.defaults
"""Default ``[landing]`` table (the registry defaults; ``results.json`` records the settings)."""
run = EXPERIMENT.run
"""Registry ``run``: :func:`compute`, ``results.json``
(:func:`hmas.scenarios.registry.config_run`); the figures are drawn afterwards."""
