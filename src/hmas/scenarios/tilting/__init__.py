"""Experiment "tilting": thesis §4.4, Tables 4.4-4.5 and Figs. 4.3-4.6 (chapter 4).

Split by job: :mod:`.config` (the frozen configuration), :mod:`.run` (cells, the per-run
function, aggregation, ``results.json``), :mod:`.figures`, :mod:`.rows` (comparison rows
declared from stored results). To fly a trajectory with your own parameters or controller
settings use :func:`hmas.sim.systems.tilting.fly` (this package only reproduces the thesis).
"""

from hmas.scenarios.registry import register_config
from hmas.scenarios.tilting.config import QUICK, VARIANT_NAMES, TiltingConfig
from hmas.scenarios.tilting.figures import figures
from hmas.scenarios.tilting.rows import THESIS_4_4, THESIS_4_5, report, rows
from hmas.scenarios.tilting.run import aggregate, cells, compute, run_cell, run_one

__all__ = ["DEFAULTS", "QUICK", "VARIANT_NAMES", "TiltingConfig", "THESIS_4_4", "THESIS_4_5",
           "cells", "run_one", "run_cell", "aggregate", "compute", "run", "rows", "report"]

EXPERIMENT = register_config(
    "tilting", "Tilting quadrotor: motor-level NMPC vs feedback linearisation (thesis ch. 4)",
    TiltingConfig, compute=compute, figures=figures, indent=1, report=report, quick=QUICK,
    chapter="4")
DEFAULTS = EXPERIMENT.defaults
"""Default ``[tilting]`` table (the registry defaults)."""
run = EXPERIMENT.run
"""``hmas reproduce tilting``: :func:`compute`, :func:`figures`, ``results.json``
(:func:`hmas.scenarios.registry.config_run`)."""
