"""The initial barrier parameter of each RTI QP, chosen from the warm start.

HPIPM, the interior-point QP solver of the ``casadi`` and ``acados`` backends, starts every
QP at the barrier (complementarity) parameter ``mu0``. The RTI QP's variables are deviations
from the shifted previous solution, so the IPM starts at that guess. When the guess keeps
every bounded variable well inside its bounds, the solution usually has no active bound and a
small ``mu0`` converges in fewer iterations; when a bound is (nearly) active, a small
``mu0`` starts the IPM with a tiny multiplier on a constraint that needs a large one, and it
takes *more* iterations. Measured on the tilting NMPC (N = 30, acados, one process, the
same states fed to both solvers): trajectory 2 with ``mu0 = 1e-3`` on every QP needed 2.5
HPIPM iterations per QP against 4.3 with acados' ``mu0 = 1``, trajectory 6 (bounds active at
every sample) 12.7 against 8.9.

:class:`ClearGuessRule` therefore uses the small value only for a QP whose guess is *clear*:
every bounded entry of ``U`` and of ``X[1:]`` lies farther than ``margin`` times its bound
range (or ``margin`` when a side is unbounded) from each finite bound. Every other QP, and
the re-solve of a QP that failed with the small value, uses the backend's default.
"""

from __future__ import annotations

import numpy as np

from hmas.errors import InvalidConfigError

__all__ = ["MU0_CLEAR", "CLEAR_MARGIN", "clear_thresholds", "check_positive", "ClearGuessRule"]

MU0_CLEAR = 1e-3
"""``mu0`` of a QP whose guess is clear of every bound (default of the ``qp_mu0_clear``
option)."""

CLEAR_MARGIN = 0.01
"""Distance from a bound, as a fraction of the bound's range, below which a guess is not
clear (default of the ``clear_margin`` option)."""


def clear_thresholds(lb: np.ndarray, ub: np.ndarray,
                     margin: float) -> tuple[np.ndarray, np.ndarray]:
    """Thresholds ``lo < v < hi`` of a clear value: ``margin`` of the range inside each bound.

    Parameters
    ----------
    lb, ub : ndarray, shape (n,)
        Bounds (``±inf`` where unbounded).
    margin : float
        Fraction of ``ub - lb`` (absolute when a side is infinite).

    Returns
    -------
    lo, hi : ndarray, shape (n,)
        ``-inf`` / ``+inf`` where the side is unbounded.
    """
    lb = np.asarray(lb, dtype=float)
    ub = np.asarray(ub, dtype=float)
    rng = ub - lb
    scale = margin * np.where(np.isfinite(rng), rng, 1.0)
    return lb + scale, ub - scale


def check_positive(value, name: str, upper: float | None = None) -> float:
    """``value`` as a finite float in ``(0, upper)``, else :class:`InvalidConfigError`."""
    try:
        v = float(value)
    except (TypeError, ValueError):
        v = float("nan")
    if not (np.isfinite(v) and v > 0 and (upper is None or v < upper)):
        bound = f" and < {upper:g}" if upper is not None else ""
        raise InvalidConfigError(f"option {name} must be a finite number > 0{bound}, "
                                 f"got {value!r}")
    return v


class ClearGuessRule:
    """Decides, per QP, whether the warm start is clear of the bounds (see the module).

    Parameters
    ----------
    mu0_clear : float or None
        ``mu0`` of a clear QP (``None`` turns the rule off: :meth:`mu0` always returns
        ``None``).
    margin : float
        :data:`CLEAR_MARGIN` by default; in ``(0, 0.5)``.
    """

    def __init__(self, mu0_clear: float | None = MU0_CLEAR, margin: float = CLEAR_MARGIN):
        self.mu0_clear = None if mu0_clear is None else check_positive(mu0_clear, "qp_mu0_clear")
        self.margin = check_positive(margin, "clear_margin", 0.5)
        self._key: tuple | None = None
        self._thr: tuple = ()
        self._cols: tuple | None = None

    def _thresholds(self, lbu, ubu, lbx, ubx) -> tuple:
        """``(ulo, uhi, xlo, xhi)``, recomputed only when a bound array is replaced."""
        key = self._key
        if key is None or not (key[0] is lbu and key[1] is ubu and key[2] is lbx
                               and key[3] is ubx):
            self._key = (lbu, ubu, lbx, ubx)
            self._thr = (*clear_thresholds(lbu, ubu, self.margin),
                         *clear_thresholds(lbx, ubx, self.margin))
        return self._thr

    def clear(self, U: np.ndarray, Xb: np.ndarray, lbu, ubu, lbx, ubx) -> bool:
        """Whether ``U`` (N, nu) and the bounded states ``Xb`` (N, nbx) are clear.

        The bound arrays are compared by identity to reuse the thresholds: pass the
        solver's own arrays (a new array, as :meth:`NmpcSolver.set_bounds` makes, renews
        them).
        """
        ulo, uhi, xlo, xhi = self._thresholds(lbu, ubu, lbx, ubx)
        return bool((U > ulo).all() and (U < uhi).all()
                    and (Xb > xlo).all() and (Xb < xhi).all())

    def mu0(self, solver) -> float | None:
        """``mu0_clear`` when the guess of ``solver`` (an :class:`NmpcSolver`) is clear,
        else ``None`` (use the default)."""
        if self.mu0_clear is None:
            return None
        idx = solver.desc.idxbx
        if self._cols is None or self._cols[0] is not idx:
            self._cols = (idx, _columns(idx))
        if self.clear(solver.U, solver.X[1:, self._cols[1]], solver.lbu, solver.ubu,
                      solver.lbx, solver.ubx):
            return self.mu0_clear
        return None


def _columns(idx: np.ndarray) -> slice | np.ndarray:
    """``idx`` as a slice when it is a contiguous increasing range (a view, no copy)."""
    idx = np.asarray(idx)
    if idx.size and np.array_equal(idx, np.arange(idx[0], idx[0] + idx.size)):
        return slice(int(idx[0]), int(idx[0]) + idx.size)
    return idx
