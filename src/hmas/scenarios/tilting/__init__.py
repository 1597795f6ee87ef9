"""Experiment "tilting": thesis §4.4, Tables 4.4-4.5 and Figs. 4.3-4.6 (chapter 4).

Split by job: :mod:`.config` (the frozen configuration), :mod:`.run` (cells, the per-run
function, aggregation, ``results.json``), :mod:`.figures`, :mod:`.rows` (comparison rows
declared from stored results). To fly a trajectory with your own parameters or controller
settings use :func:`hmas.sim.systems.tilting.fly` (this package only reproduces the thesis).
"""

from hmas.scenarios.config import from_mapping, to_dict
from hmas.scenarios.registry import Experiment, register
from hmas.scenarios.tilting.config import QUICK, VARIANT_NAMES, TiltingConfig
from hmas.scenarios.tilting.rows import THESIS_4_4, THESIS_4_5, report, rows
from hmas.scenarios.tilting.run import aggregate, cells, run, run_cell, run_one

__all__ = ["DEFAULTS", "QUICK", "VARIANT_NAMES", "TiltingConfig", "THESIS_4_4", "THESIS_4_5",
           "cells", "run_one", "run_cell", "aggregate", "run", "rows", "report"]

DEFAULTS = to_dict(TiltingConfig())
"""Default ``[tilting]`` table (the registry defaults)."""

register(Experiment(
    name="tilting",
    title="Tilting quadrotor: motor-level NMPC vs feedback linearisation (thesis ch. 4)",
    run=run, report=report, defaults=DEFAULTS, quick=QUICK, chapter="4",
    check=lambda c: from_mapping(TiltingConfig, c, "tilting"),
))
