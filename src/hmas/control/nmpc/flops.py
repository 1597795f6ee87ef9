"""Floating-point operation counts of the QP solved in one NMPC step (an estimate).

Both backends solve the real-time-iteration QP with HPIPM's interior-point method on the OCP
structure: each IPM iteration is one backward Riccati factorization and two
backward/forward substitutions (predictor and corrector). With the stage dimensions
``nx_k`` (state), ``nu_k`` (input), ``n_k = nu_k + nx_k`` and ``m = nx_{k+1}``, the
square-root Riccati recursion costs per stage ``k = 0..N-1``

* ``m² n_k``     : the triangular product ``L_{k+1}ᵀ [B_k A_k]`` (``trmm``),
* ``m n_k²``     : its Gram matrix, lower triangle (``syrk``),
* ``n_k³ / 3``   : the Cholesky factorization of the ``n_k × n_k`` block (``potrf``; its
  trailing ``nx_k × nx_k`` block is the next ``L_k``),

plus ``nx_N³ / 3`` at the terminal stage, and per substitution ``4 m n_k + 2 n_k²`` (two
products with ``[B_k A_k]`` and two triangular solves). Box constraints, the IPM's vector
updates (``O(n)`` per stage) and the linearization (integrator sensitivities, residual
Jacobians) are not counted, so GFLOP/s computed from a whole step time are a lower bound of
the rate inside the QP solver.

The first stage differs between backends: acados keeps ``x_0`` as a variable fixed by
bounds (``nx_0 = nx``); the casadi backend eliminates it (``nx_0 = 0``). Partial condensing
(acados ``qp_solver_cond_N < N``) changes the stage sizes; :func:`riccati_flops` then takes
the condensed dimensions.
"""

from __future__ import annotations

import numpy as np

from hmas.errors import InvalidInputError

__all__ = ["riccati_flops", "stage_riccati_flops", "qp_flops_per_iteration",
           "step_flop_summary"]


def stage_riccati_flops(nx: int, nu: int, nx_next: int, substitutions: int = 2) -> float:
    """Flops of one stage of one IPM iteration (factorization + ``substitutions`` solves).

    Parameters
    ----------
    nx, nu : int
        State and input dimension of the stage.
    nx_next : int
        State dimension of the next stage (``m``).
    substitutions : int
        Backward/forward substitutions per factorization (2: predictor and corrector).

    Returns
    -------
    float
        ``m² n + m n² + n³/3 + substitutions (4 m n + 2 n²)`` with ``n = nu + nx``.
    """
    n, m = nu + nx, nx_next
    return m * m * n + m * n * n + n**3 / 3.0 + substitutions * (4.0 * m * n + 2.0 * n * n)


def riccati_flops(nx: int, nu: int, N: int, nx0: int | None = None,
                  substitutions: int = 2) -> float:
    """Flops of one IPM iteration on an OCP QP with ``N`` stages of sizes ``(nx, nu)``.

    Parameters
    ----------
    nx, nu, N : int
        State and input dimensions and horizon (``N >= 1``).
    nx0 : int, optional
        State dimension of stage 0 (default ``nx``; 0 when ``x_0`` is eliminated).
    substitutions : int
        Substitutions per factorization (2).

    Returns
    -------
    float
        Sum of :func:`stage_riccati_flops` over the stages plus the terminal ``nx³/3`` and
        its substitutions.

    Raises
    ------
    InvalidInputError
        Negative dimensions or ``N < 1``.
    """
    if min(nx, nu) < 0 or N < 1 or (nx0 is not None and nx0 < 0):
        raise InvalidInputError(
            f"riccati_flops needs nx, nu >= 0 and N >= 1, got nx={nx}, nu={nu}, N={N}")
    first = nx if nx0 is None else nx0
    total = stage_riccati_flops(first, nu, nx, substitutions)
    total += (N - 1) * stage_riccati_flops(nx, nu, nx, substitutions)
    total += nx**3 / 3.0 + substitutions * 2.0 * nx * nx
    return float(total)


def qp_flops_per_iteration(nx: int, nu: int, N: int, backend: str) -> float:
    """:func:`riccati_flops` with the first-stage convention of ``backend``.

    Parameters
    ----------
    nx, nu, N : int
        Problem dimensions.
    backend : {"acados", "casadi"}
        ``acados`` keeps ``x_0`` in the QP (``nx_0 = nx``), ``casadi`` eliminates it.

    Returns
    -------
    float
        Flops of one IPM iteration.

    Raises
    ------
    InvalidInputError
        Unknown backend.
    """
    if backend not in ("acados", "casadi"):
        raise InvalidInputError(
            f"qp_flops_per_iteration: backend must be 'acados' or 'casadi', got {backend!r}")
    return riccati_flops(nx, nu, N, nx0=nx if backend == "acados" else 0)


def step_flop_summary(times_ms: list[float], iterations: list[int], flops_per_iter: float,
                      cpu_ms: list[float] | None = None) -> dict:
    """The flop columns of an NMPC benchmark row.

    Parameters
    ----------
    times_ms : list of float
        Wall times of the steps so far [ms].
    iterations : list of int
        QP iterations of the same steps.
    flops_per_iter : float
        Estimated flops of one QP iteration.
    cpu_ms : list of float, optional
        Thread CPU times of the same steps [ms] (a machine shared with other jobs inflates
        them much less than wall times).

    Returns
    -------
    dict
        ``qp_iter`` (mean), ``mflop_qp`` (flops of the mean step's QP / 1e6), ``gflop_s``
        (those flops over the median wall time) and, with ``cpu_ms``, ``cpu_ms`` (median)
        and ``gflop_s_cpu`` (over the median CPU time).
    """
    it = float(np.mean(iterations)) if len(iterations) else 0.0
    flops = flops_per_iter * it

    def rate(values) -> float | None:
        med = float(np.median(values)) if len(values) else float("nan")
        return round(flops / (med * 1e6), 3) if med > 0 else None

    out = {"qp_iter": round(it, 2), "mflop_qp": round(flops / 1e6, 3),
           "gflop_s": rate(times_ms)}
    if cpu_ms is not None:
        out["cpu_ms"] = round(float(np.median(cpu_ms)), 4) if len(cpu_ms) else None
        out["gflop_s_cpu"] = rate(cpu_ms)
    return out
