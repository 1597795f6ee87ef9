"""The fixed-step integrators of hmas, for dynamics written as ``f(x, u, params) -> xdot``.

This is the only place where a Runge-Kutta or Euler step is written. The steps use nothing
but ``+``, ``*`` and calls of ``f``, so the same function integrates NumPy arrays (the plants
of :mod:`hmas.sim`) and CasADi expressions (the discretised prediction models of
:mod:`hmas.control.nmpc` and the tilting plant's code-generated step). It lives in the models
layer so that controllers and models may discretise without importing the simulation engine;
:mod:`hmas.sim` re-exports it.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

__all__ = ["rk4_step", "euler_step"]

Dynamics = Callable[[np.ndarray, np.ndarray, object], np.ndarray]


def rk4_step(f: Dynamics, x: np.ndarray, u: np.ndarray, params: object, dt: float) -> np.ndarray:
    """One classical Runge-Kutta 4 step of ``ẋ = f(x, u, params)`` with ``u`` held constant.

    Parameters
    ----------
    f : callable
        ``f(x, u, params) -> xdot``, same shape as ``x``.
    x : ndarray or CasADi expression
        State at the start of the step.
    u : ndarray or CasADi expression
        Input held over the step (zero-order hold).
    params : object
        Passed through to ``f``.
    dt : float
        Step [s].
    """
    k1 = f(x, u, params)
    k2 = f(x + 0.5 * dt * k1, u, params)
    k3 = f(x + 0.5 * dt * k2, u, params)
    k4 = f(x + dt * k3, u, params)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def euler_step(f: Dynamics, x: np.ndarray, u: np.ndarray, params: object, dt: float) -> np.ndarray:
    """One explicit Euler step of ``ẋ = f(x, u, params)``."""
    return x + dt * f(x, u, params)
