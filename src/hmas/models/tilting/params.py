"""Parameters of the tilting quadrotor (thesis Tables 4.1-4.2 and the authors' code).

Two named sets are offered, because the published simulations were run with values that
differ from the printed tables (see docs/errata.md#authors-code-parameters):

``thesis_text``
    Tables 4.1-4.2 and (4.32) as printed: arms of 20 cm along ``β_i``, ``J_B = diag(0.03,
    0.03, 0.06)``, ``k_t = 1.76e-5``, ``k_m = 0.05 k_t``, ``|w| ∈ [100, 10000]`` rpm,
    ``|α| <= 1.04``, ``|τ_x| <= 0.1``, ``|τ_z| <= 1``.
``authors_code``
    The authors' public MATLAB data: motors at ``(±0.2, ±0.2, 0)`` m (0.283 m from the
    centre), ``J_B = diag(0.030217, 0.030217, 0.0596)``, ``k_t = 1.7578e-5``,
    ``k_m = 8.789e-7``, NMPC rotor state ``w̄ = w²/w_max² ∈ [0.01, 1]``, ``|α| <= π/3``,
    ``τ_z`` saturated at ``±k_m w_max²`` with back-calculation anti-windup ``K_b = 10``,
    ``τ_x`` unsaturated with a viscous term ``-1e-4 α̇``. The NMPC weights of both sets are
    those of Table 4.3; the authors' public ``initNMPC...m`` uses a position weight of 50
    instead of 5 (:data:`AUTHORS_REPO_WEIGHTS`). With 50 our position errors come out about
    5x below Table 4.4, with 5 they are close to it, so Table 4.3 is the default.

Propellers 1, 2 spin counter-clockwise (``σ = +1``, ``w > 0``), 3, 4 clockwise
(``σ = -1``, ``w < 0``); thrust ``T_i = σ_i k_t w_i |w_i|`` along ``z_i`` is positive in both
cases and the drag torque ``-k_m w_i |w_i|`` always opposes the spin.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np

from hmas.errors import InvalidConfigError

__all__ = [
    "TiltingParams",
    "PidGains",
    "NmpcWeights",
    "PARAM_SETS",
    "get_params",
    "with_mismatch",
    "RPM",
    "AUTHORS_REPO_WEIGHTS",
    "WEIGHT_SETS",
]

RPM = 2.0 * math.pi / 60.0
"""rad/s per rpm."""


@dataclass(frozen=True)
class PidGains:
    """Low-level PID (4.33) ``P + I/s + D N_d s/(s + N_d)`` (§4.4.1: P=0.01, I=0.1, D=1e-5,
    N_d=100). ``K_b`` is the back-calculation anti-windup gain (0 disables it)."""

    P: float = 0.01  # N m per (rad/s) [spin] or per (rad/s) of tilt rate [tilt]
    I: float = 0.1  # N m per rad
    D: float = 1e-5  # N m s per (rad/s)
    N_d: float = 100.0  # derivative filter bandwidth [rad/s]
    K_b: float = 10.0  # back-calculation gain [1/s]


@dataclass(frozen=True)
class NmpcWeights:
    """Diagonal NMPC weights of Table 4.3 (per component; the table prints ``I_3`` for the
    four-vectors α, w̄, w̄̇, α̇ — they are ``I_4``)."""

    p: float = 5.0
    q: float = 1.0
    v: float = 0.5
    omega: float = 10.0
    alpha: float = 1e-2
    wbar: float = 1e-3
    wbar_dot: float = 1e-1
    alpha_dot: float = 1e-3


AUTHORS_REPO_WEIGHTS = NmpcWeights(p=50.0)
"""Weights of the authors' public repository (``Qp = 50``; the rest as Table 4.3)."""

WEIGHT_SETS = {"table_4_3": NmpcWeights(), "authors_repo": AUTHORS_REPO_WEIGHTS}
"""Named NMPC weight sets."""


@dataclass(frozen=True)
class TiltingParams:
    """Physical and actuator parameters of a 1-dof tilting quadrotor.

    Source: thesis Tables 4.1-4.2, (4.32); the ``authors_code`` set
    (docs/errata.md#authors-code-parameters).

    Attributes
    ----------
    name : str
        Name of the set (recorded in results).
    m_b : float
        Total mass [kg].
    J_B : tuple of 3 floats
        Diagonal body inertia [kg m²].
    J_r : tuple of 3 floats
        Diagonal rotor (motor + propeller) inertia in the motor frame [kg m²].
    k_t : float
        Thrust coefficient [N s²] (unsigned; the sign is the spin direction ``sigma``).
    k_m : float
        Drag-torque coefficient [N m s²].
    positions : tuple of 4 (x, y, z)
        Motor-frame origins in the body frame [m].
    beta : tuple of 4 floats
        Tilt-plane yaw angles ``β_i`` [rad] (tilt axes along the arms).
    sigma : tuple of 4 ints
        Spin directions: +1 counter-clockwise (w > 0), -1 clockwise (w < 0).
    w_min, w_max : float
        Spin-rate magnitude limits [rad/s].
    alpha_max : float
        Tilt-angle limit [rad] (symmetric).
    alpha_dot_max : float
        Tilt-rate limit [rad/s].
    tau_x_max : float or None
        Servo torque saturation [N m] (None: unsaturated, as in the authors' code).
    tau_z_max : float
        Spin-motor torque saturation [N m].
    tau_x_damping : float
        Viscous term subtracted from the tilt torque, ``τ_x = PID - c α̇`` [N m s].
    wbar_min : float
        Lower bound of the NMPC rotor state ``w̄ = w²/w_max²`` [-].
    wbar_dot_max : float
        Bound of the NMPC input ``d w̄/dt`` [1/s].
    g : float
        Gravity [m/s²].
    pid_tilt, pid_spin : PidGains
        Low-level PID gains (4.33).
    weights : NmpcWeights
        NMPC weights (Table 4.3 by default).
    """

    name: str
    m_b: float
    J_B: tuple[float, float, float]
    J_r: tuple[float, float, float]
    k_t: float
    k_m: float
    positions: tuple[tuple[float, float, float], ...]
    beta: tuple[float, float, float, float]
    sigma: tuple[int, int, int, int] = (1, 1, -1, -1)
    w_min: float = 1000.0 * RPM
    w_max: float = 10000.0 * RPM
    alpha_max: float = math.pi / 3.0
    alpha_dot_max: float = 6.0
    tau_x_max: float | None = None
    tau_z_max: float = 1.0
    tau_x_damping: float = 0.0
    wbar_min: float = 0.01
    wbar_dot_max: float = 10.0
    g: float = 9.81
    pid_tilt: PidGains = field(default_factory=PidGains)
    pid_spin: PidGains = field(default_factory=PidGains)
    weights: NmpcWeights = field(default_factory=NmpcWeights)

    def __post_init__(self) -> None:
        if self.m_b <= 0 or min(self.J_B) <= 0 or min(self.J_r) <= 0:
            raise InvalidConfigError("mass and inertias of the tilting quadrotor must be > 0")
        if len(self.positions) != 4 or len(self.beta) != 4 or len(self.sigma) != 4:
            raise InvalidConfigError("a tilting quadrotor has exactly 4 propellers")
        if any(s not in (-1, 1) for s in self.sigma):
            raise InvalidConfigError(f"sigma entries must be +1 or -1, got {self.sigma}")
        if not 0 < self.w_min < self.w_max:
            raise InvalidConfigError("need 0 < w_min < w_max")
        if self.k_t < 0 or self.k_m < 0:
            raise InvalidConfigError("k_t and k_m must be >= 0")

    # ---- derived values -------------------------------------------------------------
    @property
    def P(self) -> np.ndarray:
        """Motor positions, shape (4, 3) [m]."""
        return np.asarray(self.positions, dtype=float)

    @property
    def J_B_mat(self) -> np.ndarray:
        return np.diag(self.J_B)

    @property
    def J_r_mat(self) -> np.ndarray:
        return np.diag(self.J_r)

    @property
    def w_hover(self) -> float:
        """Spin-rate magnitude at coplanar hover, ``sqrt(m g / (4 k_t))`` [rad/s]."""
        return math.sqrt(self.m_b * self.g / (4.0 * self.k_t))

    @property
    def wbar_hover(self) -> float:
        """Normalised squared rate at coplanar hover ``w_h²/w_max²`` [-] (≈ 1/3 here)."""
        return self.w_hover**2 / self.w_max**2

    @property
    def tau_z_hover(self) -> float:
        """Spin torque that balances the drag at hover [N m]."""
        return self.k_m * self.w_hover**2

    def hover_state(self) -> np.ndarray:
        """Accurate-model state (25,) of coplanar hover at the origin."""
        x = np.zeros(25)
        x[3] = 1.0
        x[21:25] = np.asarray(self.sigma, dtype=float) * self.w_hover
        return x


def _thesis_text() -> TiltingParams:
    beta = (-math.pi / 4, 3 * math.pi / 4, math.pi / 4, -3 * math.pi / 4)
    pos = tuple((0.2 * math.cos(b), 0.2 * math.sin(b), 0.0) for b in beta)
    w_max = 10000.0 * RPM
    w_min = 100.0 * RPM
    return TiltingParams(
        name="thesis_text", m_b=2.62, J_B=(0.03, 0.03, 0.06), J_r=(0.135e-4, 0.135e-4, 0.26e-4),
        k_t=1.76e-5, k_m=0.05 * 1.76e-5, positions=pos, beta=beta, w_min=w_min, w_max=w_max,
        alpha_max=1.04, alpha_dot_max=6.0, tau_x_max=0.1, tau_z_max=1.0, tau_x_damping=0.0,
        wbar_min=(w_min / w_max) ** 2, wbar_dot_max=10.0,
        pid_tilt=PidGains(K_b=0.0), pid_spin=PidGains(K_b=0.0), weights=NmpcWeights(),
    )


def _authors_code() -> TiltingParams:
    pos = ((0.2, -0.2, 0.0), (-0.2, 0.2, 0.0), (0.2, 0.2, 0.0), (-0.2, -0.2, 0.0))
    beta = tuple(math.atan2(p[1], p[0]) for p in pos)
    w_max = 10000.0 * RPM
    k_m = 8.789e-7
    return TiltingParams(
        name="authors_code", m_b=2.62, J_B=(0.030217, 0.030217, 0.0596),
        J_r=(0.135e-4, 0.135e-4, 0.26e-4), k_t=1.7578e-5, k_m=k_m, positions=pos, beta=beta,
        w_min=0.1 * w_max, w_max=w_max, alpha_max=math.pi / 3, alpha_dot_max=6.0,
        tau_x_max=None, tau_z_max=k_m * w_max**2, tau_x_damping=1e-4, wbar_min=0.01,
        wbar_dot_max=10.0, pid_tilt=PidGains(K_b=0.0), pid_spin=PidGains(K_b=10.0),
        weights=NmpcWeights(),
    )


PARAM_SETS = {"thesis_text": _thesis_text, "authors_code": _authors_code}
"""Named parameter sets (name -> factory)."""


def get_params(name: str = "authors_code") -> TiltingParams:
    """The named parameter set (``thesis_text`` or ``authors_code``)."""
    if name not in PARAM_SETS:
        raise InvalidConfigError(
            f"unknown tilting parameter set {name!r}; accepted: {', '.join(PARAM_SETS)}"
        )
    return PARAM_SETS[name]()


def with_mismatch(params: TiltingParams, m_b: float = 0.0, k_m: float = 0.0,
                  k_t: float = 0.0) -> TiltingParams:
    """A copy with the mass, the drag coefficient and the thrust coefficient scaled by
    ``1 + m_b``, ``1 + k_m``, ``1 + k_t`` (fractions, e.g. 0.05 for +5 %), as in Table 4.5
    (the plant differs, the controller keeps the nominal values). Table 4.5 names ``k_m``
    (docs/errata.md#mismatch-parameter-name); the text calls it a "thrust coefficient", so
    ``k_t`` is offered too. The saturation ``τ_z,max`` is kept (it is a motor property)."""
    if m_b <= -1 or k_m <= -1 or k_t <= -1:
        raise InvalidConfigError("mismatch fractions must be > -1")
    return replace(params, m_b=params.m_b * (1 + m_b), k_m=params.k_m * (1 + k_m),
                   k_t=params.k_t * (1 + k_t),
                   name=f"{params.name}+mismatch(m_b={m_b:+g},k_m={k_m:+g},k_t={k_t:+g})")
