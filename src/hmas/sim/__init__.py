"""Simulation: fixed-step integrators and closed-loop helpers."""

from hmas.sim.integrators import euler_step, rk4_step

__all__ = ["euler_step", "rk4_step"]
