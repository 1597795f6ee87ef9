"""Small OCPs used by tests, ``hmas doctor`` and the NMPC benchmarks.

They are toy problems, not thesis models: a double integrator (linear), a unicycle with a
speed-scale parameter (nonlinear, parametric) and a quadrotor with thrust and body-rate
inputs (10 states, 4 inputs; the size of the landing NMPC of thesis §5.3).
"""

from __future__ import annotations

import numpy as np

from hmas.control.nmpc._symbolic import import_casadi
from hmas.control.nmpc.problem import OcpDescription

__all__ = ["double_integrator", "unicycle", "rate_quadrotor", "rate_quadrotor_reference"]


def double_integrator(N: int = 20, Ts: float = 0.1, umax: float = 1.0,
                      vmax: float = np.inf) -> OcpDescription:
    """``p̈ = u``; state ``[p, v]``, input ``[u]``; residual ``[p, v, u]``.

    Velocity bound ``|v| <= vmax`` (state index 1) when finite.
    """
    ca = import_casadi()
    idx = np.array([1]) if np.isfinite(vmax) else np.zeros(0, dtype=int)
    lim = np.full(idx.size, vmax)
    return OcpDescription(
        name="double_integrator", nx=2, nu=1,
        dynamics=lambda x, u, p: ca.vertcat(x[1], u[0]),
        residual=lambda x, u, p: ca.vertcat(x, u),
        residual_terminal=lambda x, p: x,
        ny=3, ny_terminal=2, W=np.array([10.0, 1.0, 0.1]), W_terminal=np.array([10.0, 1.0]),
        lbu=[-umax], ubu=[umax], idxbx=idx, lbx=-lim, ubx=lim, Ts=Ts, N=N,
        x_labels=("p", "v"), u_labels=("u",),
    )


def unicycle(N: int = 25, Ts: float = 0.1, integrator_steps: int = 2) -> OcpDescription:
    """Unicycle ``ẋ = s v cos θ, ẏ = s v sin θ, θ̇ = ω`` with parameter ``s`` (speed scale).

    State ``[x, y, θ]``, input ``[v, ω]`` with ``|v| <= 1``, ``|ω| <= 2``; residual
    ``[x, y, θ, v, ω]``.
    """
    ca = import_casadi()

    def f(x, u, p):
        return ca.vertcat(p[0] * u[0] * ca.cos(x[2]), p[0] * u[0] * ca.sin(x[2]), u[1])

    return OcpDescription(
        name="unicycle", nx=3, nu=2, n_params=1, dynamics=f,
        residual=lambda x, u, p: ca.vertcat(x, u),
        residual_terminal=lambda x, p: x,
        ny=5, ny_terminal=3, W=np.array([10.0, 10.0, 1.0, 0.1, 0.1]),
        W_terminal=np.array([50.0, 50.0, 5.0]),
        lbu=[-1.0, -2.0], ubu=[1.0, 2.0], Ts=Ts, N=N, integrator_steps=integrator_steps,
        x_labels=("x", "y", "theta"), u_labels=("v", "omega"),
    )


def rate_quadrotor(N: int = 50, Ts: float = 0.03, mass: float = 1.5) -> OcpDescription:
    """Quadrotor driven by collective thrust and body rates (toy of the landing NMPC size).

    State ``[p (3), v (3), q (4, scalar first)]``, input ``[f_z [N], ω (3) [rad/s]]``;
    residual ``[x, u, |q|² - 1]`` (15), terminal ``x`` (10). ``0 <= f_z <= 30``,
    ``|ω| <= 3``.
    """
    ca = import_casadi()
    g = 9.81

    def f(x, u, p):
        qw, qx, qy, qz = x[6], x[7], x[8], x[9]
        a = u[0] / mass
        acc = ca.vertcat(2 * (qw * qy + qx * qz) * a, 2 * (qy * qz - qw * qx) * a,
                         (1 - 2 * (qx**2 + qy**2)) * a - g)
        wx, wy, wz = u[1], u[2], u[3]
        qdot = 0.5 * ca.vertcat(-qx * wx - qy * wy - qz * wz, qw * wx + qy * wz - qz * wy,
                                qw * wy - qx * wz + qz * wx, qw * wz + qx * wy - qy * wx)
        return ca.vertcat(x[3:6], acc, qdot)

    W = np.concatenate([[20, 20, 40, 2, 2, 2, 1, 1, 1, 1], [0.1, 1, 1, 1], [10]])
    return OcpDescription(
        name="rate_quadrotor", nx=10, nu=4, dynamics=f,
        residual=lambda x, u, p: ca.vertcat(x, u, ca.sumsqr(x[6:10]) - 1),
        residual_terminal=lambda x, p: x,
        ny=15, ny_terminal=10, W=W, W_terminal=10 * W[:10],
        lbu=[0.0, -3, -3, -3], ubu=[30.0, 3, 3, 3], Ts=Ts, N=N,
        x_labels=("px", "py", "pz", "vx", "vy", "vz", "qw", "qx", "qy", "qz"),
        u_labels=("fz", "wx", "wy", "wz"),
    )


def rate_quadrotor_reference(desc: OcpDescription, p_ref, mass: float = 1.5):
    """Hover references at position ``p_ref`` (3,) for :func:`rate_quadrotor`.

    Returns
    -------
    yref : ndarray, shape (N, 15)
    yref_N : ndarray, shape (10,)
    """
    yN = np.zeros(10)
    yN[:3] = p_ref
    yN[6] = 1.0
    y = np.zeros(15)
    y[:10] = yN
    y[10] = mass * 9.81
    return np.tile(y, (desc.N, 1)), yN
