"""Solver-independent description of a nonlinear least-squares OCP (the NMPC "problem").

A description is built once from symbolic CasADi expressions and handed to a backend
(``hmas.control.nmpc.build_solver``), which validates it and builds a solver (acados
``SQP_RTI``, CasADi Gauss-Newton RTI with HPIPM, or IPOPT to convergence as the reference).
Weights, references, parameters and input/state bounds are run-time values: changing them
never rebuilds the solver.

Optimal control problem (multiple shooting, ``N`` intervals of ``Ts`` seconds)::

    min  Σ_{k<N} ‖y(x_k, u_k, p_k) - yref_k‖²_W  +  ‖y_N(x_N, p_N) - yref_N‖²_{W_N}
    s.t. x_{k+1} = RK4(f, x_k, u_k, p_k, Ts, integrator_steps),  x_0 = x̂
         lbu <= u_k <= ubu,   lbx <= x_k[idxbx] <= ubx  (k >= 1)

Users write ``f``, ``y`` and ``y_N`` as Python functions of CasADi ``SX`` symbols.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

import numpy as np

from hmas.errors import InvalidConfigError

__all__ = ["OcpDescription", "NmpcStep"]


@dataclass(frozen=True)
class OcpDescription:
    """A nonlinear least-squares OCP, independent of the solver that will solve it.

    Attributes
    ----------
    name : str
        Identifier (used for generated-code folders; letters, digits and ``_`` only).
    nx, nu, n_params : int
        State, input and per-stage parameter dimensions.
    dynamics : callable
        ``f(x, u, p) -> xdot`` on CasADi SX symbols (continuous time).
    residual : callable
        ``y(x, u, p) -> SX`` of length ``ny`` (stage cost residual).
    residual_terminal : callable
        ``y_N(x, p) -> SX`` of length ``ny_N``.
    ny, ny_terminal : int
        Residual lengths.
    W, W_terminal : ndarray
        Default weight matrices (ny, ny) and (ny_N, ny_N), symmetric PSD.
    lbu, ubu : ndarray, shape (nu,)
        Default input bounds.
    idxbx, lbx, ubx : ndarray
        Indices of bounded states and their default bounds (may be empty).
    Ts : float
        Sampling time [s].
    N : int
        Horizon (intervals).
    integrator_steps : int
        RK4 steps per interval.
    x_labels, u_labels : sequence of str
        Names for logs and plots.
    """

    name: str
    nx: int
    nu: int
    dynamics: Callable
    residual: Callable
    residual_terminal: Callable
    ny: int
    ny_terminal: int
    W: np.ndarray
    W_terminal: np.ndarray
    lbu: np.ndarray
    ubu: np.ndarray
    Ts: float
    N: int
    n_params: int = 0
    idxbx: np.ndarray = field(default_factory=lambda: np.zeros(0, dtype=int))
    lbx: np.ndarray = field(default_factory=lambda: np.zeros(0))
    ubx: np.ndarray = field(default_factory=lambda: np.zeros(0))
    integrator_steps: int = 1
    x_labels: Sequence[str] = ()
    u_labels: Sequence[str] = ()

    def __post_init__(self) -> None:
        if not self.name.replace("_", "").isalnum():
            raise InvalidConfigError(f"OCP name {self.name!r} must use letters, digits and _")
        for key in ("nx", "nu", "ny", "ny_terminal", "N", "integrator_steps"):
            if int(getattr(self, key)) < 1:
                raise InvalidConfigError(f"OCP {key} must be >= 1, got {getattr(self, key)}")
        if not (self.Ts > 0 and np.isfinite(self.Ts)):
            raise InvalidConfigError(f"OCP sampling time Ts must be > 0, got {self.Ts}")
        object.__setattr__(self, "W", check_weight(self.W, self.ny, "W"))
        object.__setattr__(self, "W_terminal",
                           check_weight(self.W_terminal, self.ny_terminal, "W_terminal"))
        lbu, ubu = check_bounds(self.lbu, self.ubu, self.nu, "u")
        object.__setattr__(self, "lbu", lbu)
        object.__setattr__(self, "ubu", ubu)
        idx = np.asarray(self.idxbx, dtype=int).reshape(-1)
        if idx.size and (idx.min() < 0 or idx.max() >= self.nx):
            raise InvalidConfigError(f"idxbx must index states 0..{self.nx - 1}")
        lbx, ubx = check_bounds(self.lbx, self.ubx, idx.size, "x")
        object.__setattr__(self, "idxbx", idx)
        object.__setattr__(self, "lbx", lbx)
        object.__setattr__(self, "ubx", ubx)


def check_weight(W, n: int, name: str) -> np.ndarray:
    """A symmetric PSD ``(n, n)`` weight matrix (a length-``n`` vector means its diagonal)."""
    W = np.asarray(W, dtype=float)
    if W.ndim == 1 and W.shape == (n,):
        W = np.diag(W)
    if W.shape != (n, n):
        raise InvalidConfigError(f"{name} must be shaped ({n}, {n}) or ({n},), got {W.shape}")
    if not np.all(np.isfinite(W)):
        raise InvalidConfigError(f"{name} contains NaN or inf")
    if not np.allclose(W, W.T, atol=1e-12):
        raise InvalidConfigError(f"{name} must be symmetric")
    if np.linalg.eigvalsh(W).min() < -1e-10:
        raise InvalidConfigError(f"{name} must be positive semi-definite")
    return W


def check_bounds(lb, ub, n: int, name: str) -> tuple[np.ndarray, np.ndarray]:
    """Bounds of length ``n`` with ``lb <= ub`` (±inf allowed)."""
    lb = np.asarray(lb, dtype=float).reshape(-1)
    ub = np.asarray(ub, dtype=float).reshape(-1)
    if lb.shape != (n,) or ub.shape != (n,):
        raise InvalidConfigError(
            f"bounds on {name} must have length {n}, got {lb.shape[0]} and {ub.shape[0]}"
        )
    if np.any(np.isnan(lb)) or np.any(np.isnan(ub)) or np.any(lb > ub):
        raise InvalidConfigError(f"bounds on {name} must satisfy lb <= ub without NaN")
    return lb, ub


@dataclass
class NmpcStep:
    """Result of one NMPC step (one RTI iteration, or a converged solve for IPOPT).

    Attributes
    ----------
    u0 : ndarray, shape (nu,)
        First input to apply (the shifted previous solution after a failure).
    X : ndarray, shape (N+1, nx)
        Predicted states.
    U : ndarray, shape (N, nu)
        Predicted inputs.
    status : int
        0 on success; backend-specific code otherwise.
    solve_time_s : float
        Wall time of the step [s].
    fallback : bool
        True when the solver failed and ``u0`` comes from the shifted previous solution.
    message : str
        Backend status text.
    """

    u0: np.ndarray
    X: np.ndarray
    U: np.ndarray
    status: int
    solve_time_s: float
    fallback: bool = False
    message: str = ""
