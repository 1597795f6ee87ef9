"""Closed-loop simulation of a formation controller with noisy bearings (§2.5).

Each control period ``dt`` the simulator

1. computes the true bearings on the union of the controller's graph and the *metric* graph
   (the edges on which α (2.30) is evaluated) and records α;
2. corrupts the controller's bearings with tangent-space Gaussian noise (exp-map model,
   :func:`~hmas.control.formation.common.measure_bearings`) drawn from the run's RNG;
3. passes them, with the true distances and relative attitudes (or those of a user-given
   ``relative_state`` estimator), to ``controller.step``;
4. accumulates ``‖δ‖ dt`` (and ``‖δ‖² dt``, see :class:`SimResult`) and advances the poses
   exactly for the held body velocities (:func:`hmas.models.kinematics.step_poses`).

The run stops at the horizon or, with ``stop_at_settle``, once α and every tracked
sub-group α have gone below the threshold. A collision (two agents of an edge at the same
point) ends the run as unsettled with ``collided = True``.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field

import numpy as np

from hmas.control.formation.common import check_distinct, measure_bearings
from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.models.kinematics import rotations, step_poses
from hmas.rigidity.graph import SensingGraph

__all__ = ["SimSettings", "SimResult", "simulate"]


@dataclass(frozen=True)
class SimSettings:
    """Closed-loop settings.

    Attributes
    ----------
    dt : float
        Control period = integration step [s] (commands held, exact flow in between).
    horizon : float
        Longest simulated time [s]; runs not settled by then are *unsettled*.
    sigma : float
        Bearing noise standard deviation per tangent axis [rad] (0.5° in §2.5.2).
    noise_model : str
        ``"exp"`` (3.7), ``"tangent"`` or ``"additive"``.
    threshold : float
        Settling threshold ᾱ on α [rad] (0.75° in §2.5.2).
    stop_at_settle : bool
        Stop once everything tracked has settled (campaign runs); keep going otherwise.
    record : bool
        Keep the trajectories (positions, quaternions) for plots.
    """

    dt: float = 0.05
    horizon: float = 150.0
    sigma: float = float(np.deg2rad(0.5))
    noise_model: str = "exp"
    threshold: float = float(np.deg2rad(0.75))
    stop_at_settle: bool = True
    record: bool = False

    def __post_init__(self) -> None:
        if not (self.dt > 0 and self.horizon > self.dt):
            raise InvalidConfigError(
                f"need dt > 0 and horizon > dt, got dt={self.dt}, horizon={self.horizon}")
        if not (self.sigma >= 0 and self.threshold > 0):
            raise InvalidConfigError("sigma must be >= 0 and threshold > 0")


@dataclass
class SimResult:
    """Outcome of one closed-loop run.

    Attributes
    ----------
    t_s : float or None
        Settling time [s] (None: unsettled within the horizon).
    E_s : float or None
        ``∫_0^{t_s} ‖δ‖ dt`` (None when unsettled).
    E_total : float
        ``∫ ‖δ‖ dt`` over the simulated time.
    t_s_groups : dict
        Settling time of every tracked sub-group (e.g. ``{"uav": .., "ugv": ..}``).
    time, alpha : ndarray
        Sample times [s] and α(t) [rad].
    alpha_groups : dict of ndarray
        α restricted to each sub-group's edges.
    positions, quaternions : ndarray or None
        Trajectories (steps+1, n, 3) / (steps+1, n, 4) when recorded.
    extra : dict
        ``"E_s_groups"``: per agent group energy up to the group's settling (None if not).
    E2_s : float or None
        ``∫_0^{t_s} ‖δ‖² dt`` (None when unsettled): a quadratic effort. Unlike ``E_s``, which
        for a gradient-like law is the length of the command path and so nearly independent
        of a common gain, it grows linearly with the gain (offered because the printed
        Table 2.1 energies scale that way; ``E_s`` is the printed definition).
    E2_total : float
        ``∫ ‖δ‖² dt`` over the simulated time.
    """

    t_s: float | None
    E_s: float | None
    E_total: float
    t_s_groups: dict
    time: np.ndarray
    alpha: np.ndarray
    alpha_groups: dict
    final_positions: np.ndarray
    final_quaternions: np.ndarray
    positions: np.ndarray | None = None
    quaternions: np.ndarray | None = None
    collided: bool = False
    steps: int = 0
    extra: dict = field(default_factory=dict)
    E2_s: float | None = None
    E2_total: float = 0.0


def _edge_index(union: dict, edges: np.ndarray) -> np.ndarray:
    return np.array([union[(int(i), int(j))] for i, j in edges], dtype=np.int64)


def simulate(controller, positions0: np.ndarray, quaternions0: np.ndarray,
             metric_graph: SensingGraph, metric_b_star: np.ndarray, rng: np.random.Generator,
             settings: SimSettings | None = None,
             groups: Mapping[str, np.ndarray] | None = None,
             agent_groups: Mapping[str, np.ndarray] | None = None,
             relative_state: Callable | None = None) -> SimResult:
    """Run ``controller`` from ``(positions0, quaternions0)`` (see the module docstring).

    Parameters
    ----------
    controller : SAController or MAController
        Anything with ``graph``, ``sel`` and ``step(b, d, R_rel, p, q, dt)``.
    positions0 : ndarray, shape (n, 3)
    quaternions0 : ndarray, shape (n, 4)
    metric_graph : SensingGraph
        Edges on which α is evaluated (the same for every controller compared).
    metric_b_star : ndarray, shape (m_metric, 3)
        Desired bearings on those edges.
    rng : numpy.random.Generator
        Noise source.
    settings : SimSettings
    groups : mapping name -> edge indices into ``metric_graph``
        Sub-groups whose own α and settling time are tracked (MA sub-formations).
    relative_state : callable, optional
        ``relative_state(positions, quaternions, src, dst) -> (d, R_rel)`` giving the
        distances (m,) and relative attitudes ``R_i^T R_j`` (m, 3, 3) the controller receives
        for its edges ``(src[k], dst[k])``. Default: the true values (the simulator's), which
        is what the thesis assumes; pass an estimator here to replace them.
    agent_groups : mapping name -> agent indices, optional
        For a name also in ``groups``: the energy ``∫_0^{t_s,group} ‖δ_group‖ dt`` of those
        agents' commands up to the group's own settling time.

    Raises
    ------
    DegenerateGeometryError
        If two agents start at the same point.
    """
    st = settings or SimSettings()
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError("rng must be a numpy.random.Generator")
    p = np.array(positions0, dtype=float)
    q = np.array(quaternions0, dtype=float)
    n = metric_graph.n
    if p.shape != (n, 3) or q.shape != (n, 4):
        raise InvalidInputError(
            f"initial state must be positions (n, 3) and quaternions (n, 4) with n={n}, got "
            f"{p.shape} and {q.shape}")
    check_distinct(p)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    # union of the metric and control edges; true bearings computed once per step on it
    union: dict = {}
    for e in list(map(tuple, metric_graph.edges)) + list(map(tuple, controller.graph.edges)):
        union.setdefault((int(e[0]), int(e[1])), len(union))
    U = np.array(list(union), dtype=np.int64)
    src, dst = U[:, 0], U[:, 1]
    k_met = _edge_index(union, metric_graph.edges)
    k_ctl = _edge_index(union, controller.graph.edges)
    c_src, c_dst = src[k_ctl], dst[k_ctl]
    bstar = np.asarray(metric_b_star, dtype=float)
    n_met = len(k_met)
    groups = dict(groups or {})
    planar = controller.sel.planar
    steps = int(np.ceil(st.horizon / st.dt - 1e-9))
    alpha = np.empty(steps + 1)
    alpha_g = {g: np.empty(steps + 1) for g in groups}
    rec_p = np.empty((steps + 1, n, 3)) if st.record else None
    rec_q = np.empty((steps + 1, n, 4)) if st.record else None
    t_s = None
    E_s = None
    t_g: dict = {g: None for g in groups}
    agent_groups = {g: np.asarray(v) for g, v in (agent_groups or {}).items() if g in groups}
    e_g = {g: 0.0 for g in agent_groups}
    E_g: dict = {g: None for g in agent_groups}
    energy = 0.0
    energy2 = 0.0
    E2_s = None
    collided = False
    controller.reset()
    k = 0
    for k in range(steps + 1):
        R = rotations(q)
        diff = p[dst] - p[src]
        d = np.sqrt(np.einsum("ki,ki->k", diff, diff))
        if np.min(d) <= 1e-9:
            collided = True
            break
        b = np.einsum("kji,kj->ki", R[src], diff) / d[:, None]
        c = np.clip(np.einsum("ki,ki->k", b[k_met], bstar), -1.0, 1.0)
        err = np.arccos(c)
        a = float(err.sum()) / n_met
        alpha[k] = a
        t = k * st.dt
        if st.record:
            rec_p[k], rec_q[k] = p, q
        if t_s is None and a < st.threshold:
            t_s, E_s, E2_s = t, energy, energy2
        for g, idx in groups.items():
            ag = float(err[idx].sum()) / len(idx)
            alpha_g[g][k] = ag
            if t_g[g] is None and ag < st.threshold:
                t_g[g] = t
                if g in e_g:
                    E_g[g] = e_g[g]
        if k == steps or (st.stop_at_settle and t_s is not None
                          and all(v is not None for v in t_g.values())):
            break
        bm = measure_bearings(b[k_ctl], st.sigma, rng, st.noise_model)
        if relative_state is None:
            d_c = d[k_ctl]
            rel = np.einsum("kji,kjl->kil", R[c_src], R[c_dst])
        else:
            d_c, rel = relative_state(p, q, c_src, c_dst)
        cmd = controller.step(bm, d_c, rel, p, q, st.dt)
        nrm = cmd.norm
        energy += nrm * st.dt
        energy2 += nrm * nrm * st.dt
        for g, idx in agent_groups.items():
            e_g[g] += st.dt * float(np.sqrt(np.sum(cmd.delta_p[idx] ** 2)
                                            + np.sum(cmd.delta_o[idx] ** 2)))
        p, q = step_poses(p, q, cmd.v, cmd.w, st.dt, planar, R)
    last = k if not collided else max(k - 1, 0)
    nk = last + 1
    return SimResult(
        t_s=t_s, E_s=E_s, E_total=energy, t_s_groups=t_g,
        time=np.arange(nk) * st.dt, alpha=alpha[:nk],
        alpha_groups={g: v[:nk] for g, v in alpha_g.items()},
        final_positions=p, final_quaternions=q,
        positions=None if rec_p is None else rec_p[:nk],
        quaternions=None if rec_q is None else rec_q[:nk],
        collided=collided, steps=last, extra={"E_s_groups": E_g}, E2_s=E2_s,
        E2_total=energy2,
    )
