"""Benchmark trajectories of §4.4.3: infinity shapes (4.34) with constant attitude (4.35).

``p_r(t) = [a_x sin(ω t), a_y sin(2 ω t), 0] + s(t)``, ``ω = 1 rad/s``, with the smoothing
``s(t) = s_1 e^{-t} + s_2 e^{-2t} + s_3 e^{-3t}`` whose coefficients (3,) each are chosen so
that the reference starts at rest: ``p_r(0) = ṗ_r(0) = p̈_r(0) = 0``. ``q_r = [1, 0, 0, 0]``.
Ids 1-6 of Table 4.4: ``(a_x, a_y) = (2, 1), (3, 1.5), ..., (7, 3.5)`` m.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmas.errors import InvalidConfigError

__all__ = ["TRAJECTORIES", "InfinityTrajectory", "trajectory", "TABLE_4_4_LIMITS"]

TRAJECTORIES = {1: (2.0, 1.0), 2: (3.0, 1.5), 3: (4.0, 2.0), 4: (5.0, 2.5), 5: (6.0, 3.0),
                6: (7.0, 3.5)}
"""Table 4.4: trajectory id -> (a_x, a_y) [m]."""

TABLE_4_4_LIMITS = {1: (2.8, 4.3), 2: (4.3, 6.45), 3: (5.7, 8.6), 4: (7.1, 10.8),
                    5: (8.5, 12.9), 6: (9.9, 15.0)}
"""Table 4.4: id -> (v_r,max [m/s], a_r,max [m/s²]) as printed."""


@dataclass(frozen=True)
class InfinityTrajectory:
    """The smoothed infinity-shaped reference (4.34).

    Attributes
    ----------
    a_x, a_y : float
        Amplitudes [m].
    omega : float
        Angular frequency [rad/s] (1 in the thesis).
    """

    a_x: float
    a_y: float
    omega: float = 1.0

    @property
    def smoothing(self) -> np.ndarray:
        """Coefficients ``[s_1, s_2, s_3]`` stacked as (3, 3) (rows: s_k, columns: x, y, z)."""
        # conditions on s(0), ṡ(0), s̈(0) cancel the sinusoid's value, slope and curvature
        M = np.array([[1.0, 1.0, 1.0], [-1.0, -2.0, -3.0], [1.0, 4.0, 9.0]])
        target = np.zeros((3, 3))
        target[1] = -np.array([self.a_x * self.omega, 2.0 * self.a_y * self.omega, 0.0])
        return np.linalg.solve(M, target)

    def derivatives(self, t, order: int = 3) -> np.ndarray:
        """Position and its time derivatives, shape ``(order + 1, len(t), 3)``."""
        t = np.atleast_1d(np.asarray(t, dtype=float))
        S = self.smoothing
        out = np.zeros((order + 1, t.size, 3))
        w = self.omega
        for k in range(order + 1):
            # d^k/dt^k sin(c t) = c^k sin(c t + k π/2)
            out[k, :, 0] = self.a_x * w**k * np.sin(w * t + k * np.pi / 2)
            out[k, :, 1] = self.a_y * (2 * w) ** k * np.sin(2 * w * t + k * np.pi / 2)
            for j, lam in enumerate((1.0, 2.0, 3.0)):
                out[k] += np.outer((-lam) ** k * np.exp(-lam * t), S[j])
        return out

    def position(self, t) -> np.ndarray:
        return self.derivatives(t, 0)[0]

    def velocity(self, t) -> np.ndarray:
        return self.derivatives(t, 1)[1]

    def peak_speed_accel(self, horizon: float = 4 * np.pi) -> tuple[float, float]:
        """Max speed [m/s] and acceleration [m/s²] of the smoothed reference over
        ``[0, horizon]`` (the v_r,max, a_r,max of Table 4.4 include the smoothing transient:
        e.g. 4.30 m/s² for id 1, where the bare sinusoids peak at 4.25)."""
        t = np.linspace(0.0, horizon, 40001)
        d = self.derivatives(t, 2)
        return (float(np.linalg.norm(d[1], axis=1).max()),
                float(np.linalg.norm(d[2], axis=1).max()))


def trajectory(traj_id: int) -> InfinityTrajectory:
    """Trajectory ``traj_id`` (1-6) of Table 4.4."""
    if traj_id not in TRAJECTORIES:
        raise InvalidConfigError(f"unknown trajectory id {traj_id!r}; accepted: 1-6")
    return InfinityTrajectory(*TRAJECTORIES[traj_id])
