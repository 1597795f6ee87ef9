"""Directed sensing graphs: edge ``(i, j)`` means agent ``i`` measures agent ``j``'s bearing."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from hmas.errors import DisconnectedGraphError, InvalidInputError

__all__ = ["MEASURE_KINDS", "MixedSensing", "SensingGraph", "complete_graph"]


def _edge_array(edges) -> np.ndarray:
    """Edges as an ``(m, 2)`` int64 array; non-integer indices (0.7, "a", NaN) are refused,
    never truncated."""
    try:
        raw = np.asarray(edges)
    except (TypeError, ValueError) as err:
        raise InvalidInputError(f"edges must be an (m, 2) array of agent indices: {err}") from err
    if raw.size == 0:
        return np.zeros((0, 2), dtype=np.int64)
    if raw.dtype == bool or raw.dtype.kind not in "iuf":
        raise InvalidInputError(
            f"edge endpoints must be integer agent indices, got an array of {raw.dtype}")
    if raw.ndim != 2 or raw.shape[1] != 2:
        raise InvalidInputError(f"edges must be shaped (m, 2) (pairs i -> j), got {raw.shape}")
    if raw.dtype.kind == "f":
        bad = ~np.isfinite(raw) | (raw != np.round(raw))
        if bad.any():
            k = int(np.flatnonzero(bad.any(axis=1))[0])
            raise InvalidInputError(
                f"edge {k} = {raw[k].tolist()} has a non-integer endpoint; edge endpoints must "
                "be integer agent indices (0.7 is not truncated to 0)")
    return raw.astype(np.int64).copy()


@dataclass(frozen=True)
class SensingGraph:
    """A directed graph on agents ``0 .. n-1``.

    Parameters
    ----------
    n : int
        Number of agents (vertices).
    edges : ndarray of int, shape (m, 2)
        Row ``(i, j)``: agent ``i`` senses agent ``j``. No self loops, no duplicates.
    """

    n: int
    edges: np.ndarray

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)):
            raise InvalidInputError(f"the number of agents n must be an integer, got {self.n!r}")
        e = _edge_array(self.edges)
        if self.n < 1:
            raise InvalidInputError(f"a graph needs at least one vertex, got n={self.n}")
        if e.size and (e.min() < 0 or e.max() >= self.n):
            raise InvalidInputError(
                f"edge endpoints must be agent indices in 0..{self.n - 1}; got an edge with "
                f"endpoint {int(e.min()) if e.min() < 0 else int(e.max())}"
            )
        if np.any(e[:, 0] == e[:, 1]):
            k = int(np.flatnonzero(e[:, 0] == e[:, 1])[0])
            raise InvalidInputError(
                f"self loop ({e[k, 0]}, {e[k, 1]}): an agent cannot sense itself"
            )
        if len(np.unique(e, axis=0)) != len(e):
            raise InvalidInputError("duplicate edges in the sensing graph; list each (i, j) once")
        e.setflags(write=False)
        object.__setattr__(self, "edges", e)

    @classmethod
    def from_edges(cls, n: int, edges: Iterable[Iterable[int]]) -> SensingGraph:
        """Build from any iterable of pairs."""
        if isinstance(n, bool) or not isinstance(n, (int, np.integer)):
            raise InvalidInputError(f"the number of agents n must be an integer, got {n!r}")
        try:
            pairs = [tuple(p) for p in edges]
        except TypeError as err:
            raise InvalidInputError(f"edges must be pairs (i, j) of agent indices: {err}") from err
        return cls(int(n), _edge_array(pairs))

    @classmethod
    def undirected(cls, n: int, pairs: Iterable[Iterable[int]]) -> SensingGraph:
        """Both directions of every pair ``{i, j}`` (bidirectional sensing)."""
        out = []
        for i, j in pairs:
            out += [(i, j), (j, i)]
        return cls.from_edges(n, out)

    @property
    def m(self) -> int:
        """Number of directed edges."""
        return int(self.edges.shape[0])

    def complete(self) -> SensingGraph:
        """The complete directed graph ``K`` on the same vertices."""
        return complete_graph(self.n)

    def adjacency(self) -> sp.csr_matrix:
        """Sparse adjacency matrix, ``A[i, j] = 1`` for edge ``(i, j)``."""
        data = np.ones(self.m)
        return sp.csr_matrix((data, (self.edges[:, 0], self.edges[:, 1])), shape=(self.n, self.n))

    def is_connected(self) -> bool:
        """Weak connectivity (directions ignored), as Def. 2.1 requires."""
        if self.n == 1:
            return True
        ncomp, _ = connected_components(self.adjacency(), directed=True, connection="weak")
        return ncomp == 1

    def require_connected(self) -> None:
        """Raise :class:`DisconnectedGraphError` naming the components if not connected."""
        ncomp, labels = connected_components(self.adjacency(), directed=True, connection="weak")
        if ncomp > 1:
            groups = [np.flatnonzero(labels == c).tolist() for c in range(min(ncomp, 3))]
            raise DisconnectedGraphError(
                f"the sensing graph has {ncomp} weakly connected components (first: {groups}); "
                "a framework needs a connected graph (Def. 2.1)"
            )

    def out_neighbors(self, i: int) -> np.ndarray:
        """Agents sensed by ``i`` (``N_i``)."""
        return self.edges[self.edges[:, 0] == i, 1]

    def in_neighbors(self, i: int) -> np.ndarray:
        """Agents that sense ``i`` (``j : i ∈ N_j``)."""
        return self.edges[self.edges[:, 1] == i, 0]

    def subgraph(self, nodes: Iterable[int]) -> tuple[SensingGraph, np.ndarray]:
        """Induced subgraph on ``nodes`` (relabelled ``0..k-1``) and the kept edge indices."""
        nodes = np.asarray(list(nodes), dtype=np.int64)
        relabel = -np.ones(self.n, dtype=np.int64)
        relabel[nodes] = np.arange(len(nodes))
        keep = np.flatnonzero((relabel[self.edges[:, 0]] >= 0) & (relabel[self.edges[:, 1]] >= 0))
        return SensingGraph(len(nodes), relabel[self.edges[keep]]), keep


def complete_graph(n: int) -> SensingGraph:
    """All ``n (n - 1)`` directed edges, ordered lexicographically."""
    i, j = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    mask = i != j
    return SensingGraph(n, np.column_stack([i[mask], j[mask]]))


MEASURE_KINDS = ("bearing", "distance", "angle", "heading")
"""Measurement kinds a framework edge may carry (see :class:`MixedSensing`)."""


def _index_array(rows, width: int, n: int, what: str) -> np.ndarray:
    """``rows`` as an ``(k, width)`` int64 array of agent indices in ``0..n-1``, all distinct
    within a row and no row twice."""
    try:
        raw = np.asarray(rows)
    except (TypeError, ValueError) as err:
        raise InvalidInputError(f"{what} must be a ({'k'}, {width}) array of agent indices: "
                                f"{err}") from err
    if raw.size == 0:
        return np.zeros((0, width), dtype=np.int64)
    if raw.ndim != 2 or raw.shape[1] != width:
        raise InvalidInputError(
            f"{what} must be shaped (k, {width}) "
            f"({'[i, j] pairs' if width == 2 else '[i, j, k] triples: the angle at i'}), "
            f"got {raw.shape}")
    if raw.dtype == bool or raw.dtype.kind not in "iuf" or (
            raw.dtype.kind == "f" and np.any(~np.isfinite(raw) | (raw != np.round(raw)))):
        raise InvalidInputError(f"{what}: endpoints must be integer agent indices")
    e = raw.astype(np.int64)
    if e.min() < 0 or e.max() >= n:
        bad = int(np.flatnonzero((e < 0).any(axis=1) | (e >= n).any(axis=1))[0])
        raise InvalidInputError(
            f"{what}[{bad}] = {e[bad].tolist()} names an agent outside 0..{n - 1}; every "
            "endpoint must be an existing agent")
    for a in range(width):
        for b in range(a + 1, width):
            same = np.flatnonzero(e[:, a] == e[:, b])
            if same.size:
                raise InvalidInputError(
                    f"{what}[{int(same[0])}] = {e[same[0]].tolist()} repeats an agent; the "
                    "agents of a measurement must be distinct")
    if len(np.unique(e, axis=0)) != len(e):
        raise InvalidInputError(f"duplicate rows in {what}; list each measurement once")
    e.setflags(write=False)
    return e


@dataclass(frozen=True)
class MixedSensing:
    """Distance and angle measurements of a framework, beside its bearing graph.

    Parameters
    ----------
    n : int
        Number of agents.
    distance_edges : ndarray of int, shape (k_d, 2)
        Row ``(i, j)``: agent ``i`` measures the distance ``d_ij = ||p_j - p_i||`` [m].
    angle_edges : ndarray of int, shape (k_a, 3)
        Row ``(i, j, k)``: agent ``i`` measures the angle ``θ_ijk ∈ [0, π]`` [rad] between
        the directions to ``j`` and to ``k``.
    heading_edges : ndarray of int, shape (k_h, 2), optional
        Row ``(i, j)``: agent ``i`` measures the relative heading ``ψ_ij`` [rad] of ``j``,
        the yaw of ``R_i^T R_j`` (:func:`hmas.rigidity.mixed.headings`); both agents need an
        orientation (``c_o >= 1``). Default: none.
    """

    n: int
    distance_edges: np.ndarray
    angle_edges: np.ndarray
    heading_edges: np.ndarray | None = field(default=None)

    def __post_init__(self) -> None:
        if isinstance(self.n, bool) or not isinstance(self.n, (int, np.integer)) or self.n < 1:
            raise InvalidInputError(f"the number of agents n must be a positive integer, got "
                                    f"{self.n!r}")
        object.__setattr__(self, "distance_edges",
                           _index_array(self.distance_edges, 2, int(self.n), "distance_edges"))
        object.__setattr__(self, "angle_edges",
                           _index_array(self.angle_edges, 3, int(self.n), "angle_edges"))
        h = np.zeros((0, 2), dtype=np.int64) if self.heading_edges is None else (
            self.heading_edges)
        object.__setattr__(self, "heading_edges",
                           _index_array(h, 2, int(self.n), "heading_edges"))

    @property
    def m_distance(self) -> int:
        """Number of distance measurements."""
        return int(self.distance_edges.shape[0])

    @property
    def m_angle(self) -> int:
        """Number of angle measurements."""
        return int(self.angle_edges.shape[0])

    @property
    def m_heading(self) -> int:
        """Number of relative-heading measurements."""
        return int(self.heading_edges.shape[0])

    @property
    def empty(self) -> bool:
        """True when there are no distance, angle or heading measurements."""
        return self.m_distance == 0 and self.m_angle == 0 and self.m_heading == 0

    def pairs(self) -> np.ndarray:
        """Agent pairs linked by a distance, an angle or a heading measurement, shape (k, 2)."""
        a = self.angle_edges
        return np.concatenate([self.distance_edges, a[:, [0, 1]], a[:, [0, 2]],
                               self.heading_edges]).reshape(-1, 2)
