"""Active sensing for bearing-only target localization (thesis §3.4).

Seekers are single integrators ``ṗ_i = u_i`` (3.1). Each one climbs a reward ``R`` of the
information matrix ``H = Σ^-1 = Σ_i P_i W_i P_i / d_i²`` (evaluated at the *estimated* target)
along the projected gradient (3.21)/(3.23):

    u_i = k P(b̂_i) ∂R/∂p_i,

so it moves tangentially to its estimated bearing b̂_i (the radial part of the gradient, the
second addendum of (3.22), is removed by the projector).

Gradient. For any reward whose derivative with respect to ``H`` is the symmetric matrix
``M = ∂R/∂H``, with ``r_i = p̂_t - p_i``, ``d_i = |r_i|``, ``b_i = r_i/d_i``, ``P_i = P(b_i)``:

* general noise (``W_i = Σ_v̄_i^-1`` any SPD matrix):
  ``∂R/∂p_i = (2/d_i³) [P_i (M P_i W_i + W_i P_i M) b_i + tr(M P_i W_i P_i) b_i]``;
* isotropic noise (``W_i = I/σ_i²``, the closed form (3.24)):
  ``∂R/∂p_i = (2/(σ_i² d_i³)) [M b_i + (tr M - 2 b_iᵀ M b_i) b_i]``,
  whose tangential part is ``(2/(σ_i² d_i³)) P_i M b_i``.

Rewards (:data:`REWARDS`, selected by name):

* ``"det"``: ``R = J = det(Σ^-1)`` (3.20), ``M = J Σ`` -- the thesis law;
* ``"trace"``: ``R = -tr(Σ)`` (minimise the trace, §3.4), ``M = Σ²``;
* ``"max_eig"``: ``R = -λ_max(Σ) = -1/λ_min(H)`` (minimise the largest eigenvalue),
  ``M = v vᵀ / λ_min(H)²`` with ``v`` the unit eigenvector of ``λ_min(H)`` (the gradient of a
  repeated eigenvalue is not unique; this picks one).

The rewards have very different magnitudes: the gain ``k`` is reward-specific (the thesis's
``k = 0.002`` is for ``"det"`` with σ = 1°).

The controller steps on measurements only; the closed loop (measure, re-estimate, move) runs on
the engine: :mod:`hmas.sim.systems.active_sensing` (``run_active_sensing``, ``SeekerTeam``). A
tangential step of finite length can only increase the distance to the estimate it was computed
from (``|r + T u|² = d² + T² |u|²``).
"""

from __future__ import annotations

import numpy as np

from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.estimation.localization import (
    bearing_function,
    information_matrix,
    isotropic_sigmas,
    noise_covariances,
)

__all__ = [
    "REWARDS",
    "reward_value",
    "reward_matrix_gradient",
    "reward_gradient",
    "active_sensing_control",
    "active_sensing_control_batch",
]

REWARDS = ("det", "trace", "max_eig")
"""Reward names accepted by the controller (see module docstring)."""


def _check_reward(reward: str) -> None:
    if reward not in REWARDS:
        raise InvalidConfigError(f"unknown reward {reward!r}; accepted: {', '.join(REWARDS)}")


def reward_value(H, reward: str = "det") -> np.ndarray:
    """Reward of an information matrix ``H = Σ^-1`` (..., 3, 3): ``det H``, ``-tr H^-1`` or
    ``-λ_max(H^-1)``."""
    _check_reward(reward)
    H = np.asarray(H, dtype=float)
    if reward == "det":
        return np.linalg.det(H)
    if reward == "trace":
        return -np.trace(np.linalg.inv(H), axis1=-2, axis2=-1)
    return -1.0 / np.linalg.eigvalsh(H)[..., 0]


def reward_matrix_gradient(H, reward: str = "det") -> np.ndarray:
    """``M = ∂R/∂H`` (symmetric, (3, 3)) for the named reward at ``H``."""
    _check_reward(reward)
    H = np.asarray(H, dtype=float)
    G = np.linalg.inv(H)
    if reward == "det":
        return np.linalg.det(H) * G
    if reward == "trace":
        return G @ G
    w, V = np.linalg.eigh(H)
    v = V[:, 0]
    return np.outer(v, v) / w[0] ** 2


def _geometry(estimate, seekers):
    s = np.asarray(seekers, dtype=float)
    b = bearing_function(np.asarray(estimate, dtype=float), s)  # raises on a seeker
    d = np.linalg.norm(np.asarray(estimate, dtype=float) - s, axis=1)
    return s, b, d


def reward_gradient(estimate, seekers, sigma=None, cov=None, reward: str = "det",
                    form: str = "auto") -> np.ndarray:
    """Full gradient ``∂R/∂p_i`` of the reward with respect to every seeker, shape (n, 3).

    Parameters
    ----------
    estimate : array_like (3,)
        Target estimate p̂_t [m] where ``H`` is evaluated.
    seekers : array_like (n, 3)
        Seeker positions [m].
    sigma, cov
        Noise (see :func:`hmas.estimation.localization.noise_covariances`).
    reward : {"det", "trace", "max_eig"}
    form : {"auto", "closed", "general"}
        ``"closed"``: the isotropic closed form from (3.24) (needs ``σ_i² I`` noise);
        ``"general"``: the formula for any ``W_i``; ``"auto"`` picks ``"closed"`` when the
        noise is isotropic.
    """
    _check_reward(reward)
    if form not in ("auto", "closed", "general"):
        raise InvalidConfigError(f"unknown form {form!r}; accepted: auto, closed, general")
    s, b, d = _geometry(estimate, seekers)
    C = noise_covariances(s.shape[0], sigma, cov)
    H = information_matrix(estimate, s, cov=C)
    M = reward_matrix_gradient(H, reward)
    sig = isotropic_sigmas(C)
    if form == "closed" and sig is None:
        raise InvalidInputError("the closed form (3.24) needs isotropic noise Σ_v̄_i = σ_i² I")
    if form == "closed" or (form == "auto" and sig is not None):
        Mb = b @ M  # (n, 3): M b_i (M symmetric)
        bMb = np.sum(b * Mb, axis=1)
        coef = 2.0 / (sig**2 * d**3)
        return coef[:, None] * (Mb + (np.trace(M) - 2.0 * bMb)[:, None] * b)
    W = np.linalg.inv(C)
    P = np.eye(3) - b[:, :, None] * b[:, None, :]
    inner = M @ P @ W + W @ P @ M  # (n, 3, 3)
    tang = np.einsum("nij,njk,nk->ni", P, inner, b)
    radial = np.trace(M @ P @ W @ P, axis1=1, axis2=2)
    return (2.0 / d**3)[:, None] * (tang + radial[:, None] * b)


def active_sensing_control(estimate, seekers, gain: float, sigma=None, cov=None,
                           reward: str = "det") -> np.ndarray:
    """Projected gradient ascent (3.21)/(3.23): ``u_i = k P(b̂_i) ∂R/∂p_i``, shape (n, 3) [m/s].

    Parameters
    ----------
    estimate : array_like (3,)
        Estimated target position [m].
    seekers : array_like (n, 3)
        Seeker positions [m].
    gain : float
        ``k > 0``.
    sigma, cov, reward
        As in :func:`reward_gradient`.
    """
    if not (np.isfinite(gain) and gain > 0):
        raise InvalidInputError(f"gain must be finite and > 0, got {gain}")
    g = reward_gradient(estimate, seekers, sigma, cov, reward)
    _, b, _ = _geometry(estimate, seekers)
    return gain * (g - np.sum(g * b, axis=1, keepdims=True) * b)


def active_sensing_control_batch(estimates, seekers, gain: float, sigma=None, cov=None,
                                 reward: str = "det") -> np.ndarray:
    """:func:`active_sensing_control` of ``B`` independent worlds at once, shape (B, n, 3).

    Parameters
    ----------
    estimates : array_like (B, 3)
        Each world's estimated target [m].
    seekers : array_like (B, n, 3)
        Each world's seeker positions [m].
    gain, sigma, cov, reward
        As in :func:`active_sensing_control` (one noise description for all worlds).

    The same formulas with a leading world axis (closed form for isotropic noise, the general
    one otherwise); each world's command equals the one-world command to rounding (tested).
    """
    if not (np.isfinite(gain) and gain > 0):
        raise InvalidInputError(f"gain must be finite and > 0, got {gain}")
    _check_reward(reward)
    p = np.asarray(estimates, dtype=float)
    s = np.asarray(seekers, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or s.ndim != 3 or s.shape[2] != 3 \
            or s.shape[0] != p.shape[0]:
        raise InvalidInputError(f"estimates must be (B, 3) and seekers (B, n, 3), got "
                                f"{p.shape} and {s.shape}")
    b = bearing_function(p, s)  # (B, n, 3); raises on a seeker
    d = np.linalg.norm(p[:, None, :] - s, axis=2)
    C = noise_covariances(s.shape[1], sigma, cov)
    H = information_matrix(p, s, cov=C)  # (B, 3, 3)
    M = _reward_matrix_gradient_batch(H, reward)
    sig = isotropic_sigmas(C)
    if sig is not None:
        Mb = b @ M  # (B, n, 3): M b_i (M symmetric)
        bMb = np.sum(b * Mb, axis=2)
        coef = 2.0 / (sig**2 * d**3)
        g = coef[..., None] * (Mb + (np.trace(M, axis1=1, axis2=2)[:, None] - 2.0 * bMb)[..., None]
                               * b)
    else:
        W = np.linalg.inv(C)  # (n, 3, 3)
        P = np.eye(3) - b[..., :, None] * b[..., None, :]  # (B, n, 3, 3)
        Mw = M[:, None]
        inner = Mw @ P @ W + W @ P @ Mw
        tang = np.einsum("bnij,bnjk,bnk->bni", P, inner, b)
        radial = np.trace(Mw @ P @ W @ P, axis1=2, axis2=3)
        g = (2.0 / d**3)[..., None] * (tang + radial[..., None] * b)
    return gain * (g - np.sum(g * b, axis=2, keepdims=True) * b)


def _reward_matrix_gradient_batch(H: np.ndarray, reward: str) -> np.ndarray:
    """:func:`reward_matrix_gradient` of a stack ``H`` (B, 3, 3)."""
    G = np.linalg.inv(H)
    if reward == "det":
        return np.linalg.det(H)[:, None, None] * G
    if reward == "trace":
        return G @ G
    w, V = np.linalg.eigh(H)
    v = V[:, :, 0]
    return v[:, :, None] * v[:, None, :] / (w[:, 0] ** 2)[:, None, None]
