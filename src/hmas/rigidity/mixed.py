"""Heterogeneous sensing rigidity: bearings, distances and angles in one framework.

Measurements (agent ``i`` measures; ``R_i`` body to world; ``g_ij = (p_j - p_i) / d_ij``)
----------------------------------------------------------------------------------------
* bearing ``b_ij = R_i^T g_ij`` (3 rows per edge, :func:`hmas.rigidity.matrix.rigidity_matrix`);
* distance ``d_ij = ||p_j - p_i||`` [m] (1 row);
* angle ``θ_ijk = atan2(||g_ij × g_ik||, g_ij · g_ik) ∈ [0, π]`` [rad] at ``i`` between ``j``
  and ``k`` (1 row);
* relative heading ``ψ_ij = atan2(Q_10, Q_00) ∈ (-π, π]`` [rad], the yaw of
  ``Q = R_i^T R_j`` (1 row; agents with orientation only). In SE(2) and R³×S¹
  (``R_a = R_z(ψ_a)``) it is ``ψ_j - ψ_i``; in R³×S³ it is the yaw part of the attitude of
  ``j`` seen in the frame of ``i``.

Jacobians are over the selected commands ``δ`` of (2.10): an agent moves as
``ṗ_a = R_a S_p,a δ_p,a`` and ``Ṙ_a = R_a [S_o,a δ_o,a]_×``. Distances and angles do not depend
on attitudes, so their columns on ``δ_o`` are zero; headings do not depend on positions, so
their columns on ``δ_p`` are zero.

The generalized rigidity matrix (:func:`mixed_rigidity_matrix`) stacks the bearing rows,
the distance rows divided by ``d_ij`` (the Jacobian of ``ln d_ij``), the angle rows and the
heading rows. Every position row then scales as 1 / length (heading rows do not scale), so the
one relative tolerance ``RANK_RTOL`` of
:mod:`hmas.rigidity.analysis` gives a verdict that does not change when the framework is
scaled; dividing a row by ``d_ij > 0`` does not change the rank.

Trivial motions
---------------
The motions that keep every measurement of the kinds present, on the complete graph of each
kind: bearings keep the similarities (translations, scaling, rotations that turn positions and
frames together); distances keep the Euclidean motions of the positions and any attitude of
any agent; angles keep the similarities of the positions and any attitude; headings keep any
motion of the positions and a rotation of all frames together (``Q = R_i^T R_j`` does not
change when every ``R_a`` becomes ``G R_a``). Headings therefore leave the trivial motions of
bearings unchanged; without bearings they replace "any attitude" by "a common rotation of the
frames of the agents with orientation" (and with headings alone every position motion is
trivial). The trivial motions
of a mixed framework are the intersection, restricted to what every agent's selection matrices
admit (as :func:`hmas.rigidity.analysis.trivial_motions`).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import scipy.sparse as sp

from hmas.errors import DegenerateGeometryError, InvalidConfigError, InvalidInputError
from hmas.rigidity.framework import GeneralizedFramework
from hmas.rigidity.graph import MEASURE_KINDS, MixedSensing, SensingGraph
from hmas.rigidity.matrix import command_offsets, rigidity_matrix

__all__ = [
    "ANGLE_SIN_MIN",
    "MEASURE_KINDS",
    "HEADING_NORM_MIN",
    "angle_jacobian",
    "angles",
    "distance_jacobian",
    "distances",
    "heading_jacobian",
    "heading_rate_gradients",
    "headings",
    "measurement_list",
    "measures_present",
    "mixed_rigidity_matrix",
    "mixed_trivial_motions",
    "sensing_of",
    "union_graph",
    "without_measurement",
]

ANGLE_SIN_MIN = 1e-9
"""An angle measurement at ``sin θ <= ANGLE_SIN_MIN`` (three collinear agents) is refused:
``θ`` is not differentiable there."""


def _require(fw, where: str) -> None:
    if not isinstance(fw, GeneralizedFramework):
        raise InvalidInputError(f"{where} needs a GeneralizedFramework, got {type(fw).__name__}")


HEADING_NORM_MIN = 1e-9
"""A heading measurement with ``sqrt(Q_00² + Q_10²) <= HEADING_NORM_MIN`` (relative pitch of
±90°, where the yaw of ``Q = R_i^T R_j`` is undefined) is refused."""


def sensing_of(fw: GeneralizedFramework) -> MixedSensing:
    """The framework's distance/angle/heading measurements (empty when it has bearings
    only)."""
    if fw.sensing is not None:
        return fw.sensing
    return MixedSensing(fw.n, np.zeros((0, 2), dtype=np.int64), np.zeros((0, 3), dtype=np.int64))


def measures_present(fw: GeneralizedFramework) -> tuple[str, ...]:
    """The measurement kinds of :data:`MEASURE_KINDS` the framework has at least one of."""
    s = sensing_of(fw)
    have = {"bearing": fw.graph.m > 0, "distance": s.m_distance > 0, "angle": s.m_angle > 0,
            "heading": s.m_heading > 0}
    return tuple(k for k in MEASURE_KINDS if have[k])


def measurement_list(fw: GeneralizedFramework) -> list[tuple[str, int]]:
    """Every measurement as ``(kind, index in its kind's edge list)``: bearings, distances,
    angles, headings (the order of the rows of :func:`mixed_rigidity_matrix`)."""
    s = sensing_of(fw)
    return ([("bearing", k) for k in range(fw.graph.m)]
            + [("distance", k) for k in range(s.m_distance)]
            + [("angle", k) for k in range(s.m_angle)]
            + [("heading", k) for k in range(s.m_heading)])


def without_measurement(fw: GeneralizedFramework, kind: str, k: int) -> GeneralizedFramework:
    """The framework without measurement ``k`` of ``kind`` (every other one kept)."""
    s = sensing_of(fw)
    if kind == "bearing":
        return fw.with_graph(SensingGraph(fw.n, np.delete(fw.graph.edges, k, axis=0)))
    if kind not in MEASURE_KINDS:
        raise InvalidInputError(f"unknown measurement kind {kind!r}; accepted: "
                                f"{list(MEASURE_KINDS)}")
    parts = {"distance": s.distance_edges, "angle": s.angle_edges, "heading": s.heading_edges}
    parts[kind] = np.delete(parts[kind], k, axis=0)
    rest = MixedSensing(fw.n, parts["distance"], parts["angle"], parts["heading"])
    return fw.with_sensing(None if rest.empty else rest)


def union_graph(fw: GeneralizedFramework) -> SensingGraph:
    """Directed graph of every agent pair linked by some measurement (for connectivity)."""
    pairs = np.concatenate([fw.graph.edges, sensing_of(fw).pairs()])
    return SensingGraph(fw.n, np.unique(pairs, axis=0) if len(pairs) else pairs)


def _pair_geometry(fw: GeneralizedFramework, edges: np.ndarray, what: str
                   ) -> tuple[np.ndarray, np.ndarray]:
    """World unit vectors ``g_ij`` (k, 3) and distances ``d_ij`` (k,) of ``edges``."""
    diff = fw.positions[edges[:, 1]] - fw.positions[edges[:, 0]]
    d = np.linalg.norm(diff, axis=1)
    scale = max(float(np.abs(fw.positions).max(initial=0.0)), 1.0)
    bad = np.flatnonzero(d <= 1e-12 * scale)
    if bad.size:
        i, j = (int(v) for v in edges[bad[0]])
        raise DegenerateGeometryError(
            f"agents {i} ({fw.names[i]}) and {j} ({fw.names[j]}) of the {what} measurement "
            f"({i}, {j}) are at the same position; {what}s need distinct positions")
    return diff / d[:, None], d


def _as_edges(fw: GeneralizedFramework, edges, width: int, what: str) -> np.ndarray:
    s = sensing_of(fw)
    if what == "heading_edges":
        return s.heading_edges if edges is None else MixedSensing(
            fw.n, np.zeros((0, 2)), np.zeros((0, 3)), edges).heading_edges
    if edges is None:
        return s.distance_edges if width == 2 else s.angle_edges
    if width == 2:
        return MixedSensing(fw.n, edges, np.zeros((0, 3))).distance_edges
    return MixedSensing(fw.n, np.zeros((0, 2)), edges).angle_edges


def distances(fw: GeneralizedFramework, edges=None) -> np.ndarray:
    """Distances ``d_ij`` [m] of the distance edges (default: the framework's), shape (k,)."""
    _require(fw, "distances")
    e = _as_edges(fw, edges, 2, "distance_edges")
    return _pair_geometry(fw, e, "distance")[1]


def _angle_parts(fw: GeneralizedFramework, tri: np.ndarray):
    g1, d1 = _pair_geometry(fw, tri[:, [0, 1]], "angle")
    g2, d2 = _pair_geometry(fw, tri[:, [0, 2]], "angle")
    c = np.einsum("ki,ki->k", g1, g2)
    s = np.linalg.norm(np.cross(g1, g2), axis=1)
    return g1, d1, g2, d2, c, s


def angles(fw: GeneralizedFramework, triples=None) -> np.ndarray:
    """Angles ``θ_ijk ∈ [0, π]`` [rad] at ``i`` between ``j`` and ``k``, shape (k,)."""
    _require(fw, "angles")
    tri = _as_edges(fw, triples, 3, "angle_edges")
    _, _, _, _, c, s = _angle_parts(fw, tri)
    return np.arctan2(s, c)


def _body_position_rows(fw: GeneralizedFramework, row_ids: np.ndarray, agents: np.ndarray,
                        grads: np.ndarray, n_rows: int) -> sp.csr_matrix:
    """Sparse ``(n_rows, c)`` matrix with, for every (row, agent, world gradient ``G``) triple,
    the block ``G^T R_a S_p,a`` on ``δ_p,a`` (``ṗ_a = R_a S_p,a δ_p,a``)."""
    R = fw.rotations
    cp = fw.c_p
    off_p, _ = command_offsets(fw)
    Sp = np.zeros((fw.n, 3, 3))
    cache: dict[int, np.ndarray] = {}
    for a, act in enumerate(fw.actuation):
        if id(act) not in cache:
            blk = np.zeros((3, 3))
            blk[:, :act.c_p] = act.S_p
            cache[id(act)] = blk
        Sp[a] = cache[id(act)]
    RS = np.einsum("aij,ajk->aik", R[agents], Sp[agents])
    vals = np.einsum("ki,kij->kj", grads, RS)  # (K, 3), column k valid for k < c_p
    cols = off_p[agents][:, None] + np.arange(3)[None, :]
    valid = np.arange(3)[None, :] < cp[agents][:, None]
    rows = np.broadcast_to(row_ids[:, None], vals.shape)
    M = sp.csr_matrix((vals[valid], (rows[valid], cols[valid])), shape=(n_rows, fw.c))
    M.sum_duplicates()
    return M


def distance_jacobian(fw: GeneralizedFramework, edges=None, dense: bool = False):
    """Jacobian ``∂d / ∂δ`` of the distances (:func:`distances`), shape (k, c) [m per command].

    ``ḋ_ij = g_ij^T (ṗ_j - ṗ_i)``; zero on every ``δ_o``.
    """
    _require(fw, "distance_jacobian")
    e = _as_edges(fw, edges, 2, "distance_edges")
    g, _ = _pair_geometry(fw, e, "distance")
    k = len(e)
    r = np.arange(k)
    J = _body_position_rows(fw, np.concatenate([r, r]), np.concatenate([e[:, 0], e[:, 1]]),
                            np.concatenate([-g, g]), k)
    return J.toarray() if dense else J


def angle_jacobian(fw: GeneralizedFramework, triples=None, dense: bool = False):
    """Jacobian ``∂θ / ∂δ`` of the angles (:func:`angles`), shape (k, c) [rad per command].

    With ``cos θ = g_ij · g_ik`` and ``ġ_ij = P(g_ij) (ṗ_j - ṗ_i) / d_ij``:
    ``θ̇ = -(g_ik^T P(g_ij) (ṗ_j - ṗ_i) / d_ij + g_ij^T P(g_ik) (ṗ_k - ṗ_i) / d_ik) / sin θ``.

    Raises
    ------
    DegenerateGeometryError
        When the three agents of an angle are collinear (``sin θ <=`` :data:`ANGLE_SIN_MIN`).
    """
    _require(fw, "angle_jacobian")
    tri = _as_edges(fw, triples, 3, "angle_edges")
    g1, d1, g2, d2, c, s = _angle_parts(fw, tri)
    bad = np.flatnonzero(s <= ANGLE_SIN_MIN)
    if bad.size:
        i, j, k = (int(v) for v in tri[bad[0]])
        raise DegenerateGeometryError(
            f"angle ({i}, {j}, {k}): agents {i}, {j}, {k} are collinear (angle 0 or pi), where "
            "the angle is not differentiable; measure it at a non-collinear configuration")
    # gradient of cos θ w.r.t. p_j and p_k (world), p_i gets minus their sum
    gj = (g2 - c[:, None] * g1) / d1[:, None]
    gk = (g1 - c[:, None] * g2) / d2[:, None]
    gj, gk = -gj / s[:, None], -gk / s[:, None]
    m = len(tri)
    r = np.arange(m)
    J = _body_position_rows(fw, np.concatenate([r, r, r]),
                            np.concatenate([tri[:, 0], tri[:, 1], tri[:, 2]]),
                            np.concatenate([-(gj + gk), gj, gk]), m)
    return J.toarray() if dense else J


def _heading_parts(fw: GeneralizedFramework, edges) -> tuple[np.ndarray, np.ndarray]:
    """Heading edges (k, 2) and ``Q = R_i^T R_j`` (k, 3, 3), after the orientation check."""
    e = _as_edges(fw, edges, 2, "heading_edges")
    c_o = fw.c_o
    bad = np.flatnonzero((c_o[e] == 0).any(axis=1)) if len(e) else np.zeros(0, dtype=int)
    if bad.size:
        i, j = (int(v) for v in e[bad[0]])
        k = i if c_o[i] == 0 else j
        raise InvalidInputError(
            f"heading measurement ({i}, {j}): agent {k} ({fw.names[k]}) has no orientation "
            "(no rotational dof); a relative heading needs agents with orientation")
    R = fw.rotations
    return e, np.einsum("kji,kjl->kil", R[e[:, 0]], R[e[:, 1]])


def headings(fw: GeneralizedFramework, edges=None) -> np.ndarray:
    """Relative headings ``ψ_ij = atan2(Q_10, Q_00)``, ``Q = R_i^T R_j``, in (-π, π] [rad]
    of the heading edges (default: the framework's), shape (k,)."""
    _require(fw, "headings")
    _, Q = _heading_parts(fw, edges)
    return np.arctan2(Q[:, 1, 0], Q[:, 0, 0])


def _skew(v: np.ndarray) -> np.ndarray:
    """``[v]_×`` of every row of ``v`` (k, 3) -> (k, 3, 3)."""
    z = np.zeros(len(v))
    return np.stack([np.stack([z, -v[:, 2], v[:, 1]], 1), np.stack([v[:, 2], z, -v[:, 0]], 1),
                     np.stack([-v[:, 1], v[:, 0], z], 1)], 1)


def heading_rate_gradients(Q: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Gradients ``a_i, a_j`` (k, 3) of ``ψ̇ = a_i · ω_i + a_j · ω_j`` (body rates).

    From ``Q̇ = -[ω_i]_× Q + Q [ω_j]_×`` and ``ψ̇ = (Q_00 Q̇_10 - Q_10 Q̇_00) / (Q_00² + Q_10²)``.

    Raises
    ------
    DegenerateGeometryError
        When ``sqrt(Q_00² + Q_10²) <=`` :data:`HEADING_NORM_MIN` (yaw undefined).
    """
    c, s = Q[:, 0, 0], Q[:, 1, 0]
    r2 = c * c + s * s
    bad = np.flatnonzero(np.sqrt(r2) <= HEADING_NORM_MIN)
    if bad.size:
        raise DegenerateGeometryError(
            f"heading measurement {int(bad[0])}: the relative attitude R_i^T R_j has a pitch "
            "of ±90°, where its yaw is undefined; measure it at another attitude")
    K = _skew(Q[:, :, 0])            # d Q̇[:, 0] / d ω_i = [Q e_1]_×
    a_i = (c[:, None] * K[:, 1] - s[:, None] * K[:, 0]) / r2[:, None]
    E = _skew(np.tile([1.0, 0.0, 0.0], (len(Q), 1)))
    QE = np.einsum("kij,kjl->kil", Q, E)  # d Q̇[:, 0] / d ω_j = -Q [e_1]_×
    a_j = (-c[:, None] * QE[:, 1] + s[:, None] * QE[:, 0]) / r2[:, None]
    return a_i, a_j


def heading_jacobian(fw: GeneralizedFramework, edges=None, dense: bool = False):
    """Jacobian ``∂ψ / ∂δ`` of the headings (:func:`headings`), shape (k, c) [rad per command].

    Zero on every ``δ_p``; on ``δ_o,a`` the row is ``a^T S_o,a`` with ``a`` from
    :func:`heading_rate_gradients`.

    Raises
    ------
    InvalidInputError
        When an agent of a heading edge has no rotational dof.
    DegenerateGeometryError
        When a relative attitude has a pitch of ±90°.
    """
    _require(fw, "heading_jacobian")
    e, Q = _heading_parts(fw, edges)
    k = len(e)
    a_i, a_j = heading_rate_gradients(Q) if k else (np.zeros((0, 3)), np.zeros((0, 3)))
    _, off_o = command_offsets(fw)
    So = np.zeros((fw.n, 3, 3))  # S_o padded to 3 columns
    for a, act in enumerate(fw.actuation):
        So[a, :, :act.c_o] = act.S_o
    agents = np.concatenate([e[:, 0], e[:, 1]])
    vals = np.einsum("ki,kij->kj", np.concatenate([a_i, a_j]), So[agents])
    cols = off_o[agents][:, None] + np.arange(3)[None, :]
    valid = np.arange(3)[None, :] < fw.c_o[agents][:, None]
    rows = np.broadcast_to(np.concatenate([np.arange(k), np.arange(k)])[:, None], vals.shape)
    J = sp.csr_matrix((vals[valid], (rows[valid], cols[valid])), shape=(k, fw.c))
    J.sum_duplicates()
    return J.toarray() if dense else J


def mixed_rigidity_matrix(fw: GeneralizedFramework, dense: bool = False
                          ) -> tuple[sp.csr_matrix | np.ndarray, dict[str, slice]]:
    """Generalized rigidity matrix of all measurements and the rows of each kind.

    Returns
    -------
    M : csr_matrix or ndarray, shape (3 m_b + m_d + m_a + m_h, c)
        Bearing rows (2.24), then distance rows ``∂ ln d / ∂δ``, then angle rows ``∂θ / ∂δ``,
        then heading rows ``∂ψ / ∂δ``.
    rows : dict
        ``{"bearing": slice, "distance": slice, "angle": slice}`` into the rows of ``M``, and
        ``"heading": slice`` when the framework has heading measurements (so a framework
        without them reports exactly the keys it did before headings existed).
    """
    _require(fw, "mixed_rigidity_matrix")
    s = sensing_of(fw)
    blocks = [rigidity_matrix(fw) if fw.graph.m else sp.csr_matrix((0, fw.c))]
    if s.m_distance:
        d = distances(fw)
        blocks.append(sp.diags(1.0 / d) @ distance_jacobian(fw))
    else:
        blocks.append(sp.csr_matrix((0, fw.c)))
    blocks.append(angle_jacobian(fw) if s.m_angle else sp.csr_matrix((0, fw.c)))
    kinds = list(MEASURE_KINDS[:3])
    if s.m_heading:
        blocks.append(heading_jacobian(fw))
        kinds.append("heading")
    sizes = [b.shape[0] for b in blocks]
    ends = np.cumsum(sizes)
    rows = {k: slice(int(e - z), int(e)) for k, z, e in zip(kinds, sizes, ends)}
    M = sp.vstack(blocks, format="csr")
    return (M.toarray() if dense else M), rows


def _ambient_mixed_basis(fw: GeneralizedFramework, kinds: Sequence[str]) -> np.ndarray:
    """Body velocities ``u`` (6n, t0) spanning the motions that keep every kind in ``kinds``
    on its complete graph (before the selection matrices are applied)."""
    from hmas.rigidity.analysis import ambient_trivial_basis

    T = ambient_trivial_basis(fw)  # translations x3, scaling, rotations x3 (frames too)
    keep = [0, 1, 2]
    if "distance" not in kinds:
        keep.append(3)
    if "bearing" in kinds:
        return T[:, keep + [4, 5, 6]]
    n = fw.n
    # no bearings: positions rotate without the frames, and every attitude is free (or, with
    # headings, the frames of the agents with orientation rotate together)
    Tpos = T[:, keep + [4, 5, 6]].copy()
    Tpos[3 * n:] = 0.0
    if tuple(kinds) == ("heading",):  # headings alone say nothing about positions
        Tpos = np.zeros((6 * n, 3 * n))
        Tpos[:3 * n] = np.eye(3 * n)
    if "heading" in kinds:
        att = T[:, [4, 5, 6]].copy()
        att[:3 * n] = 0.0
        still = np.repeat(fw.c_o == 0, 3)
        att[3 * n:][still] = 0.0
        return np.hstack([Tpos, att])
    free = np.zeros((6 * n, 3 * n))
    free[3 * n:] = np.eye(3 * n)
    return np.hstack([Tpos, free])


def mixed_trivial_motions(fw: GeneralizedFramework) -> np.ndarray:
    """Orthonormal basis (c, t) of the trivial motions shared by every measurement present.

    See the module docstring; valid for non-degenerate configurations (Def. 2.2).
    """
    from hmas.rigidity.analysis import admissible_motions

    _require(fw, "mixed_trivial_motions")
    kinds = measures_present(fw)
    if not kinds:
        raise InvalidConfigError("the framework has no measurements (no bearing, distance, "
                                 "angle or heading edges)")
    return admissible_motions(fw, _ambient_mixed_basis(fw, kinds))[0]
