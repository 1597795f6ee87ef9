"""Bearing-only tracking of a moving target by seekers at known positions (beyond thesis §3.3).

The thesis localizes a *static* target. :class:`BearingEKF` tracks a target with the
nearly-constant-velocity model ``x = [p, v]`` (6,) of :func:`hmas.models.target.cv_transition`
/ :func:`hmas.models.target.cv_process_noise` (acceleration noise intensity ``q`` [m²/s³]).

Measurement model. Seeker ``i`` measures the unit bearing ``b̃_i`` (perturbation model "exp"
(3.7), ``Σ_v̄_i = σ_i² I``). With ``E_i`` (3, 2) an orthonormal basis of the tangent plane of the
*predicted* bearing ``f_i(p̂) = (p̂ - p_i)/|p̂ - p_i|``, the measurement used is
``z_i = E_iᵀ b̃_i`` (2,), predicted 0, with Jacobian ``[E_iᵀ / d_i, 0]`` (2, 6) (from (3.12):
``E_iᵀ P(f_i) = E_iᵀ``) and noise ``σ_i² I_2`` (the exp model's tangent noise). The update is
the EKF one written in information form (:meth:`BearingEKF.update`).

Observability. One bearing fixes two of the three position coordinates; a constant-velocity
target seen by a *single* seeker is observable only if the seeker manoeuvres (its own motion
must not be a constant-velocity one). With two or more seekers whose bearings are not parallel
the position is fixed at every sample and the velocity follows from successive fixes: no
manoeuvre is needed. :func:`observable_now` checks the instantaneous condition (at least two
non-parallel bearings).

Consistency. :func:`nees` is the normalised estimation error squared
``(x - x̂)ᵀ P^-1 (x - x̂)``; over ``M`` independent runs its average at one time is
``χ²(6M)/M`` for a consistent filter, inside :func:`nees_band` with probability ``1 - alpha``.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import stats

from hmas.errors import InvalidInputError, MeasurementError
from hmas.estimation.localization import localize
from hmas.models.target import cv_process_noise, cv_transition

__all__ = ["BearingEKF", "TrackUpdate", "nees", "nees_band", "observable_now"]


def nees(x_true, x_est, P) -> float:
    """``(x - x̂)ᵀ P^-1 (x - x̂)`` for one state (d,) and covariance (d, d)."""
    e = np.asarray(x_true, float) - np.asarray(x_est, float)
    return float(e @ np.linalg.solve(np.asarray(P, float), e))


def nees_band(dof: int, runs: int, alpha: float = 0.05) -> tuple[float, float]:
    """Two-sided ``1 - alpha`` band of the average NEES over ``runs`` independent runs:
    ``[χ²_{α/2}(dof·runs), χ²_{1-α/2}(dof·runs)] / runs``."""
    if runs < 1 or dof < 1 or not 0 < alpha < 1:
        raise InvalidInputError(f"nees_band needs dof >= 1, runs >= 1, 0 < alpha < 1; got "
                                f"{dof}, {runs}, {alpha}")
    k = dof * runs
    return (float(stats.chi2.ppf(alpha / 2, k) / runs),
            float(stats.chi2.ppf(1 - alpha / 2, k) / runs))


def observable_now(seekers, bearings, used=None, tol: float = 1e-6) -> bool:
    """At least two usable bearings that are not parallel (``|b_i × b_j| > tol``)."""
    b = np.asarray(bearings, float)
    ok = np.all(np.isfinite(b), axis=1) if used is None else np.asarray(used, bool)
    b = b[ok]
    if b.shape[0] < 2:
        return False
    b = b / np.linalg.norm(b, axis=1, keepdims=True)
    c = np.linalg.norm(np.cross(b[:, None], b[None]), axis=2)
    return bool(np.max(c) > tol)


@dataclass(frozen=True)
class TrackUpdate:
    """What one :meth:`BearingEKF.update` did: ``used`` (n,) bool, ``nis`` (normalised
    innovation squared), ``dof`` (2 per used bearing)."""

    used: np.ndarray
    nis: float
    dof: int


@dataclass
class BearingEKF:
    """Extended Kalman filter for a nearly-constant-velocity target from bearings.

    Parameters
    ----------
    q : float
        Acceleration noise intensity [m²/s³] of the motion model.
    sigma : float or array_like (n,)
        Bearing noise standard deviation [rad] (``Σ_v̄_i = σ_i² I``).
    x, P : ndarray (6,), (6, 6), optional
        State and covariance; set by :meth:`initialize` (or give them).
    """

    q: float
    sigma: float | np.ndarray
    x: np.ndarray | None = None
    P: np.ndarray | None = None
    updates: int = field(default=0)
    _model: tuple | None = field(default=None, repr=False)

    def __post_init__(self) -> None:
        if not (np.isfinite(self.q) and self.q >= 0):
            raise InvalidInputError(f"q must be finite and >= 0 [m²/s³], got {self.q!r}")
        s = np.asarray(self.sigma, float)
        if not (np.all(np.isfinite(s)) and np.all(s > 0)):
            raise InvalidInputError(f"sigma must be finite and > 0 [rad], got {self.sigma!r}")

    def initialize(self, seekers, bearings, v_sigma: float, v0=None) -> None:
        """Start from one set of bearings: position from Algorithm 1 with its covariance
        (3.19), velocity ``v0`` (default 0) with covariance ``v_sigma² I`` [m/s].

        Raises
        ------
        MeasurementError
            Fewer than 2 usable bearings.
        """
        p_s = np.asarray(seekers, float)
        b = np.asarray(bearings, float)
        ok = np.all(np.isfinite(b), axis=1)
        if ok.sum() < 2:
            raise MeasurementError(f"tracker initialisation needs 2 usable bearings, got "
                                   f"{int(ok.sum())}")
        s = np.broadcast_to(np.asarray(self.sigma, float), (p_s.shape[0],))
        fix = localize(p_s[ok], b[ok], sigma=s[ok])
        self.x = np.concatenate([fix.estimate, np.zeros(3) if v0 is None
                                 else np.asarray(v0, float)])
        self.P = np.zeros((6, 6))
        self.P[:3, :3] = fix.covariance
        self.P[3:, 3:] = v_sigma**2 * np.eye(3)

    def predict(self, dt: float) -> None:
        """Propagate ``x``, ``P`` over ``dt`` [s] with the constant-velocity model."""
        if self._model is None or self._model[0] != dt:
            self._model = (dt, cv_transition(dt), cv_process_noise(dt, self.q))
        _, F, Q = self._model
        self.x = F @ self.x
        self.P = F @ self.P @ F.T + Q

    def update(self, seekers, bearings) -> TrackUpdate:
        """EKF update with the bearings (n, 3) of seekers at ``seekers`` (n, 3) [m]; rows that
        are NaN/inf (not seen) are skipped.

        Information form of the update of the module docstring: with ``E_i E_iᵀ = P(f_i)``,
        ``Hᵀ R^-1 H`` adds ``Σ P(f_i) / (σ_i² d_i²)`` to the position block of ``P^-1`` (the
        (3.24) sum) and ``Hᵀ R^-1 z = Σ P(f_i) b̃_i / (σ_i² d_i)``; no tangent basis is needed.
        The new covariance is computed by the Woodbury identity (one 3x3 solve, no inverse of
        ``P``).
        """
        p_s = np.asarray(seekers, float)
        b = np.asarray(bearings, float)
        n = p_s.shape[0]
        s2 = np.asarray(self.sigma, float) ** 2
        s2 = s2 if s2.ndim else np.full(n, float(s2))
        r = self.x[:3] - p_s
        d = np.sqrt((r * r).sum(axis=1))
        used = np.isfinite(b.sum(axis=1)) & (d > 1e-9)
        if not used.any():
            return TrackUpdate(used, float("nan"), 0)
        du, bu, s2u = d[used], b[used], s2[used]
        f = r[used] / du[:, None]
        bu = bu / np.sqrt((bu * bu).sum(axis=1))[:, None]
        Pb = bu - (f * bu).sum(axis=1)[:, None] * f  # P(f_i) b̃_i = E_i z_i
        w = 1.0 / (s2u * du * du)
        Hinfo = np.eye(3) * w.sum() - (f * w[:, None]).T @ f
        h = (1.0 / (s2u * du)) @ Pb
        # (P^-1 + U Hinfo Uᵀ)^-1 with U = [I3; 0] (Woodbury): one 3x3 solve
        P = self.P
        Pn = P - P[:, :3] @ Hinfo @ np.linalg.solve(np.eye(3) + P[:3, :3] @ Hinfo, P[:3, :])
        Pn = 0.5 * (Pn + Pn.T)
        dx = Pn[:, :3] @ h
        nis = float((1.0 / s2u) @ (Pb * Pb).sum(axis=1) - h @ dx[:3])
        self.x = self.x + dx
        self.P = Pn
        self.updates += 1
        return TrackUpdate(used, nis, 2 * int(used.sum()))
