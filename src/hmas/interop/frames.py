"""Frame conventions at the boundary with PX4 / MAVLink, done once.

This library
    world ENU (x east, y north, z up), body FLU (x forward, y left, z up); quaternions
    scalar-first ``[w, x, y, z]`` rotating body vectors into the world (body -> world).
PX4 / MAVLink
    world NED (x north, y east, z down), body FRD (x forward, y right, z down); quaternions are
    also scalar-first ``[w, x, y, z]`` and body -> world, but between FRD and NED.

The two world frames differ by the proper rotation ``T_w`` (swap x and y, flip z; 180 deg about
``(1, 1, 0)/sqrt 2``), the two body frames by ``T_b = diag(1, -1, -1)`` (180 deg about x). Both
are symmetric involutions, so every conversion is its own inverse::

    v_ned = T_w v_enu          ω_frd = T_b ω_flu
    R_ned_frd = T_w R_enu_flu T_b     q_ned_frd = q_Tw ∘ q_enu_flu ∘ q_Tb

Thrust
    PX4's ``SET_ATTITUDE_TARGET.thrust`` is a normalised collective thrust in ``[0, 1]`` along
    the body -z (FRD) axis. :class:`ThrustModel` maps newtons to it through the hover thrust
    ``u_h`` (PX4 parameter ``MPC_THR_HOVER``): with ``r = F / (m g)``,

    ``model="linear"``     ``u = u_h r``          (PX4's own assumption: thrust linear in
                                                   the command, e.g. ``THR_MDL_FAC = 1``)
    ``model="quadratic"``  ``u = u_h sqrt(r)``    (command linear in rotor speed, thrust
                                                   quadratic in it: ``THR_MDL_FAC = 0``)

    clipped to ``[u_min, u_max]``; :meth:`ThrustModel.to_newtons` is the inverse (used by the
    MAVLink vehicle simulator).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.geometry import quat_multiply

__all__ = [
    "G",
    "T_WORLD",
    "T_BODY",
    "Q_WORLD",
    "Q_BODY",
    "enu_to_ned",
    "ned_to_enu",
    "flu_to_frd",
    "frd_to_flu",
    "quat_enu_flu_to_ned_frd",
    "quat_ned_frd_to_enu_flu",
    "rot_enu_flu_to_ned_frd",
    "rot_ned_frd_to_enu_flu",
    "quat_to_xyzw",
    "quat_from_xyzw",
    "ThrustModel",
]

G = 9.81
"""Gravity [m/s^2], as in the rest of the library."""

T_WORLD = np.array([[0.0, 1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, -1.0]])
"""ENU <-> NED vector map (symmetric, orthogonal, det +1)."""

T_BODY = np.diag([1.0, -1.0, -1.0])
"""FLU <-> FRD vector map (symmetric, orthogonal, det +1)."""

_S = np.sqrt(0.5)
Q_WORLD = np.array([0.0, _S, _S, 0.0])
"""Quaternion of :data:`T_WORLD` (180 deg about (1, 1, 0)/sqrt 2)."""

Q_BODY = np.array([0.0, 1.0, 0.0, 0.0])
"""Quaternion of :data:`T_BODY` (180 deg about x)."""


def _vec3(v, name: str) -> np.ndarray:
    a = np.asarray(v, dtype=float)
    if a.shape[-1:] != (3,):
        raise InvalidInputError(f"{name} must have shape (..., 3), got {a.shape}")
    return a


def _quat(q, name: str) -> np.ndarray:
    a = np.asarray(q, dtype=float)
    if a.shape[-1:] != (4,):
        raise InvalidInputError(f"{name} must have shape (..., 4) [w, x, y, z], got {a.shape}")
    return a


def enu_to_ned(v) -> np.ndarray:
    """World vector(s) ``(..., 3)`` from ENU to NED: ``[y, x, -z]``."""
    a = _vec3(v, "v")
    return np.stack([a[..., 1], a[..., 0], -a[..., 2]], axis=-1)


def ned_to_enu(v) -> np.ndarray:
    """World vector(s) ``(..., 3)`` from NED to ENU (the same map: it is an involution)."""
    return enu_to_ned(v)


def flu_to_frd(v) -> np.ndarray:
    """Body vector(s) ``(..., 3)`` (positions, rates, forces) from FLU to FRD: ``[x, -y, -z]``."""
    a = _vec3(v, "v")
    return np.stack([a[..., 0], -a[..., 1], -a[..., 2]], axis=-1)


def frd_to_flu(v) -> np.ndarray:
    """Body vector(s) ``(..., 3)`` from FRD to FLU (the same map)."""
    return flu_to_frd(v)


def quat_enu_flu_to_ned_frd(q) -> np.ndarray:
    """Attitude ``[w, x, y, z]`` (FLU body -> ENU world) to PX4's (FRD body -> NED world).

    ``q_ned_frd = q_Tw ∘ q ∘ q_Tb``; the sign is made canonical (``w >= 0``).
    """
    a = _quat(q, "q")
    out = quat_multiply(quat_multiply(Q_WORLD, a), Q_BODY)
    return np.where(out[..., :1] < 0, -out, out)


def quat_ned_frd_to_enu_flu(q) -> np.ndarray:
    """PX4 attitude ``[w, x, y, z]`` (FRD -> NED) to this library's (FLU -> ENU), ``w >= 0``."""
    # q_Tw and q_Tb are their own inverses up to sign, so the map is the same.
    return quat_enu_flu_to_ned_frd(q)


def rot_enu_flu_to_ned_frd(R) -> np.ndarray:
    """Rotation matrix ``(..., 3, 3)`` body -> world from (FLU, ENU) to (FRD, NED)."""
    R = np.asarray(R, dtype=float)
    if R.shape[-2:] != (3, 3):
        raise InvalidInputError(f"R must have shape (..., 3, 3), got {R.shape}")
    return T_WORLD @ R @ T_BODY


def rot_ned_frd_to_enu_flu(R) -> np.ndarray:
    """Rotation matrix ``(..., 3, 3)`` body -> world from (FRD, NED) to (FLU, ENU)."""
    return rot_enu_flu_to_ned_frd(R)


def quat_to_xyzw(q) -> np.ndarray:
    """Scalar-first ``[w, x, y, z]`` to scalar-last ``[x, y, z, w]`` (SciPy, RotorPy, Foxglove)."""
    a = _quat(q, "q")
    return np.concatenate([a[..., 1:], a[..., :1]], axis=-1)


def quat_from_xyzw(q) -> np.ndarray:
    """Scalar-last ``[x, y, z, w]`` to scalar-first ``[w, x, y, z]``."""
    a = _quat(q, "q")
    return np.concatenate([a[..., 3:], a[..., :3]], axis=-1)


_THRUST_MODELS = ("linear", "quadratic")


@dataclass(frozen=True)
class ThrustModel:
    """Newtons <-> PX4 normalised collective thrust, through the hover thrust.

    Attributes
    ----------
    mass_kg : float
        Vehicle mass [kg] (the thrust that hovers is ``mass_kg * G`` newtons).
    hover_thrust : float
        Normalised thrust that hovers, in ``(0, 1)`` (PX4 ``MPC_THR_HOVER``; 0.5 by default,
        a vehicle with a thrust-to-weight ratio of 2 under the linear model).
    model : str
        ``"linear"`` or ``"quadratic"`` (see the module docstring).
    u_min, u_max : float
        Clip of the normalised command (PX4 idles near 0.05-0.1 when armed in flight).
    """

    mass_kg: float
    hover_thrust: float = 0.5
    model: str = "linear"
    u_min: float = 0.0
    u_max: float = 1.0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.mass_kg) and self.mass_kg > 0):
            raise InvalidConfigError(f"mass_kg must be > 0 [kg], got {self.mass_kg}")
        if not (0.0 < self.hover_thrust < 1.0):
            raise InvalidConfigError(
                f"hover_thrust must be in (0, 1) (PX4 MPC_THR_HOVER), got {self.hover_thrust}")
        if self.model not in _THRUST_MODELS:
            raise InvalidConfigError(
                f"thrust model {self.model!r} unknown; accepted: {', '.join(_THRUST_MODELS)}")
        if not (0.0 <= self.u_min < self.u_max <= 1.0):
            raise InvalidConfigError(
                f"need 0 <= u_min < u_max <= 1, got u_min={self.u_min}, u_max={self.u_max}")

    @property
    def hover_newtons(self) -> float:
        """Thrust that hovers [N]."""
        return self.mass_kg * G

    @property
    def max_newtons(self) -> float:
        """Thrust at ``u = 1`` [N]."""
        return self.to_newtons(1.0, clip=False)

    def to_normalized(self, thrust_n, clip: bool = True):
        """Collective thrust [N] (scalar or array, >= 0) to normalised thrust."""
        f = np.asarray(thrust_n, dtype=float)
        r = np.maximum(f, 0.0) / self.hover_newtons
        u = self.hover_thrust * (r if self.model == "linear" else np.sqrt(r))
        if clip:
            u = np.clip(u, self.u_min, self.u_max)
        return float(u) if u.ndim == 0 else u

    def to_newtons(self, u, clip: bool = True):
        """Normalised thrust (scalar or array) to collective thrust [N] (inverse map)."""
        u = np.asarray(u, dtype=float)
        if clip:
            u = np.clip(u, self.u_min, self.u_max)
        r = u / self.hover_thrust
        f = self.hover_newtons * (r if self.model == "linear" else r * r)
        return float(f) if f.ndim == 0 else f
