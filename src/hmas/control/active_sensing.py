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

Closed loop (:func:`run_active_sensing`), at every sample ``t_k = k T``: noisy bearings are drawn
from the *true* positions (:func:`hmas.geometry.perturb_bearings`, model ``"exp"`` (3.3)); the
target is re-estimated with Algorithm 1 warm-started at the previous estimate (the first sample
uses the line initialisation (3.16)); the control is computed from the estimate only; the
seekers move by ``T u_i`` (exact zero-order-hold integration of (3.1)). A tangential step of
finite length can only increase the distance to the estimate it was computed from
(``|r + T u|² = d² + T² |u|²``); the recorded ``motion_distance_change`` measures exactly that,
while the distance to the *next* estimate also moves with the estimation noise.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.estimation.localization import (
    bearing_function,
    condition_number,
    information_matrix,
    isotropic_sigmas,
    localize,
    noise_covariances,
)
from hmas.geometry import NOISE_MODELS, perturb_bearings

__all__ = [
    "REWARDS",
    "ActiveSensingParams",
    "ActiveSensingResult",
    "reward_value",
    "reward_matrix_gradient",
    "reward_gradient",
    "active_sensing_control",
    "run_active_sensing",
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


@dataclass(frozen=True)
class ActiveSensingParams:
    """Closed-loop settings (thesis §3.5.3: T = 0.1 s, k = 0.002, 30 s, reward det).

    Attributes
    ----------
    gain : float      # k of (3.21) [-]
    period : float    # sampling period T [s]
    duration : float  # simulated time [s]
    reward : str      # one of REWARDS
    noise_model : str # bearing perturbation model, "exp" = (3.3)
    eps : float       # Algorithm 1 stopping threshold [m]
    max_iter : int    # Algorithm 1 iteration cap
    """

    gain: float = 0.002
    period: float = 0.1
    duration: float = 30.0
    reward: str = "det"
    noise_model: str = "exp"
    eps: float = 1e-4
    max_iter: int = 50

    def __post_init__(self) -> None:
        _check_reward(self.reward)
        if self.noise_model not in NOISE_MODELS:
            raise InvalidConfigError(
                f"unknown noise model {self.noise_model!r}; accepted: {', '.join(NOISE_MODELS)}"
            )
        for name in ("gain", "period", "duration", "eps"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v > 0):
                raise InvalidConfigError(f"{name} must be finite and > 0, got {v}")

    @property
    def steps(self) -> int:
        """Number of control steps ``round(duration / period)``."""
        return int(round(self.duration / self.period))


@dataclass(frozen=True)
class ActiveSensingResult:
    """Time series of a closed loop (K = steps; sample k at ``t = k T``).

    Attributes
    ----------
    t : (K+1,) [s]
    seekers : (K+1, n, 3) [m]            positions at each sample
    estimates : (K+1, 3) [m]             Algorithm 1 estimate at each sample
    bearings : (K+1, n, 3)               measured bearings
    J_estimate, cond_estimate : (K+1,)   reward / c_Σ at the estimate (what the controller uses)
    J_true, cond_true : (K+1,)           the same at the true target (geometry only)
    reward : (K+1,)                      the selected reward at the estimate
    iterations : (K+1,) int, converged : (K+1,) bool
    distance_to_estimate : (K+1, n) [m]  |p̂_k - p_i(k)|
    distance_to_target : (K+1, n) [m]    |p_t - p_i(k)|
    motion_distance_change : (K, n) [m]  |p_i(k+1) - p̂_k| - |p_i(k) - p̂_k| (>= 0 by design)
    seed : int or None
    """

    t: np.ndarray
    seekers: np.ndarray
    estimates: np.ndarray
    bearings: np.ndarray
    J_estimate: np.ndarray
    cond_estimate: np.ndarray
    J_true: np.ndarray
    cond_true: np.ndarray
    reward: np.ndarray
    iterations: np.ndarray
    converged: np.ndarray
    distance_to_estimate: np.ndarray
    distance_to_target: np.ndarray
    motion_distance_change: np.ndarray
    seed: int | None = None

    def time_to_fraction(self, frac: float = 0.95, series: str = "J_true") -> float:
        """First time [s] at which ``series`` reaches ``frac`` times its final value."""
        y = getattr(self, series)
        hit = np.flatnonzero(y >= frac * y[-1])
        return float(self.t[hit[0]]) if hit.size else float("nan")


def run_active_sensing(seekers0, target, rng: np.random.Generator, sigma=None, cov=None,
                       params: ActiveSensingParams | None = None,
                       seed: int | None = None) -> ActiveSensingResult:
    """Closed loop of §3.5.3: measure, re-estimate (warm start), move; see module docstring.

    Parameters
    ----------
    seekers0 : array_like (n, 3)
        Initial seeker positions [m].
    target : array_like (3,)
        True (static) target position [m], used only to draw the measurements and for the
        ``*_true`` diagnostics.
    rng : numpy.random.Generator
        Source of the bearing noise.
    sigma, cov
        Bearing noise (``Σ_v̄``), used both to draw the noise and as the estimator weight.
    params : ActiveSensingParams
    seed : int, optional
        Recorded in the result (the seed ``rng`` was made from).
    """
    params = params or ActiveSensingParams()
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError("rng must be a numpy.random.Generator")
    p = np.array(seekers0, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or p.shape[0] < 2:
        raise InvalidInputError(f"seekers0 must be shaped (n, 3) with n >= 2, got {p.shape}")
    pt = np.asarray(target, dtype=float)
    if pt.shape != (3,) or not np.all(np.isfinite(pt)):
        raise InvalidInputError(f"target must be a finite (3,) position, got {pt!r}")
    n = p.shape[0]
    C = noise_covariances(n, sigma, cov)
    K = params.steps
    T = params.period

    P_hist = np.zeros((K + 1, n, 3))
    E_hist = np.zeros((K + 1, 3))
    B_hist = np.zeros((K + 1, n, 3))
    Je, ce, Jt, ct, Rw = (np.zeros(K + 1) for _ in range(5))
    its = np.zeros(K + 1, dtype=np.int64)
    conv = np.zeros(K + 1, dtype=bool)
    dmove = np.zeros((K, n))
    est = None
    for k in range(K + 1):
        b_true = bearing_function(pt, p)
        b_meas = perturb_bearings(b_true, C, rng, params.noise_model)
        res = localize(p, b_meas, cov=C, initial=est, eps=params.eps, max_iter=params.max_iter)
        est = res.estimate
        P_hist[k], E_hist[k], B_hist[k] = p, est, b_meas
        its[k], conv[k] = res.iterations, res.converged
        Je[k], ce[k] = res.J, res.cond
        Rw[k] = reward_value(res.information, params.reward)
        Ht = information_matrix(pt, p, cov=C)
        Jt[k], ct[k] = np.linalg.det(Ht), condition_number(Ht)
        if k == K:
            break
        u = active_sensing_control(est, p, params.gain, cov=C, reward=params.reward)
        p_next = p + T * u
        dmove[k] = np.linalg.norm(p_next - est, axis=1) - np.linalg.norm(p - est, axis=1)
        p = p_next
    return ActiveSensingResult(
        t=np.arange(K + 1) * T, seekers=P_hist, estimates=E_hist, bearings=B_hist,
        J_estimate=Je, cond_estimate=ce, J_true=Jt, cond_true=ct, reward=Rw,
        iterations=its, converged=conv,
        distance_to_estimate=np.linalg.norm(P_hist - E_hist[:, None, :], axis=2),
        distance_to_target=np.linalg.norm(P_hist - pt, axis=2),
        motion_distance_change=dmove, seed=seed,
    )
