"""Multi-action (MA) hierarchical baseline of §2.5.1.

Three pieces run in parallel:

1. **UGV sub-formation** (``G_G`` in SE(2)): the bearing-only gradient law of Zelazo,
   Robuffo Giordano & Franchi (CDC 2015). Bearings are angles ``β_ij = atan2(b_y, b_x)`` in
   the body frame of ``i``; the potential ``½ Σ wrap(β_ij - β*_ij)²`` is descended in the
   agents' planar positions and headings::

       v_i = k_G [ Σ_{j∈N_i} e_ij n_ij / d_ij - Σ_{j: i∈N_j} e_ji R_i^T R_j n_ji / d_ji ]
       ω_i = k_G Σ_{j∈N_i} e_ij e3

   with ``e_ij = wrap(β_ij - β*_ij)`` and ``n_ij = [-sin β_ij, cos β_ij, 0]``.
2. **UAV sub-formation** (``G_A`` in R³×S³): the law of Michieletto & Cenedese (2019),
   ``δ_A = -k_A B_A^T (b_A - b*_A) = k_A B_A^T b*_A`` (the two are equal since
   ``B^T b = 0``), evaluated with :func:`hmas.control.formation.sa.sa_command` on ``G_A``.
3. **Leader-follower** PIDs (2.26)-(2.29): the UGV sub-formation generates references for the
   relative displacement ``p̄ = p̄_A - p̄_G`` of the barycentres, the relative orientation
   ``q̄ = q_g^{-1} ∘ q_a`` of the leader pair (UGV ``g``, UAV ``a``: the green edge of
   Fig. 2.5) and the scale ratio ``ρ = r_A / r_G`` (RMS distances of the agents from their
   sub-formation barycentre), and the UAVs receive the common trivial motion (2.29).

Choices where the thesis is silent (all parameters of :class:`MAParams`):

* References from ``b*_K``: ``x*`` is a realisation of ``b*_K`` (the desired framework; any
  other one differs by a similarity). The planar similarity (scale ``s``, yaw ``ψ``,
  translation) that best maps the desired UGV positions onto the current ones (least squares,
  Umeyama/Procrustes in the plane) gives ``p̄* = s R_z(ψ) (p̄*_A - p̄*_G)``;
  ``ρ* = r*_A / r*_G`` and ``q̄* = q*_g^{-1} ∘ q*_a`` are shape invariants.
* Errors: ``p̄* - p̄`` (world, m), ``ρ* - ρ`` (dimensionless) and, for (2.27), the world-frame
  rotation vector ``2 vec(q_err)`` of ``q_err = (q_g ∘ q̄*) ∘ q_a^{-1}`` (sign chosen for the
  shortest rotation), i.e. the rotation that brings the leader UAV to its reference attitude.
* PIDs: parallel form ``u = k_p e + k_i ∫e + k_d ė`` discretised at the control period, the
  derivative by backward difference (zero on the first sample), anti-windup by clamping each
  integral component to ``±i_limit``. Defaults are PI.
* ``p̄, q̄, ρ`` are computed from the true state, like the distances and relative attitudes of
  the SA law (they are not bearing measurements; an estimator can replace them).
* UGV law: ``ugv_law="angle"`` is the angle-error form above; ``"chordal"`` descends
  ``½‖b - b*‖²`` on unit bearings instead (numerically the SA law restricted to ``G_G``).
  In our §2.5 runs (K4 on the UGV square, uniform random starts in a 12 m box) the angle
  form stopped at a spurious equilibrium with α_G ≈ 45° in 3 of 16 runs, the chordal form in
  none, so the ``formation`` experiment uses ``"chordal"`` by default.
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import numpy as np

from hmas.control.formation.common import _einsum, edge_topology
from hmas.control.formation.sa import (
    FormationCommand,
    sa_command,
    sa_command_batch,
    validate_bearings,
)
from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.geometry.quaternion import quat_conjugate, quat_multiply, quat_product
from hmas.models.kinematics import (
    commands_to_body_batch,
    cross,
    einsum_rows,
    rotations,
    selection_arrays,
)
from hmas.rigidity.analysis import require_rigid
from hmas.rigidity.framework import GeneralizedFramework
from hmas.rigidity.graph import SensingGraph
from hmas.rigidity.matrix import bearings

__all__ = [
    "UGV_LAWS",
    "PIDGains",
    "MAParams",
    "MAState",
    "MAController",
    "pid_step",
    "zelazo_se2_command",
    "planar_similarity",
    "leader_follower_twist",
    "trivial_twist_velocities",
]


UGV_LAWS = ("angle", "chordal")
"""Accepted :attr:`MAParams.ugv_law` values."""


@dataclass(frozen=True)
class PIDGains:
    """Gains of one (vector) PID channel; ``i_limit`` clamps each integral component."""

    kp: float
    ki: float = 0.0
    kd: float = 0.0
    i_limit: float = 1.0

    def __post_init__(self) -> None:
        for k in ("kp", "ki", "kd", "i_limit"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v >= 0):
                raise InvalidConfigError(f"PID gain {k} must be finite and >= 0, got {v}")

    def scaled(self, f: float) -> PIDGains:
        """All gains times ``f`` (the integral limit unchanged)."""
        return PIDGains(self.kp * f, self.ki * f, self.kd * f, self.i_limit)


@dataclass(frozen=True)
class MAParams:
    """Parameters of the MA baseline (none are printed in the thesis; chosen here).

    Attributes
    ----------
    k_ugv : float
        Gain of the SE(2) bearing law on the UGV sub-formation [1/s].
    k_uav : float
        Gain of the R³×S³ bearing law on the UAV sub-formation.
    pid_v : PIDGains
        (2.26) relative displacement [1/s].
    pid_q : PIDGains
        (2.27) relative orientation [1/s].
    pid_rho : PIDGains
        (2.28) relative scale [1/s].
    gain_scale : float
        Common factor on every gain above (the single knob used for automatic tuning).
    ugv_law : {"angle", "chordal"}
        UGV sub-formation law: gradient of the squared bearing-*angle* errors (Zelazo et al.
        2015, default) or of the squared chordal errors ``½‖b - b*‖²`` (the SA law on G_G).
    """

    k_ugv: float = 1.0
    k_uav: float = 1.0
    pid_v: PIDGains = field(default_factory=lambda: PIDGains(0.3, 0.02, 0.0, 2.0))
    pid_q: PIDGains = field(default_factory=lambda: PIDGains(0.3, 0.02, 0.0, 1.0))
    pid_rho: PIDGains = field(default_factory=lambda: PIDGains(0.3, 0.02, 0.0, 1.0))
    gain_scale: float = 1.0
    ugv_law: str = "angle"

    def __post_init__(self) -> None:
        if self.ugv_law not in UGV_LAWS:
            raise InvalidConfigError(
                f"unknown ugv_law {self.ugv_law!r}; accepted: {', '.join(UGV_LAWS)}")
        for k in ("k_ugv", "k_uav", "gain_scale"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v > 0):
                raise InvalidConfigError(f"MA parameter {k} must be finite and > 0, got {v}")

    def with_scale(self, f: float) -> MAParams:
        """Same parameters with ``gain_scale = f``."""
        return replace(self, gain_scale=float(f))


@dataclass(frozen=True)
class MAState:
    """PID memories: integrals and previous errors of the v, q, ρ channels."""

    i_v: np.ndarray = field(default_factory=lambda: np.zeros(3))
    i_q: np.ndarray = field(default_factory=lambda: np.zeros(3))
    i_rho: float = 0.0
    e_v: np.ndarray | None = None
    e_q: np.ndarray | None = None
    e_rho: float | None = None


def pid_step(g: PIDGains, scale: float, error, integral, prev_error, dt: float):
    """One PID update: returns ``(output, new_integral)`` (see the module docstring)."""
    error = np.asarray(error, dtype=float)
    integral = np.clip(integral + error * dt, -g.i_limit, g.i_limit)
    deriv = 0.0 if prev_error is None else (error - prev_error) / dt
    out = scale * (g.kp * error + g.ki * integral + g.kd * deriv)
    return out, integral


def _wrap(a: np.ndarray) -> np.ndarray:
    return (a + np.pi) % (2.0 * np.pi) - np.pi


def zelazo_se2_command(topo, b_meas: np.ndarray, beta_star: np.ndarray, distances: np.ndarray,
                       rel_rot: np.ndarray, k: float) -> tuple[np.ndarray, np.ndarray]:
    """Body velocities of the SE(2) bearing-only law (module docstring, item 1).

    Parameters
    ----------
    topo : EdgeTopology
        Graph of the planar agents (local indices).
    b_meas : ndarray, shape (m, 3)
        Measured bearings (only their planar part is used).
    beta_star : ndarray, shape (m,)
        Desired bearing angles [rad].
    distances : ndarray, shape (m,)
    rel_rot : ndarray, shape (m, 3, 3)
        ``R_i^T R_j``.
    k : float

    Returns
    -------
    v, w : ndarray, shape (n, 3)
        Body linear velocity (in span{e1, e2}) and angular velocity (along e3).
    """
    beta = np.arctan2(b_meas[:, 1], b_meas[:, 0])
    e = _wrap(beta - beta_star)
    nvec = np.column_stack([-np.sin(beta), np.cos(beta), np.zeros_like(beta)])
    g = (e / distances)[:, None] * nvec
    t = np.einsum("kji,kj->ki", rel_rot, g)
    v = k * (topo.out_op @ g - topo.in_op @ t)
    v[:, 2] = 0.0
    w = np.zeros_like(v)
    w[:, 2] = k * (topo.out_op @ e)
    return v, w


def planar_similarity(src: np.ndarray, dst: np.ndarray) -> tuple[float, float, np.ndarray]:
    """Least-squares planar similarity ``dst ≈ s R_z(ψ) src + t`` (x, y only).

    Returns ``(s, ψ, t)`` with ``t`` a 3-vector whose z is zero.
    """
    a = src[:, :2] - src[:, :2].mean(axis=0)
    b = dst[:, :2] - dst[:, :2].mean(axis=0)
    za = a[:, 0] + 1j * a[:, 1]
    zb = b[:, 0] + 1j * b[:, 1]
    c = np.vdot(za, zb)  # Σ conj(za) zb
    den = float(np.vdot(za, za).real)
    if den <= 1e-300:
        raise InvalidInputError("planar similarity needs source points that are not all equal")
    s = abs(c) / den
    psi = float(np.angle(c))
    Rz = np.array([[np.cos(psi), -np.sin(psi)], [np.sin(psi), np.cos(psi)]])
    t = np.zeros(3)
    t[:2] = dst[:, :2].mean(axis=0) - s * Rz @ src[:, :2].mean(axis=0)
    return float(s), psi, t


def _qmul(p: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Hamilton product of two single quaternions (hot path of the PIDs)."""
    return np.array(quat_product(p, q))


def _rz(psi: float) -> np.ndarray:
    c, s = np.cos(psi), np.sin(psi)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _rms_radius(p: np.ndarray) -> tuple[np.ndarray, float]:
    c = p.sum(axis=0) / len(p)
    r = p - c
    return c, float(np.sqrt(np.einsum("ki,ki->", r, r) / len(p)))


def _index(idx: np.ndarray):
    """A slice for an ascending run of consecutive indices (a view instead of a gather: the
    same values), else ``idx`` itself."""
    if len(idx) and np.array_equal(idx, np.arange(idx[0], idx[0] + len(idx))):
        return slice(int(idx[0]), int(idx[0]) + len(idx))
    return idx


def _mean0(x: np.ndarray) -> np.ndarray:
    """``x.mean(axis=0)`` by the two ufunc calls it makes (same bits, no wrappers)."""
    return np.add.reduce(x, axis=0) / x.shape[0]


def _pid_lists(g: PIDGains, scale: float, e: list, integral: list, prev: list | None,
               dt: float) -> tuple[list, list]:
    """:func:`pid_step` on Python floats, component by component: the same IEEE operations
    in the same order, and the clip as ``min(max(x, lo), hi)`` (which keeps a NaN and picks
    the same signed zero as ``np.clip``; checked in the tests), so the same bits."""
    lo, hi = -g.i_limit, g.i_limit
    kp, ki, kd = g.kp, g.ki, g.kd
    out, new = [], []
    for k, ek in enumerate(e):
        ik = min(max(integral[k] + ek * dt, lo), hi)
        dk = 0.0 if prev is None else (ek - prev[k]) / dt
        out.append(scale * (kp * ek + ki * ik + kd * dk))
        new.append(ik)
    return out, new


def trivial_twist_velocities(positions: np.ndarray, rotations: np.ndarray, v_bar: np.ndarray,
                             omega_bar: np.ndarray, s: float) -> tuple[np.ndarray, np.ndarray]:
    """(2.29): body velocities of a common translation ``v̄`` [m/s], rotation ``ω̄`` [rad/s]
    (world frame, about the barycentre) and scaling rate ``s`` [1/s] of a group of agents.

    Returns ``v_i = R_i^T (v̄ + s r_i + ω̄ × r_i)`` and ``ω_i = R_i^T ω̄`` with
    ``r_i = p_i - p̄``, each (k, 3). These are trivial motions: the bearings among the group's
    agents, in their body frames, do not change.
    """
    r = positions - positions.mean(axis=0)
    vw = v_bar[None, :] + s * r + cross(omega_bar[None, :], r)
    v = np.einsum("nji,nj->ni", rotations, vw)
    w = np.einsum("nji,j->ni", rotations, omega_bar)
    return v, w


def leader_follower_twist(params: MAParams, state: MAState, refs: dict, positions: np.ndarray,
                          quaternions: np.ndarray, uav: np.ndarray, ugv: np.ndarray,
                          leader: tuple[int, int], dt: float):
    """The three PIDs (2.26)-(2.28): returns ``(v̄, ω̄, s_A, new_state, errors)``.

    ``refs`` holds the desired UGV positions ``p_G*`` (k_G, 3), ``dp_star`` =
    ``p̄*_A - p̄*_G`` (3,), ``rho_star`` and ``q_bar_star`` (4,), all from ``x*``.
    """
    pG, pA = positions[ugv], positions[uav]
    cG, rG = _rms_radius(pG)
    cA, rA = _rms_radius(pA)
    s, psi, _ = planar_similarity(refs["pG_star"], pG)
    dp_star = s * (_rz(psi) @ refs["dp_star"])
    e_v = dp_star - (cA - cG)
    e_rho = refs["rho_star"] - rA / max(rG, 1e-12)
    g, a = leader
    q_ref = _qmul(quaternions[g], refs["q_bar_star"])
    qa = quaternions[a]
    q_err = _qmul(q_ref, np.array([qa[0], -qa[1], -qa[2], -qa[3]]))
    if q_err[0] < 0:
        q_err = -q_err
    e_q = 2.0 * q_err[1:]
    k = params.gain_scale
    v_bar, i_v = pid_step(params.pid_v, k, e_v, state.i_v, state.e_v, dt)
    w_bar, i_q = pid_step(params.pid_q, k, e_q, state.i_q, state.e_q, dt)
    s_A, i_rho = pid_step(params.pid_rho, k, e_rho, state.i_rho, state.e_rho, dt)
    new = MAState(i_v, i_q, float(i_rho), e_v, e_q, float(e_rho))
    errs = {"e_v": float(np.linalg.norm(e_v)), "e_q": float(np.linalg.norm(e_q)),
            "e_rho": float(e_rho)}
    return v_bar, w_bar, float(s_A), new, errs


class MAController:
    """The MA baseline on a formation of UAVs and UGVs (see the module docstring).

    Parameters
    ----------
    desired : GeneralizedFramework
        Desired configuration ``x*`` (a realisation of ``b*_K``) with the *MA sensing graph*:
        its edges must all be inside the UAV group or inside the UGV group.
    uav, ugv : sequence of int
        Agent indices of the two sub-formations (UGVs must be planar agents).
    leader : (int, int)
        ``(UGV g, UAV a)`` pair whose relative orientation is regulated by (2.27).
    params : MAParams
    check_rigidity : bool
        Require both sub-formations to be infinitesimally bearing rigid at ``x*`` (their laws
        converge only then), else :class:`~hmas.errors.NotRigidError`.
    """

    def __init__(self, desired: GeneralizedFramework, uav, ugv, leader: tuple[int, int],
                 params: MAParams | None = None, check_rigidity: bool = True) -> None:
        self.params = params or MAParams()
        self.graph: SensingGraph = desired.graph
        n = desired.n
        self.uav = np.asarray(uav, dtype=np.int64)
        self.ugv = np.asarray(ugv, dtype=np.int64)
        if len(np.intersect1d(self.uav, self.ugv)) or len(self.uav) + len(self.ugv) != n:
            raise InvalidInputError("uav and ugv must partition the agents 0..n-1")
        if len(self.uav) < 2 or len(self.ugv) < 2:
            raise InvalidInputError("each sub-formation needs at least two agents")
        g, a = leader
        if g not in set(self.ugv.tolist()) or a not in set(self.uav.tolist()):
            raise InvalidInputError(f"leader pair {leader} must be (a UGV index, a UAV index)")
        self.leader = (int(g), int(a))
        self.sel = selection_arrays(desired.actuation)
        if not np.all(self.sel.planar[self.ugv]):
            raise InvalidInputError("the UGV sub-formation must contain planar agents (ugv kind)")
        grp = np.full(n, -1)
        grp[self.uav] = 0
        grp[self.ugv] = 1
        e = desired.graph.edges
        if np.any(grp[e[:, 0]] != grp[e[:, 1]]):
            k = int(np.flatnonzero(grp[e[:, 0]] != grp[e[:, 1]])[0])
            raise InvalidInputError(
                f"MA sensing edge ({e[k, 0]}, {e[k, 1]}) joins the two sub-formations; the MA "
                "graph holds only G_A and G_G edges")
        b_star = validate_bearings(bearings(desired), desired.graph.m, "desired bearings")
        self.kA = np.flatnonzero(grp[e[:, 0]] == 0)
        self.kG = np.flatnonzero(grp[e[:, 0]] == 1)
        loc = np.empty(n, dtype=np.int64)
        loc[self.uav] = np.arange(len(self.uav))
        loc[self.ugv] = np.arange(len(self.ugv))
        self.graph_A = SensingGraph(len(self.uav), loc[e[self.kA]])
        self.graph_G = SensingGraph(len(self.ugv), loc[e[self.kG]])
        if check_rigidity:
            for grp_idx, gr, what in ((self.uav, self.graph_A, "UAV sub-formation G_A"),
                                      (self.ugv, self.graph_G, "UGV sub-formation G_G")):
                sub = GeneralizedFramework(gr, desired.positions[grp_idx],
                                           desired.quaternions[grp_idx],
                                           tuple(desired.actuation[i] for i in grp_idx))
                require_rigid(sub, what)
        self.topo_A = edge_topology(self.graph_A)
        self.topo_G = edge_topology(self.graph_G)
        self.sel_A = selection_arrays([desired.actuation[i] for i in self.uav])
        self.bA_star = b_star[self.kA]
        bG = b_star[self.kG]
        self.bG_star = bG
        self.sel_G = selection_arrays([desired.actuation[i] for i in self.ugv])
        self.betaG_star = np.arctan2(bG[:, 1], bG[:, 0])
        p_star, q_star = desired.positions, desired.quaternions
        cA, rA = _rms_radius(p_star[self.uav])
        cG, rG = _rms_radius(p_star[self.ugv])
        self.refs = {
            "pG_star": p_star[self.ugv].copy(),
            "dp_star": cA - cG,
            "rho_star": rA / rG,
            "q_bar_star": quat_multiply(quat_conjugate(q_star[g]), q_star[a]),
        }
        self.state = MAState()
        # constants of the hot path: index slices (views), the fixed half of the Procrustes
        # step (the desired UGV points, centred, as complex numbers) and q̄* as floats
        self._ix = tuple(_index(i) for i in (self.kG, self.kA, self.ugv, self.uav))
        a_star = self.refs["pG_star"][:, :2] - _mean0(self.refs["pG_star"][:, :2])
        self._za_star = a_star[:, 0] + 1j * a_star[:, 1]
        self._den_star = float(np.vdot(self._za_star, self._za_star).real)
        self._qbar_star = self.refs["q_bar_star"].tolist()

    def reset(self) -> None:
        """Clear the PID memories."""
        self.state = MAState()

    @property
    def last_errors(self) -> dict:
        """Errors of the last step: ``{"e_v": ‖p̄* - p̄‖ [m], "e_q": ‖2 vec(q_err)‖ [rad],
        "e_rho": ρ* - ρ}`` (empty before the first step); from the PID memories."""
        st = self.state
        if st.e_v is None or st.e_q is None:
            return {}
        return {"e_v": float(np.sqrt(st.e_v.dot(st.e_v))),  # np.linalg.norm
                "e_q": float(np.sqrt(st.e_q.dot(st.e_q))), "e_rho": st.e_rho}

    def step(self, b_meas: np.ndarray, distances: np.ndarray, rel_rot: np.ndarray,
             positions: np.ndarray, quaternions: np.ndarray, dt: float) -> FormationCommand:
        """Commands of all agents for one control period ``dt`` [s] (updates the PIDs).

        ``b_meas``, ``distances``, ``rel_rot`` are per edge of the MA graph (``self.graph``);
        ``positions``/``quaternions`` (true state) feed the leader-follower layer.
        """
        p = self.params
        kG, kA, ugv, uav = self._ix
        n = self.sel.n
        v = np.zeros((n, 3))
        w = np.zeros((n, 3))
        if p.ugv_law == "angle":
            vG, wG = zelazo_se2_command(self.topo_G, b_meas[kG], self.betaG_star,
                                        distances[kG], rel_rot[kG], p.k_ugv * p.gain_scale)
        else:
            dpG, doG = sa_command(self.topo_G, self.sel_G, b_meas[kG], self.bG_star,
                                  distances[kG], rel_rot[kG], p.k_ugv * p.gain_scale)
            vG = _einsum("nij,nj->ni", self.sel_G.S_p, dpG)  # commands_to_body
            wG = _einsum("nij,nj->ni", self.sel_G.S_o, doG)
        v[ugv], w[ugv] = vG, wG
        dpA, doA = sa_command(self.topo_A, self.sel_A, b_meas[kA], self.bA_star,
                              distances[kA], rel_rot[kA], p.k_uav * p.gain_scale)
        vA = _einsum("nij,nj->ni", self.sel_A.S_p, dpA)
        wA = _einsum("nij,nj->ni", self.sel_A.S_o, doA)
        pA = positions[uav]
        v_bar, w_bar, s_A, r = self._leader_follower(positions[ugv], pA, quaternions, dt)
        # (2.29) as trivial_twist_velocities, with r = pA - mean(pA) from the PID layer
        R_A = rotations(quaternions[uav])
        w0, w1, w2 = w_bar.tolist()
        wxr = np.empty_like(r)
        wxr[:, 0] = w1 * r[:, 2] - w2 * r[:, 1]
        wxr[:, 1] = w2 * r[:, 0] - w0 * r[:, 2]
        wxr[:, 2] = w0 * r[:, 1] - w1 * r[:, 0]
        vw = v_bar[None, :] + s_A * r + wxr
        v[uav] = vA + _einsum("nji,nj->ni", R_A, vw)
        w[uav] = wA + _einsum("nji,j->ni", R_A, w_bar)
        sel = self.sel
        dp = _einsum("nij,nj->ni", sel.S_p_pinv, v)  # body_to_commands
        do = _einsum("nij,nj->ni", sel.S_o_pinv, w)
        v = _einsum("nij,nj->ni", sel.S_p, dp)  # commands_to_body
        w = _einsum("nij,nj->ni", sel.S_o, do)
        return FormationCommand(dp, do, v, w)

    def same_setup(self, other: MAController) -> bool:
        """True if ``other`` runs the same law (parameters, groups, graph, ``x*``): the
        condition for stepping both in one :meth:`step_many` call."""
        if type(other) is not type(self) or other.params != self.params:
            return False
        if other.leader != self.leader:
            return False
        mine = (self.uav, self.ugv, self.graph.edges, self.bA_star, self.bG_star,
                self.refs["pG_star"], self.refs["dp_star"], self.refs["q_bar_star"],
                self.sel.S_p, self.sel.S_o)
        theirs = (other.uav, other.ugv, other.graph.edges, other.bA_star, other.bG_star,
                  other.refs["pG_star"], other.refs["dp_star"], other.refs["q_bar_star"],
                  other.sel.S_p, other.sel.S_o)
        return (all(a.shape == b.shape and a.tobytes() == b.tobytes()
                    for a, b in zip(mine, theirs))
                and repr(other.refs["rho_star"]) == repr(self.refs["rho_star"]))

    @staticmethod
    def step_many(controllers, b_meas: np.ndarray, distances: np.ndarray,
                  rel_rot: np.ndarray, positions: np.ndarray, quaternions: np.ndarray,
                  dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`step` of ``k`` controllers with the same setup (:meth:`same_setup`), one
        world each, in one vectorised call; each controller's PIDs are updated.

        Parameters
        ----------
        controllers : sequence of MAController, length k
        b_meas : ndarray, shape (k, m, 3)
        distances : ndarray, shape (k, m)
        rel_rot : ndarray, shape (k, m, 3, 3)
        positions : ndarray, shape (k, n, 3)
        quaternions : ndarray, shape (k, n, 4)
        dt : float
            Control period [s].

        Returns
        -------
        delta_p, delta_o, v, w : ndarray, shape (k, n, 3)
            Row ``c`` is ``controllers[c].step(b_meas[c], ...)``, bit for bit (the same
            operations per world: elementwise arithmetic, row-wise einsums, one BLAS
            product per world; the complex dot product, angle and ``cos``/``sin`` of the
            Procrustes step stay per world). The ``"angle"`` UGV law and subclasses that
            override :meth:`step` are stepped world by world.
        """
        c0 = controllers[0]
        prm = c0.params
        if prm.ugv_law == "angle" or type(c0).step is not MAController.step:
            # not batched (the angle law; a subclass's own step): world by world
            out = [c.step(b_meas[i], distances[i], rel_rot[i], positions[i], quaternions[i], dt)
                   for i, c in enumerate(controllers)]
            return tuple(np.stack([getattr(o, f) for o in out])  # type: ignore[return-value]
                         for f in ("delta_p", "delta_o", "v", "w"))
        kG, kA, ugv, uav = c0._ix
        k, n = len(controllers), c0.sel.n
        v = np.zeros((k, n, 3))
        w = np.zeros((k, n, 3))
        vG, wG = commands_to_body_batch(c0.sel_G, *sa_command_batch(
            c0.topo_G, c0.sel_G, b_meas[:, kG], c0.bG_star, distances[:, kG], rel_rot[:, kG],
            prm.k_ugv * prm.gain_scale))
        v[:, ugv], w[:, ugv] = vG, wG
        vA, wA = commands_to_body_batch(c0.sel_A, *sa_command_batch(
            c0.topo_A, c0.sel_A, b_meas[:, kA], c0.bA_star, distances[:, kA], rel_rot[:, kA],
            prm.k_uav * prm.gain_scale))
        pG, pA = positions[:, ugv], positions[:, uav]
        nA = pA.shape[1]
        v_bar, w_bar, s_A, r = _leader_follower_many(controllers, pG, pA, quaternions, dt)
        R_A = rotations(quaternions[:, uav].reshape(-1, 4)).reshape(k, nA, 3, 3)
        w0, w1, w2 = (w_bar[:, j, None] for j in range(3))
        wxr = np.empty_like(r)
        wxr[..., 0] = w1 * r[..., 2] - w2 * r[..., 1]
        wxr[..., 1] = w2 * r[..., 0] - w0 * r[..., 2]
        wxr[..., 2] = w0 * r[..., 1] - w1 * r[..., 0]
        vw = v_bar[:, None, :] + s_A[:, None, None] * r + wxr
        v[:, uav] = vA + einsum_rows("nji,nj->ni", R_A, vw)
        w[:, uav] = wA + np.stack([_einsum("nji,j->ni", R_A[i], w_bar[i]) for i in range(k)])
        sel = c0.sel
        dp = einsum_rows("nij,nj->ni", np.broadcast_to(sel.S_p_pinv, (k, n, 3, 3)), v)
        do = einsum_rows("nij,nj->ni", np.broadcast_to(sel.S_o_pinv, (k, n, 3, 3)), w)
        v, w = commands_to_body_batch(sel, dp, do)
        return dp, do, v, w

    def _leader_follower(self, pG: np.ndarray, pA: np.ndarray, quaternions: np.ndarray,
                         dt: float) -> tuple[np.ndarray, np.ndarray, float, np.ndarray]:
        """:func:`leader_follower_twist` with the constants of ``x*`` precomputed and the
        PIDs and quaternion products on floats (the same operations in the same order: the
        same bits); updates ``state`` and returns ``(v̄, ω̄, s_A, pA - p̄_A)``.
        """
        if self._den_star <= 1e-300:  # degenerate x*: the reference function raises
            planar_similarity(self.refs["pG_star"], pG)
        p, refs, st = self.params, self.refs, self.state
        cG = np.add.reduce(pG, axis=0) / len(pG)  # _rms_radius (ndarray.sum is add.reduce)
        r = pG - cG
        rG = float(np.sqrt(_einsum("ki,ki->", r, r) / len(pG)))
        cA = np.add.reduce(pA, axis=0) / len(pA)
        rA_vec = pA - cA
        rA = float(np.sqrt(_einsum("ki,ki->", rA_vec, rA_vec) / len(pA)))
        b = pG[:, :2] - _mean0(pG[:, :2])  # planar_similarity(pG_star, pG), s and ψ only
        c = np.vdot(self._za_star, b[:, 0] + 1j * b[:, 1])
        s = float(abs(c) / self._den_star)
        psi = float(np.arctan2(c.imag, c.real))  # np.angle(c)
        e_v = s * (_rz(psi) @ refs["dp_star"]) - (cA - cG)
        e_rho = refs["rho_star"] - rA / max(rG, 1e-12)
        g, a = self.leader
        q_ref = quat_product(quaternions[g].tolist(), self._qbar_star)
        qa = quaternions[a].tolist()
        q_err = quat_product(q_ref, (qa[0], -qa[1], -qa[2], -qa[3]))
        if q_err[0] < 0:
            q_err = [-x for x in q_err]
        e_q_l = [2.0 * x for x in q_err[1:]]
        e_q = np.array(e_q_l)
        k = p.gain_scale
        v_bar, i_v = _pid_lists(p.pid_v, k, e_v.tolist(), st.i_v.tolist(),
                                None if st.e_v is None else st.e_v.tolist(), dt)
        w_bar, i_q = _pid_lists(p.pid_q, k, e_q_l, st.i_q.tolist(),
                                None if st.e_q is None else st.e_q.tolist(), dt)
        e_rho = float(e_rho)
        s_A, i_rho = _pid_lists(p.pid_rho, k, [e_rho], [st.i_rho],
                                None if st.e_rho is None else [st.e_rho], dt)
        self.state = MAState(np.array(i_v), np.array(i_q), i_rho[0], e_v, e_q, e_rho)
        return np.array(v_bar), np.array(w_bar), s_A[0], rA_vec


def _pid_many(g: PIDGains, scale: float, e: np.ndarray, integral: np.ndarray,
              prev: np.ndarray, has_prev: np.ndarray, dt: float) -> tuple[np.ndarray, np.ndarray]:
    """:func:`pid_step` of ``k`` worlds (rows): ``e``, ``integral``, ``prev`` (k, c) and
    ``has_prev`` (k, 1) (no derivative where False), elementwise as the one-world step."""
    integral = np.clip(integral + e * dt, -g.i_limit, g.i_limit)
    deriv = np.where(has_prev, (e - prev) / dt, 0.0)
    return scale * (g.kp * e + g.ki * integral + g.kd * deriv), integral


def _previous(errs: list, c: int) -> tuple[np.ndarray, np.ndarray]:
    """Previous errors of ``k`` PID channels of width ``c`` (``None``: first sample, zeros
    here) as (k, c), and (k, 1) True where there is one."""
    has = np.array([[e is not None] for e in errs])
    zero = np.zeros(c)
    return np.array([zero if e is None else np.reshape(e, c) for e in errs]), has


def _leader_follower_many(ctls, pG: np.ndarray, pA: np.ndarray, quaternions: np.ndarray,
                          dt: float) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """:meth:`MAController._leader_follower` of ``k`` controllers of one setup (positions
    (k, n_G, 3), (k, n_A, 3), quaternions (k, n, 4)): ``(v̄, ω̄, s_A, pA - p̄_A)`` (k, 3),
    (k, 3), (k,), (k, n_A, 3), each row that controller's, bit for bit; updates each state."""
    c0 = ctls[0]
    if c0._den_star <= 1e-300:  # degenerate x*: the reference function raises
        planar_similarity(c0.refs["pG_star"], pG[0])
    p, refs = c0.params, c0.refs
    k, nG, nA = len(ctls), pG.shape[1], pA.shape[1]
    cG = np.add.reduce(pG, axis=1) / nG  # row-wise: the one-world sums, in order
    r = pG - cG[:, None]
    rG = np.sqrt(_einsum("bj,bj->b", r.reshape(k, -1), r.reshape(k, -1)) / nG)
    cA = np.add.reduce(pA, axis=1) / nA
    rA_vec = pA - cA[:, None]
    ra = rA_vec.reshape(k, -1)
    rA = np.sqrt(_einsum("bj,bj->b", ra, ra) / nA)
    b = pG[:, :, :2] - np.add.reduce(pG[:, :, :2], axis=1)[:, None] / nG
    zb = b[:, :, 0] + 1j * b[:, :, 1]
    za, den = c0._za_star, c0._den_star
    s = np.empty(k)
    cs = np.empty(k)
    sn = np.empty(k)
    for i in range(k):  # BLAS zdotc, |c| and the angle of one world, as in step
        c = np.vdot(za, zb[i])
        s[i] = abs(c) / den
        psi = np.arctan2(c.imag, c.real)
        cs[i], sn[i] = np.cos(psi), np.sin(psi)
    Rz = np.zeros((k, 3, 3))
    Rz[:, 0, 0], Rz[:, 0, 1], Rz[:, 1, 0], Rz[:, 1, 1], Rz[:, 2, 2] = cs, -sn, sn, cs, 1.0
    e_v = s[:, None] * (Rz @ refs["dp_star"]) - (cA - cG)
    e_rho = refs["rho_star"] - rA / np.maximum(rG, 1e-12)
    g, a = c0.leader
    q_ref = quat_product(quaternions[:, g].T, c0._qbar_star)
    qa = quaternions[:, a].T
    q_err = np.array(quat_product(q_ref, (qa[0], -qa[1], -qa[2], -qa[3])))  # (4, k)
    q_err = np.where(q_err[0] < 0, -q_err, q_err)
    e_q = np.ascontiguousarray((2.0 * q_err[1:]).T)
    # the PID memories as (k, c) arrays: those of the previous call when every controller
    # still holds the state it set (the same values), else gathered from the states
    cache = getattr(c0, "_many_cache", None)
    if (cache is not None and len(cache[0]) == k
            and all(st is c.state for st, c in zip(cache[0], ctls))):
        i_v0, i_q0, i_r0, pv, pq, pr, has = cache[1]
        hv = hq = hr = has
    else:
        sts = [c.state for c in ctls]
        i_v0 = np.array([st.i_v for st in sts])
        i_q0 = np.array([st.i_q for st in sts])
        i_r0 = np.array([[st.i_rho] for st in sts])
        pv, hv = _previous([st.e_v for st in sts], 3)
        pq, hq = _previous([st.e_q for st in sts], 3)
        pr, hr = _previous([st.e_rho for st in sts], 1)
    kg = p.gain_scale
    v_bar, i_v = _pid_many(p.pid_v, kg, e_v, i_v0, pv, hv, dt)
    w_bar, i_q = _pid_many(p.pid_q, kg, e_q, i_q0, pq, hq, dt)
    e_r = e_rho[:, None]
    s_A, i_r = _pid_many(p.pid_rho, kg, e_r, i_r0, pr, hr, dt)
    i_rho, e_rho_l = i_r[:, 0].tolist(), e_rho.tolist()
    states = tuple(MAState(i_v[i], i_q[i], i_rho[i], e_v[i], e_q[i], e_rho_l[i])
                   for i in range(k))
    for c, st in zip(ctls, states):
        c.state = st
    c0._many_cache = (states, (i_v, i_q, i_r, e_v, e_q, e_r, np.ones((k, 1), dtype=bool)))
    return v_bar, w_bar, s_A[:, 0], rA_vec
