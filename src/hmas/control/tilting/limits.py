"""Actuator limits and the attitude error of the tilting experiment (thesis §4.4).

Actuator limits applied to every controller's commands (the same for NMPC and FL): tilt-rate
references clipped to ``±α̇_max`` and stopped at the tilt limit ``±α_max`` (a servo with end
stops), spin references clipped to ``[w_min, w_max]`` in magnitude, with the spin direction
``σ_i`` of the parameter set.
"""

from __future__ import annotations

import numpy as np

from hmas.models.tilting.params import TiltingParams

__all__ = ["actuator_limits", "attitude_error_angle"]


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
