"""Experiment "landing" (thesis chapter 5, §5.4): bearing-and-altitude landing on a moving
platform, the decoder noise study of Fig. 5.3, and the lab effect of §5.4.5.

``results.json`` keys: ``simulation`` (the §5.4.4 mission, IRIS-like vehicle, Table 5.2
simulation weights, platform on a rounded rectangle above 1 m/s; plant ``"hmas"`` or
``"rotorpy"``), ``experiment`` (QAV250-like, experiment weights, rotors producing
``1/thrust_mismatch`` of the assumed thrust, no integral action), ``experiment_integral`` (the
same with the integral action on altitude, thesis future work), ``repeats`` (further missions
of each kind, no traces), ``decoder_study`` (Fig. 5.3). Each mission is a
:class:`hmas.sim.systems.landing.LandingMission` run on the engine.

Parts: :mod:`.config` (:class:`LandingConfig`), :mod:`.run` (per-run function and
aggregation), :mod:`.figures`, :mod:`.rows` (the comparison rows).
"""

from hmas.scenarios.config import from_mapping, to_dict
from hmas.scenarios.landing.config import MISSIONS, PLANTS, QUICK, LandingConfig
from hmas.scenarios.landing.rows import THESIS, report
from hmas.scenarios.landing.run import (
    config_of,
    decoder_study,
    mission_for,
    mission_run,
    require_rotorpy,
    run,
    run_kind,
)
from hmas.scenarios.registry import Experiment, register

__all__ = ["DEFAULTS", "QUICK", "MISSIONS", "PLANTS", "THESIS", "LandingConfig", "check_config",
           "config_of", "decoder_study", "mission_for", "mission_run", "require_rotorpy", "run",
           "run_kind", "report"]

DEFAULTS = to_dict(LandingConfig())
"""The default settings (``results.json`` records the ones used)."""


def check_config(config: dict) -> None:
    """Check a landing configuration (:func:`hmas.scenarios.config.from_mapping` of
    :class:`LandingConfig`); raises :class:`~hmas.errors.InvalidConfigError`."""
    from_mapping(LandingConfig, config, "landing")


register(Experiment(
    name="landing",
    title="Bearing-based landing on a moving platform (thesis ch. 5)",
    run=run, report=report, defaults=DEFAULTS, quick=QUICK, chapter="5", check=check_config,
))
