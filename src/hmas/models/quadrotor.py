"""Coplanar quadrotor (thesis §5.2.1, (5.1)-(5.4)), its mixer, a PX4-like body-rate
controller and a noisy attitude estimate.

State of the rigid-body model (5.3), shape ``(13,)``::

    x = [p (3) world [m], v (3) world [m/s], q (4) body->world [w, x, y, z], ω (3) body [rad/s]]

Input: squared rotor speeds ``w² (4,)`` [rad²/s²] (the mixer (5.4) maps them to ``[f_z, τ]``).

Frames: world z up, gravity ``-g e3``; body x forward, y left, z up (thrust along ``+e3``).
Rotor ``i`` sits at ``p_i`` (body frame) and spins counter-clockwise about ``+e3`` when
``spin[i] = +1``; its drag torque on the body is ``-spin[i] k_m w_i² e3`` (REFERENCE errata of
(5.4): ``τ = Σ (k_t p_i × e3 + k_m,i e3) w_i²`` with ``k_m,i = -spin_i k_m``).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.geometry import quat_multiply, quat_to_rotation

__all__ = [
    "G",
    "QuadrotorParams",
    "iris",
    "qav250",
    "mixer_matrix",
    "wrench_from_rotor_speeds",
    "rotor_speeds_from_wrench",
    "allocate",
    "quadrotor_dynamics",
    "RateControllerParams",
    "RateController",
    "AttitudeEstimateParams",
    "AttitudeEstimator",
    "quat_exp_small",
]

G = 9.81  # gravity [m/s^2]


def _x_layout(arm: float) -> np.ndarray:
    """Rotor positions of a PX4 quad-X (motor order 1 front-right, 2 rear-left,
    3 front-left, 4 rear-right), arm length ``arm`` [m] from the centre."""
    a = arm / np.sqrt(2.0)
    return np.array([[a, -a, 0.0], [-a, a, 0.0], [a, a, 0.0], [-a, -a, 0.0]])


@dataclass(frozen=True)
class QuadrotorParams:
    """Physical parameters of a coplanar quadrotor (thesis (5.1)-(5.3)).

    Attributes
    ----------
    name : str
        Label.
    mass : float
        Mass ``m`` [kg].
    inertia : ndarray (3, 3)
        Inertia ``J_B`` about the CoM, body frame [kg m²].
    k_t : float
        Thrust coefficient [N s²/rad²], ``f_i = k_t w_i²``.
    k_m : float
        Drag-torque coefficient [N m s²/rad²], ``τ_i = k_m w_i²``.
    rotor_positions : ndarray (4, 3)
        ``p_i`` in the body frame [m].
    spin : ndarray (4,)
        +1 for a rotor spinning counter-clockwise about ``+e3`` (seen from above), -1 else.
    w_min, w_max : float
        Rotor speed limits [rad/s].
    """

    name: str
    mass: float
    inertia: np.ndarray
    k_t: float
    k_m: float
    rotor_positions: np.ndarray
    spin: np.ndarray = field(default_factory=lambda: np.array([1.0, 1.0, -1.0, -1.0]))
    w_min: float = 0.0
    w_max: float = 1100.0

    def __post_init__(self) -> None:
        J = np.asarray(self.inertia, dtype=float)
        if J.shape == (3,):
            J = np.diag(J)
        P = np.asarray(self.rotor_positions, dtype=float)
        s = np.asarray(self.spin, dtype=float).reshape(-1)
        if not (np.isfinite(self.mass) and self.mass > 0):
            raise InvalidConfigError(f"mass must be > 0 kg, got {self.mass}")
        if J.shape != (3, 3) or not np.allclose(J, J.T) or np.linalg.eigvalsh(J).min() <= 0:
            raise InvalidConfigError("inertia must be a symmetric positive definite (3, 3) array")
        if not (self.k_t > 0 and self.k_m > 0):
            raise InvalidConfigError(f"k_t and k_m must be > 0, got {self.k_t}, {self.k_m}")
        if P.shape != (4, 3) or s.shape != (4,) or not np.all(np.abs(s) == 1):
            raise InvalidConfigError("rotor_positions must be (4, 3) and spin four values ±1")
        if not (0 <= self.w_min < self.w_max):
            raise InvalidConfigError(f"need 0 <= w_min < w_max, got {self.w_min}, {self.w_max}")
        object.__setattr__(self, "inertia", J)
        object.__setattr__(self, "rotor_positions", P)
        object.__setattr__(self, "spin", s)
        try:
            np.linalg.inv(mixer_matrix(self))
        except np.linalg.LinAlgError as err:
            raise InvalidConfigError(
                "degenerate rotor layout: the mixer (5.4) is singular") from err

    @property
    def f_z_max(self) -> float:
        """Largest collective thrust ``4 k_t w_max²`` [N]."""
        return 4.0 * self.k_t * self.w_max**2

    @property
    def hover_thrust(self) -> float:
        """``m g`` [N]."""
        return self.mass * G

    @property
    def hover_speed(self) -> float:
        """Rotor speed at hover [rad/s]."""
        return float(np.sqrt(self.hover_thrust / (4.0 * self.k_t)))

    def scaled(self, k_t: float = 1.0, k_m: float = 1.0, mass: float = 1.0) -> QuadrotorParams:
        """A copy with ``k_t``, ``k_m`` and ``mass`` multiplied by the given factors."""
        return replace(self, k_t=self.k_t * k_t, k_m=self.k_m * k_m, mass=self.mass * mass)


def iris() -> QuadrotorParams:
    """IRIS-like vehicle (1.5 kg), the thesis's Gazebo model (§5.4.4).

    Values from the PX4 SITL Gazebo model ``iris.sdf`` (PX4-SITL_gazebo): mass 1.5 kg,
    inertia diag(0.029125, 0.029125, 0.055225) kg m², motorConstant 5.84e-6 N s²,
    momentConstant 0.06 m (k_m = 0.06 k_t), maxRotVelocity 1100 rad/s; the rotors of that model
    sit at (±0.13, ±0.22) m / (±0.13, ±0.20) m, replaced here by a symmetric X of 0.25 m arm
    (about the 50 cm diagonal quoted in §5.4.4).
    """
    return QuadrotorParams(
        name="iris", mass=1.5, inertia=np.diag([0.029125, 0.029125, 0.055225]),
        k_t=5.84e-6, k_m=0.06 * 5.84e-6, rotor_positions=_x_layout(0.25),
        w_min=100.0, w_max=1100.0,
    )


def qav250() -> QuadrotorParams:
    """QAV250-like vehicle (0.86 kg, 25 cm diagonal), the thesis's lab drone (§5.4.1, §5.4.4).

    Mass and size from the thesis. The inertia, rotor coefficients and speed limit are NOT
    published: they are representative values for a 250-class frame with 5-inch propellers,
    chosen here (inertia diag(0.0045, 0.0045, 0.0080) kg m², k_t = 1.2e-6 N s², k_m/k_t =
    0.016 m, w_max = 2600 rad/s, i.e. about 8 N per rotor and a thrust-to-weight ratio of 3.9).
    """
    return QuadrotorParams(
        name="qav250", mass=0.86, inertia=np.diag([0.0045, 0.0045, 0.0080]),
        k_t=1.2e-6, k_m=0.016 * 1.2e-6, rotor_positions=_x_layout(0.125),
        w_min=200.0, w_max=2600.0,
    )


def mixer_matrix(params: QuadrotorParams) -> np.ndarray:
    """The mixer ``F`` of (5.4) (REFERENCE errata): ``[f_z; τ] = F w²``, shape (4, 4).

    Row 0: ``k_t`` for each rotor; rows 1-3: ``k_t p_i × e3 + k_m,i e3`` with
    ``k_m,i = -spin_i k_m``.
    """
    e3 = np.array([0.0, 0.0, 1.0])
    F = np.empty((4, 4))
    F[0, :] = params.k_t
    for i in range(4):
        F[1:, i] = params.k_t * np.cross(params.rotor_positions[i], e3) \
            - params.spin[i] * params.k_m * e3
    return F


def wrench_from_rotor_speeds(w2, params: QuadrotorParams) -> tuple[float, np.ndarray]:
    """``(f_z [N], τ (3,) [N m])`` from squared rotor speeds ``w² (4,)`` [rad²/s²]."""
    w2 = np.asarray(w2, dtype=float).reshape(4)
    out = mixer_matrix(params) @ w2
    return float(out[0]), out[1:]


def allocate(f_z: float, tau, Finv: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """Thrust-priority allocation with rotor limits, for a precomputed ``Finv = F^{-1}``.

    Returns squared rotor speeds (4,) in ``[w_min², w_max²]``: ``F^{-1} [f_z; τ]`` when it
    fits; otherwise the collective-thrust part is clipped and the torque part scaled down
    until every rotor fits (a simple version of PX4's airmode-off mixer).
    """
    tau = np.asarray(tau, dtype=float).reshape(3)
    lo, hi = params.w_min**2, params.w_max**2
    base = np.clip(Finv[:, 0] * float(f_z), lo, hi)
    dt = Finv[:, 1:] @ tau
    tot = base + dt
    if np.all((tot >= lo) & (tot <= hi)):
        return tot
    scale = 1.0
    for i in range(4):
        if dt[i] > 0 and tot[i] > hi:
            scale = min(scale, (hi - base[i]) / dt[i])
        elif dt[i] < 0 and tot[i] < lo:
            scale = min(scale, (lo - base[i]) / dt[i])
    return np.clip(base + max(scale, 0.0) * dt, lo, hi)


def rotor_speeds_from_wrench(f_z: float, tau, params: QuadrotorParams,
                             saturate: bool = True) -> np.ndarray:
    """Squared rotor speeds ``F^{-1} [f_z; τ]`` (4,) of (5.4).

    With ``saturate`` the result is clipped to ``[w_min², w_max²]`` by :func:`allocate`
    (thrust kept, torque scaled down when the rotors cannot deliver both).
    """
    Finv = np.linalg.inv(mixer_matrix(params))
    if not saturate:
        wrench = np.concatenate([[float(f_z)], np.asarray(tau, dtype=float).reshape(3)])
        return Finv @ wrench
    return allocate(f_z, tau, Finv, params)


def quadrotor_dynamics(x: np.ndarray, u: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """Right-hand side of (5.3) with the mixer (5.4): ``ẋ = f(x, w², params)``.

    Parameters
    ----------
    x : ndarray (13,)
        ``[p, v, q, ω]`` (see module docstring).
    u : ndarray (4,)
        Squared rotor speeds [rad²/s²] (already saturated by the caller).
    params : QuadrotorParams

    Returns
    -------
    ndarray (13,)
    """
    q = x[6:10]
    w = x[10:13]
    f_z, tau = wrench_from_rotor_speeds(u, params)
    R = quat_to_rotation(q)
    J = params.inertia
    dx = np.empty(13)
    dx[0:3] = x[3:6]
    dx[3:6] = f_z / params.mass * R[:, 2] - np.array([0.0, 0.0, G])
    qw, qx, qy, qz = q
    wx, wy, wz = w
    dx[6] = 0.5 * (-qx * wx - qy * wy - qz * wz)
    dx[7] = 0.5 * (qw * wx + qy * wz - qz * wy)
    dx[8] = 0.5 * (qw * wy + qz * wx - qx * wz)
    dx[9] = 0.5 * (qw * wz + qx * wy - qy * wx)
    dx[10:13] = np.linalg.solve(J, tau - np.cross(w, J @ w))
    return dx


@dataclass(frozen=True)
class RateControllerParams:
    """PX4-like body-rate PID, one per axis, with integrator clamp and torque saturation.

    Gains act on the rate error and are multiplied by the inertia, so the same gains suit
    both vehicles: ``τ = J (K_p e + K_i ∫e - K_d dω/dt) + ω × J ω``.
    Values are representative of PX4 ``MC_ROLLRATE_*`` tunings (not printed in the thesis).

    Attributes
    ----------
    k_p, k_i, k_d : ndarray (3,)
        Gains [1/s], [1/s²], [-] per body axis.
    integ_limit : float
        Clamp of ``∫e`` [rad].
    tau_max : ndarray (3,)
        Torque saturation [N m] (None: from the rotor limits only).
    d_filter_hz : float
        Cut-off of the derivative filter [Hz].
    """

    k_p: np.ndarray = field(default_factory=lambda: np.array([25.0, 25.0, 12.0]))
    k_i: np.ndarray = field(default_factory=lambda: np.array([40.0, 40.0, 20.0]))
    k_d: np.ndarray = field(default_factory=lambda: np.array([0.3, 0.3, 0.0]))
    integ_limit: float = 0.3
    tau_max: np.ndarray | None = None
    d_filter_hz: float = 30.0


class RateController:
    """Discrete body-rate PID (thin state holder around :class:`RateControllerParams`)."""

    def __init__(self, params: RateControllerParams, vehicle: QuadrotorParams) -> None:
        self.p = params
        self.vehicle = vehicle
        self.reset()

    def reset(self) -> None:
        self.integ = np.zeros(3)
        self.prev_w = None
        self.dw = np.zeros(3)

    def torque(self, omega_ref: np.ndarray, omega_meas: np.ndarray, dt: float) -> np.ndarray:
        """Torque command [N m] tracking ``omega_ref`` (body, rad/s) from a measured rate."""
        e = np.asarray(omega_ref, float) - omega_meas
        self.integ = np.clip(self.integ + e * dt, -self.p.integ_limit, self.p.integ_limit)
        if self.prev_w is not None:
            a = dt / (dt + 1.0 / (2 * np.pi * self.p.d_filter_hz))
            self.dw = (1 - a) * self.dw + a * (omega_meas - self.prev_w) / dt
        self.prev_w = np.array(omega_meas, float)
        J = self.vehicle.inertia
        acc = self.p.k_p * e + self.p.k_i * self.integ - self.p.k_d * self.dw
        tau = J @ acc + np.cross(omega_meas, J @ omega_meas)
        if self.p.tau_max is not None:
            tau = np.clip(tau, -np.asarray(self.p.tau_max), np.asarray(self.p.tau_max))
        return tau


def quat_exp_small(phi: np.ndarray) -> np.ndarray:
    """Unit quaternion of the rotation vector ``phi`` (3,) [rad]."""
    phi = np.asarray(phi, float)
    a = float(np.linalg.norm(phi))
    if a < 1e-12:
        return np.array([1.0, *(0.5 * phi)]) / np.sqrt(1.0 + 0.25 * a * a)
    return np.concatenate([[np.cos(a / 2)], np.sin(a / 2) * phi / a])


@dataclass(frozen=True)
class AttitudeEstimateParams:
    """Attitude estimate ``q̂ = q ∘ exp(bias + n)``, ``n ~ N(0, σ² I)`` per sample.

    Attributes
    ----------
    sigma : float
        Per-sample noise [rad] (white; PX4's EKF2 attitude error is of the order of 0.5°).
    bias : ndarray (3,)
        Constant body-frame rotation-vector bias [rad].
    gyro_sigma : float
        White noise on the rate measured by the low-level controller [rad/s].
    """

    sigma: float = 0.0
    bias: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gyro_sigma: float = 0.0

    def __post_init__(self) -> None:
        b = np.asarray(self.bias, float).reshape(-1)
        if b.shape != (3,) or not np.all(np.isfinite(b)):
            raise InvalidConfigError("attitude bias must be three finite values [rad]")
        if not (self.sigma >= 0 and self.gyro_sigma >= 0):
            raise InvalidConfigError("attitude noise standard deviations must be >= 0")
        object.__setattr__(self, "bias", b)


class AttitudeEstimator:
    """Noisy, biased attitude and rate estimates at the plant rate (explicit RNG)."""

    def __init__(self, params: AttitudeEstimateParams, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError("rng must be a numpy.random.Generator")
        self.p = params
        self.rng = rng

    def attitude(self, q_true: np.ndarray) -> np.ndarray:
        """``q̂`` (4,) for the true attitude ``q_true``."""
        phi = self.p.bias + (self.p.sigma * self.rng.standard_normal(3) if self.p.sigma else 0.0)
        return quat_multiply(q_true, quat_exp_small(phi))

    def rate(self, w_true: np.ndarray) -> np.ndarray:
        """Measured body rate (3,) [rad/s]."""
        if self.p.gyro_sigma:
            return w_true + self.p.gyro_sigma * self.rng.standard_normal(3)
        return np.array(w_true, float)
