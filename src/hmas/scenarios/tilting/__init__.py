"""Experiment "tilting": thesis §4.4, Tables 4.4-4.5 and Figs. 4.3-4.6 (chapter 4).

Split by job: :mod:`.config` (the frozen configuration), :mod:`.run` (cells, the per-run
function, aggregation, ``results.json``, ``traces.json``); its figures and comparison rows are
:mod:`hmas.report.experiments.tilting`'s (drawn from those stored files). To fly a
trajectory with your own parameters or controller settings use
:func:`hmas.sim.systems.tilting.fly` (this package only reproduces the thesis).
"""

from hmas.scenarios.registry import register_config
from hmas.scenarios.tilting.config import QUICK, VARIANT_NAMES, TiltingConfig
from hmas.scenarios.tilting.run import aggregate, cells, compute, run_cell, run_one

__all__ = ["DEFAULTS", "QUICK", "VARIANT_NAMES", "TiltingConfig", "cells", "run_one",
           "run_cell", "aggregate", "compute", "run"]

EXPERIMENT = register_config(
    "tilting", "Tilting quadrotor: motor-level NMPC vs feedback linearisation (thesis ch. 4)",
    TiltingConfig, compute=compute, indent=1, report=None, quick=QUICK, chapter="4")
DEFAULTS = EXPERIMENT.defaults
"""Default ``[tilting]`` table (the registry defaults)."""
run = EXPERIMENT.run
"""``hmas reproduce tilting``: :func:`compute`, ``results.json``
(:func:`hmas.scenarios.registry.config_run`); the figures are drawn afterwards."""
