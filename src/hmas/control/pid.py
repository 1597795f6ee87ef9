"""A small discrete PID with derivative filter, saturation and back-calculation anti-windup.

Continuous form (thesis (4.33), Simulink's parallel PID)::

    u = P e + I ∫e + D N_d s / (s + N_d) e

discretised with forward Euler at step ``dt`` (Simulink's default). State ``(i, f)``: the
integrator output and the derivative-filter state. With saturation ``[lo, hi]`` the
integrator is fed back ``K_b (u_sat - u)`` (back-calculation anti-windup).

:func:`pid_step` is a pure function that works elementwise on numpy arrays and on CasADi
symbols (so the low-level loop can be compiled into the plant function);
:class:`Pid` is a thin stateful wrapper.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmas.errors import InvalidConfigError

__all__ = ["PidConfig", "pid_step", "Pid"]


@dataclass(frozen=True)
class PidConfig:
    """Gains and limits of a discrete PID.

    Attributes
    ----------
    P, I, D : float
        Proportional, integral [1/s] and derivative [s] gains.
    N_d : float
        Derivative-filter bandwidth [rad/s] (``N_d dt < 2`` for stability).
    dt : float
        Step [s].
    u_min, u_max : float
        Output saturation (``-inf, inf``: none).
    K_b : float
        Back-calculation anti-windup gain [1/s] (0: none).
    """

    P: float
    I: float = 0.0
    D: float = 0.0
    N_d: float = 100.0
    dt: float = 1e-3
    u_min: float = -np.inf
    u_max: float = np.inf
    K_b: float = 0.0

    def __post_init__(self) -> None:
        if not self.dt > 0:
            raise InvalidConfigError(f"PID dt must be > 0, got {self.dt}")
        if self.D != 0 and not 0 < self.N_d * self.dt < 2:
            raise InvalidConfigError(
                f"PID derivative filter unstable with forward Euler: need 0 < N_d dt < 2, "
                f"got N_d={self.N_d}, dt={self.dt}"
            )
        if self.u_min > self.u_max:
            raise InvalidConfigError("PID saturation needs u_min <= u_max")


def _is_casadi(*xs) -> bool:
    return any(type(x).__module__.startswith("casadi") for x in xs)


def _clip(u, lo, hi):
    if _is_casadi(u):
        import casadi as ca

        if np.isfinite(hi):
            u = ca.fmin(u, hi)
        if np.isfinite(lo):
            u = ca.fmax(u, lo)
        return u
    return np.clip(u, lo, hi)


def pid_step(integ, filt, e, cfg: PidConfig, u_ff=0.0):
    """One PID step.

    Parameters
    ----------
    integ, filt : array or casadi symbol
        Integrator output and derivative-filter state (same shape as ``e``).
    e : array or casadi symbol
        Error (reference minus measurement).
    cfg : PidConfig
    u_ff : array, optional
        Feed-forward added before saturation.

    Returns
    -------
    u : saturated output
    integ_next, filt_next : next states
    """
    d = cfg.N_d * (cfg.D * e - filt)
    u_raw = cfg.P * e + integ + d + u_ff
    u = _clip(u_raw, cfg.u_min, cfg.u_max)
    integ_next = integ + cfg.dt * (cfg.I * e + cfg.K_b * (u - u_raw))
    filt_next = filt + cfg.dt * d
    return u, integ_next, filt_next


class Pid:
    """Stateful vector PID (``n`` independent channels) around :func:`pid_step`."""

    def __init__(self, cfg: PidConfig, n: int = 1, integ0=0.0):
        self.cfg = cfg
        self.n = int(n)
        self.integ = np.broadcast_to(np.asarray(integ0, dtype=float), (self.n,)).copy()
        self.filt = np.zeros(self.n)

    def reset(self, integ0=0.0) -> None:
        self.integ[:] = integ0
        self.filt[:] = 0.0

    def __call__(self, e, u_ff=0.0) -> np.ndarray:
        """Output for error ``e`` (n,), advancing the state by one step."""
        e = np.asarray(e, dtype=float)
        u, self.integ, self.filt = pid_step(self.integ, self.filt, e, self.cfg, u_ff)
        return u
