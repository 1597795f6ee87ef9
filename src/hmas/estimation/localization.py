"""Bearing-only localization of a static target by seekers that know their positions (§3.3).

The maths of thesis chapter 3, as pure array functions, plus two solvers of (3.11):

* :func:`iwls` / :func:`localize` -- Algorithm 1 for one set of measurements, written literally
  with the stacked Jacobian ``F_S`` (3n x 3) of (3.12) and the full weight ``W`` (3n x 3n). This
  is the reference implementation and the public entry point on user data: bad input raises a
  typed :mod:`hmas.errors` exception.
* :func:`localize_batch` -- the same iteration for many independent trials at once (Monte Carlo
  draws, many targets), written with the per-seeker sums ``F_S^T W F_S = Σ P_i W_i P_i / d_i²``
  over arrays shaped ``(N, n, 3)``. A degenerate trial does not stop the batch: it gets a
  status code (:data:`STATUS`), ``converged = False`` and a NaN estimate, and
  :meth:`BatchLocalizationResult.errors` / :meth:`BatchLocalizationResult.raise_for_status`
  say what went wrong and where.

Conventions
-----------
* Bearings are unit vectors from seeker to target, ``b_i = (p_t - p_i) / |p_t - p_i|`` (3.2).
  Measured bearings are normalised on input (any non-zero length is accepted).
* Noise: either ``sigma`` [rad] (scalar or one per seeker, ``Σ_v̄_i = σ_i² I``) or ``cov``
  ``Σ_v̄`` [rad²] (3x3, or one 3x3 per seeker). Following (3.25) the weight is
  ``W = blockdiag(Σ_v̄_i)^-1``, and the covariance reported is (3.19) with ``Σ_n ≈ Σ_v̄``.
  σ = 1° means ``Σ_v̄ = (π/180)² I`` (docs/errata.md#bearing-noise-variance).
* Iterations (Algorithm 1, with the errata of line 3: ``Δb = b̃_S - f_S(p̂)``): the count is the
  number of updates ``p̂ <- p̂ + Δp̂`` performed, *including* the last one, whose norm is below
  ``eps``. Stopping rule: stop as soon as ``|Δp̂| <= eps`` (converged) or after ``max_iter``
  updates (not converged). The returned estimate includes the last update.
* Initialisation: the point closest to all measured lines (3.16)-(3.17) (errata of (3.15)),
  ``p0 = A^-1 y``, ``A = Σ P(b̃_i)``, ``y = Σ P(b̃_i) p_i``; or a warm start ``initial=``.
* In front of every seeker: (3.11) uses the projectors ``P(b̃_i)``, which do not see the sign
  of a bearing, so the iteration also "converges" when bearings point away from the target
  (all reversed: the true target is found as if nothing were wrong). After the iteration the
  estimate is checked to lie in front of each seeker, ``b̃_i · (p̂ - p_i) > 0``; if not,
  :attr:`LocalizationResult.behind` lists the seekers and ``converged`` is False (batch:
  status 7, no estimate).
"""

from __future__ import annotations

import weakref
from dataclasses import dataclass, field

import numpy as np

from hmas.errors import (
    DegenerateGeometryError,
    InvalidInputError,
    MeasurementError,
    SolverError,
)
from hmas.geometry.sphere import normalize

__all__ = [
    "STATUS",
    "LocalizationResult",
    "BatchLocalizationResult",
    "noise_covariances",
    "isotropic_sigmas",
    "bearing_function",
    "bearing_jacobian",
    "line_initialization",
    "information_matrix",
    "theoretical_covariance",
    "sandwich_covariance",
    "reward_J",
    "reward_J_closed_form",
    "condition_number",
    "covariance_ellipsoid",
    "theta_M",
    "iwls",
    "localize",
    "localize_batch",
]

STATUS: dict[int, str] = {
    0: "converged",
    1: "iteration cap reached before |Δp| <= eps (not converged; estimate kept)",
    2: "invalid input: NaN/inf seeker position or bearing, or a zero-length bearing",
    3: "all bearings are parallel: A = Σ P(b_i) is singular, the lines do not fix a point",
    4: "the estimate reached a seeker position (a seeker on the target has no bearing)",
    5: "information matrix F_S^T W F_S became singular at the estimate",
    6: "the iteration diverged (non-finite estimate)",
    7: "the estimate lies behind a seeker (its measured bearing points away from it: "
       "reversed or wrong bearings)",
}
"""Per-trial status codes of :func:`localize_batch` (0 and 1 keep an estimate, >= 2 give NaN)."""

_ZERO_BEARING = 1e-12  # bearings shorter than this are "zero-length"
_COLLINEAR_TOL = 1e-12  # λ_min(A) / n below this: all bearings parallel
_SINGULAR_TOL = 1e-13  # λ_min(H) / λ_max(H) below this: information matrix singular


def _on_seeker_tol(seekers: np.ndarray) -> float:
    """Distance [m] below which an estimate is taken to sit on a seeker (scale-aware)."""
    return 1e-9 * (1.0 + float(np.max(np.abs(seekers))))


# ---------------------------------------------------------------------------------------------
# input handling
# ---------------------------------------------------------------------------------------------


def _float_array(x, name: str, shape: str) -> np.ndarray:
    """``x`` as a float array; strings, ragged lists and objects are typed errors."""
    if isinstance(x, (str, bytes)):
        raise InvalidInputError(f"{name} must be an array of numbers shaped {shape}, got a "
                                f"string {x!r:.40}")
    try:
        return np.asarray(x, dtype=float)
    except (TypeError, ValueError) as err:
        raise InvalidInputError(
            f"{name} must be an array of numbers shaped {shape}: {err}") from err


def _check_scalar(value, name: str, unit: str) -> float:
    """A finite number > 0 (``eps``), typed error otherwise."""
    if isinstance(value, bool) or not isinstance(value, (int, float, np.integer, np.floating)):
        raise InvalidInputError(f"{name} must be a finite number > 0 [{unit}], got {value!r}")
    if not (np.isfinite(value) and value > 0):
        raise InvalidInputError(f"{name} must be finite and > 0 [{unit}], got {value}")
    return float(value)


def _behind(estimate: np.ndarray, seekers: np.ndarray, bearings: np.ndarray) -> tuple:
    """Seekers whose measured bearing points away from the estimate."""
    ahead = np.einsum("ni,ni->n", bearings, estimate[None, :] - seekers)
    return tuple(int(i) for i in np.flatnonzero(ahead <= 0.0))


def _as_seekers(seekers, name: str = "seekers") -> np.ndarray:
    p = _float_array(seekers, name, "(n, 3) [m]")
    if p.ndim != 2 or p.shape[1] != 3:
        raise InvalidInputError(f"{name} must be shaped (n, 3) [m], got {p.shape}")
    if p.shape[0] < 2:
        raise InvalidInputError(
            f"at least 2 seekers are needed to localize a target from bearings, got {p.shape[0]}"
        )
    if not np.all(np.isfinite(p)):
        bad = np.flatnonzero(~np.all(np.isfinite(p), axis=1)).tolist()
        raise InvalidInputError(f"{name} contains NaN or inf (rows {bad}); only finite values")
    return p


def _as_bearings(bearings, n: int) -> np.ndarray:
    b = _float_array(bearings, "bearings", f"({n}, 3)")
    if b.shape != (n, 3):
        raise InvalidInputError(
            f"bearings must be shaped (n, 3) = ({n}, 3) like the seekers, got {b.shape}"
        )
    if not np.all(np.isfinite(b)):
        bad = np.flatnonzero(~np.all(np.isfinite(b), axis=1)).tolist()
        raise MeasurementError(f"bearings of seekers {bad} contain NaN or inf")
    nb = np.linalg.norm(b, axis=1)
    if np.any(nb <= _ZERO_BEARING):
        bad = np.flatnonzero(nb <= _ZERO_BEARING).tolist()
        raise MeasurementError(
            f"bearings of seekers {bad} have zero length; a bearing must be a non-zero direction"
        )
    return b / nb[:, None]


def noise_covariances(n: int, sigma=None, cov=None) -> np.ndarray:
    """Per-seeker ambient noise covariances ``Σ_v̄_i`` [rad²], shape ``(n, 3, 3)``.

    Parameters
    ----------
    n : int
        Number of seekers.
    sigma : float or array_like (n,), optional
        Standard deviation(s) [rad]: ``Σ_v̄_i = σ_i² I`` (the thesis case, (3.24)).
    cov : array_like (3, 3) or (n, 3, 3), optional
        Symmetric positive definite ``Σ_v̄`` [rad²]. Exactly one of ``sigma``/``cov``.

    Raises
    ------
    InvalidInputError
        Neither or both given, wrong shape, non-finite, not symmetric positive definite.
    """
    if sigma is None and _trusted(cov, n):
        return cov
    if (sigma is None) == (cov is None):
        raise InvalidInputError(
            "give exactly one noise description: sigma [rad] (scalar or one per seeker) or "
            "cov [rad²] (3x3 or (n, 3, 3))"
        )
    if sigma is not None:
        s = _float_array(sigma, "sigma", f"a scalar or ({n},) [rad]")
        if s.ndim == 0:
            s = np.full(n, float(s))
        if s.shape != (n,):
            raise InvalidInputError(f"sigma must be a scalar or shaped ({n},), got {s.shape}")
        if not np.all(np.isfinite(s)) or np.any(s <= 0):
            raise InvalidInputError(f"sigma must be finite and > 0 [rad], got {s}")
        return s[:, None, None] ** 2 * np.eye(3)
    C = _float_array(cov, "cov", f"(3, 3) or ({n}, 3, 3) [rad²]")
    if C.shape == (3, 3):
        C = np.broadcast_to(C, (n, 3, 3)).copy()
    if C.shape != (n, 3, 3):
        raise InvalidInputError(f"cov must be shaped (3, 3) or ({n}, 3, 3), got {C.shape}")
    if not np.all(np.isfinite(C)):
        raise InvalidInputError("cov contains NaN or inf")
    if not np.allclose(C, np.swapaxes(C, -1, -2), rtol=1e-10, atol=1e-15):
        raise InvalidInputError("cov must be symmetric")
    w = np.linalg.eigvalsh(C)
    if np.any(w <= 0):
        raise InvalidInputError(
            "cov must be positive definite (W = Σ_v̄^-1 is the weight of (3.11)); smallest "
            f"eigenvalue {w.min():.3g}"
        )
    if C is cov and not C.flags.writeable and C.base is None:  # owns its data: cannot change
        _CHECKED[id(C)] = C
    return C


_CHECKED: weakref.WeakValueDictionary = weakref.WeakValueDictionary()
"""Read-only ``(n, 3, 3)`` covariance arrays owning their data that passed
:func:`noise_covariances` (by id; an entry dies with its array). Such an array cannot change,
so it is not checked again: the closed loops pass the same ``Σ_v̄`` to every call of every
sample."""


def _trusted(cov, n: int) -> bool:
    """``cov`` is a read-only array of shape (n, 3, 3) already checked."""
    return (isinstance(cov, np.ndarray) and _CHECKED.get(id(cov)) is cov
            and not cov.flags.writeable and cov.shape == (n, 3, 3))


def isotropic_sigmas(C: np.ndarray) -> np.ndarray | None:
    """σ_i if every ``C_i`` is ``σ_i² I`` (to rounding), else ``None``."""
    s2 = np.trace(C, axis1=-2, axis2=-1) / 3.0
    if np.allclose(C, s2[..., None, None] * np.eye(3), rtol=1e-12, atol=0.0):
        return np.sqrt(s2)
    return None


# ---------------------------------------------------------------------------------------------
# the maths (vectorised over leading axes)
# ---------------------------------------------------------------------------------------------


def _bearings_and_distances(p, seekers) -> tuple[np.ndarray, np.ndarray]:
    try:
        pa, sa = np.asarray(p, dtype=float), np.asarray(seekers, dtype=float)
    except (TypeError, ValueError) as err:
        raise InvalidInputError(f"positions must be numbers [m] ({err})") from err
    if pa.ndim < 1 or pa.shape[-1] != 3 or sa.ndim < 2 or sa.shape[-1] != 3:
        raise InvalidInputError(
            f"the point must be shaped (..., 3) and the seekers (n, 3) or (..., n, 3) [m], "
            f"got {pa.shape} and {sa.shape}")
    r = pa[..., None, :] - sa
    d = np.linalg.norm(r, axis=-1)
    return r / np.where(d > 0, d, 1.0)[..., None], d


def bearing_function(p, seekers) -> np.ndarray:
    """``f_S(p)``: unit bearings from each seeker to the point ``p`` (3.2), (3.10).

    Parameters
    ----------
    p : array_like, shape (..., 3)
        Candidate target position(s) [m].
    seekers : array_like, shape (n, 3) or (..., n, 3)
        Seeker positions [m].

    Returns
    -------
    ndarray, shape (..., n, 3)

    Raises
    ------
    DegenerateGeometryError
        If ``p`` coincides with a seeker (the bearing is undefined).
    InvalidInputError
        If ``p`` or a seeker position is NaN or inf.
    """
    return _checked_bearings(p, seekers)[0]


def _checked_bearings(p, seekers) -> tuple[np.ndarray, np.ndarray]:
    """:func:`bearing_function` and the distances ``|p - p_i|`` (..., n) of one computation."""
    b, d = _bearings_and_distances(p, seekers)
    if not np.isfinite(d).all():
        raise InvalidInputError(
            "bearing function needs finite positions: the point or a seeker is NaN or inf")
    if (d <= 1e-12).any():
        raise DegenerateGeometryError(
            "bearing function undefined: the point coincides with a seeker position"
        )
    return b, d


def bearing_jacobian(p, seekers) -> np.ndarray:
    """Closed-form Jacobian (3.12): ``F_S(p) = [P(f_i(p)) / |p - p_i|]_i`` stacked.

    Parameters
    ----------
    p : array_like, shape (..., 3)
    seekers : array_like, shape (n, 3) or (..., n, 3)

    Returns
    -------
    ndarray, shape (..., 3n, 3)
        Rows ``3i:3i+3`` are ``∂f_i/∂p`` [1/m].
    """
    return _jacobian_from(*_checked_bearings(p, seekers))


def _jacobian_from(b: np.ndarray, d: np.ndarray) -> np.ndarray:
    """(3.12) from the bearings (..., n, 3) and distances (..., n) at ``p``."""
    P = np.eye(3) - b[..., :, None] * b[..., None, :]
    F = P / d[..., None, None]
    return F.reshape(F.shape[:-3] + (3 * F.shape[-3], 3))


def _line_system(seekers, bearings) -> tuple[np.ndarray, np.ndarray]:
    b = np.asarray(bearings, dtype=float)
    P = np.eye(3) - b[..., :, None] * b[..., None, :]
    A = P.sum(axis=-3)
    y = np.einsum("...nij,...nj->...i", P, np.broadcast_to(seekers, b.shape)).copy()
    return A, y


def _collinear_message(bearings: np.ndarray, lam_min: float) -> str:
    n = bearings.shape[0]
    d = bearings[0]
    ang = np.degrees(np.arccos(np.clip(np.abs(bearings @ d), 0.0, 1.0)))
    return (
        f"all {n} bearings (seekers {list(range(n))}) are parallel to ±{np.round(d, 6).tolist()} "
        f"(largest angle to the first: {ang.max():.3g} deg), so A = Σ P(b_i) of (3.17) is "
        f"singular (λ_min = {lam_min:.3g}) and the target's position along that direction is "
        "not determined; at least two non-parallel bearings are needed"
    )


def line_initialization(seekers, bearings) -> np.ndarray:
    """Point closest to the measured lines, (3.16)-(3.17): ``p0 = A^-1 y``.

    Parameters
    ----------
    seekers : array_like, shape (n, 3)
        Seeker positions [m].
    bearings : array_like, shape (n, 3)
        Measured bearings (normalised here).

    Returns
    -------
    ndarray, shape (3,)

    Raises
    ------
    DegenerateGeometryError
        All bearings parallel (A singular); the message names the common direction.
    """
    p = _as_seekers(seekers)
    b = _as_bearings(bearings, p.shape[0])
    A, y = _line_system(p, b)
    lam = np.linalg.eigvalsh(A)
    if lam[0] <= _COLLINEAR_TOL * p.shape[0]:
        raise DegenerateGeometryError(_collinear_message(b, float(lam[0])))
    return np.linalg.solve(A, y)


def _weights(C: np.ndarray) -> np.ndarray:
    """``W_i = Σ_v̄_i^-1`` (n, 3, 3); kept for a checked read-only ``C`` (same numbers)."""
    if _trusted(C, C.shape[0]):
        W = _WEIGHTS.get(id(C))
        if W is not None and W[0]() is C:
            return W[1]
        Wc = np.linalg.inv(C)
        Wc.setflags(write=False)
        _WEIGHTS[id(C)] = (weakref.ref(C), Wc)
        weakref.finalize(C, _WEIGHTS.pop, id(C), None)
        return Wc
    return np.linalg.inv(C)


_WEIGHTS: dict = {}
"""``id(C) -> (weak reference to C, inv(C))`` for the arrays of :data:`_CHECKED` (removed
with ``C``)."""


def information_matrix(p, seekers, sigma=None, cov=None) -> np.ndarray:
    """``Σ^-1 = F_S(p)^T W F_S(p) = Σ_i P_i W_i P_i / d_i²`` with ``W_i = Σ_v̄_i^-1``.

    For ``sigma`` this is the closed form (3.24), ``Σ_i P(b_i) / (σ_i² d_i²)``.

    Parameters
    ----------
    p : array_like, shape (..., 3)
        Point where the Jacobian is evaluated (the estimate, or the true target) [m].
    seekers : array_like, shape (n, 3)
    sigma, cov
        Noise, see :func:`noise_covariances`.

    Returns
    -------
    ndarray, shape (..., 3, 3)  [1/m²]
    """
    s = np.asarray(seekers, dtype=float)
    C = noise_covariances(s.shape[-2], sigma, cov)
    b, d = _checked_bearings(p, s)
    P = np.eye(3) - b[..., :, None] * b[..., None, :]
    return np.sum(P @ _weights(C) @ P / (d**2)[..., None, None], axis=-3)


def theoretical_covariance(p, seekers, sigma=None, cov=None) -> np.ndarray:
    """Covariance (3.19) ``(F_S^T Σ_n^-1 F_S)^-1`` with ``Σ_n ≈ Σ_v̄`` (3.25), shape (..., 3, 3).

    Raises
    ------
    DegenerateGeometryError
        If the information matrix is singular (all bearings parallel at ``p``).
    """
    H = information_matrix(p, seekers, sigma, cov)
    w = np.linalg.eigvalsh(H)
    if np.any(w[..., 0] <= _SINGULAR_TOL * w[..., -1]):
        raise DegenerateGeometryError(
            "information matrix F_S^T W F_S is singular (all bearings parallel at this point); "
            "the covariance (3.19) is unbounded"
        )
    return np.linalg.inv(H)


def sandwich_covariance(p, seekers, W, Sigma_n) -> np.ndarray:
    """General covariance (3.18) for an arbitrary weight ``W`` and noise covariance ``Σ_n``.

    ``Σ = K Σ_n K^T`` with ``K = (F^T W F)^-1 F^T W``; equals (3.19) when ``W = Σ_n^-1``.

    Parameters
    ----------
    p : array_like, shape (3,)
    seekers : array_like, shape (n, 3)
    W, Sigma_n : array_like, shape (3n, 3n)
        Positive definite weight and noise covariance of the stacked bearings.
    """
    s = _as_seekers(seekers)
    n3 = 3 * s.shape[0]
    W = np.asarray(W, dtype=float)
    S = np.asarray(Sigma_n, dtype=float)
    if W.shape != (n3, n3) or S.shape != (n3, n3):
        raise InvalidInputError(
            f"W and Sigma_n must be shaped ({n3}, {n3}), got {W.shape} and {S.shape}"
        )
    F = bearing_jacobian(np.asarray(p, dtype=float), s)
    K = np.linalg.solve(F.T @ W @ F, F.T @ W)
    return K @ S @ K.T


def reward_J(p, seekers, sigma=None, cov=None) -> np.ndarray:
    """Estimation reward (3.20): ``J = det(Σ^-1) = det(F_S^T Σ_n^-1 F_S)`` [1/m⁶]."""
    return np.linalg.det(information_matrix(p, seekers, sigma, cov))


def reward_J_closed_form(p, seekers, sigma) -> np.ndarray:
    """``J`` from the closed form (3.24) ``det(Σ_i P(b_i) / (σ_i² d_i²))`` (isotropic noise).

    Written independently of :func:`information_matrix` (same value, used as a check).
    """
    s = np.asarray(seekers, dtype=float)
    sig = np.broadcast_to(np.asarray(sigma, dtype=float), (s.shape[-2],))
    b = bearing_function(p, s)
    _, d = _bearings_and_distances(p, s)
    M = np.zeros(b.shape[:-2] + (3, 3))
    for i in range(s.shape[-2]):
        bi = b[..., i, :]
        w = 1.0 / (sig[i] ** 2 * d[..., i] ** 2)
        M = M + w[..., None, None] * (np.eye(3) - bi[..., :, None] * bi[..., None, :])
    return np.linalg.det(M)


def condition_number(Sigma) -> np.ndarray:
    """``c_Σ = λ_max / λ_min`` of a symmetric positive definite matrix (..., 3, 3)."""
    w = np.linalg.eigvalsh(np.asarray(Sigma, dtype=float))
    return w[..., -1] / w[..., 0]


def covariance_ellipsoid(C, center, scale: float = 3.0, m: int = 24
                         ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Surface points of the ``scale``-σ ellipsoid of a 3-D covariance, for plotting.

    The points ``center + scale * V diag(sqrt(λ)) u`` for unit vectors ``u`` on an
    (azimuth, polar) grid, with ``C = V diag(λ) V^T`` (negative round-off eigenvalues are
    clipped to 0, so a singular ``C`` gives a flat ellipsoid).

    Parameters
    ----------
    C : array_like, shape (3, 3)
        Symmetric covariance [m²] (e.g. (3.19) or (3.27)).
    center : array_like, shape (3,)
        Ellipsoid centre [m].
    scale : float
        Number of standard deviations along each principal axis (> 0).
    m : int
        Azimuth samples (>= 4); ``m // 2`` polar samples.

    Returns
    -------
    x, y, z : numpy.ndarray, each shape (m // 2, m)
        Grid of surface points [m], as ``Axes3D.plot_wireframe`` / ``plot_surface`` take them.

    Raises
    ------
    InvalidInputError
        ``C`` not a finite symmetric 3x3 matrix, ``center`` not a finite 3-vector, ``scale``
        not > 0 or ``m`` not an integer >= 4.
    """
    Ca = _float_array(C, "C", "(3, 3)")
    c = _float_array(center, "center", "(3,)")
    if Ca.shape != (3, 3) or not np.all(np.isfinite(Ca)) or not np.allclose(
            Ca, Ca.T, rtol=1e-9, atol=1e-12 * float(np.max(np.abs(Ca)))):
        raise InvalidInputError(f"C must be a finite symmetric 3x3 covariance, got "
                                f"{Ca.tolist() if Ca.size <= 9 else Ca.shape}")
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise InvalidInputError(f"center must be a finite 3-vector, got {c.tolist()}")
    scale = _check_scalar(scale, "scale", "standard deviations")
    if isinstance(m, bool) or not isinstance(m, (int, np.integer)) or m < 4:
        raise InvalidInputError(f"m must be an integer >= 4 (azimuth samples), got {m!r}")
    w, V = np.linalg.eigh(Ca)
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, m), np.linspace(0, np.pi, m // 2))
    xyz = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    pts = (xyz * (scale * np.sqrt(np.clip(w, 0, None)))) @ V.T + c
    return pts[..., 0], pts[..., 1], pts[..., 2]


def theta_M(bearings) -> np.ndarray:
    """Average pairwise angle (3.26): mean over pairs of ``arcsin(|b_i x b_j|)`` in [0, π/2].

    (errata: arcsin of a norm lies in [0, π/2], not [0, π].)

    Parameters
    ----------
    bearings : array_like, shape (..., n, 3)
        Bearings (normalised here; finite and non-zero).
    """
    b = normalize(bearings, "bearings")
    if b.ndim < 2:
        raise InvalidInputError(f"theta_M needs bearings shaped (..., n, 3), got {b.shape}")
    n = b.shape[-2]
    if n < 2:
        raise InvalidInputError("theta_M needs at least 2 bearings")
    i, j = np.triu_indices(n, k=1)
    cr = np.linalg.norm(np.cross(b[..., i, :], b[..., j, :]), axis=-1)
    return np.mean(np.arcsin(np.clip(cr, 0.0, 1.0)), axis=-1)


# ---------------------------------------------------------------------------------------------
# single trial: Algorithm 1 written literally
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class LocalizationResult:
    """Outcome of :func:`localize` / :func:`iwls`.

    Attributes
    ----------
    estimate : ndarray (3,)
        Target position estimate p̂_t [m].
    covariance : ndarray (3, 3)
        (3.19) at the estimate, ``Σ_n ≈ Σ_v̄`` [m²].
    iterations : int
        Updates performed, the last one (|Δp| <= eps) included.
    converged : bool
        ``|Δp| <= eps`` was reached within ``max_iter`` updates.
    initial : ndarray (3,)
        Starting point (line minimiser (3.16) or the warm start).
    last_step : float
        ``|Δp|`` of the last update [m].
    eps : float
        Stopping threshold [m].
    behind : tuple of int
        Seekers whose measured bearing points away from the estimate (``b̃_i · (p̂ - p_i)
        <= 0``); not empty means the bearings are reversed or wrong, and then ``converged``
        is False even if the iteration stopped.
    """

    estimate: np.ndarray
    covariance: np.ndarray
    iterations: int
    converged: bool
    initial: np.ndarray
    last_step: float
    eps: float
    information: np.ndarray = field(repr=False)
    behind: tuple[int, ...] = ()

    @property
    def in_front(self) -> bool:
        """True if the estimate lies in front of every seeker (see :attr:`behind`)."""
        return not self.behind

    @property
    def J(self) -> float:
        """Reward (3.20) ``det(Σ^-1)`` at the estimate [1/m⁶]."""
        return float(np.linalg.det(self.information))

    @property
    def cond(self) -> float:
        """Condition number ``c_Σ`` of the covariance."""
        return float(condition_number(self.covariance))


def iwls(seekers, bearings, sigma=None, cov=None, *, initial=None, eps: float = 1e-4,
         max_iter: int = 50) -> LocalizationResult:
    """Algorithm 1 (iterative WLS) on one set of bearings, literally with (3.12) stacked.

    Same arguments and errors as :func:`localize` (which is this function).
    """
    p_s = _as_seekers(seekers)
    n = p_s.shape[0]
    b_meas = _as_bearings(bearings, n)
    eps = _check_scalar(eps, "eps", "m")
    if not isinstance(max_iter, (int, np.integer)) or isinstance(max_iter, bool) or max_iter < 1:
        raise InvalidInputError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    C = noise_covariances(n, sigma, cov)
    # W = Σ_n^-1 ≈ blockdiag(Σ_v̄_i)^-1 (3.25), full 3n x 3n as in (3.11)
    W = np.zeros((3 * n, 3 * n))
    for i, Wi in enumerate(_weights(C)):
        W[3 * i:3 * i + 3, 3 * i:3 * i + 3] = Wi
    if initial is None:
        p = line_initialization(p_s, b_meas)
    else:
        p = _float_array(initial, "initial", "(3,) [m]")
        if p.shape != (3,) or not np.all(np.isfinite(p)):
            raise InvalidInputError(f"initial must be a finite (3,) position [m], got {p!r}")
        p = p.copy()
    p0 = p.copy()
    b_tilde = b_meas.reshape(-1)
    tol_d = _on_seeker_tol(p_s)
    it, step, converged = 0, np.inf, False
    H = None
    while it < max_iter:
        d = np.linalg.norm(p - p_s, axis=1)
        if np.any(d <= tol_d):
            i = int(np.argmin(d))
            raise DegenerateGeometryError(
                f"the estimate {p.round(6).tolist()} coincides with seeker {i} at "
                f"{p_s[i].tolist()}: a seeker on the target has no bearing; move that seeker "
                "or drop its measurement"
            )
        f_p, d_p = _checked_bearings(p, p_s)  # f_S(p) and |p - p_i|, once per iteration
        F = _jacobian_from(f_p, d_p)  # (3n, 3), (3.12)
        db = b_tilde - f_p.reshape(-1)  # line 3 (errata: f_S, not F_S)
        H = F.T @ W @ F
        w = np.linalg.eigvalsh(H)
        if w[0] <= _SINGULAR_TOL * w[-1]:
            raise DegenerateGeometryError(
                f"information matrix F_S^T W F_S is singular at the estimate "
                f"{p.round(6).tolist()} (all predicted bearings parallel); the seekers and the "
                "estimate are collinear"
            )
        dp = np.linalg.solve(H, F.T @ W @ db)  # line 4
        p = p + dp  # line 5
        it += 1
        step = float(np.linalg.norm(dp))
        if not np.all(np.isfinite(p)):
            raise SolverError("Algorithm 1 diverged (non-finite estimate)")
        if step <= eps:  # line 6: stop when |Δp| <= eps
            converged = True
            break
    Hf = information_matrix(p, p_s, cov=C)
    behind = _behind(p, p_s, b_meas)
    return LocalizationResult(
        estimate=p, covariance=np.linalg.inv(Hf), iterations=it,
        converged=bool(converged and not behind), initial=p0, last_step=step, eps=float(eps),
        information=Hf, behind=behind,
    )


def localize(seekers, bearings, sigma=None, cov=None, *, initial=None, eps: float = 1e-4,
             max_iter: int = 50) -> LocalizationResult:
    """Localize a static target from the bearings measured by seekers at known positions.

    Parameters
    ----------
    seekers : array_like, shape (n, 3)
        Seeker positions [m], ``n >= 2``.
    bearings : array_like, shape (n, 3)
        Measured bearings from each seeker towards the target (normalised here).
    sigma : float or array_like (n,), optional
        Bearing noise standard deviation [rad] (``Σ_v̄_i = σ_i² I``).
    cov : array_like (3, 3) or (n, 3, 3), optional
        Bearing noise covariance ``Σ_v̄`` [rad²] (instead of ``sigma``).
    initial : array_like (3,), optional
        Warm start (e.g. the previous estimate); default the line minimiser (3.16).
    eps : float
        Stop when ``|Δp̂| <= eps`` [m] (thesis: 1e-4 m).
    max_iter : int
        Iteration cap; reaching it returns ``converged=False`` (no exception).

    Returns
    -------
    LocalizationResult
        ``converged`` is False, and ``behind`` lists the seekers, when the estimate does not
        lie in front of every seeker (reversed bearings; no exception).

    Raises
    ------
    InvalidInputError
        Fewer than 2 seekers, mismatched shapes, non-finite positions, bad noise or options.
    MeasurementError
        NaN/inf or zero-length bearings.
    DegenerateGeometryError
        All bearings parallel (A of (3.17) singular; says along which direction), the estimate
        on a seeker, or a singular information matrix.
    SolverError
        Non-finite iterate.
    """
    return iwls(seekers, bearings, sigma, cov, initial=initial, eps=eps, max_iter=max_iter)


# ---------------------------------------------------------------------------------------------
# batched trials
# ---------------------------------------------------------------------------------------------


@dataclass(frozen=True)
class BatchLocalizationResult:
    """Outcome of :func:`localize_batch` for ``N`` independent trials.

    Attributes
    ----------
    estimate : ndarray (N, 3)
        Estimates [m]; NaN rows for trials with ``status >= 2``.
    information : ndarray (N, 3, 3)
        ``F_S^T W F_S`` at each estimate [1/m²] (NaN where no estimate).
    iterations : ndarray (N,) int
        Updates performed per trial (convention of the module docstring).
    converged : ndarray (N,) bool
    status : ndarray (N,) int
        Codes of :data:`STATUS`.
    initial : ndarray (N, 3)
        Starting points (NaN where the line initialisation was impossible).
    """

    estimate: np.ndarray
    information: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    status: np.ndarray
    initial: np.ndarray

    @property
    def ok(self) -> np.ndarray:
        """Trials with an estimate (status 0 or 1)."""
        return self.status <= 1

    @property
    def covariance(self) -> np.ndarray:
        """(3.19) at each estimate, shape (N, 3, 3) [m²]; NaN where no estimate."""
        out = np.full_like(self.information, np.nan)
        good = self.ok
        out[good] = np.linalg.inv(self.information[good])
        return out

    @property
    def J(self) -> np.ndarray:
        """Reward (3.20) at each estimate, shape (N,)."""
        return np.linalg.det(self.information)

    def errors(self) -> dict[int, str]:
        """Trial index -> reason, for every trial that is not converged."""
        return {int(i): STATUS[int(s)] for i, s in enumerate(self.status) if s != 0}

    def raise_for_status(self) -> None:
        """Raise the typed error of the first failed trial (``status >= 2``), if any."""
        bad = np.flatnonzero(self.status >= 2)
        if bad.size == 0:
            return
        i = int(bad[0])
        s = int(self.status[i])
        msg = f"trial {i} (and {bad.size - 1} more): {STATUS[s]}"
        if s == 2:
            raise MeasurementError(msg)
        if s == 6:
            raise SolverError(msg)
        raise DegenerateGeometryError(msg)


def localize_batch(seekers, bearings, sigma=None, cov=None, *, initial=None,
                   eps: float = 1e-4, max_iter: int = 50) -> BatchLocalizationResult:
    """Algorithm 1 on ``N`` independent trials at once (array operations, no Python loop
    over trials).

    Gives the same estimates and iteration counts as :func:`localize` trial by trial (to
    rounding: the sums are ordered differently from the stacked 3n x 3n products).

    Parameters
    ----------
    seekers : array_like, shape (n, 3) or (N, n, 3)
        Seeker positions [m], shared by all trials or one set per trial.
    bearings : array_like, shape (N, n, 3)
        Measured bearings per trial.
    sigma, cov
        Noise shared by all trials, see :func:`noise_covariances`.
    initial : array_like, shape (3,) or (N, 3), optional
        Warm starts; default the line minimiser (3.16) of each trial.
    eps, max_iter
        As in :func:`localize`.

    Returns
    -------
    BatchLocalizationResult
        Degenerate trials are *flagged*, not raised: NaN/inf/zero-length inputs (status 2),
        parallel bearings (3), estimate on a seeker (4), singular information (5), divergence
        (6). Call :meth:`BatchLocalizationResult.raise_for_status` to turn them into errors.

    Raises
    ------
    InvalidInputError
        Whole-batch problems only: shapes, fewer than 2 seekers, bad noise or options.
    """
    b = _float_array(bearings, "bearings", "(N, n, 3)")
    if b.ndim != 3 or b.shape[2] != 3:
        raise InvalidInputError(f"bearings must be shaped (N, n, 3), got {b.shape}")
    N, n = b.shape[:2]
    if n < 2:
        raise InvalidInputError(
            f"at least 2 seekers are needed to localize a target from bearings, got {n}"
        )
    s = _float_array(seekers, "seekers", f"({n}, 3) or ({N}, {n}, 3) [m]")
    if s.shape == (n, 3):
        s = np.broadcast_to(s, (N, n, 3))
    elif s.shape != (N, n, 3):
        raise InvalidInputError(
            f"seekers must be shaped ({n}, 3) or ({N}, {n}, 3) to match bearings {b.shape}, "
            f"got {s.shape}"
        )
    eps = _check_scalar(eps, "eps", "m")
    if not isinstance(max_iter, (int, np.integer)) or isinstance(max_iter, bool) or max_iter < 1:
        raise InvalidInputError(f"max_iter must be an integer >= 1, got {max_iter!r}")
    W = _weights(noise_covariances(n, sigma, cov))  # (n, 3, 3)

    status = np.zeros(N, dtype=np.int64)
    iters = np.zeros(N, dtype=np.int64)
    conv = np.zeros(N, dtype=bool)
    # status 2: invalid input, per trial
    nb = np.linalg.norm(b, axis=2)
    finite = np.all(np.isfinite(b), axis=(1, 2)) & np.all(np.isfinite(s), axis=(1, 2))
    valid = finite & np.all(np.where(np.isfinite(nb), nb, 0.0) > _ZERO_BEARING, axis=1)
    status[~valid] = 2
    bt = np.where(valid[:, None, None], b, 1.0) / np.where(valid[:, None], nb, np.sqrt(3.0))[
        ..., None]
    sv = np.where(valid[:, None, None], s, 0.0)

    p = np.full((N, 3), np.nan)
    if initial is None:
        A, y = _line_system(sv, bt)
        lam = np.linalg.eigvalsh(A)[:, 0]
        par = valid & (lam <= _COLLINEAR_TOL * n)
        status[par] = 3
        good = status == 0
        p[good] = np.linalg.solve(A[good], y[good][..., None])[..., 0]
    else:
        p0 = _float_array(initial, "initial", f"(3,) or ({N}, 3) [m]")
        if p0.shape == (3,):
            p0 = np.broadcast_to(p0, (N, 3))
        if p0.shape != (N, 3):
            raise InvalidInputError(f"initial must be shaped (3,) or ({N}, 3), got {p0.shape}")
        bad0 = ~np.all(np.isfinite(p0), axis=1) & (status == 0)
        status[bad0] = 2
        good = status == 0
        p[good] = p0[good]
    p_init = p.copy()

    tol_d = _on_seeker_tol(sv[valid]) if np.any(valid) else 1e-9
    active = status == 0
    eye = np.eye(3)
    for _ in range(max_iter):
        idx = np.flatnonzero(active)
        if idx.size == 0:
            break
        pa, sa, ba = p[idx], sv[idx], bt[idx]
        r = pa[:, None, :] - sa  # (m, n, 3)
        d = np.linalg.norm(r, axis=2)
        on = np.any(d <= tol_d, axis=1)
        if np.any(on):
            status[idx[on]] = 4
            active[idx[on]] = False
            keep = ~on
            idx, pa, sa, ba, r, d = idx[keep], pa[keep], sa[keep], ba[keep], r[keep], d[keep]
            if idx.size == 0:
                break
        f = r / d[..., None]  # f_S(p̂)
        P = eye - f[..., :, None] * f[..., None, :]
        PW = P @ W  # (m, n, 3, 3)
        H = np.sum(PW @ P / (d**2)[..., None, None], axis=1)
        g = np.sum(np.einsum("mnij,mnj->mni", PW, ba - f) / d[..., None], axis=1)
        ev = np.linalg.eigvalsh(H)
        sing = ev[:, 0] <= _SINGULAR_TOL * ev[:, -1]
        if np.any(sing):
            status[idx[sing]] = 5
            active[idx[sing]] = False
            keep = ~sing
            idx, pa, H, g = idx[keep], pa[keep], H[keep], g[keep]
            if idx.size == 0:
                break
        dp = np.linalg.solve(H, g[..., None])[..., 0]
        pn = pa + dp
        p[idx] = pn
        iters[idx] += 1
        div = ~np.all(np.isfinite(pn), axis=1)
        status[idx[div]] = 6
        active[idx[div]] = False
        done = ~div & (np.linalg.norm(dp, axis=1) <= eps)
        conv[idx[done]] = True
        active[idx[done]] = False
    status[active] = 1  # cap reached
    kept = np.flatnonzero(status <= 1)
    if kept.size:  # the last update may itself have landed on a seeker
        d_last = np.linalg.norm(p[kept][:, None, :] - sv[kept], axis=2)
        status[kept[np.any(d_last <= tol_d, axis=1)]] = 4
        kept = np.flatnonzero(status <= 1)
        ahead = np.einsum("kni,kni->kn", bt[kept], p[kept][:, None, :] - sv[kept])
        back = kept[np.any(ahead <= 0.0, axis=1)]
        status[back] = 7  # reversed bearings: the projectors do not see the sign
        conv[back] = False
    ok = status <= 1
    p[~ok] = np.nan
    info = np.full((N, 3, 3), np.nan)
    if np.any(ok):
        r = p[ok][:, None, :] - sv[ok]
        d = np.linalg.norm(r, axis=2)
        f = r / d[..., None]
        P = eye - f[..., :, None] * f[..., None, :]
        info[ok] = np.sum(P @ W @ P / (d**2)[..., None, None], axis=1)
    return BatchLocalizationResult(estimate=p, information=info, iterations=iters,
                                   converged=conv, status=status, initial=p_init)
