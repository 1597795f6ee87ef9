"""Distributed active sensing: each seeker climbs its own part of ``∇ det(FIM)`` (beyond §3.4).

The centralized law of §3.4 (:func:`hmas.control.active_sensing.active_sensing_control`) needs
the whole information matrix ``H = Σ_j P_j W_j P_j / d_j²``. Here seeker ``i`` uses only what
it holds after the consensus of :func:`hmas.estimation.distributed.distributed_localize`: its own
estimate ``p̂_i`` and its own consensus value ``H_i ≈ H`` (``information[i]``). Its command is
its part of the projected gradient (3.21)/(3.23) of ``J = det H``, with ``M_i = J_i H_i^-1``,
``r_i = p̂_i - p_i``, ``d_i = |r_i|``, ``b_i = r_i/d_i``, ``P_i = P(b_i)``:

    ∂J/∂p_i = (2/d_i³) [P_i (M_i P_i W_i + W_i P_i M_i) b_i + tr(M_i P_i W_i P_i) b_i],
    u_i = k P_i ∂J/∂p_i,

(the general-noise formula of :mod:`hmas.control.active_sensing`, with each seeker's own ``M_i``).
The command is tangential to ``b_i``, so a seeker's distance to *its own* estimate never
decreases, as in the thesis' controller. With exact consensus (complete graph) every ``H_i``
is the centralized ``H`` and the commands equal the centralized law to rounding.

A seeker without an estimate (its component has too few bearings) holds still (``u_i = 0``).
"""

from __future__ import annotations

import numpy as np

from hmas.errors import InvalidInputError
from hmas.estimation.localization import noise_covariances

__all__ = ["distributed_det_gradient", "distributed_active_sensing_control"]


def distributed_det_gradient(estimates, seekers, information, sigma=None,
                             cov=None) -> np.ndarray:
    """Each seeker's ``∂J/∂p_i`` (n, 3) from its own estimate (n, 3) [m] and information
    ``H_i`` (n, 3, 3) [1/m²]; rows with a NaN estimate or singular ``H_i`` are 0."""
    p_s = np.asarray(seekers, float)
    E = np.asarray(estimates, float)
    H = np.asarray(information, float)
    n = p_s.shape[0]
    if E.shape != (n, 3) or H.shape != (n, 3, 3):
        raise InvalidInputError(f"estimates must be ({n}, 3) and information ({n}, 3, 3) like "
                                f"the seekers, got {E.shape} and {H.shape}")
    W = np.linalg.inv(noise_covariances(n, sigma, cov))
    r = E - p_s
    d = np.linalg.norm(r, axis=1)
    ok = np.all(np.isfinite(r), axis=1) & np.all(np.isfinite(H), axis=(1, 2)) & (d > 1e-9)
    if ok.any():
        w = np.linalg.eigvalsh(np.where(ok[:, None, None], H, np.eye(3)))
        ok &= w[:, 0] > 1e-13 * w[:, -1]
    out = np.zeros((n, 3))
    if not ok.any():
        return out
    b = r[ok] / d[ok, None]
    P = np.eye(3) - b[:, :, None] * b[:, None, :]
    Hk = H[ok]
    M = np.linalg.det(Hk)[:, None, None] * np.linalg.inv(Hk)  # ∂ det H / ∂H = J H^-1
    Wk = W[ok]
    inner = M @ P @ Wk + Wk @ P @ M
    tang = np.einsum("nij,njk,nk->ni", P, inner, b)
    radial = np.trace(M @ P @ Wk @ P, axis1=1, axis2=2)
    out[ok] = (2.0 / d[ok] ** 3)[:, None] * (tang + radial[:, None] * b)
    return out


def distributed_active_sensing_control(estimates, seekers, information, gain: float,
                                       sigma=None, cov=None) -> np.ndarray:
    """``u_i = k P(b̂_i) ∂J/∂p_i`` (n, 3) [m/s] from each seeker's own estimate and
    information (see the module docstring); ``gain`` ``k > 0``."""
    if isinstance(gain, bool) or not (np.isfinite(gain) and gain > 0):
        raise InvalidInputError(f"gain must be finite and > 0, got {gain!r}")
    g = distributed_det_gradient(estimates, seekers, information, sigma, cov)
    r = np.asarray(estimates, float) - np.asarray(seekers, float)
    d = np.linalg.norm(r, axis=1)
    b = np.where(np.isfinite(d)[:, None] & (d > 0)[:, None],
                 r / np.where(d > 0, d, 1.0)[:, None], 0.0)
    b = np.nan_to_num(b)
    return gain * (g - np.sum(g * b, axis=1, keepdims=True) * b)
