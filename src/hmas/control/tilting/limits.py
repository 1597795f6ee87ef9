"""Actuator limits and the attitude error of the tilting experiment (thesis §4.4).

Actuator limits applied to every controller's commands (the same for NMPC and FL): tilt-rate
references clipped to ``±α̇_max`` and stopped at the tilt limit ``±α_max`` (a servo with end
stops), spin references clipped to ``[w_min, w_max]`` in magnitude, with the spin direction
``σ_i`` of the parameter set.
"""

from __future__ import annotations

import numpy as np

from hmas.models.tilting.params import TiltingParams

__all__ = ["actuator_limits", "attitude_error_angle", "ActuatorLimitsBatch"]


def attitude_error_angle(q: np.ndarray, q_r: np.ndarray | None = None) -> np.ndarray:
    """Rotation angle between unit quaternions.

    Parameters
    ----------
    q : ndarray, shape (..., 4)
        Scalar-first quaternions (normalised here).
    q_r : ndarray, shape (..., 4), optional
        Reference; identity when omitted.

    Returns
    -------
    ndarray, shape (...)
        ``2 acos |<q, q_r>|`` [rad], in ``[0, π]``.
    """
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    if q_r is None:
        c = np.abs(q[..., 0])
    else:
        c = np.abs(np.sum(q * np.asarray(q_r, dtype=float), axis=-1))
    return 2.0 * np.arccos(np.clip(c, 0.0, 1.0))


def actuator_limits(alpha_dot_r, w_r, x, params: TiltingParams):
    """Clip tilt-rate and spin references to the physical limits (module docstring).

    Parameters
    ----------
    alpha_dot_r : array_like, shape (4,)
        Tilt-rate references [rad/s].
    w_r : array_like, shape (4,)
        Spin-rate references [rad/s] (sign ignored; ``σ_i`` applied).
    x : ndarray, shape (25,)
        Current accurate-model state (the tilt angles ``x[13:17]`` are read).
    params : TiltingParams
        Limits ``alpha_dot_max``, ``alpha_max``, ``w_min``, ``w_max`` and ``sigma``.

    Returns
    -------
    (ndarray (4,), ndarray (4,))
        Limited tilt-rate and signed spin references.
    """
    # ndarray.clip: np.clip's values at less call overhead; the end stops only when a tilt
    # sits at its limit (the values of the two np.where of the rule, fewer calls)
    ad = np.asarray(alpha_dot_r, float).clip(-params.alpha_dot_max, params.alpha_dot_max)
    al = x[13:17]
    am = params.alpha_max
    if (al >= am).any() or (al <= -am).any():
        ad = np.where((al >= am) & (ad > 0), 0.0, ad)
        ad = np.where((al <= -am) & (ad < 0), 0.0, ad)
    sig = np.asarray(params.sigma, dtype=float)
    w = sig * np.abs(np.asarray(w_r, float)).clip(params.w_min, params.w_max)
    return ad, w


class ActuatorLimitsBatch:
    """:func:`actuator_limits` for ``B`` worlds in one call, each with its own parameters.

    The limits are per-world columns (B, 1) (one scalar where every world has the same), and
    every operation is the one-world rule elementwise, so each row equals the one-world
    result bit for bit.

    Parameters
    ----------
    params : sequence of TiltingParams
        Limits of each world.
    """

    def __init__(self, params) -> None:
        params = list(params)
        self.B = len(params)

        def col(values):
            v = np.asarray(values, dtype=float).reshape(self.B, -1)
            return float(v[0, 0]) if v.shape[1] == 1 and np.all(v == v[0]) else v

        self._adm = col([p.alpha_dot_max for p in params])
        self._am = col([p.alpha_max for p in params])
        self._wmin = col([p.w_min for p in params])
        self._wmax = col([p.w_max for p in params])
        sig = np.asarray([np.asarray(p.sigma, dtype=float) for p in params])
        self._sig = sig[0] if np.all(sig == sig[0]) else sig

    def __call__(self, alpha_dot_r: np.ndarray, w_r: np.ndarray, x: np.ndarray):
        """Limited ``(α̇_r (B, 4), w_r (B, 4))`` from the references (B, 4) and the states
        ``x`` (B, >= 17) (tilt angles ``x[:, 13:17]``)."""
        adm, am = self._adm, self._am
        ad = np.asarray(alpha_dot_r, float).clip(-adm, adm)
        al = x[:, 13:17]
        hi, lo = al >= am, al <= -am
        if hi.any() or lo.any():
            ad = np.where(hi & (ad > 0), 0.0, ad)
            ad = np.where(lo & (ad < 0), 0.0, ad)
        w = self._sig * np.abs(np.asarray(w_r, float)).clip(self._wmin, self._wmax)
        return ad, w
