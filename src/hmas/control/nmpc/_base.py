"""Backend-independent parts of a built NMPC solver: input checks, warm start, fallback, stats.

Every backend subclasses :class:`NmpcSolver` and implements :meth:`NmpcSolver._solve`, which
improves the stored guess ``(X, U)`` (one RTI iteration, or a converged solve) and reports a
status. Everything the caller sees (shapes, errors, the fallback rule, statistics, the fault
hook) lives here, so all backends behave the same way.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from hmas.control.nmpc.problem import NmpcStep, OcpDescription, check_bounds, check_weight
from hmas.errors import InvalidConfigError, InvalidInputError

__all__ = ["NmpcSolver", "SolveOutcome", "as_matrix", "check_options", "shift_trajectory"]


@dataclass
class SolveOutcome:
    """What a backend's ``_solve`` returns.

    ``X`` (N+1, nx) and ``U`` (N, nu) are the new iterate (ignored unless ``status == 0``);
    ``status`` 0 means success; ``message`` is the backend's text.
    """

    X: np.ndarray
    U: np.ndarray
    status: int
    message: str = ""
    iterations: int = 0


def check_options(options: dict | None, accepted: set[str], backend: str) -> dict:
    """A copy of a backend's ``options``; unknown keys raise :class:`InvalidConfigError`
    listing the accepted ones."""
    opts = dict(options or {})
    unknown = set(opts) - set(accepted)
    if unknown:
        raise InvalidConfigError(
            f"unknown {backend} backend option(s) {sorted(unknown)}; accepted: {sorted(accepted)}"
        )
    return opts


def as_matrix(a, shape: tuple[int, ...], name: str, finite: bool = True) -> np.ndarray:
    """A float array of exactly ``shape`` (finite unless ``finite=False``), else a typed error."""
    try:
        arr = np.asarray(a, dtype=float)
    except (TypeError, ValueError) as exc:
        raise InvalidInputError(f"{name} must be a numeric array shaped {shape}") from exc
    if arr.shape != shape:
        raise InvalidInputError(f"{name} must be shaped {shape}, got {arr.shape}")
    if finite and not np.all(np.isfinite(arr)):
        raise InvalidInputError(f"{name} contains NaN or inf")
    return arr


def shift_trajectory(X: np.ndarray, U: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Shift a predicted trajectory by one interval, repeating the last state and input.

    Parameters
    ----------
    X : ndarray, shape (N+1, nx)
    U : ndarray, shape (N, nu)

    Returns
    -------
    (X, U) shifted copies of the same shapes.
    """
    Xs = np.empty_like(X)
    Us = np.empty_like(U)
    Xs[:-1] = X[1:]
    Xs[-1] = X[-1]
    Us[:-1] = U[1:]
    Us[-1] = U[-1]
    return Xs, Us


class NmpcSolver:
    """A built NMPC solver (the common interface of every backend).

    Build one with :func:`hmas.control.nmpc.build_solver`; then call :meth:`step` once per
    controller sample. Weights and bounds may change between steps (:meth:`set_weights`,
    :meth:`set_bounds`) without rebuilding anything.

    Attributes
    ----------
    desc : OcpDescription
        The problem this solver was built from.
    backend : str
        ``"casadi"``, ``"acados"`` or ``"ipopt"``.
    stats : dict
        ``steps`` (int), ``fallbacks`` (int), ``solve_times_s`` (list of float, one per step,
        wall time of :meth:`step` [s]), ``statuses`` (list of int), ``iterations`` (list of
        int: QP/NLP iterations per step).
    """

    backend = "base"

    def __init__(self, desc: OcpDescription, options: dict | None = None) -> None:
        if not isinstance(desc, OcpDescription):
            raise InvalidConfigError(
                f"build_solver needs an OcpDescription, got {type(desc).__name__}"
            )
        self.desc = desc
        self.options = dict(options or {})
        self.shift = bool(self.options.pop("shift", True))
        N, nx, nu = desc.N, desc.nx, desc.nu
        self.W = desc.W.copy()
        self.W_terminal = desc.W_terminal.copy()
        self.lbu = desc.lbu.copy()
        self.ubu = desc.ubu.copy()
        self.lbx = desc.lbx.copy()
        self.ubx = desc.ubx.copy()
        self.X = np.zeros((N + 1, nx))
        self.U = np.zeros((N, nu))
        self._initialized = False
        self._faults = 0
        self.stats: dict = {}
        self._reset_stats()
        self.reset()

    # ------------------------------------------------------------------ run-time settings
    def set_weights(self, W=None, W_terminal=None) -> None:
        """Change the stage and/or terminal weight matrices (no rebuild).

        Parameters
        ----------
        W : array_like, shape (ny, ny) or (ny,), optional
            Stage weight (a vector means its diagonal). ``None`` keeps the current one.
        W_terminal : array_like, shape (ny_N, ny_N) or (ny_N,), optional
            Terminal weight.

        Raises
        ------
        InvalidConfigError
            Wrong shape, NaN, not symmetric or not positive semi-definite.
        """
        if W is not None:
            self.W = check_weight(W, self.desc.ny, "W")
        if W_terminal is not None:
            self.W_terminal = check_weight(W_terminal, self.desc.ny_terminal, "W_terminal")

    def set_bounds(self, lbu=None, ubu=None, lbx=None, ubx=None) -> None:
        """Change input bounds (nu,) and/or bounds of the states ``desc.idxbx`` (no rebuild).

        ``None`` keeps the current value; ±inf is allowed.

        Raises
        ------
        InvalidConfigError
            Wrong length, NaN or ``lb > ub``.
        """
        lbu = self.lbu if lbu is None else lbu
        ubu = self.ubu if ubu is None else ubu
        lbx = self.lbx if lbx is None else lbx
        ubx = self.ubx if ubx is None else ubx
        self.lbu, self.ubu = check_bounds(lbu, ubu, self.desc.nu, "u")
        self.lbx, self.ubx = check_bounds(lbx, ubx, self.desc.idxbx.size, "x")

    def reset(self, X_guess=None, U_guess=None) -> None:
        """Forget the warm start; optionally set a new initial guess.

        Parameters
        ----------
        X_guess : array_like, shape (N+1, nx), optional
            State guess; default: the first ``x0`` given to :meth:`step`, repeated.
        U_guess : array_like, shape (N, nu), optional
            Input guess; default: zeros clipped into the input bounds.
        """
        N, nx, nu = self.desc.N, self.desc.nx, self.desc.nu
        if U_guess is None:
            self.U = np.tile(np.clip(np.zeros(nu), self.lbu, self.ubu), (N, 1))
        else:
            self.U = as_matrix(U_guess, (N, nu), "U_guess").copy()
        if X_guess is None:
            self._initialized = False
            self.X = np.zeros((N + 1, nx))
        else:
            self.X = as_matrix(X_guess, (N + 1, nx), "X_guess").copy()
            self._initialized = True
        self._reset_backend()

    def inject_fault(self, n: int = 1) -> None:
        """Test hook: the next ``n`` steps report a failure (status 4) and fall back."""
        if int(n) < 0:
            raise InvalidInputError(f"inject_fault needs n >= 0, got {n}")
        self._faults += int(n)

    def _reset_stats(self) -> None:
        self.stats = {
            "steps": 0,
            "fallbacks": 0,
            "solve_times_s": [],
            "statuses": [],
            "iterations": [],
            "clear_qps": 0,
            "clear_retries": 0,
        }

    def _count(self, key: str) -> None:
        """Add one to the integer statistic ``key`` (backend counters such as
        ``clear_qps``: QPs started from the small barrier of
        :class:`hmas.control.nmpc.barrier.ClearGuessRule`, ``clear_retries``: those that
        failed and were solved again from the default one)."""
        self.stats[key] = self.stats.get(key, 0) + 1

    # ------------------------------------------------------------------ the step
    def step(self, x0, yref, yref_N, params=None) -> NmpcStep:
        """One NMPC sample: improve the warm-started solution and return the first input.

        Parameters
        ----------
        x0 : array_like, shape (nx,)
            Current state estimate.
        yref : array_like, shape (N, ny)
            Stage residual references.
        yref_N : array_like, shape (ny_N,)
            Terminal residual reference.
        params : array_like, shape (N+1, n_params), optional
            Per-stage parameters; ``None`` means zeros.

        Returns
        -------
        NmpcStep
            ``u0`` (nu,), predictions ``X`` (N+1, nx) and ``U`` (N, nu), ``status`` (0 on
            success), ``solve_time_s``, ``fallback`` and ``message``. A failed solve (QP or NLP
            status not success, NaN, exception, injected fault) never raises: the shifted
            previous solution is returned with ``fallback=True`` and counted in ``stats``.
            Status codes: 0 success, 1 QP/NLP failure, 2 NaN in the solution, 3 exception
            in the backend, 4 injected fault, 5 NaN/inf in the inputs (a diverged estimate
            must not crash a loop either; nothing is solved and ``message`` names the input).

        Raises
        ------
        InvalidInputError
            Wrong shapes (checked before anything is solved).
        """
        d = self.desc
        t0 = time.perf_counter()
        x0 = as_matrix(x0, (d.nx,), "x0", finite=False)
        yref = as_matrix(yref, (d.N, d.ny), "yref", finite=False)
        yref_N = as_matrix(yref_N, (d.ny_terminal,), "yref_N", finite=False)
        if params is None:
            P = np.zeros((d.N + 1, d.n_params))
        else:
            P = as_matrix(params, (d.N + 1, d.n_params), "params", finite=False)
        bad = [name for name, a in (("x0", x0), ("yref", yref), ("yref_N", yref_N),
                                    ("params", P)) if not np.isfinite(a).all()]

        if not self._initialized:
            if bad:  # nothing to start from yet: a guess with the NaN entries zeroed
                x0 = np.where(np.isfinite(x0), x0, 0.0)
            self.X = np.tile(x0, (d.N + 1, 1))
            self._initialized = True
        elif self.shift:
            self.X, self.U = shift_trajectory(self.X, self.U)
        if not bad:
            self.X[0] = x0

        if bad:
            out = SolveOutcome(self.X, self.U, 5, f"non-finite input: {', '.join(bad)}")
        elif self._faults > 0:
            self._faults -= 1
            out = SolveOutcome(self.X, self.U, 4, "injected fault")
        else:
            try:
                out = self._solve(x0, yref, yref_N, P)
            except Exception as exc:  # noqa: BLE001 - a solver failure must never crash a loop
                out = SolveOutcome(self.X, self.U, 3, f"exception: {exc}")
            if out.status == 0 and not (np.isfinite(out.X).all() and np.isfinite(out.U).all()):
                out = SolveOutcome(self.X, self.U, 2, "NaN in the solution")

        fallback = out.status != 0
        if not fallback:
            self.X = np.array(out.X, dtype=float)
            self.U = np.array(out.U, dtype=float)
            self.X[0] = x0
        dt = time.perf_counter() - t0
        st = self.stats
        st["steps"] += 1
        st["fallbacks"] += int(fallback)
        st["solve_times_s"].append(dt)
        st["statuses"].append(int(out.status))
        st["iterations"].append(int(out.iterations))
        return NmpcStep(
            u0=self.U[0].copy(),
            X=self.X.copy(),
            U=self.U.copy(),
            status=int(out.status),
            solve_time_s=dt,
            fallback=fallback,
            message=out.message or ("success" if not fallback else "failure"),
        )

    # ------------------------------------------------------------------ backend hooks
    def _reset_backend(self) -> None:
        """Clear backend warm-start data (multipliers, ...)."""

    def _solve(self, x0: np.ndarray, yref: np.ndarray, yref_N: np.ndarray,
               P: np.ndarray) -> SolveOutcome:  # pragma: no cover - abstract
        raise NotImplementedError
