"""Formation metrics of §2.5.2: mean bearing error α(t) (2.30), settling time, energy.

* ``α(t) = (1/m) Σ_k arccos(b_k(x(t))^T b*_k)`` [rad], evaluated on the *true* bearings of
  the state ``x(t)`` as (2.30) writes it (not on the noisy measurements, whose own error
  floor — Rayleigh mean ``σ √(π/2)`` ≈ 0.63° for σ = 0.5° — would sit next to the threshold).
* settling time ``t_s``: the first sample time with ``α < ᾱ`` (ᾱ = 0.75° in the thesis);
  ``None`` when the horizon ends first (the run is counted as *unsettled*).
* energy ``E_s = ∫_0^{t_s} ‖δ(t)‖ dt``: with the commands held over each control period
  (zero-order hold) the integral is the exact sum ``Σ ‖δ_k‖ Δt`` over the periods before
  ``t_s``.
"""

from __future__ import annotations

import numpy as np

__all__ = ["ALPHA_THRESHOLD_DEG", "mean_bearing_error", "settling_index", "ecdf"]

ALPHA_THRESHOLD_DEG = 0.75
"""ᾱ of §2.5.2 [deg]."""


def mean_bearing_error(b: np.ndarray, b_star: np.ndarray) -> float | np.ndarray:
    """α of (2.30) [rad] for bearings ``b`` and ``b*`` shaped (..., m, 3)."""
    c = np.clip(np.sum(b * b_star, axis=-1), -1.0, 1.0)
    return np.mean(np.arccos(c), axis=-1)


def settling_index(alpha: np.ndarray, threshold: float) -> int | None:
    """Index of the first sample with ``alpha < threshold`` [rad], or ``None``."""
    below = np.flatnonzero(np.asarray(alpha) < threshold)
    return int(below[0]) if below.size else None


def ecdf(values) -> tuple[np.ndarray, np.ndarray]:
    """Empirical CDF (2.31)/(2.32) of the finite ``values``: sorted x and F(x) = k / N.

    ``N`` counts every value passed, so unsettled runs (NaN / None) keep the curve below one.
    """
    v = np.asarray([np.nan if x is None else x for x in values], dtype=float)
    N = max(len(v), 1)
    x = np.sort(v[np.isfinite(v)])
    return x, np.arange(1, len(x) + 1) / N
