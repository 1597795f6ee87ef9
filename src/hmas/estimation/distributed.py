"""Distributed bearing-only localization on a communication graph (beyond thesis §3.3).

The thesis' Algorithm 1 is centralized: one node holds every bearing. Here each seeker ``i``
holds only its own position ``p_i`` and, when it sees the target, its own bearing ``b̃_i``, and
talks only to its neighbours on a :class:`CommGraph`. Every quantity Algorithm 1 needs is a
*sum over seekers* of local terms, so each one is obtained by **average consensus** (Metropolis
weights, :func:`metropolis_weights`) and scaled by the component size:

* line initialisation (3.16)-(3.17): ``A = Σ P(b̃_i)``, ``y = Σ P(b̃_i) p_i``;
* each IWLS iteration (3.11): ``H = Σ P_i W_i P_i / d_i²`` and ``g = Σ P_i W_i Δb_i / d_i``,
  every seeker evaluating its own term at *its own* current estimate ``p̂_i``; then each seeker
  updates ``p̂_i <- p̂_i + H̄_i^-1 ḡ_i`` from its consensus values (the ``1/n`` cancels);
* the covariance (3.19): ``Σ_i = (n_c H̄_i)^-1`` from one more consensus on the information
  terms at the final estimates.

A consensus is ``r`` rounds ``X <- W X``; one round sends one message (9 floats: the 6 entries
of a symmetric 3x3 and a 3-vector) along every edge in each direction, ``2 |E|`` messages. The
stopping rule of Algorithm 1 (``max_i |Δp̂_i| <= eps``) is a max-consensus over ``diam(G)``
rounds of one float, counted as well.

Tolerance versus rounds. With ``ρ`` the second largest ``|λ|`` of the weight matrix (per
connected component), ``r`` rounds leave ``|x_i(r) - x̄| <= ρ^r |x(0) - x̄|``; ``rounds=None``
picks ``r = ceil(log(consensus_tol) / log ρ)`` (:meth:`CommGraph.rounds_for`). On a complete
graph Metropolis weights are ``1/n`` everywhere, ``ρ = 0`` and one round gives the exact average:
the distributed estimate equals the centralized :func:`hmas.estimation.localization.localize`
to rounding. On a sparse graph with a fixed ``r``, the difference to the centralized estimate
shrinks like ``ρ^r`` (the experiment ``localization_distributed`` plots it against the
algebraic connectivity).

Assumptions stated: every seeker knows ``n_c``, the size of its connected component (needed only
to turn averages into sums for the covariance) and the graph's diameter (for the stop flag).

Bad input
---------
A seeker that does not see the target (``visible[i] = False``), or whose bearing is NaN/inf or
zero-length, contributes nothing but still relays messages (``excluded`` says why). A
component with fewer than 2 usable bearings, or whose bearings are all parallel, gets no
estimate (NaN, :attr:`DistributedLocalizationResult.node_status`); a disconnected graph gives
one estimate per component and ``status = "disconnected"``.
:meth:`DistributedLocalizationResult.raise_for_status` turns these into typed errors.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from scipy import sparse
from scipy.sparse import csgraph

from hmas.errors import (
    DegenerateGeometryError,
    DisconnectedGraphError,
    InvalidConfigError,
    InvalidInputError,
    MeasurementError,
)
from hmas.estimation.localization import noise_covariances

__all__ = [
    "GRAPH_KINDS",
    "NODE_STATUS",
    "CommGraph",
    "complete_graph",
    "path_graph",
    "ring_graph",
    "random_geometric_graph",
    "knn_graph",
    "make_graph",
    "algebraic_connectivity",
    "metropolis_weights",
    "consensus",
    "local_information",
    "DistributedLocalizationResult",
    "distributed_localize",
]

GRAPH_KINDS = ("complete", "path", "ring", "random_geometric", "knn")
"""Communication graph kinds of :func:`make_graph`."""

NODE_STATUS: dict[int, str] = {
    0: "converged",
    1: "iteration cap reached before max |Δp| <= eps (estimate kept)",
    2: "fewer than 2 seekers of this node's connected component see the target",
    3: "the consensus information (A or H) of this node is singular: the bearings that reach "
       "it are all parallel",
    4: "the estimate lies behind this seeker (its bearing points away from it)",
}
"""Per-node status codes of :class:`DistributedLocalizationResult` (0, 1, 4 keep an estimate)."""

_IU = np.triu_indices(3)  # the 6 entries of a symmetric 3x3 sent in a message
_SINGULAR_TOL = 1e-13
_FLOATS = 9  # floats per message: 6 (symmetric 3x3) + 3


def _adjacency(adj, n_expected: int | None = None) -> np.ndarray:
    A = np.asarray(adj)
    if A.ndim != 2 or A.shape[0] != A.shape[1]:
        raise InvalidInputError(f"adjacency must be a square (n, n) matrix, got {A.shape}")
    if n_expected is not None and A.shape[0] != n_expected:
        raise InvalidInputError(f"the graph has {A.shape[0]} nodes but there are {n_expected} "
                                "seekers; accepted: one node per seeker")
    if A.dtype != bool:
        if not np.all(np.isfinite(A.astype(float))):
            raise InvalidInputError("adjacency contains NaN or inf; accepted: 0/1 or bool")
        A = A.astype(float) != 0
    if not np.array_equal(A, A.T):
        raise InvalidInputError("adjacency must be symmetric (undirected communication)")
    A = A.copy()
    np.fill_diagonal(A, False)
    return A


@dataclass(frozen=True)
class CommGraph:
    """An undirected communication graph on ``n`` seekers.

    Attributes
    ----------
    adjacency : ndarray (n, n) bool
        Symmetric, no self loops.
    kind : str
        How it was built (one of :data:`GRAPH_KINDS` or ``"custom"``).
    """

    adjacency: np.ndarray
    kind: str = "custom"
    _cache: dict = field(default_factory=dict, compare=False, repr=False)

    def __post_init__(self) -> None:
        A = _adjacency(self.adjacency)
        A.setflags(write=False)
        object.__setattr__(self, "adjacency", A)

    @property
    def n(self) -> int:
        """Number of nodes."""
        return int(self.adjacency.shape[0])

    @property
    def n_edges(self) -> int:
        """Undirected edges ``|E|``."""
        return int(self.adjacency.sum() // 2)

    @property
    def degrees(self) -> np.ndarray:
        """Node degrees (n,)."""
        return self.adjacency.sum(axis=1)

    @property
    def components(self) -> np.ndarray:
        """Connected-component label of each node (n,) int."""
        if "comp" not in self._cache:
            _, lab = csgraph.connected_components(sparse.csr_matrix(self.adjacency),
                                                  directed=False)
            self._cache["comp"] = lab
        return self._cache["comp"]

    @property
    def n_components(self) -> int:
        return int(self.components.max()) + 1 if self.n else 0

    @property
    def connected(self) -> bool:
        return self.n_components == 1

    @property
    def component_sizes(self) -> np.ndarray:
        """Size of the component of each node (n,)."""
        return np.bincount(self.components)[self.components]

    @property
    def diameter(self) -> int:
        """Largest hop distance within a component (0 for isolated nodes)."""
        if "diam" not in self._cache:
            D = csgraph.shortest_path(sparse.csr_matrix(self.adjacency), unweighted=True,
                                      directed=False)
            self._cache["diam"] = int(np.max(D[np.isfinite(D)])) if self.n else 0
        return self._cache["diam"]

    @property
    def algebraic_connectivity(self) -> float:
        """``λ_2`` of the Laplacian ``L = D - A`` (0 when disconnected)."""
        if "lam2" not in self._cache:
            self._cache["lam2"] = algebraic_connectivity(self.adjacency)
        return self._cache["lam2"]

    @property
    def weights(self) -> sparse.csr_matrix:
        """Metropolis weight matrix (sparse, doubly stochastic), see :func:`metropolis_weights`."""
        if "W" not in self._cache:
            self._cache["W"] = metropolis_weights(self.adjacency)
        return self._cache["W"]

    @property
    def mixing_rate(self) -> float:
        """``ρ``: largest ``|λ|`` of the weight matrix once the eigenvalue 1 of each component
        is removed (0 for a complete graph; the consensus error shrinks like ``ρ^r``)."""
        if "rho" not in self._cache:
            w = np.sort(np.abs(np.linalg.eigvalsh(self.weights.toarray())))[::-1]
            rest = w[self.n_components:]
            self._cache["rho"] = float(rest[0]) if rest.size else 0.0
        return self._cache["rho"]

    def rounds_for(self, tol: float) -> int:
        """Rounds ``r >= 1`` with ``ρ^r <= tol`` (relative consensus error bound)."""
        if not (np.isfinite(tol) and 0 < tol < 1):
            raise InvalidInputError(f"consensus tolerance must be in (0, 1), got {tol!r}")
        rho = self.mixing_rate
        if rho <= 1e-12:
            return 1
        return max(1, int(np.ceil(np.log(tol) / np.log(rho))))

    def messages_per_round(self) -> int:
        """Messages of one consensus round: one per edge and direction, ``2 |E|``."""
        return 2 * self.n_edges


def algebraic_connectivity(adj) -> float:
    """Second smallest eigenvalue ``λ_2`` of the graph Laplacian (> 0 iff connected).

    Parameters
    ----------
    adj : array_like (n, n)
        Symmetric adjacency (bool or 0/1).
    """
    A = _adjacency(adj).astype(float)
    if A.shape[0] < 2:
        return 0.0
    L = np.diag(A.sum(axis=1)) - A
    lam = np.linalg.eigvalsh(L)
    return float(max(lam[1], 0.0))


def metropolis_weights(adj) -> sparse.csr_matrix:
    """Metropolis-Hastings weights: ``w_ij = 1 / (1 + max(deg_i, deg_j))`` on edges,
    ``w_ii = 1 - Σ_j w_ij``; symmetric and doubly stochastic, so ``X <- W X`` converges to the
    average on each connected component. Complete graph: every weight ``1/n``."""
    A = _adjacency(adj)
    deg = A.sum(axis=1)
    i, j = np.nonzero(A)
    w = 1.0 / (1.0 + np.maximum(deg[i], deg[j]))
    n = A.shape[0]
    W = sparse.csr_matrix((w, (i, j)), shape=(n, n))
    diag = 1.0 - np.asarray(W.sum(axis=1)).ravel()
    return (W + sparse.diags(diag)).tocsr()


def consensus(W, X: np.ndarray, rounds: int) -> np.ndarray:
    """``rounds`` rounds of average consensus ``X <- W X`` on node values ``X`` (n, m)."""
    if isinstance(rounds, bool) or not isinstance(rounds, (int, np.integer)) or rounds < 0:
        raise InvalidInputError(f"rounds must be an integer >= 0, got {rounds!r}")
    for _ in range(int(rounds)):
        X = W @ X
    return X


def complete_graph(n: int) -> CommGraph:
    """Every seeker talks to every other (the thesis' assumption)."""
    n = _count(n)
    A = ~np.eye(n, dtype=bool)
    return CommGraph(A, "complete")


def path_graph(n: int) -> CommGraph:
    """Seekers ``0 - 1 - ... - n-1`` in a line."""
    n = _count(n)
    A = np.zeros((n, n), dtype=bool)
    idx = np.arange(n - 1)
    A[idx, idx + 1] = A[idx + 1, idx] = True
    return CommGraph(A, "path")


def ring_graph(n: int, hops: int = 1) -> CommGraph:
    """Each seeker talks to the ``hops`` next ones on each side of a cycle (by index)."""
    n = _count(n)
    if isinstance(hops, bool) or not isinstance(hops, (int, np.integer)) or hops < 1:
        raise InvalidInputError(f"hops must be an integer >= 1, got {hops!r}")
    A = np.zeros((n, n), dtype=bool)
    idx = np.arange(n)
    for h in range(1, int(hops) + 1):
        A[idx, (idx + h) % n] = A[(idx + h) % n, idx] = True
    np.fill_diagonal(A, False)
    return CommGraph(A, "ring")


def _positions(positions) -> np.ndarray:
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] != 3 or not np.all(np.isfinite(p)):
        raise InvalidInputError(f"positions must be finite and shaped (n, 3) [m], got {p.shape}")
    return p


def random_geometric_graph(positions, radius: float) -> CommGraph:
    """Seekers closer than ``radius`` [m] talk (a radio range)."""
    p = _positions(positions)
    if not (np.isfinite(radius) and radius > 0):
        raise InvalidInputError(f"radius must be finite and > 0 [m], got {radius!r}")
    D = np.linalg.norm(p[:, None] - p[None], axis=2)
    return CommGraph(D <= radius, "random_geometric")


def knn_graph(positions, k: int) -> CommGraph:
    """Each seeker talks to its ``k`` nearest seekers (symmetrised: an edge if either picks
    the other)."""
    p = _positions(positions)
    n = p.shape[0]
    if isinstance(k, bool) or not isinstance(k, (int, np.integer)) or not 1 <= k < n:
        raise InvalidInputError(f"k must be an integer in 1..n-1 = 1..{n - 1}, got {k!r}")
    D = np.linalg.norm(p[:, None] - p[None], axis=2)
    np.fill_diagonal(D, np.inf)
    nn = np.argsort(D, axis=1, kind="stable")[:, :k]
    A = np.zeros((n, n), dtype=bool)
    A[np.repeat(np.arange(n), k), nn.ravel()] = True
    return CommGraph(A | A.T, "knn")


def make_graph(kind: str, positions, *, radius: float | None = None, k: int | None = None,
               hops: int = 1) -> CommGraph:
    """A graph of :data:`GRAPH_KINDS` on the seekers at ``positions`` (n, 3) [m].

    ``random_geometric`` needs ``radius`` [m], ``knn`` needs ``k``; ``ring`` uses ``hops``.
    """
    p = _positions(positions)
    n = p.shape[0]
    if kind == "complete":
        return complete_graph(n)
    if kind == "path":
        return path_graph(n)
    if kind == "ring":
        return ring_graph(n, hops)
    if kind == "random_geometric":
        if radius is None:
            raise InvalidConfigError("graph 'random_geometric' needs radius [m]")
        return random_geometric_graph(p, radius)
    if kind == "knn":
        if k is None:
            raise InvalidConfigError("graph 'knn' needs k (neighbours per seeker)")
        return knn_graph(p, k)
    raise InvalidConfigError(f"unknown graph kind {kind!r}; accepted: {', '.join(GRAPH_KINDS)}")


def _count(n) -> int:
    if isinstance(n, bool) or not isinstance(n, (int, np.integer)) or n < 1:
        raise InvalidInputError(f"number of nodes must be an integer >= 1, got {n!r}")
    return int(n)


# ---------------------------------------------------------------------------------------------
# the estimator
# ---------------------------------------------------------------------------------------------


def _pack(H: np.ndarray, g: np.ndarray) -> np.ndarray:
    return np.concatenate([H[:, _IU[0], _IU[1]], g], axis=1)


def _unpack(X: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n = X.shape[0]
    H = np.zeros((n, 3, 3))
    H[:, _IU[0], _IU[1]] = X[:, :6]
    H[:, _IU[1], _IU[0]] = X[:, :6]
    return H, X[:, 6:9]


def local_information(estimates, seekers, bearings, weights, used) -> tuple[np.ndarray,
                                                                           np.ndarray]:
    """Each seeker's term of (3.11) at its own estimate: ``H_i = P_i W_i P_i / d_i²`` (n, 3, 3)
    [1/m²] and ``g_i = P_i W_i (b̃_i - f_i) / d_i`` (n, 3) [1/m]; zero for unused seekers.

    Parameters
    ----------
    estimates : (n, 3) [m]      each seeker's current target estimate
    seekers : (n, 3) [m]
    bearings : (n, 3)           measured unit bearings (any value where not used)
    weights : (n, 3, 3) [1/rad²] ``W_i = Σ_v̄_i^-1``
    used : (n,) bool
    """
    r = estimates - seekers
    d = np.linalg.norm(r, axis=1)
    ok = used & (d > 0) & np.isfinite(d)
    ds = np.where(ok, d, 1.0)
    f = r / ds[:, None]
    P = np.eye(3) - f[:, :, None] * f[:, None, :]
    PW = P @ weights
    H = PW @ P / (ds**2)[:, None, None]
    db = np.where(ok[:, None], bearings - f, 0.0)
    g = np.einsum("nij,nj->ni", PW, db) / ds[:, None]
    H[~ok] = 0.0
    g[~ok] = 0.0
    return H, g


@dataclass(frozen=True)
class DistributedLocalizationResult:
    """Outcome of :func:`distributed_localize` (one estimate per seeker).

    Attributes
    ----------
    estimates : ndarray (n, 3) [m]
        Each seeker's estimate of the target (NaN where ``node_status`` is 2 or 3).
    covariances : ndarray (n, 3, 3) [m²]
        Each seeker's (3.19), ``(n_c H̄_i)^-1`` at the final estimates (NaN where none).
    information : ndarray (n, 3, 3) [1/m²]
        Each seeker's consensus value of ``Σ^-1 = F_S^T W F_S`` (``n_c H̄_i``).
    iterations : int
        IWLS updates performed (the last one, below ``eps``, included); each connected
        component stops on its own flag, this is the largest count.
    rounds : int
        Communication rounds in total (consensus rounds and stop-flag rounds).
    messages : int
        Point-to-point messages sent in total.
    floats_sent : int
        Numbers sent in total (9 per consensus message, 1 per stop-flag message).
    rounds_per_consensus : int
    node_status : ndarray (n,) int
        Codes of :data:`NODE_STATUS`.
    components : ndarray (n,) int
        Connected component of each seeker.
    used : ndarray (n,) bool
        Seekers whose bearing entered the estimate.
    excluded : dict
        Seeker -> why its bearing was not used (not visible, NaN/inf, zero-length).
    converged : bool
        Every estimating node reached ``max |Δp| <= eps`` and no estimate lies behind a seeker.
    status : str
        ``"ok"``, ``"not_converged"``, ``"disconnected"`` (one estimate per component),
        ``"too_few_seeing"`` (no component has 2 usable bearings) or ``"degenerate"``.
    disagreement_m : float
        Largest distance [m] between two seekers' estimates within a component.
    """

    estimates: np.ndarray
    covariances: np.ndarray
    information: np.ndarray
    iterations: int
    rounds: int
    messages: int
    floats_sent: int
    rounds_per_consensus: int
    node_status: np.ndarray
    components: np.ndarray
    used: np.ndarray
    excluded: dict
    converged: bool
    status: str
    disagreement_m: float

    @property
    def ok(self) -> np.ndarray:
        """Nodes with an estimate (n,) bool."""
        return np.isin(self.node_status, (0, 1, 4))

    @property
    def estimate(self) -> np.ndarray:
        """Mean of the nodes' estimates over the largest component that has one (3,) [m]
        (NaN if none)."""
        ok = self.ok
        if not ok.any():
            return np.full(3, np.nan)
        labs, counts = np.unique(self.components[ok], return_counts=True)
        c = labs[np.argmax(counts)]
        return self.estimates[ok & (self.components == c)].mean(axis=0)

    def raise_for_status(self) -> None:
        """Raise the typed error of a result that is not ``"ok"``/``"not_converged"``."""
        if self.status == "disconnected":
            raise DisconnectedGraphError(
                f"the communication graph has {int(self.components.max()) + 1} components: "
                "each one got its own estimate; accepted: a connected graph for one estimate")
        if self.status == "too_few_seeing":
            raise MeasurementError(
                f"fewer than 2 seekers of any component have a usable bearing "
                f"(excluded: {self.excluded}); at least 2 non-parallel bearings are needed")
        if self.status == "degenerate":
            raise DegenerateGeometryError(
                "the bearings that reach the seekers are all parallel (consensus information "
                "singular); at least two non-parallel bearings are needed")


def distributed_localize(seekers, bearings, graph: CommGraph, sigma=None, cov=None, *,
                         visible=None, rounds: int | None = None, consensus_tol: float = 1e-12,
                         max_rounds: int = 100_000, initial=None, eps: float = 1e-4,
                         max_iter: int = 50) -> DistributedLocalizationResult:
    """Algorithm 1 run by the seekers themselves, by average consensus on its sums.

    Parameters
    ----------
    seekers : array_like (n, 3) [m]
        Seeker positions, ``n >= 2``.
    bearings : array_like (n, 3)
        Measured bearings (normalised here); NaN/inf or zero rows are excluded, not fatal.
    graph : CommGraph
        Communication graph on the ``n`` seekers.
    sigma, cov
        Bearing noise, see :func:`hmas.estimation.localization.noise_covariances`.
    visible : array_like (n,) bool, optional
        Which seekers see the target (default all); the others only relay.
    rounds : int, optional
        Consensus rounds per sum; default ``graph.rounds_for(consensus_tol)`` capped at
        ``max_rounds``.
    consensus_tol : float
        Relative consensus error bound ``ρ^r`` used when ``rounds`` is None.
    max_rounds : int
        Cap on the automatic ``rounds``.
    initial : array_like (3,) or (n, 3), optional
        Warm start(s) [m]; default the distributed line initialisation (3.16).
    eps, max_iter
        As in :func:`hmas.estimation.localization.localize`; a component stops when
        ``max_i |Δp̂_i| <= eps`` over its seekers (max-consensus).

    Returns
    -------
    DistributedLocalizationResult

    Raises
    ------
    InvalidInputError
        Shapes, fewer than 2 seekers, non-finite positions, a graph of the wrong size, bad
        options. (Bad bearings, invisible seekers and disconnected graphs are *results*.)
    """
    p_s = np.asarray(seekers, dtype=float)
    if p_s.ndim != 2 or p_s.shape[1] != 3 or p_s.shape[0] < 2:
        raise InvalidInputError(f"seekers must be shaped (n, 3) with n >= 2, got {p_s.shape}")
    if not np.all(np.isfinite(p_s)):
        raise InvalidInputError("seekers contains NaN or inf; only finite positions [m]")
    n = p_s.shape[0]
    if not isinstance(graph, CommGraph):
        raise InvalidInputError(f"graph must be a CommGraph (see make_graph), got "
                                f"{type(graph).__name__}")
    if graph.n != n:
        raise InvalidInputError(f"the graph has {graph.n} nodes but there are {n} seekers; "
                                "accepted: one node per seeker")
    b = np.asarray(bearings, dtype=float)
    if b.shape != (n, 3):
        raise InvalidInputError(f"bearings must be shaped ({n}, 3) like the seekers, got "
                                f"{b.shape}")
    vis = np.ones(n, dtype=bool) if visible is None else np.asarray(visible)
    if vis.shape != (n,) or vis.dtype != bool:
        raise InvalidInputError(f"visible must be a bool array shaped ({n},), got "
                                f"{getattr(vis, 'dtype', type(vis))} {vis.shape}")
    for name, v in (("eps", eps), ("consensus_tol", consensus_tol)):
        if isinstance(v, bool) or not isinstance(v, (int, float)) or not (np.isfinite(v)
                                                                         and v > 0):
            raise InvalidInputError(f"{name} must be a finite number > 0, got {v!r}")
    for name, v in (("max_iter", max_iter), ("max_rounds", max_rounds)):
        if isinstance(v, bool) or not isinstance(v, (int, np.integer)) or v < 1:
            raise InvalidInputError(f"{name} must be an integer >= 1, got {v!r}")
    if rounds is None:
        r = min(int(max_rounds), graph.rounds_for(float(consensus_tol)))
    elif isinstance(rounds, bool) or not isinstance(rounds, (int, np.integer)) or rounds < 1:
        raise InvalidInputError(f"rounds must be an integer >= 1 or None, got {rounds!r}")
    else:
        r = int(rounds)
    Wt = np.linalg.inv(noise_covariances(n, sigma, cov))

    excluded: dict[int, str] = {}
    finite = np.all(np.isfinite(b), axis=1)
    nb = np.linalg.norm(np.where(finite[:, None], b, 0.0), axis=1)
    for i in range(n):
        if not vis[i]:
            excluded[i] = "does not see the target"
        elif not finite[i]:
            excluded[i] = "NaN or inf bearing"
        elif nb[i] <= 1e-12:
            excluded[i] = "zero-length bearing"
    used = np.array([i not in excluded for i in range(n)])
    bt = np.where(used[:, None], b, 0.0) / np.where(used, nb, 1.0)[:, None]

    W = graph.weights
    comp = graph.components
    n_c = graph.component_sizes.astype(float)
    per_round = graph.messages_per_round()
    cnt = {"rounds": 0, "messages": 0, "floats": 0}

    def mix(H: np.ndarray, g: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        cnt["rounds"] += r
        cnt["messages"] += r * per_round
        cnt["floats"] += r * per_round * _FLOATS
        return _unpack(consensus(W, _pack(H, g), r))

    def stop_flag() -> None:  # max-consensus of one float over diam(G) rounds
        D = graph.diameter
        cnt["rounds"] += D
        cnt["messages"] += D * per_round
        cnt["floats"] += D * per_round

    status = np.zeros(n, dtype=np.int64)
    seeing = np.bincount(comp, weights=used.astype(float))[comp]
    status[seeing < 2] = 2

    def singular(H: np.ndarray) -> np.ndarray:
        w = np.linalg.eigvalsh(H)
        return ~(w[:, 0] > _SINGULAR_TOL * np.maximum(w[:, -1], 1e-300))

    # line initialisation (3.16)-(3.17), distributed
    if initial is None:
        P0 = np.eye(3) - bt[:, :, None] * bt[:, None, :]
        P0[~used] = 0.0
        y0 = np.einsum("nij,nj->ni", P0, p_s)
        A, y = mix(P0, y0)
        bad = (status == 0) & singular(A)
        status[bad] = 3
        p = np.full((n, 3), np.nan)
        good = status == 0
        p[good] = np.linalg.solve(A[good], y[good][..., None])[..., 0]
    else:
        p0 = np.asarray(initial, dtype=float)
        if p0.shape == (3,):
            p0 = np.broadcast_to(p0, (n, 3))
        if p0.shape != (n, 3):
            raise InvalidInputError(f"initial must be shaped (3,) or ({n}, 3) [m], got "
                                    f"{p0.shape}")
        p = np.where((status == 0)[:, None], p0, np.nan)
        status[(status == 0) & ~np.all(np.isfinite(p), axis=1)] = 3
    it = 0
    done = np.zeros(n, dtype=bool)  # node's component has stopped (max-consensus per component)
    while it < max_iter and np.any((status == 0) & ~done):
        act = (status == 0) & ~done
        H, g = local_information(np.where(act[:, None], p, 0.0), p_s, bt, Wt, used & act)
        Hb, gb = mix(H, g)
        bad = act & singular(Hb)
        status[bad] = 3
        act = (status == 0) & ~done
        dp = np.zeros((n, 3))
        dp[act] = np.linalg.solve(Hb[act], gb[act][..., None])[..., 0]
        p[act] += dp[act]
        it += 1
        stop_flag()
        status[act & ~np.all(np.isfinite(p), axis=1)] = 3
        step = np.linalg.norm(dp, axis=1)
        for c in np.unique(comp[act]):
            members = comp == c
            if np.max(step[members & act]) <= eps:
                done |= members
    converged = bool(np.all(done[status == 0])) and np.any(status == 0)
    status[(status == 0) & ~done] = 1
    keep = np.isin(status, (0, 1))
    p[~keep] = np.nan
    # covariance (3.19): one more consensus on the information terms at the final estimates
    H, g = local_information(np.where(keep[:, None], p, 0.0), p_s, bt, Wt, used & keep)
    Hb, _ = mix(H, g)
    info = n_c[:, None, None] * Hb
    covs = np.full((n, 3, 3), np.nan)
    inv_ok = keep & ~singular(np.where(keep[:, None, None], info, np.eye(3)))
    covs[inv_ok] = np.linalg.inv(info[inv_ok])
    info[~keep] = np.nan
    # each seeker checks that the estimate is in front of it
    ahead = np.einsum("ni,ni->n", bt, np.where(keep[:, None], p, 0.0) - p_s)
    behind = keep & used & (ahead <= 0.0)
    status[behind] = 4
    dis = 0.0
    for c in np.unique(comp[keep]):
        q = p[keep & (comp == c)]
        dis = max(dis, float(np.max(np.linalg.norm(q[:, None] - q[None], axis=2))))
    ok = np.isin(status, (0, 1, 4))
    if not ok.any():
        st = "too_few_seeing" if np.all(status == 2) else "degenerate"
    elif not graph.connected:
        st = "disconnected"
    elif not converged or behind.any():
        st = "not_converged"
    else:
        st = "ok"
    return DistributedLocalizationResult(
        estimates=p, covariances=covs, information=info, iterations=it, rounds=cnt["rounds"],
        messages=cnt["messages"], floats_sent=cnt["floats"], rounds_per_consensus=r,
        node_status=status, components=comp.copy(), used=used, excluded=excluded,
        converged=bool(converged and not behind.any()), status=st, disagreement_m=dis)
