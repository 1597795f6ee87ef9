"""Experiment "localization_distributed" (issue 17): distributed IWLS on communication graphs
and distributed active sensing, against the centralized Algorithm 1 and §3.4 law.

Parts: :mod:`.config`, :mod:`.run`, :mod:`.figures`, :mod:`.rows`. For your own seekers use
:func:`hmas.estimation.distributed.distributed_localize` and
:func:`hmas.sim.systems.distributed_sensing.run_distributed_sensing`.
"""

from hmas.scenarios.config import from_mapping, to_dict
from hmas.scenarios.localization_distributed.config import QUICK, DistributedConfig
from hmas.scenarios.localization_distributed.rows import report
from hmas.scenarios.localization_distributed.run import compute, run_experiment, trial
from hmas.scenarios.registry import Experiment, register

__all__ = ["QUICK", "DEFAULTS", "DistributedConfig", "compute", "trial", "run_experiment",
           "report"]

DEFAULTS = to_dict(DistributedConfig())
"""Default ``[localization_distributed]`` table."""

register(Experiment(
    name="localization_distributed",
    title="Beyond Ch. 3: distributed localization and active sensing on partial graphs",
    run=run_experiment,
    report=report,
    defaults=DEFAULTS,
    quick=QUICK,
    chapter="3",
    check=lambda c: from_mapping(DistributedConfig, c, "localization_distributed"),
))
