"""Single-action (SA) heterogeneous formation controller, (2.13) written per agent as (2.25).

The law (2.13) is ``δ = k_c B_G(x)^T b*_G``. With the rows of ``B_G`` of (2.24) (derived in
``docs/errata.md#bearing-rigidity-matrix-rows``), agent ``i`` computes from its own
measurements (edges ``(i, j)``, ``j ∈ N_i``) and those of the agents that measure it (edges
``(j, i)``)::

    δ_p,i = -k_c Σ_{j ∈ N_i}    w_ij S_p,i^T P(b_ij) b*_ij
            +k_c Σ_{j: i ∈ N_j} w_ji S_p,i^T R_i^T R_j P(b_ji) b*_ji
    δ_o,i =  k_c Σ_{j ∈ N_i}    S_o,i^T [b_ij]_x^T b*_ij

with ``w_ij = 1/d_ij`` — exactly (2.13) (``scaling="inverse"``, the default) — or
``w_ij = d_ij`` as printed in (2.25) (``scaling="distance"``, an explicit variant; see the
errata). The sums are evaluated for all edges at once (no per-edge Python loop): per-edge
vectors are accumulated on agents with the incidence operators of
:class:`~hmas.control.formation.common.EdgeTopology`.

Inputs are *measured* bearings (possibly noisy) plus the distances ``d_ij`` and relative
orientations ``R_i^T R_j``: the latter two come from the simulator
(:func:`~hmas.control.formation.common.relative_geometry`) unless an estimator provides them.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmas.control.formation.common import EdgeTopology, _einsum, edge_topology
from hmas.errors import InfeasibleShapeError, InvalidConfigError, InvalidInputError
from hmas.geometry.quaternion import quat_to_rotation
from hmas.models.kinematics import (
    Selection,
    commands_to_body,
    commands_to_body_batch,
    cross,
    cross3,
    dot3,
    einsum_rows,
    matTvec3,
    matvec3,
    pack_commands,
    selection_arrays,
)
from hmas.rigidity.analysis import require_rigid
from hmas.rigidity.framework import GeneralizedFramework
from hmas.rigidity.graph import SensingGraph
from hmas.rigidity.matrix import bearings, rigidity_matrix

__all__ = [
    "SCALINGS",
    "SAParams",
    "FormationCommand",
    "SAController",
    "sa_command",
    "sa_command_matrix",
    "sa_command_batch",
    "sa_command3",
    "check_feasible_shape",
    "validate_bearings",
]

SCALINGS = ("inverse", "distance")


@dataclass(frozen=True)
class SAParams:
    """Parameters of the SA law (2.13)/(2.25).

    Attributes
    ----------
    k_c : float
        Gain ``k_c > 0`` [1/s for the angular part; m/s per unit bearing error times the
        distance weight for the linear part].
    scaling : {"inverse", "distance"}
        Edge weight ``1/d_ij`` (exact (2.13), default) or ``d_ij`` (as printed in (2.25)).
    """

    k_c: float = 1.0
    scaling: str = "inverse"

    def __post_init__(self) -> None:
        if not (np.isfinite(self.k_c) and self.k_c > 0):
            raise InvalidConfigError(f"SA gain k_c must be finite and > 0, got {self.k_c}")
        if self.scaling not in SCALINGS:
            raise InvalidConfigError(
                f"unknown SA scaling {self.scaling!r}; accepted: {', '.join(SCALINGS)}")


@dataclass(frozen=True)
class FormationCommand:
    """Commands of all agents in the padded layout of :mod:`hmas.models.kinematics`.

    Attributes
    ----------
    delta_p, delta_o : ndarray, shape (n, 3)
        Padded ``δ_p,i`` and ``δ_o,i`` (unused entries zero).
    v, w : ndarray, shape (n, 3)
        Resulting body velocities ``S_p δ_p`` [m/s] and ``S_o δ_o`` [rad/s].
    """

    delta_p: np.ndarray
    delta_o: np.ndarray
    v: np.ndarray
    w: np.ndarray

    @property
    def norm(self) -> float:
        """``‖δ‖`` of the stacked command vector (the integrand of ``E_s``)."""
        return float(np.sqrt(np.sum(self.delta_p**2) + np.sum(self.delta_o**2)))

    def packed(self, sel: Selection) -> np.ndarray:
        """The flat command vector ``δ`` (c,) of (2.10)."""
        return pack_commands(sel, self.delta_p, self.delta_o)


def validate_bearings(b: np.ndarray, m: int, what: str = "bearings") -> np.ndarray:
    """``b`` as a float (m, 3) array of unit vectors, else :class:`InvalidInputError`."""
    b = np.asarray(b, dtype=float)
    if b.shape != (m, 3):
        raise InvalidInputError(f"{what} must be shaped (m, 3) = ({m}, 3), got {b.shape}")
    if not np.all(np.isfinite(b)):
        raise InvalidInputError(f"{what} contain NaN or inf")
    nrm = np.linalg.norm(b, axis=1)
    if np.any(np.abs(nrm - 1.0) > 1e-6):
        k = int(np.argmax(np.abs(nrm - 1.0)))
        raise InvalidInputError(f"{what} must be unit vectors; row {k} has norm {nrm[k]:.6g}")
    return b


def check_feasible_shape(graph: SensingGraph, b_star: np.ndarray, quaternions: np.ndarray,
                         tol: float = 1e-7) -> np.ndarray:
    """Check that desired local bearings ``b*`` are realisable with the given attitudes.

    With attitudes ``R_i`` fixed, the world bearings ``g_ij = R_i b*_ij`` are realised by some
    positions iff ``P(g_ij)(p_j - p_i) = 0`` has a solution that is not a common translation and
    points along (not against) every ``g_ij``. The test looks at the null space of the stacked
    projectors (the bearing Laplacian).

    Returns
    -------
    ndarray, shape (n, 3)
        A realisation (positions up to translation and scale, mean zero, RMS radius one).

    Raises
    ------
    InfeasibleShapeError
        If no such positions exist, naming the worst-violated edge.
    """
    n, m = graph.n, graph.m
    b_star = validate_bearings(b_star, m, "desired bearings b*")
    R = quat_to_rotation(np.asarray(quaternions, dtype=float))
    g = np.einsum("kij,kj->ki", R[graph.edges[:, 0]], b_star)
    P = np.eye(3) - g[:, :, None] * g[:, None, :]
    A = np.zeros((3 * m, 3 * n))
    for k, (i, j) in enumerate(graph.edges):  # setup only, not in a control loop
        A[3 * k:3 * k + 3, 3 * j:3 * j + 3] += P[k]
        A[3 * k:3 * k + 3, 3 * i:3 * i + 3] -= P[k]
    # remove common translations, then look for a solution
    T = np.kron(np.ones((n, 1)), np.eye(3)) / np.sqrt(n)
    Q = np.eye(3 * n) - T @ T.T
    _, s, Vt = np.linalg.svd(A @ Q)
    s_pad = np.zeros(3 * n)
    s_pad[: s.size] = s
    N = Vt[s_pad <= tol * max(s_pad[0], 1.0)]  # null space of A Q, translations included
    # keep its part orthogonal to the translations
    if len(N):
        u, sv, _ = np.linalg.svd((N @ Q).T, full_matrices=False)
        null = u[:, sv > 1e-6].T
    else:
        null = N
    msg_tail = ("desired bearings must be those of some configuration x* (Problem 2.1); "
                "build them with bearings(framework_at_x*)")
    if len(null) == 0:
        res = (A @ Q).reshape(m, 3, -1)
        k = int(np.argmax(np.linalg.norm(res, axis=(1, 2))))
        raise InfeasibleShapeError(
            f"desired shape is infeasible: no positions realise the bearings (edge "
            f"({graph.edges[k, 0]}, {graph.edges[k, 1]}) conflicts with the others); {msg_tail}")
    p = (Q @ null[0]).reshape(n, 3)
    proj = np.einsum("ki,ki->k", p[graph.edges[:, 1]] - p[graph.edges[:, 0]], g)
    if np.sum(proj) < 0:
        p, proj = -p, -proj
    if len(null) == 1 and np.any(proj <= 1e-9 * np.max(np.abs(proj))):
        k = int(np.argmin(proj))
        raise InfeasibleShapeError(
            f"desired shape is infeasible: edge ({graph.edges[k, 0]}, {graph.edges[k, 1]}) "
            f"would point away from its target in every realisation; {msg_tail}")
    p = p - p.mean(axis=0)
    return p / np.sqrt(np.mean(np.sum(p * p, axis=1)))


def sa_command(topo: EdgeTopology, sel: Selection, b_meas: np.ndarray, b_star: np.ndarray,
               distances: np.ndarray, rel_rot: np.ndarray, k_c: float,
               scaling: str = "inverse") -> tuple[np.ndarray, np.ndarray]:
    """The SA law (2.25) for all agents at once (pure function, no validation: hot path).

    Parameters
    ----------
    topo : EdgeTopology
    sel : Selection
    b_meas : ndarray, shape (m, 3)
        Measured unit bearings ``b_ij`` (sensing agent's frame).
    b_star : ndarray, shape (m, 3)
        Desired bearings ``b*_ij``.
    distances : ndarray, shape (m,)
        ``d_ij`` [m].
    rel_rot : ndarray, shape (m, 3, 3)
        ``R_i^T R_j`` for every edge ``(i, j)``.
    k_c : float
        Gain.
    scaling : {"inverse", "distance"}
        Edge weights ``1/d`` (2.13) or ``d`` (as printed in (2.25)).

    Returns
    -------
    delta_p, delta_o : ndarray, shape (n, 3)
        Padded commands.
    """
    wgt = 1.0 / distances if scaling == "inverse" else distances
    dots = _einsum("ki,ki->k", b_meas, b_star)
    g = wgt[:, None] * (b_star - dots[:, None] * b_meas)  # w P(b) b*, frame of i
    t = _einsum("kji,kj->ki", rel_rot, g)  # R_j^T R_i g: the same vector in j's frame
    u_p = k_c * (topo.in_op @ t - topo.out_op @ g)
    u_o = k_c * (topo.out_op @ cross(b_star, b_meas))  # [b]_x^T b* = b* x b
    dp = _einsum("nji,nj->ni", sel.S_p, u_p)
    do = _einsum("nji,nj->ni", sel.S_o, u_o)
    return dp, do


def _apply_op(op, x: np.ndarray) -> np.ndarray:
    """``op @ x[b]`` for every world: op (n, m) dense or sparse, x (B, m, 3) -> (B, n, 3)
    (one product per world, as in the one-world law, so the results are the same bits; a
    dense ``op`` is broadcast by ``matmul``, which makes the same BLAS call per world)."""
    if isinstance(op, np.ndarray):
        return np.matmul(op, x)
    return np.stack([op @ xb for xb in x]) if len(x) else np.zeros((0, op.shape[0], 3))


def _apply_op3(op, x: np.ndarray) -> np.ndarray:
    """``op @ x`` of every world on component-first edge vectors: op (n, m), x (3, k, m) ->
    (3, k, n), by the one-world product of each world (:func:`_apply_op` on the row-major
    ``(k, m, 3)`` copy: the same BLAS call per world, so the same bits; one product over all
    worlds at once would let BLAS pick other kernels for other sizes)."""
    out = _apply_op(op, np.ascontiguousarray(x.transpose(1, 2, 0)))
    return out.transpose(2, 0, 1)


def sa_command3(topo: EdgeTopology, S_p3: np.ndarray, S_o3: np.ndarray, b_meas: np.ndarray,
                b_star3: np.ndarray, distances: np.ndarray, rel_rot: np.ndarray, k_c: float,
                scaling: str = "inverse") -> tuple[np.ndarray, np.ndarray]:
    """:func:`sa_command` of ``k`` worlds on component-first arrays (the batched loop's
    layout), the same arithmetic element by element.

    Parameters
    ----------
    topo : EdgeTopology
    S_p3, S_o3 : ndarray, shape (3, 3, 1, n)
        Padded selection matrices, component-first (``sel.S_p.transpose(1, 2, 0)[:, :, None]``).
    b_meas : ndarray, shape (3, k, m)
    b_star3 : ndarray, shape (3, 1, m)
    distances : ndarray, shape (k, m)
    rel_rot : ndarray, shape (3, 3, k, m)

    Returns
    -------
    delta_p, delta_o : ndarray, shape (3, k, n)
    """
    wgt = 1.0 / distances if scaling == "inverse" else distances
    dots = dot3(b_meas, b_star3)
    g = wgt * (b_star3 - dots * b_meas)
    t = matTvec3(rel_rot, g)
    u_p = k_c * (_apply_op3(topo.in_op, t) - _apply_op3(topo.out_op, g))
    u_o = k_c * _apply_op3(topo.out_op, cross3(b_star3, b_meas))
    return matTvec3(S_p3, u_p), matTvec3(S_o3, u_o)


def sa_command_batch(topo: EdgeTopology, sel: Selection, b_meas: np.ndarray,
                     b_star: np.ndarray, distances: np.ndarray, rel_rot: np.ndarray,
                     k_c: float, scaling: str = "inverse") -> tuple[np.ndarray, np.ndarray]:
    """:func:`sa_command` for ``B`` worlds at once (same graph, gain and ``b*``).

    Parameters
    ----------
    b_meas : ndarray, shape (B, m, 3)
    b_star : ndarray, shape (m, 3)
    distances : ndarray, shape (B, m)
    rel_rot : ndarray, shape (B, m, 3, 3)

    Returns
    -------
    delta_p, delta_o : ndarray, shape (B, n, 3)
        Each world's padded commands (those of :func:`sa_command`, bit for bit).
    """
    wgt = 1.0 / distances if scaling == "inverse" else distances
    bs = np.broadcast_to(b_star, b_meas.shape)
    dots = einsum_rows("ki,ki->k", b_meas, bs)
    g = wgt[..., None] * (b_star - dots[..., None] * b_meas)
    t = einsum_rows("kji,kj->ki", rel_rot, g)
    u_p = k_c * (_apply_op(topo.in_op, t) - _apply_op(topo.out_op, g))
    u_o = k_c * _apply_op(topo.out_op, cross(b_star, b_meas))
    B = b_meas.shape[0]
    dp = einsum_rows("nji,nj->ni", np.broadcast_to(sel.S_p, (B,) + sel.S_p.shape), u_p)
    do = einsum_rows("nji,nj->ni", np.broadcast_to(sel.S_o, (B,) + sel.S_o.shape), u_o)
    return dp, do


def sa_command_matrix(fw: GeneralizedFramework, b_star: np.ndarray, k_c: float) -> np.ndarray:
    """Reference form of (2.13): ``k_c B_G(x)^T b*`` with the sparse rigidity matrix (c,).

    Uses the true bearings of ``fw``; the baseline of the ``formation_sa_step_n100`` benchmark
    and the oracle of the unit tests.
    """
    B = rigidity_matrix(fw)
    return k_c * (B.T @ np.asarray(b_star, dtype=float).ravel())


class SAController:
    """Thin wrapper holding the topology, selection matrices, ``b*`` and :class:`SAParams`.

    Parameters
    ----------
    graph : SensingGraph
        Directed sensing graph ``G``.
    actuation : sequence
        Agent kinds or :class:`~hmas.rigidity.Actuation` (one per agent).
    b_star : ndarray, shape (m, 3)
        Desired local bearings ``b*_G`` (unit vectors, edge order of ``graph``).
    params : SAParams
    desired_quaternions : ndarray, shape (n, 4), optional
        Attitudes of the desired configuration; when given, ``b*`` is checked to be realisable
        (:func:`check_feasible_shape`, :class:`InfeasibleShapeError` otherwise).
    """

    def __init__(self, graph: SensingGraph, actuation, b_star: np.ndarray,
                 params: SAParams | None = None,
                 desired_quaternions: np.ndarray | None = None) -> None:
        self.graph = graph
        self.topo = edge_topology(graph)
        self.sel = selection_arrays(actuation)
        if self.sel.n != graph.n:
            raise InvalidInputError(
                f"need one actuation per agent: graph has {graph.n} agents, got {self.sel.n}")
        self.b_star = validate_bearings(b_star, graph.m, "desired bearings b*")
        if desired_quaternions is not None:
            check_feasible_shape(graph, self.b_star, desired_quaternions)
        self.params = params or SAParams()

    @classmethod
    def from_framework(cls, desired: GeneralizedFramework, params: SAParams | None = None,
                       check_rigidity: bool = True) -> SAController:
        """Controller whose ``b*`` are the bearings of the desired framework ``x*``.

        With ``check_rigidity`` the framework must be infinitesimally bearing rigid
        (Prop. 2.7's sufficient condition), else :class:`~hmas.errors.NotRigidError`.
        """
        if check_rigidity:
            require_rigid(desired, "desired formation (sensing graph at x*)")
        return cls(desired.graph, desired.actuation, bearings(desired), params)

    def command(self, b_meas: np.ndarray, distances: np.ndarray, rel_rot: np.ndarray
                ) -> FormationCommand:
        """Commands from measured bearings (m, 3), distances (m,) and ``R_i^T R_j`` (m, 3, 3)."""
        dp, do = sa_command(self.topo, self.sel, b_meas, self.b_star, distances, rel_rot,
                            self.params.k_c, self.params.scaling)
        v, w = commands_to_body(self.sel, dp, do)
        return FormationCommand(dp, do, v, w)

    def step(self, b_meas: np.ndarray, distances: np.ndarray, rel_rot: np.ndarray,
             positions: np.ndarray | None = None, quaternions: np.ndarray | None = None,
             dt: float | None = None) -> FormationCommand:
        """Closed-loop interface shared with the MA controller (the state is not used)."""
        return self.command(b_meas, distances, rel_rot)

    def step_batch(self, b_meas: np.ndarray, distances: np.ndarray, rel_rot: np.ndarray
                   ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """Commands of ``B`` worlds (:func:`sa_command_batch`): ``(δ_p, δ_o, v, w)``, each
        (B, n, 3)."""
        dp, do = sa_command_batch(self.topo, self.sel, b_meas, self.b_star, distances,
                                  rel_rot, self.params.k_c, self.params.scaling)
        v, w = commands_to_body_batch(self.sel, dp, do)
        return dp, do, v, w

    def step_batch3(self, b_meas: np.ndarray, distances: np.ndarray, rel_rot: np.ndarray
                    ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """:meth:`step_batch` on component-first arrays (:func:`sa_command3`): bearings
        (3, k, m), distances (k, m), ``R_i^T R_j`` (3, 3, k, m) -> ``(δ_p, δ_o, v, w)``, each
        (3, k, n). A subclass that overrides :meth:`step_batch` (another law, or none) is
        served by its own :meth:`step_batch`, on row-major copies."""
        if type(self).step_batch is not SAController.step_batch:
            out = self.step_batch(np.ascontiguousarray(b_meas.transpose(1, 2, 0)), distances,
                                  np.ascontiguousarray(rel_rot.transpose(2, 3, 0, 1)))
            return tuple(np.ascontiguousarray(a.transpose(2, 0, 1)) for a in out)
        S_p3, S_o3 = self._sel3()
        dp, do = sa_command3(self.topo, S_p3, S_o3, b_meas, self.b_star.T[:, None, :],
                             distances, rel_rot, self.params.k_c, self.params.scaling)
        return dp, do, matvec3(S_p3, dp), matvec3(S_o3, do)

    def _sel3(self) -> tuple[np.ndarray, np.ndarray]:
        c = getattr(self, "_sel3_cache", None)
        if c is None:
            c = self._sel3_cache = (
                np.ascontiguousarray(self.sel.S_p.transpose(1, 2, 0)[:, :, None]),
                np.ascontiguousarray(self.sel.S_o.transpose(1, 2, 0)[:, :, None]))
        return c

    def reset(self) -> None:
        """Stateless: nothing to reset."""
