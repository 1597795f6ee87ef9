"""The landing NMPC (thesis §5.3.2) as a solver-independent :class:`OcpDescription`.

State ``x = [p_r (3) [m], v_r (3) [m/s], q (4)]`` (nx = 10), input
``u = [f_z [N], ω_d (3) [rad/s]]`` (nu = 4), model (5.10) with ``a_t = 0`` over the horizon::

    ṗ_r = v_r,   v̇_r = (1 + δ) f_z / m R(q) e3 - g e3,   q̇ = ½ M(q) ω_d

where ``δ`` (the one per-stage parameter) is a thrust-effectiveness correction, 0 nominally;
the optional integral action on altitude of :class:`LandingController` adapts it (an addition:
the thesis's NMPC has none, §5.4.5).

Stage residual (5.11), ny = 11, reference ``yref = [p_r^d, v_r^d, 0, f_ref, 0, 0, 0]``::

    y = [p_r (3), v_r (3), qᵀq - 1, f_z, ω_d (3)]

so that ``y - yref = [-e_p, -e_v, e_q, e_fz, e_w]`` (signs do not matter in a least-squares
cost). Terminal residual ``y_N = [p_r, v_r, qᵀq - 1]`` (ny_N = 7) with the stage weights of
those entries (the thesis does not print a terminal weight).
Bounds (5.12) / Table 5.1: ``0 <= f_z <= f_z^max``, ``|ω_d,i| <= 1.5 rad/s``.

Camera field of view (issue 14, not in the thesis; ``fov_half_angle`` set): the platform must
stay inside the camera's cone, ``c(x) = cos α - (R(q) a)ᵀ (-p_r) / |p_r| <= 0`` (``a`` the
camera axis in the body frame, ``α`` the cone's half angle). It is a *soft* constraint with an
L2 penalty on its slack: ``min e_fov s²`` s.t. ``c(x) <= s``, ``s >= 0`` has the solution
``s = max(0, c(x))``, so the slack is eliminated and ``max(0, c(x))`` is one more entry of the
least-squares residual (ny = 12, weight ``e_fov``) — it needs no inequality constraint from the
backend (the Gauss-Newton Hessian of the hinge is exact on either side of the cone's edge).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmas.control.nmpc.problem import OcpDescription
from hmas.errors import InvalidConfigError
from hmas.models.quadrotor import G

__all__ = [
    "LandingWeights",
    "landing_ocp",
    "stage_weight",
    "terminal_weight",
    "NX",
    "NU",
    "NY",
    "NY_N",
    "fov_violation",
    "linear_drag",
]

NX, NU, NY, NY_N = 10, 4, 11, 7


@dataclass(frozen=True)
class LandingWeights:
    """NMPC weights and thrust bound of Table 5.2 (diagonals).

    Attributes
    ----------
    p_r : tuple (3,)
        Relative-position weight [1/m²].
    v_r : tuple (3,)
        Relative-velocity weight [s²/m²].
    e_q : float
        Quaternion-norm soft-constraint weight [-].
    e_w : tuple (3,)
        Body-rate weight [s²/rad²].
    e_fz : float
        Thrust-deviation weight [1/N²].
    f_z_max : float
        Thrust bound of (5.12) [N] (printed with unit "N m" in Table 5.2).
    e_fov : float
        Weight of the field-of-view slack [-] (used only by an OCP built with
        ``fov_half_angle``; not in the thesis).
    """

    p_r: tuple = (1.0, 1.0, 2.0)
    v_r: tuple = (0.1, 0.1, 0.1)
    e_q: float = 1.0
    e_w: tuple = (1.0, 1.0, 1.0)
    e_fz: float = 0.1
    f_z_max: float = 20.0
    e_fov: float = 1e4

    def __post_init__(self) -> None:
        for k in ("p_r", "v_r", "e_w"):
            v = np.asarray(getattr(self, k), float)
            if v.shape != (3,) or np.any(~np.isfinite(v)) or np.any(v < 0):
                raise InvalidConfigError(f"weight {k} must be three finite values >= 0, got {v}")
        if not (np.isfinite(self.e_q) and np.isfinite(self.e_fz) and np.isfinite(self.f_z_max)
                and self.e_q >= 0 and self.e_fz >= 0 and self.f_z_max > 0
                and np.isfinite(self.e_fov) and self.e_fov >= 0):
            raise InvalidConfigError(f"e_q, e_fz, e_fov must be finite >= 0 and f_z_max finite > 0 "
                                     f"[N], got {self.e_q}, {self.e_fz}, {self.e_fov}, "
                                     f"{self.f_z_max}")

    @classmethod
    def simulation(cls) -> LandingWeights:
        """Table 5.2, simulation column (IRIS-like vehicle)."""
        return cls()

    @classmethod
    def for_vehicle(cls, vehicle, base: LandingWeights | None = None,
                    thrust_fraction: float = 0.9, reference_mass: float = 1.5
                    ) -> LandingWeights:
        """``base`` (default: Table 5.2 simulation) scaled to ``vehicle`` (issue 14).

        * ``f_z_max = thrust_fraction * vehicle.f_z_max`` (``4 k_t w_max²``): the bound the
          rotors can deliver, with headroom for the attitude torques of the thrust-priority
          allocation; Table 5.2's 20 N is an absolute number (above a 30 g vehicle's 0.6 N
          limit, and so unreachable for it).
        * ``e_fz = base.e_fz (m_ref / m)²``: the thrust deviation is weighted in units of the
          vehicle's weight, so the cost balance of Table 5.2 (tuned on the 1.5 kg IRIS,
          ``reference_mass``) holds for any mass.

        Parameters
        ----------
        vehicle : QuadrotorParams
        base : LandingWeights, optional
        thrust_fraction : float
            In (0, 1].
        reference_mass : float
            Mass [kg] the ``base`` weights were tuned for.
        """
        from hmas.models.quadrotor import QuadrotorParams

        if not isinstance(vehicle, QuadrotorParams):
            raise InvalidConfigError("for_vehicle needs a QuadrotorParams")
        if not (np.isfinite(thrust_fraction) and 0 < thrust_fraction <= 1):
            raise InvalidConfigError(f"thrust_fraction must be in (0, 1], got {thrust_fraction}")
        if not (np.isfinite(reference_mass) and reference_mass > 0):
            raise InvalidConfigError(f"reference_mass must be > 0 [kg], got {reference_mass}")
        b = base or cls.simulation()
        f_max = thrust_fraction * vehicle.f_z_max
        if f_max <= vehicle.mass * G:
            raise InvalidConfigError(
                f"vehicle {vehicle.name!r} cannot hover: {thrust_fraction:g} x its thrust limit "
                f"{vehicle.f_z_max:.3g} N is below its weight {vehicle.mass * G:.3g} N")
        return cls(p_r=b.p_r, v_r=b.v_r, e_q=b.e_q, e_w=b.e_w,
                   e_fz=b.e_fz * (reference_mass / vehicle.mass) ** 2, f_z_max=f_max,
                   e_fov=b.e_fov)

    @classmethod
    def experiment(cls) -> LandingWeights:
        """Table 5.2, experiment column (QAV250)."""
        return cls(p_r=(4.0, 4.0, 8.0), v_r=(0.2, 0.2, 0.5), f_z_max=15.0)


def stage_weight(w: LandingWeights, fov: bool = False) -> np.ndarray:
    """Diagonal (11, 11) stage weight of (5.11); (12, 12) with the field-of-view slack's
    weight ``e_fov`` last when ``fov``."""
    return np.diag([*w.p_r, *w.v_r, w.e_q, w.e_fz, *w.e_w, *([w.e_fov] if fov else [])]
                   ).astype(float)


def linear_drag(vehicle, aero) -> tuple[float, float, float]:
    """Body-frame linear drag ``(k_x, k_y, k_z)`` [1/s] of ``aero``
    (:class:`~hmas.models.quadrotor.AeroParams`) at hover of ``vehicle``: the rotor drag
    ``k_d Σ ω_i`` and induced inflow ``k_z Σ ω_i`` per unit body airspeed, over the mass, with
    the four rotors at the hover speed ``sqrt(m g / (4 k_t))`` (the parasitic drag, quadratic,
    is left out)."""
    om = 4.0 * float(np.sqrt(vehicle.mass * G / (4.0 * vehicle.k_t)))
    return (aero.k_d * om / vehicle.mass, aero.k_d * om / vehicle.mass,
            aero.k_z * om / vehicle.mass)


def _rotation(q) -> list:
    """Rows of ``R(q)`` (3 x 3 nested list) of ``q`` ``[w, x, y, z]`` body->world, entry by
    entry, so that it works on numbers and on CasADi symbols alike."""
    qw, qx, qy, qz = q[0], q[1], q[2], q[3]
    return [[1 - 2 * (qy * qy + qz * qz), 2 * (qx * qy - qw * qz), 2 * (qx * qz + qw * qy)],
            [2 * (qx * qy + qw * qz), 1 - 2 * (qx * qx + qz * qz), 2 * (qy * qz - qw * qx)],
            [2 * (qx * qz - qw * qy), 2 * (qy * qz + qw * qx), 1 - 2 * (qx * qx + qy * qy)]]


def fov_violation(p_r, q, cos_half_angle: float, camera_axis=(0.0, 0.0, -1.0), eps=1e-4):
    """Field-of-view constraint value ``c = cos α - (R(q) a)ᵀ (-p_r) / |p_r|`` [-]: <= 0 when
    the platform is inside the camera's cone (``p_r`` (3,) [m] the UAV minus the platform,
    ``q`` (4,) ``[w, x, y, z]`` body->world, ``a`` the camera axis in the body frame, unit).
    Works on numbers and on CasADi symbols; ``eps`` [m²] regularises ``|p_r|`` at 0."""
    import casadi as ca

    R = _rotation(q)
    a = [float(v) for v in camera_axis]
    ax = [R[i][0] * a[0] + R[i][1] * a[1] + R[i][2] * a[2] for i in range(3)]
    dot = -(ax[0] * p_r[0] + ax[1] * p_r[1] + ax[2] * p_r[2])
    n = ca.sqrt(p_r[0] * p_r[0] + p_r[1] * p_r[1] + p_r[2] * p_r[2] + eps)
    return cos_half_angle - dot / n


def terminal_weight(w: LandingWeights) -> np.ndarray:
    """Diagonal (7, 7) terminal weight (stage weights of p_r, v_r and e_q)."""
    return np.diag([*w.p_r, *w.v_r, w.e_q]).astype(float)


def landing_ocp(mass: float, weights: LandingWeights | None = None, rate_max: float = 1.5,
                N: int = 50, Ts: float = 0.03, name: str = "landing",
                disturbance: bool = False, fov_half_angle: float | None = None,
                camera_axis=(0.0, 0.0, -1.0), drag=(0.0, 0.0, 0.0)) -> OcpDescription:
    """Build the landing OCP (5.10)-(5.12).

    With ``disturbance`` (issue 14, offset-free tracking) the per-stage parameters are
    ``[δ, d_x, d_y, d_z]`` and the model is ``v̇_r = (1 + δ) f_z / m R(q) e3 - g e3 + d``: ``d``
    [m/s²] is the estimated unmodelled relative acceleration (drag, wind, platform
    acceleration) of :class:`hmas.estimation.landing.RelativeKF` with ``disturbance=True``,
    given per stage (held, or extrapolated by :class:`~hmas.control.landing.LandingController`
    along the horizon). Without it (the thesis) the one parameter is ``δ``.

    ``drag`` (3,) [1/s] (issue 14; zeros: the thesis) adds the linear body-frame drag of the
    velocity relative to the platform, ``- R(q) diag(drag) R(q)ᵀ v_r`` (the rotor drag and
    induced inflow of :class:`~hmas.models.quadrotor.AeroParams` linearised at hover, see
    :func:`linear_drag`): the part of the drag that changes along the horizon as the vehicle
    changes its velocity; the drag of the mean airspeed stays in ``d``.

    With ``fov_half_angle`` [rad] (issue 14) the stage residual gets the field-of-view slack
    ``max(0, c(x))`` of :func:`fov_violation` (ny = 12, weight ``weights.e_fov``); the cone is
    the camera's around ``camera_axis`` (body frame; default straight down, ``-z``).

    Parameters
    ----------
    mass : float
        Vehicle mass used by the model [kg].
    weights : LandingWeights, optional
        Table 5.2 values (default: simulation column).
    rate_max : float
        Body-rate bound on all axes [rad/s] (Table 5.1: 1.5).
    N, Ts : int, float
        Horizon and sampling time [s] (Table 5.1: 50, 30 ms).
    """
    import casadi as ca

    if not (np.isfinite(mass) and mass > 0):
        raise InvalidConfigError(f"mass must be > 0 kg, got {mass}")
    if not (np.isfinite(rate_max) and rate_max > 0):
        raise InvalidConfigError(f"rate_max must be > 0 rad/s, got {rate_max}")
    fov = fov_half_angle is not None
    if fov and not (np.isfinite(fov_half_angle) and 0 < fov_half_angle < np.pi / 2):
        raise InvalidConfigError(f"fov_half_angle must be in (0, π/2) rad or None, got "
                                 f"{fov_half_angle}")
    axis = np.asarray(camera_axis, float).reshape(-1)
    if axis.shape != (3,) or not np.all(np.isfinite(axis)) or np.linalg.norm(axis) < 1e-9:
        raise InvalidConfigError(f"camera_axis must be 3 finite numbers, not zero, got "
                                 f"{camera_axis!r}")
    axis = axis / np.linalg.norm(axis)
    cos_fov = float(np.cos(fov_half_angle)) if fov else 1.0
    kdrag = np.asarray(drag, float).reshape(-1)
    if kdrag.shape != (3,) or not np.all(np.isfinite(kdrag)) or np.any(kdrag < 0):
        raise InvalidConfigError(f"drag must be three finite values >= 0 [1/s], got {drag!r}")
    has_drag = bool(np.any(kdrag > 0))
    w = weights or LandingWeights.simulation()
    m = float(mass)

    def dynamics(x, u, p):
        q = x[6:10]
        qw, qx, qy, qz = q[0], q[1], q[2], q[3]
        R = _rotation(q)
        # third column of R(q): body z axis in the world frame
        r3 = ca.vertcat(R[0][2], R[1][2], R[2][2])
        acc = (1 + p[0]) * u[0] / m * r3 - ca.vertcat(0, 0, G)
        if has_drag:
            v = x[3:6]
            if kdrag[0] == kdrag[1]:
                # R diag(k, k, k_z) R^T = k I + (k_z - k) r3 r3^T
                acc = acc - kdrag[0] * v - (kdrag[2] - kdrag[0]) * ca.dot(r3, v) * r3
            else:
                r1 = ca.vertcat(R[0][0], R[1][0], R[2][0])
                r2 = ca.vertcat(R[0][1], R[1][1], R[2][1])
                acc = acc - (kdrag[0] * ca.dot(r1, v) * r1 + kdrag[1] * ca.dot(r2, v) * r2
                             + kdrag[2] * ca.dot(r3, v) * r3)
        if disturbance:
            acc = acc + ca.vertcat(p[1], p[2], p[3])
        wx, wy, wz = u[1], u[2], u[3]
        qdot = 0.5 * ca.vertcat(-qx * wx - qy * wy - qz * wz,
                                qw * wx + qy * wz - qz * wy,
                                qw * wy + qz * wx - qx * wz,
                                qw * wz + qx * wy - qy * wx)
        return ca.vertcat(x[3:6], acc, qdot)

    def residual(x, u, p):
        q = x[6:10]
        if fov:
            c = fov_violation(x[0:3], q, cos_fov, axis)
            return ca.vertcat(x[0:6], ca.dot(q, q) - 1, u, ca.fmax(c, 0))
        return ca.vertcat(x[0:6], ca.dot(q, q) - 1, u)

    def residual_terminal(x, p):
        q = x[6:10]
        return ca.vertcat(x[0:6], ca.dot(q, q) - 1)

    return OcpDescription(
        name=name, nx=NX, nu=NU, n_params=4 if disturbance else 1,
        dynamics=dynamics, residual=residual, residual_terminal=residual_terminal,
        ny=NY + int(fov), ny_terminal=NY_N, W=stage_weight(w, fov), W_terminal=terminal_weight(w),
        lbu=np.array([0.0, -rate_max, -rate_max, -rate_max]),
        ubu=np.array([w.f_z_max, rate_max, rate_max, rate_max]),
        Ts=float(Ts), N=int(N),
        x_labels=("p_rx", "p_ry", "p_rz", "v_rx", "v_ry", "v_rz", "qw", "qx", "qy", "qz"),
        u_labels=("f_z", "w_x", "w_y", "w_z"),
    )
