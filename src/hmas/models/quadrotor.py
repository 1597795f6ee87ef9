"""Coplanar quadrotor (thesis §5.2.1, (5.1)-(5.4)), its mixer, a PX4-like body-rate
controller and a noisy attitude estimate.

State of the rigid-body model (5.3), shape ``(13,)``::

    x = [p (3) world [m], v (3) world [m/s], q (4) body->world [w, x, y, z], ω (3) body [rad/s]]

Input: squared rotor speeds ``w² (4,)`` [rad²/s²] (the mixer (5.4) maps them to ``[f_z, τ]``).

Frames: world z up, gravity ``-g e3``; body x forward, y left, z up (thrust along ``+e3``).
Rotor ``i`` sits at ``p_i`` (body frame) and spins counter-clockwise about ``+e3`` when
``spin[i] = +1``; its drag torque on the body is ``-spin[i] k_m w_i² e3``
(docs/errata.md#mixer-matrix, on (5.4): ``τ = Σ (k_t p_i × e3 + k_m,i e3) w_i²`` with
``k_m,i = -spin_i k_m``).

Performance: everything that depends only on the parameters (the mixer ``F``, ``F^{-1}``,
``J_B^{-1}``) is computed once when a :class:`QuadrotorParams` is built and kept on it
(read-only); the right-hand side, the RK4 step :func:`quadrotor_step` and the rate PID work on
Python floats, so one plant step (RK4 + rate PID + allocation) costs some tens of microseconds
(benchmark ``landing_plant_realtime``), far below the 2 ms plant step.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.geometry import quat_multiply, quat_to_rotation
from hmas.models.integrators import on_lists, rk4_step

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
    "rigid_body_dynamics",
    "quadrotor_step",
    "RateControllerParams",
    "RateController",
    "AttitudeEstimateParams",
    "AttitudeEstimator",
    "quat_exp_small",
    "AeroParams",
    "ConstantWind",
    "GustWind",
    "aero_force",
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
        # private copies, made read-only below: the derived matrices cached on this object
        # must stay consistent with the fields
        J = np.array(self.inertia, dtype=float)
        if J.shape == (3,):
            J = np.diag(J)
        P = np.array(self.rotor_positions, dtype=float)
        s = np.array(self.spin, dtype=float).reshape(-1)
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
        for name, arr in (("inertia", J), ("rotor_positions", P), ("spin", s)):
            arr.setflags(write=False)
            object.__setattr__(self, name, arr)
        # derived values, computed once per parameter set (not dataclass fields: they take
        # no part in __eq__/__repr__ and are rebuilt by dataclasses.replace)
        F = _compute_mixer(self)
        try:
            Finv = np.linalg.inv(F)
        except np.linalg.LinAlgError as err:
            raise InvalidConfigError(
                "degenerate rotor layout: the mixer (5.4) is singular") from err
        Jinv = np.linalg.inv(J)
        for arr in (F, Finv, Jinv):
            arr.setflags(write=False)
        object.__setattr__(self, "_mixer", F)
        object.__setattr__(self, "_mixer_inv", Finv)
        object.__setattr__(self, "_inertia_inv", Jinv)
        # plain-float copies for the scalar hot paths
        object.__setattr__(self, "_J_t", tuple(map(tuple, J.tolist())))
        object.__setattr__(self, "_Jinv_t", tuple(map(tuple, Jinv.tolist())))
        object.__setattr__(self, "_Finv_rows", tuple(map(tuple, Finv.tolist())))

    def __setstate__(self, state: dict) -> None:
        # unpickling (process pools) restores the cache; keep its arrays read-only
        self.__dict__.update(state)
        for v in state.values():
            if isinstance(v, np.ndarray):
                v.setflags(write=False)

    @property
    def mixer(self) -> np.ndarray:
        """The mixer ``F`` of (5.4), (4, 4), computed once (read-only array)."""
        return self._mixer

    @property
    def mixer_inv(self) -> np.ndarray:
        """``F^{-1}`` (4, 4), computed once (read-only array)."""
        return self._mixer_inv

    @property
    def inertia_inv(self) -> np.ndarray:
        """``J_B^{-1}`` (3, 3) [1/(kg m²)], computed once (read-only array)."""
        return self._inertia_inv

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


def _compute_mixer(params: QuadrotorParams) -> np.ndarray:
    """The mixer of (5.4) computed from the fields (called once per parameter set)."""
    e3 = np.array([0.0, 0.0, 1.0])
    F = np.empty((4, 4))
    F[0, :] = params.k_t
    for i in range(4):
        F[1:, i] = params.k_t * np.cross(params.rotor_positions[i], e3) \
            - params.spin[i] * params.k_m * e3
    return F


def mixer_matrix(params: QuadrotorParams) -> np.ndarray:
    """The mixer ``F`` of (5.4) (docs/errata.md#mixer-matrix): ``[f_z; τ] = F w²``, shape (4, 4).

    Row 0: ``k_t`` for each rotor; rows 1-3: ``k_t p_i × e3 + k_m,i e3`` with
    ``k_m,i = -spin_i k_m``. Computed once per :class:`QuadrotorParams` (cached on it); this
    returns a writeable copy (use ``params.mixer`` for the cached read-only array).
    """
    return params.mixer.copy()


def wrench_from_rotor_speeds(w2, params: QuadrotorParams) -> tuple[float, np.ndarray]:
    """``(f_z [N], τ (3,) [N m])`` from squared rotor speeds ``w² (4,)`` [rad²/s²]."""
    w2 = np.asarray(w2, dtype=float).reshape(4)
    out = params.mixer @ w2
    return float(out[0]), out[1:]


def allocate(f_z: float, tau, Finv: np.ndarray, params: QuadrotorParams) -> np.ndarray:
    """Thrust-priority allocation with rotor limits, for a precomputed ``Finv = F^{-1}``.

    Returns squared rotor speeds (4,) in ``[w_min², w_max²]``: ``F^{-1} [f_z; τ]`` when it
    fits; otherwise the collective-thrust part is clipped and the torque part scaled down
    until every rotor fits (a simple version of PX4's airmode-off mixer). NaN/inf inputs
    raise :class:`~hmas.errors.InvalidInputError` (they would reach the rotors as NaN).
    """
    t0, t1, t2 = np.asarray(tau, dtype=float).reshape(3).tolist()
    f = float(f_z)
    if not (math.isfinite(f) and math.isfinite(t0) and math.isfinite(t1) and math.isfinite(t2)):
        raise InvalidInputError(
            f"allocate needs a finite thrust [N] and torque [N m]; got f_z={f!r}, "
            f"tau={[t0, t1, t2]!r}")
    lo, hi = params.w_min**2, params.w_max**2
    base, dt = [], []
    # the vehicle's own F^{-1} (the autopilot's case) as floats converted once
    rows = (getattr(params, "_Finv_rows", None) if Finv is params._mixer_inv else None) \
        or np.asarray(Finv, dtype=float).tolist()
    for r in rows:
        b = r[0] * f
        base.append(lo if b < lo else (hi if b > hi else b))
        dt.append(r[1] * t0 + r[2] * t1 + r[3] * t2)
    tot = [b + d for b, d in zip(base, dt)]
    if all(lo <= v <= hi for v in tot):
        return np.array(tot)
    scale = 1.0
    for i in range(4):
        if dt[i] > 0 and tot[i] > hi:
            scale = min(scale, (hi - base[i]) / dt[i])
        elif dt[i] < 0 and tot[i] < lo:
            scale = min(scale, (lo - base[i]) / dt[i])
    scale = max(scale, 0.0)
    return np.array([min(max(b + scale * d, lo), hi) for b, d in zip(base, dt)])


def rotor_speeds_from_wrench(f_z: float, tau, params: QuadrotorParams,
                             saturate: bool = True) -> np.ndarray:
    """Squared rotor speeds ``F^{-1} [f_z; τ]`` (4,) of (5.4).

    With ``saturate`` the result is clipped to ``[w_min², w_max²]`` by :func:`allocate`
    (thrust kept, torque scaled down when the rotors cannot deliver both).
    """
    Finv = params.mixer_inv
    if not saturate:
        wrench = np.concatenate([[float(f_z)], np.asarray(tau, dtype=float).reshape(3)])
        return Finv @ wrench
    return allocate(f_z, tau, Finv, params)


_INF = math.inf


def _rhs(s: list, u: tuple, _params: object = None) -> list:
    """(5.3) on Python floats: ``s`` the 13 state values, ``u = (f_m, tx, ty, tz, J, Ji)``
    with ``f_m = f_z / m`` [m/s²], torque ``(tx, ty, tz)`` [N m], ``J``/``Ji`` the inertia
    and its inverse as nested tuples (the ``f(x, u, params)`` form of the integrators)."""
    f_m, tx, ty, tz, J, Ji = u
    _, _, _, vx, vy, vz, qw, qx, qy, qz, wx, wy, wz = s
    n2 = qw * qw + qx * qx + qy * qy + qz * qz
    if not 1e-24 < n2 < _INF:
        raise InvalidInputError(
            "quaternion is zero, NaN or inf; pass finite non-zero [w, x, y, z] (normalised here)")
    # third column of R(q / |q|): the body z axis in the world
    a = 2.0 * f_m / n2
    J0, J1, J2 = J
    Jw0 = J0[0] * wx + J0[1] * wy + J0[2] * wz
    Jw1 = J1[0] * wx + J1[1] * wy + J1[2] * wz
    Jw2 = J2[0] * wx + J2[1] * wy + J2[2] * wz
    # τ - ω × J ω
    c0 = tx - (wy * Jw2 - wz * Jw1)
    c1 = ty - (wz * Jw0 - wx * Jw2)
    c2 = tz - (wx * Jw1 - wy * Jw0)
    K0, K1, K2 = Ji
    return [
        vx, vy, vz,
        a * (qx * qz + qw * qy),
        a * (qy * qz - qw * qx),
        f_m - a * (qx * qx + qy * qy) - G,
        0.5 * (-qx * wx - qy * wy - qz * wz),
        0.5 * (qw * wx + qy * wz - qz * wy),
        0.5 * (qw * wy + qz * wx - qx * wz),
        0.5 * (qw * wz + qx * wy - qy * wx),
        K0[0] * c0 + K0[1] * c1 + K0[2] * c2,
        K1[0] * c0 + K1[1] * c1 + K1[2] * c2,
        K2[0] * c0 + K2[1] * c1 + K2[2] * c2,
    ]


def _state_list(x) -> list:
    x = np.asarray(x, dtype=float)
    if x.shape != (13,):
        raise InvalidInputError(f"quadrotor state must have shape (13,), got {x.shape}")
    return x.tolist()


def _wrench_list(wrench) -> list:
    w = np.asarray(wrench, dtype=float)
    if w.shape != (4,):
        raise InvalidInputError(f"wrench [f_z, τ] must have shape (4,), got {w.shape}")
    return w.tolist()


def rigid_body_dynamics(x: np.ndarray, wrench: np.ndarray,
                        params: QuadrotorParams) -> np.ndarray:
    """Right-hand side of (5.3) for a body wrench: ``ẋ = f(x, [f_z, τ], params)``.

    Parameters
    ----------
    x : ndarray (13,)
        ``[p, v, q, ω]`` (see module docstring). The rotation uses ``q / |q|``; ``q̇ =
        ½ M(q) ω`` uses ``q`` as given.
    wrench : ndarray (4,)
        ``[f_z [N], τ (3,) [N m]]`` in the body frame (the mixer output ``F w²``).
    params : QuadrotorParams

    Returns
    -------
    ndarray (13,)
    """
    f, tx, ty, tz = _wrench_list(wrench)
    return np.array(_rhs(_state_list(x), (f / params.mass, tx, ty, tz,
                                          params._J_t, params._Jinv_t)))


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
    u = np.asarray(u, dtype=float)
    if u.shape != (4,):
        raise InvalidInputError(f"squared rotor speeds must have shape (4,), got {u.shape}")
    return rigid_body_dynamics(x, params.mixer @ u, params)


_RK4_LISTS = on_lists(rk4_step)


def quadrotor_step(x: np.ndarray, w2: np.ndarray | None, params: QuadrotorParams, dt: float,
                   *, wrench: np.ndarray | None = None, normalize: bool = True) -> np.ndarray:
    """One classical RK4 step of (5.3)-(5.4) with the rotor speeds held over the step.

    :func:`hmas.models.integrators.rk4_step` (the one RK4 of hmas), traced onto Python float
    lists by :func:`hmas.models.integrators.on_lists`, on the right-hand side (5.3) written on
    floats with the mixer applied once per step instead of once per stage; the same result
    as ``rk4_step`` on :func:`quadrotor_dynamics`.

    Parameters
    ----------
    x : ndarray (13,)
        State at the start of the step.
    w2 : ndarray (4,) or None
        Squared rotor speeds [rad²/s²] held over the step (ignored when ``wrench`` is given).
    params : QuadrotorParams
    dt : float
        Step [s].
    wrench : ndarray (4,), optional
        ``[f_z, τ]`` held over the step instead of ``w2``.
    normalize : bool
        Renormalise the quaternion after the step.

    Returns
    -------
    ndarray (13,)
        State at ``t + dt``.
    """
    if wrench is None:
        if w2 is None:
            raise InvalidInputError("pass the squared rotor speeds w2 or a wrench")
        u = np.asarray(w2, dtype=float)
        if u.shape != (4,):
            raise InvalidInputError(f"squared rotor speeds must have shape (4,), got {u.shape}")
        f, tx, ty, tz = (params._mixer @ u).tolist()
    else:
        f, tx, ty, tz = _wrench_list(wrench)
    u = (f / params.mass, tx, ty, tz, params._J_t, params._Jinv_t)
    out = _RK4_LISTS(_rhs, _state_list(x), u, None, float(dt))
    if normalize:
        n = (out[6] ** 2 + out[7] ** 2 + out[8] ** 2 + out[9] ** 2) ** 0.5
        out[6] /= n
        out[7] /= n
        out[8] /= n
        out[9] /= n
    return np.array(out)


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
    """Discrete body-rate PID (thin state holder around :class:`RateControllerParams`).

    State: ``integ`` (3,) [rad] the clamped integral of the rate error, ``dw`` (3,) [rad/s²]
    the filtered rate derivative, ``prev_w`` the previous measured rate (None after a reset).
    The step runs on Python floats (gains and inertia converted once, at construction).
    """

    def __init__(self, params: RateControllerParams, vehicle: QuadrotorParams) -> None:
        self.p = params
        self.vehicle = vehicle
        self._kp = _float3(params.k_p, "k_p")
        self._ki = _float3(params.k_i, "k_i")
        self._kd = _float3(params.k_d, "k_d")
        self._tau_max = None if params.tau_max is None else _float3(params.tau_max, "tau_max")
        self._J = vehicle._J_t
        self._fc = 1.0 / (2 * np.pi * params.d_filter_hz)
        self.reset()

    def reset(self) -> None:
        """Zero the integral and the derivative filter."""
        self._integ = [0.0, 0.0, 0.0]
        self._prev = None
        self._dw = [0.0, 0.0, 0.0]

    @property
    def integ(self) -> np.ndarray:
        """Clamped integral of the rate error (3,) [rad]."""
        return np.array(self._integ)

    @property
    def dw(self) -> np.ndarray:
        """Filtered derivative of the measured rate (3,) [rad/s²]."""
        return np.array(self._dw)

    @property
    def prev_w(self) -> np.ndarray | None:
        """Previous measured rate (3,) [rad/s] (None after a reset)."""
        return None if self._prev is None else np.array(self._prev)

    def torque(self, omega_ref: np.ndarray, omega_meas: np.ndarray, dt: float) -> np.ndarray:
        """Torque command [N m] tracking ``omega_ref`` (body, rad/s) from a measured rate.

        ``τ = J (K_p e + K_i ∫e - K_d dω/dt) + ω × J ω``, clipped to ``tau_max`` when set.
        """
        r = np.asarray(omega_ref, dtype=float).reshape(3).tolist()
        w = np.asarray(omega_meas, dtype=float).reshape(3).tolist()
        lim = self.p.integ_limit
        kp, ki, kd = self._kp, self._ki, self._kd
        integ, dw, prev = self._integ, self._dw, self._prev
        a = dt / (dt + self._fc) if prev is not None else 0.0
        acc = [0.0, 0.0, 0.0]
        for i in range(3):
            e = r[i] - w[i]
            v = integ[i] + e * dt
            integ[i] = -lim if v < -lim else (lim if v > lim else v)
            if prev is not None:
                dw[i] = (1 - a) * dw[i] + a * (w[i] - prev[i]) / dt
            acc[i] = kp[i] * e + ki[i] * integ[i] - kd[i] * dw[i]
        self._prev = w
        (J00, J01, J02), (J10, J11, J12), (J20, J21, J22) = self._J
        wx, wy, wz = w
        Jw0 = J00 * wx + J01 * wy + J02 * wz
        Jw1 = J10 * wx + J11 * wy + J12 * wz
        Jw2 = J20 * wx + J21 * wy + J22 * wz
        tau = [J00 * acc[0] + J01 * acc[1] + J02 * acc[2] + (wy * Jw2 - wz * Jw1),
               J10 * acc[0] + J11 * acc[1] + J12 * acc[2] + (wz * Jw0 - wx * Jw2),
               J20 * acc[0] + J21 * acc[1] + J22 * acc[2] + (wx * Jw1 - wy * Jw0)]
        if self._tau_max is not None:
            tau = [min(max(t, -m), m) for t, m in zip(tau, self._tau_max)]
        return np.array(tau)


def _float3(v, name: str) -> list:
    a = np.asarray(v, dtype=float).reshape(-1)
    if a.shape == (1,):
        a = np.repeat(a, 3)
    if a.shape != (3,) or not np.all(np.isfinite(a)):
        raise InvalidConfigError(f"rate controller {name} must be 3 finite values (one per axis)")
    return a.tolist()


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


# ---------------------------------------------------------------------- drag and wind
@dataclass(frozen=True)
class AeroParams:
    """Aerodynamic drag of a quadrotor (issue 14), the model of RotorPy's ``Multirotor``
    (rotor drag and induced inflow linear in the body airspeed and the rotor speeds,
    parasitic drag quadratic)::

        v_a = R^T (v - w)                                    body airspeed [m/s]
        F_b = -(Σ_i ω_i) diag(k_d, k_d, k_z) v_a - diag(c_dx, c_dy, c_dz) |v_a| v_a

    Attributes
    ----------
    k_d : float
        Rotor drag coefficient [kg/rad] (RotorPy's ``k_d``).
    k_z : float
        Induced inflow coefficient [kg/rad] (RotorPy's ``k_z``).
    c_d : tuple (3,)
        Parasitic drag coefficients [N/(m/s)²] (RotorPy's ``c_Dx, c_Dy, c_Dz``).
    """

    k_d: float = 0.0
    k_z: float = 0.0
    c_d: tuple = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        c = np.asarray(self.c_d, float)
        if (not (math.isfinite(self.k_d) and self.k_d >= 0 and math.isfinite(self.k_z)
                 and self.k_z >= 0) or c.shape != (3,) or not np.all(np.isfinite(c))
                or np.any(c < 0)):
            raise InvalidConfigError(f"AeroParams need finite k_d, k_z >= 0 [kg/rad] and three "
                                     f"finite c_d >= 0 [N s²/m²], got {self}")
        # the coefficient vectors of aero_force, built once (not fields: no part in __eq__)
        kv, cv = np.array([self.k_d, self.k_d, self.k_z]), np.array(c)
        for a in (kv, cv):
            a.setflags(write=False)
        object.__setattr__(self, "_k_vec", kv)
        object.__setattr__(self, "_c_vec", cv)

    @classmethod
    def from_rotorpy(cls, quad_params: dict) -> AeroParams:
        """The coefficients of a RotorPy parameter dict."""
        return cls(k_d=float(quad_params.get("k_d", 0.0)), k_z=float(quad_params.get("k_z", 0.0)),
                   c_d=(float(quad_params.get("c_Dx", 0.0)), float(quad_params.get("c_Dy", 0.0)),
                        float(quad_params.get("c_Dz", 0.0))))


def aero_force(x: np.ndarray, w2: np.ndarray, wind: np.ndarray, aero: AeroParams) -> np.ndarray:
    """World-frame drag force (3,) [N] of :class:`AeroParams` at the state ``x`` (13,) with
    squared rotor speeds ``w2`` (4,) [rad²/s²] in the wind ``wind`` (3,) [m/s]."""
    R = quat_to_rotation(x[6:10])
    va = R.T @ (x[3:6] - np.asarray(wind, float))
    om = float(np.sum(np.sqrt(np.maximum(np.asarray(w2, float), 0.0))))
    fb = -om * aero._k_vec * va
    fb -= aero._c_vec * np.linalg.norm(va) * va
    return R @ fb


class ConstantWind:
    """A steady wind ``(3,)`` [m/s] (world frame); ``update(t, position)`` as RotorPy's
    wind profiles, so either plant takes it."""

    def __init__(self, velocity) -> None:
        v = np.asarray(velocity, float).reshape(-1)
        if v.shape != (3,) or not np.all(np.isfinite(v)):
            raise InvalidConfigError(f"wind velocity must be 3 finite numbers [m/s], got "
                                     f"{velocity!r}")
        self.velocity = v

    def update(self, t: float, position=None) -> np.ndarray:
        """The wind [m/s] at time ``t`` [s]."""
        return self.velocity.copy()


class GustWind(ConstantWind):
    """A mean wind plus gusts: a sum of ``n`` sinusoids per axis with periods between
    ``period_min`` and ``period_max`` [s] and random phases, scaled so that each horizontal
    axis' gust has standard deviation ``gust`` [m/s] along the mean direction and ``gust / 2``
    across it and vertically (a stationary, smooth, reproducible stand-in for turbulence).

    Parameters
    ----------
    velocity : array_like (3,)
        Mean wind [m/s].
    gust : float
        Gust standard deviation along the mean wind [m/s].
    rng : numpy.random.Generator
        Draws the phases and periods (record its seed).
    n, period_min, period_max : int, float, float
    """

    def __init__(self, velocity, gust: float, rng: np.random.Generator, n: int = 6,
                 period_min: float = 1.0, period_max: float = 10.0) -> None:
        super().__init__(velocity)
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError("GustWind needs a numpy.random.Generator")
        if not (math.isfinite(gust) and gust >= 0) or int(n) < 1 or not (
                0 < period_min <= period_max < math.inf):
            raise InvalidConfigError(f"GustWind needs gust >= 0 [m/s], n >= 1 and 0 < "
                                     f"period_min <= period_max finite [s], got {gust}, {n}, "
                                     f"{period_min}, {period_max}")
        self.gust = float(gust)
        self._om = 2 * np.pi / rng.uniform(period_min, period_max, size=(3, int(n)))
        self._ph = rng.uniform(0, 2 * np.pi, size=(3, int(n)))
        h = self.velocity[:2]
        e = h / np.linalg.norm(h) if np.linalg.norm(h) > 1e-9 else np.array([1.0, 0.0])
        self._axes = np.array([[e[0], e[1], 0.0], [-e[1], e[0], 0.0], [0.0, 0.0, 1.0]])
        self._amp = np.array([1.0, 0.5, 0.5]) * self.gust * np.sqrt(2.0 / int(n))

    def update(self, t: float, position=None) -> np.ndarray:
        g = self._amp * np.sum(np.sin(self._om * float(t) + self._ph), axis=1)
        return self.velocity + self._axes.T @ g
