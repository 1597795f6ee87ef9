"""Bearing function (2.8) and bearing rigidity matrix (2.24), vectorised over edges.

Conventions
-----------
* Bearings in local frames: ``b_ij = R_i^T (p_j - p_i) / d_ij``, stacked edge by edge as an
  ``(m, 3)`` array (flatten row-major to get ``b_G ∈ R^{3m}``).
* Command vector ``δ = [δ_p,1 .. δ_p,n, δ_o,1 .. δ_o,n]`` as in (2.10); its length is
  ``c = Σ c_p,i + Σ c_o,i``.
* Body velocities ``u = [v_1 .. v_n, ω_1 .. ω_n] = S δ`` as in (2.9).
* ``ḃ_G = B_G(x) δ``, with the rows of (2.24) as derived in
  docs/errata.md#bearing-rigidity-matrix-rows: for edge ``(i, j)`` the block on ``δ_p,i`` is
  ``-(1/d) P(b) S_p,i``, on ``δ_p,j`` it is ``(1/d) P(b) R_i^T R_j S_p,j``, on ``δ_o,i`` it
  is ``[b]_x S_o,i`` and zero on ``δ_o,j``.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp

from hmas.errors import DegenerateGeometryError, InvalidInputError
from hmas.geometry.so3 import skew
from hmas.rigidity.framework import GeneralizedFramework
from hmas.rigidity.graph import SensingGraph

__all__ = [
    "bearings",
    "edge_geometry",
    "selection_matrix",
    "velocity_rigidity_matrix",
    "rigidity_matrix",
    "command_offsets",
    "command_labels",
    "formation_shape",
]


def edge_geometry(
    edges: np.ndarray, positions: np.ndarray, rotations: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Local-frame bearings ``b_ij`` (m, 3) and distances ``d_ij`` (m,) of the given edges.

    Raises
    ------
    DegenerateGeometryError
        If the two endpoints of an edge coincide.
    """
    i, j = edges[:, 0], edges[:, 1]
    diff = positions[j] - positions[i]
    d = np.linalg.norm(diff, axis=1)
    if np.any(d <= 1e-12):
        k = int(np.flatnonzero(d <= 1e-12)[0])
        raise DegenerateGeometryError(
            f"agents {i[k]} and {j[k]} of edge ({i[k]}, {j[k]}) are at the same position; "
            "bearings need distinct positions"
        )
    b = np.einsum("kji,kj->ki", rotations[i], diff / d[:, None])
    return b, d


def _graph_for(fw: GeneralizedFramework, graph: SensingGraph | None) -> SensingGraph:
    """``graph`` (or the framework's own), checked to be a graph on the framework's agents."""
    if graph is None:
        return fw.graph
    if not isinstance(graph, SensingGraph):
        raise InvalidInputError(
            f"graph must be a SensingGraph (e.g. fw.graph.complete()), got {type(graph).__name__}")
    if graph.n != fw.n:
        raise InvalidInputError(
            f"the graph has {graph.n} agents but the framework has {fw.n}; give a graph on the "
            "same agents (e.g. fw.graph.complete())")
    return graph


def bearings(fw: GeneralizedFramework, graph: SensingGraph | None = None) -> np.ndarray:
    """Bearing function ``b_G(x)`` (2.8), shape (m, 3), in the sensing agents' body frames."""
    g = _graph_for(fw, graph)
    return edge_geometry(g.edges, fw.positions, fw.rotations)[0]


def formation_shape(fw: GeneralizedFramework) -> np.ndarray:
    """``b_K(x)``: bearings of the complete graph (Def. 2.6), shape (n (n-1), 3)."""
    return bearings(fw, fw.graph.complete())


def command_offsets(fw: GeneralizedFramework) -> tuple[np.ndarray, np.ndarray]:
    """Start index of ``δ_p,i`` and ``δ_o,i`` in ``δ`` for every agent, each shape (n,)."""
    cp, co = np.zeros(fw.n, dtype=np.int64), np.zeros(fw.n, dtype=np.int64)
    for a, idx in _actuation_groups(fw):  # per actuation object, not per agent
        cp[idx], co[idx] = a.c_p, a.c_o
    off_p = np.concatenate([[0], np.cumsum(cp)[:-1]])
    off_o = cp.sum() + np.concatenate([[0], np.cumsum(co)[:-1]])
    return off_p.astype(np.int64), off_o.astype(np.int64)


_AXES = ("x", "y", "z")


def _column_label(col: np.ndarray, symbol: str) -> str:
    """``v_x`` for a (signed) coordinate axis, ``v·(0.71,0.71,0)`` for another direction."""
    nz = np.flatnonzero(np.abs(col) > 1e-12)
    if nz.size == 1:
        a = int(nz[0])
        sign = "" if col[a] > 0 else "-"
        mag = "" if abs(abs(col[a]) - 1.0) <= 1e-12 else f"{abs(col[a]):.3g}*"
        return f"{sign}{mag}{symbol}_{_AXES[a]}"
    return f"{symbol}·(" + ",".join(f"{x:.2g}" for x in col) + ")"


def command_labels(fw: GeneralizedFramework) -> tuple[str, ...]:
    """Human-readable name of every entry of the command vector ``δ`` (length ``c``).

    Entry ``k`` of ``δ_p,i`` is the body linear velocity along column ``k`` of ``S_p,i`` and is
    labelled ``<agent>.v_x`` / ``v_y`` / ``v_z`` when that column is a coordinate axis of the
    body frame (``<agent>.w_z`` etc. for ``δ_o,i``), or ``<agent>.v·(a,b,c)`` for another
    direction. The order is that of (2.10): all ``δ_p,i`` first, then all ``δ_o,i``.

    Returns
    -------
    tuple of str, length ``fw.c``
    """
    labels = [""] * fw.c
    off_p, off_o = command_offsets(fw)
    cache: dict[int, tuple[list[str], list[str]]] = {}
    for i, (name, a) in enumerate(zip(fw.names, fw.actuation)):
        if id(a) not in cache:
            cache[id(a)] = ([_column_label(a.S_p[:, k], "v") for k in range(a.c_p)],
                            [_column_label(a.S_o[:, k], "w") for k in range(a.c_o)])
        lp, lo = cache[id(a)]
        for off, local in ((off_p[i], lp), (off_o[i], lo)):
            for k, lab in enumerate(local):
                labels[off + k] = f"{name}.{lab}"
    return tuple(labels)


_GROUPS_CACHE: list = [None]  # [(the actuation tuple last grouped, its groups)]


def _actuation_groups(fw: GeneralizedFramework) -> list[tuple[object, np.ndarray]]:
    """``[(actuation, agent indices)]``: agents sharing one :class:`Actuation` object.

    The last framework's grouping is kept (keyed by its actuation tuple, which a frozen
    framework never changes), since one analysis asks for it several times.
    """
    act = fw.actuation
    last = _GROUPS_CACHE[0]  # one (key, value) pair: a thread never sees a half-written one
    if last is not None and last[0] is act:
        return last[1]
    ids = np.fromiter((id(a) for a in act), dtype=np.int64, count=len(act))
    uniq, first, inv = np.unique(ids, return_index=True, return_inverse=True)
    order = np.argsort(inv, kind="stable")
    bounds = np.concatenate([[0], np.cumsum(np.bincount(inv, minlength=uniq.size))])
    groups = [(act[int(first[g])], order[bounds[g]:bounds[g + 1]].astype(np.int64))
              for g in np.argsort(first)]
    _GROUPS_CACHE[0] = (act, groups)
    return groups


def selection_matrix(fw: GeneralizedFramework) -> sp.csr_matrix:
    """Block-diagonal ``S = diag(S_p, S_o)`` of (2.10), shape (6n, c), sparse.

    Built per group of agents sharing an actuation (one ``nonzero`` per group, broadcast over
    its agents), so its cost is ``O(n)`` array work, not ``n`` Python iterations.
    """
    n = fw.n
    rows, cols, vals = [], [], []
    off_p, off_o = command_offsets(fw)
    for a, idx in _actuation_groups(fw):
        for blk, r0, c0 in ((a.S_p, 3 * idx, off_p[idx]), (a.S_o, 3 * n + 3 * idx, off_o[idx])):
            if blk.shape[1] == 0:
                continue
            rr, cc = np.nonzero(blk)
            rows.append((r0[:, None] + rr[None, :]).ravel())
            cols.append((c0[:, None] + cc[None, :]).ravel())
            vals.append(np.broadcast_to(blk[rr, cc], (idx.size, rr.size)).ravel())
    if rows:
        r, c, v = np.concatenate(rows), np.concatenate(cols), np.concatenate(vals)
    else:
        r = c = np.zeros(0, dtype=np.int64)
        v = np.zeros(0)
    return sp.csr_matrix((v, (r, c)), shape=(6 * n, fw.c))


def velocity_rigidity_matrix(
    fw: GeneralizedFramework, graph: SensingGraph | None = None
) -> sp.csr_matrix:
    """``B_u`` with ``ḃ_G = B_u u`` for body velocities ``u`` (before selection), (3m, 6n)."""
    g = _graph_for(fw, graph)
    n, m = fw.n, g.m
    R = fw.rotations
    b, d = edge_geometry(g.edges, fw.positions, R)
    i, j = g.edges[:, 0], g.edges[:, 1]
    P = np.eye(3) - b[:, :, None] * b[:, None, :]
    Pd = P / d[:, None, None]
    blk_pi = -Pd
    blk_pj = Pd @ np.einsum("kji,kjl->kil", R[i], R[j])
    blk_oi = skew(b)
    rr = (3 * np.arange(m))[:, None, None] + np.arange(3)[None, :, None]
    rr = np.broadcast_to(rr, (m, 3, 3))
    cc = np.arange(3)[None, None, :]
    rows = np.concatenate([rr.ravel()] * 3)
    cols = np.concatenate([
        np.broadcast_to(3 * i[:, None, None] + cc, (m, 3, 3)).ravel(),
        np.broadcast_to(3 * j[:, None, None] + cc, (m, 3, 3)).ravel(),
        np.broadcast_to(3 * n + 3 * i[:, None, None] + cc, (m, 3, 3)).ravel(),
    ])
    vals = np.concatenate([blk_pi.ravel(), blk_pj.ravel(), blk_oi.ravel()])
    return sp.csr_matrix((vals, (rows, cols)), shape=(3 * m, 6 * n))


def rigidity_matrix(
    fw: GeneralizedFramework, graph: SensingGraph | None = None, dense: bool = False
):
    """Bearing rigidity matrix ``B_G(x)`` (2.24): ``ḃ_G = B_G δ``, shape (3m, c).

    Parameters
    ----------
    fw : GeneralizedFramework
    graph : SensingGraph, optional
        Use another graph on the same agents (e.g. ``fw.graph.complete()`` for ``B_K``).
    dense : bool
        Return a dense ndarray instead of a ``scipy.sparse.csr_matrix``.

    Raises
    ------
    InvalidInputError
        If ``fw`` is not a framework or ``graph`` is not a graph on its ``n`` agents.
    """
    if not isinstance(fw, GeneralizedFramework):
        raise InvalidInputError(
            f"rigidity_matrix needs a GeneralizedFramework, got {type(fw).__name__}")
    B = (velocity_rigidity_matrix(fw, graph) @ selection_matrix(fw)).tocsr()
    B.eliminate_zeros()
    return B.toarray() if dense else B
