"""Closed loops of the systems hmas ships, each assembled from the parts of
:mod:`hmas.sim.engine` (a plant, stages, controllers, probes, events), never a loop of its own.

Import the module of the system you need (``hmas.sim.systems.formation``, ``.landing``,
``.tilting``, ``.active_sensing``); this package imports none of them, so that using one system
never loads the others' dependencies (CasADi for the NMPCs, for instance).
"""
