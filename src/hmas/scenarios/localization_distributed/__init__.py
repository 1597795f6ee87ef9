"""Experiment "localization_distributed" (issue 17): distributed IWLS on communication graphs
and distributed active sensing, against the centralized Algorithm 1 and §3.4 law.

Parts: :mod:`.config`, :mod:`.run`, :mod:`.figures`, :mod:`.rows`. For your own seekers use
:func:`hmas.estimation.distributed.distributed_localize` and
:func:`hmas.sim.systems.distributed_sensing.run_distributed_sensing`.
"""

from hmas.scenarios.localization_distributed.config import QUICK, DistributedConfig
from hmas.scenarios.localization_distributed.figures import figures
from hmas.scenarios.localization_distributed.rows import report
from hmas.scenarios.localization_distributed.run import compute, trial
from hmas.scenarios.registry import register_config

__all__ = ["QUICK", "DEFAULTS", "DistributedConfig", "compute", "trial", "run_experiment",
           "report"]

EXPERIMENT = register_config(
    "localization_distributed",
    "Beyond Ch. 3: distributed localization and active sensing on partial graphs",
    DistributedConfig, compute=compute, figures=figures, indent=1, report=report, quick=QUICK,
    chapter="3")
DEFAULTS = EXPERIMENT.defaults
"""Default ``[localization_distributed]`` table."""
run_experiment = EXPERIMENT.run
"""``run_experiment(ctx) -> results``: the registry entry's ``run``
(:func:`hmas.scenarios.registry.config_run` of :func:`compute`: check ``ctx.config``, compute,
draw, write ``results.json``)."""
