"""Bearing perturbation models of §3.2, each drawing from an explicit ``numpy.random.Generator``.

* ``"additive"`` (3.5): ``b1 = normalise(b0 + n)``, ``n ~ N(0, Σ)``;
* ``"tangent"`` (3.6): ``b2 = normalise(b0 + P(b0) n)``;
* ``"exp"`` (3.7): ``b3 = exp_{b0}(P(b0) n)`` (the arc length equals ``|P(b0) n|``).

The tangent-space covariance is built as (3.4): ``Σ_v = P(b) Σ_v̄ P(b)^T``. For an isotropic
``Σ_v̄ = σ² I`` the angle between ``b0`` and ``b3`` is Rayleigh distributed with scale ``σ``.
"""

from __future__ import annotations

import numpy as np

from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.geometry._checks import as_array
from hmas.geometry.so3 import projector
from hmas.geometry.sphere import sphere_exp

__all__ = ["NOISE_MODELS", "tangent_covariance", "noise_factor", "perturb_bearings",
           "apply_bearing_noise", "isotropic_cov"]

NOISE_MODELS = ("additive", "tangent", "exp")
"""Names of the bearing noise models accepted by :func:`perturb_bearings` ((3.5)-(3.7))."""


def isotropic_cov(sigma: float) -> np.ndarray:
    """``σ² I₃`` for a standard deviation ``σ`` [rad]."""
    if not np.isfinite(sigma) or sigma < 0:
        raise InvalidInputError(f"noise standard deviation must be finite and >= 0, got {sigma}")
    return float(sigma) ** 2 * np.eye(3)


def tangent_covariance(b, cov_bar) -> np.ndarray:
    """``Σ_v = P(b) Σ_v̄ P(b)^T`` of (3.4): rank-2 covariance in the tangent plane of ``b``.

    Parameters
    ----------
    b : array_like, shape (..., 3)
    cov_bar : array_like, shape (3, 3) or (..., 3, 3)
        Positive (semi-)definite ambient covariance [rad²].

    Returns
    -------
    ndarray, shape (..., 3, 3)

    Raises
    ------
    InvalidInputError
        ``cov_bar`` not finite, not shaped (..., 3, 3), not symmetric or not positive
        semi-definite (the checks of :func:`noise_factor`, which draws with it).
    """
    P = projector(as_array(b, 3, "b"))
    C = _checked_cov(cov_bar)
    return P @ C @ np.swapaxes(P, -1, -2)


def _checked_cov(cov_bar, psd: bool = True) -> np.ndarray:
    """``cov_bar`` (..., 3, 3) if finite, symmetric and (with ``psd``) positive
    semi-definite (to 1e-12)."""
    C = as_array(cov_bar, (3, 3), "cov_bar")
    if not np.allclose(C, np.swapaxes(C, -1, -2), atol=1e-12):
        raise InvalidInputError("noise covariance must be symmetric")
    if psd:
        _check_psd(np.linalg.eigvalsh(C))
    return C


def _check_psd(eigenvalues: np.ndarray) -> None:
    if np.any(eigenvalues < -1e-12):
        raise InvalidInputError("noise covariance must be positive semi-definite")


def noise_factor(cov_bar) -> np.ndarray:
    """The factor ``L`` of ``Σ_v̄ = L Lᵀ`` that :func:`perturb_bearings` draws its noise with.

    ``L = V diag(sqrt(λ))`` from the eigendecomposition ``Σ_v̄ = V diag(λ) Vᵀ`` (round-off
    negative eigenvalues clipped to 0), so ``L z`` with ``z`` standard normal has covariance
    ``Σ_v̄``. Callers that perturb many samples with one covariance factor it once.

    Parameters
    ----------
    cov_bar : array_like, shape (3, 3) or (..., 3, 3)
        Ambient covariance ``Σ_v̄`` [rad²], symmetric positive semi-definite.

    Returns
    -------
    numpy.ndarray, shape like ``cov_bar``
        ``L`` [rad].

    Raises
    ------
    InvalidInputError
        ``cov_bar`` not finite, not shaped (..., 3, 3), not symmetric or not positive
        semi-definite.
    """
    w, V = np.linalg.eigh(_checked_cov(cov_bar, psd=False))
    _check_psd(w)
    return V * np.sqrt(np.clip(w, 0.0, None))[..., None, :]


def _sample(shape, cov_bar, rng: np.random.Generator) -> np.ndarray:
    L = noise_factor(cov_bar)
    z = rng.standard_normal(tuple(shape) + (3,))
    return np.einsum("...ij,...j->...i", L, z)


def perturb_bearings(b, cov_bar, rng: np.random.Generator, model: str = "exp") -> np.ndarray:
    """Noisy copies of unit bearings ``b`` (``(..., 3)``) under one of :data:`NOISE_MODELS`.

    Parameters
    ----------
    b : array_like, shape (..., 3)
        True unit bearings.
    cov_bar : array_like, shape (3, 3) or (..., 3, 3)
        Ambient covariance ``Σ_v̄`` [rad²]; use :func:`isotropic_cov` for ``σ² I``.
    rng : numpy.random.Generator
        Source of randomness (required: results are reproducible from its seed).
    model : {"additive", "tangent", "exp"}
        Perturbation model; ``"exp"`` is (3.7), the thesis default.
    """
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError(
            f"rng must be a numpy.random.Generator (np.random.default_rng(seed)), got {type(rng)}"
        )
    if model not in NOISE_MODELS:
        raise InvalidConfigError(f"unknown noise model {model!r}; accepted: {NOISE_MODELS}")
    b = as_array(b, 3, "b")
    return apply_bearing_noise(b, _sample(b.shape[:-1], cov_bar, rng), model)


def apply_bearing_noise(b: np.ndarray, n: np.ndarray, model: str = "exp") -> np.ndarray:
    """Unit bearings ``b`` perturbed by given ambient noise vectors ``n`` under ``model``.

    The deterministic half of :func:`perturb_bearings`, for callers that draw the noise
    themselves (in blocks, or per world of a batch) and need the same numbers.

    Parameters
    ----------
    b : numpy.ndarray, shape (..., 3)
        True unit bearings (not checked: the caller's hot loop checked them).
    n : numpy.ndarray, shape (..., 3)
        Ambient noise vectors ``v̄`` [rad], drawn with covariance ``Σ_v̄``.
    model : {"additive", "tangent", "exp"}
        As in :func:`perturb_bearings` (not checked here).
    """
    if model == "additive":
        out = b + n
        return out / np.linalg.norm(out, axis=-1, keepdims=True)
    nt = n - np.sum(n * b, axis=-1, keepdims=True) * b
    if model == "tangent":
        out = b + nt
        return out / np.linalg.norm(out, axis=-1, keepdims=True)
    return sphere_exp(b, nt)
