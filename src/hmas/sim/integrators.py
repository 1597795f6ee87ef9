"""Fixed-step integrators for dynamics written as pure functions ``f(x, u, params) -> xdot``."""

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
    x : ndarray
        State at the start of the step.
    u : ndarray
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
