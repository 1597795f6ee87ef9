"""The closed-loop engine every experiment and plant runs through.

:mod:`hmas.sim.engine` holds the one multi-rate loop (plant, stages, controllers, contact,
probes, events, recorder). The fixed-step integrators live in :mod:`hmas.models.integrators`
(so that models and controllers can discretise without importing the engine) and are
re-exported here.
"""

from hmas.models.integrators import euler_step, rk4_step
from hmas.sim.engine import (
    Controller,
    Event,
    OdePlant,
    Plant,
    Probe,
    Recorder,
    SimResult,
    Simulation,
    Stage,
    simulate,
    ticks_per_period,
)

__all__ = [
    "Controller",
    "Event",
    "OdePlant",
    "Plant",
    "Probe",
    "Recorder",
    "SimResult",
    "Simulation",
    "Stage",
    "euler_step",
    "rk4_step",
    "simulate",
    "ticks_per_period",
]
