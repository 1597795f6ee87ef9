"""Experiment "localization_distributed" (issue 17): distributed IWLS on communication graphs
and distributed active sensing, against the centralized Algorithm 1 and §3.4 law.

Parts: :mod:`.config`, :mod:`.run`; its figures and comparison rows are
:mod:`hmas.report.experiments.localization_distributed`'s. For your own seekers use
:func:`hmas.estimation.distributed.distributed_localize` and
:func:`hmas.sim.systems.distributed_sensing.run_distributed_sensing`.
"""

from hmas.scenarios.localization_distributed.config import QUICK, DistributedConfig
from hmas.scenarios.localization_distributed.run import compute, trial
from hmas.scenarios.registry import register_config

__all__ = ["QUICK", "DEFAULTS", "DistributedConfig", "compute", "trial", "run_experiment"]

EXPERIMENT = register_config(
    "localization_distributed",
    "Beyond Ch. 3: distributed localization and active sensing on partial graphs",
    DistributedConfig, compute=compute, indent=1, report=None, quick=QUICK, chapter="3")
DEFAULTS = EXPERIMENT.defaults
"""Default ``[localization_distributed]`` table."""
run_experiment = EXPERIMENT.run
"""``run_experiment(ctx) -> results``: the registry entry's ``run``
(:func:`hmas.scenarios.registry.config_run` of :func:`compute`: check ``ctx.config``, compute,
write ``results.json``; ``hmas reproduce`` then draws the figures)."""
