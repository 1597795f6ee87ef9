"""Directed sensing graphs: edge ``(i, j)`` means agent ``i`` measures agent ``j``'s bearing."""

from __future__ import annotations

from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
from scipy.sparse.csgraph import connected_components

from hmas.errors import DisconnectedGraphError, InvalidInputError

__all__ = ["SensingGraph", "complete_graph"]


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
