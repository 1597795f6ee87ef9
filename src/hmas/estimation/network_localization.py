"""Bearing-only network self-localization (Zhao & Zelazo's bearing-only localization law).

Every agent ``i`` knows its own attitude ``R_i`` and measures the bearings ``b_ij`` (body
frame) of its neighbours, so it knows the world bearings ``g_ij = R_i b_ij``; an edge is used in
both directions (``g_ji = -g_ij`` is sent to ``j``). Anchors know their positions. The
estimate ``p̂`` minimises ``Σ_edges ‖P(g_ij) (p̂_j - p̂_i)‖²`` with the anchors fixed, i.e. it
solves the bearing-Laplacian system ``L_ff p̂_f = -L_fa p_a`` (:func:`centralized_solution`).

Distributed law (:func:`localization_step`): each free agent moves its estimate with its
neighbours' estimates only,

    p̂_i ← p̂_i - (1 / (2 deg_i)) Σ_{j ∈ N_i} P(g_ij) (p̂_i - p̂_j),

a Jacobi-preconditioned Richardson iteration (``L ⪯ 2 Deg``, so it converges whenever
``L_ff`` is non-singular) whose fixed point is the centralized solution, on noisy bearings
too. ``L_ff`` is non-singular — the network can localize — when the framework of the agents as
points in R³ (attitudes known) with this graph is infinitesimally bearing rigid and at least
two anchors are at distinct positions; :func:`localizability` checks it with
:func:`hmas.rigidity.analyze` before anything runs.

With 0 or 1 anchors bearings fix the configuration only up to its trivial motions:
translations and scaling (0 anchors) or scaling about the anchor (1 anchor).
:func:`localize_up_to_trivial` returns the least-squares configuration in a documented gauge
(:data:`GAUGES`), :func:`aligned_error` compares an estimate with the truth after the best
trivial motion, and :func:`localizability_summary` says what is undetermined.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from hmas.errors import InvalidConfigError, InvalidInputError, NotRigidError
from hmas.rigidity import GeneralizedFramework, RigidityReport, SensingGraph, analyze

__all__ = [
    "GAUGES",
    "BearingLocalizer",
    "LocalizationOperator",
    "NetworkLocalizationProblem",
    "NetworkLocalizationResult",
    "TrivialLocalization",
    "aligned_error",
    "bearing_laplacian",
    "centralized_solution",
    "localizability",
    "localizability_summary",
    "localization_step",
    "localize_network",
    "localize_up_to_trivial",
    "undetermined_motions",
    "problem_from_positions",
]


@dataclass(frozen=True)
class NetworkLocalizationProblem:
    """Bearing-only network localization data.

    Parameters
    ----------
    n : int
        Number of agents.
    edges : ndarray of int, shape (m, 2)
        Undirected sensing pairs ``(i, j)``, ``i < j``, each once.
    world_bearings : ndarray, shape (m, 3)
        Unit bearing ``g_ij`` from ``i`` to ``j`` in the world frame (``R_i b_ij``).
    anchors : ndarray of int, shape (a,)
        Agents that know their position.
    anchor_positions : ndarray, shape (a, 3)
        Their positions [m].
    """

    n: int
    edges: np.ndarray
    world_bearings: np.ndarray
    anchors: np.ndarray
    anchor_positions: np.ndarray

    def __post_init__(self) -> None:
        e = np.asarray(self.edges, dtype=np.int64).reshape(-1, 2)
        g = np.asarray(self.world_bearings, dtype=float)
        a = np.asarray(self.anchors, dtype=np.int64).reshape(-1)
        pa = np.asarray(self.anchor_positions, dtype=float)
        if g.shape != (len(e), 3) or not np.all(np.isfinite(g)):
            raise InvalidInputError(
                f"world_bearings must be finite, shaped ({len(e)}, 3) (one per edge), got "
                f"{g.shape}")
        if e.size and (e.min() < 0 or e.max() >= self.n or np.any(e[:, 0] == e[:, 1])):
            raise InvalidInputError(f"edges must be pairs of distinct agents in 0..{self.n - 1}")
        if pa.shape != (len(a), 3) or not np.all(np.isfinite(pa)):
            raise InvalidInputError(
                f"anchor_positions must be finite, shaped ({len(a)}, 3), got {pa.shape}")
        if a.size and (a.min() < 0 or a.max() >= self.n or len(np.unique(a)) != len(a)):
            raise InvalidInputError(f"anchors must be distinct agents in 0..{self.n - 1}")
        for name, v in (("edges", e), ("world_bearings", g), ("anchors", a),
                        ("anchor_positions", pa)):
            v.setflags(write=False)
            object.__setattr__(self, name, v)

    @property
    def free(self) -> np.ndarray:
        """Agents that estimate their position (non-anchors), shape (n - a,)."""
        return np.setdiff1d(np.arange(self.n), self.anchors)


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def problem_from_positions(positions, edges, anchors, rng: np.random.Generator | None = None,
                           noise_std: float = 0.0) -> NetworkLocalizationProblem:
    """Bearings of a true configuration, optionally with Gaussian noise.

    Parameters
    ----------
    positions : array_like, shape (n, 3) or (n, 2)
        True positions [m].
    edges : array_like of int, shape (m, 2)
        Sensing pairs (directions ignored, duplicates merged).
    anchors : array_like of int
        Agents that know their position.
    rng : numpy.random.Generator, optional
        Needed when ``noise_std > 0``.
    noise_std : float
        Standard deviation [rad] of an isotropic tangent-plane perturbation of each bearing
        (planar configurations keep planar bearings).
    """
    p = np.asarray(positions, dtype=float)
    if p.ndim != 2 or p.shape[1] not in (2, 3):
        raise InvalidInputError(f"positions must be shaped (n, 3) or (n, 2), got {p.shape}")
    planar = p.shape[1] == 2
    if planar:
        p = np.column_stack([p, np.zeros(len(p))])
    e = np.sort(np.asarray(edges, dtype=np.int64).reshape(-1, 2), axis=1)
    e = np.unique(e, axis=0)
    g = _unit(p[e[:, 1]] - p[e[:, 0]])
    if noise_std > 0:
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError("noise_std > 0 needs rng, a numpy.random.Generator")
        w = rng.standard_normal(g.shape) * noise_std
        if planar:
            w[:, 2] = 0.0
        w -= np.einsum("ki,ki->k", w, g)[:, None] * g
        g = _unit(g + w)
    a = np.asarray(anchors, dtype=np.int64).reshape(-1)
    return NetworkLocalizationProblem(len(p), e, g, a, p[a])


def bearing_laplacian(problem: NetworkLocalizationProblem) -> sp.csr_matrix:
    """Bearing Laplacian ``L`` (3n, 3n): blocks ``Σ_j P(g_ij)`` on the diagonal, ``-P(g_ij)``
    off it; ``x^T L x = Σ_edges ‖P(g_ij)(x_i - x_j)‖²``."""
    e, g, n = problem.edges, problem.world_bearings, problem.n
    P = np.eye(3)[None] - g[:, :, None] * g[:, None, :]
    i, j = e[:, 0], e[:, 1]
    r3 = np.arange(3)
    rows, cols, vals = [], [], []
    for a, b, s in ((i, i, 1.0), (j, j, 1.0), (i, j, -1.0), (j, i, -1.0)):
        rows.append((3 * a[:, None, None] + r3[None, :, None]) + 0 * r3[None, None, :])
        cols.append((3 * b[:, None, None] + r3[None, None, :]) + 0 * r3[None, :, None])
        vals.append(s * P)
    return sp.csr_matrix((np.concatenate([v.ravel() for v in vals]),
                          (np.concatenate([r.ravel() for r in rows]),
                           np.concatenate([c.ravel() for c in cols]))), shape=(3 * n, 3 * n))


def localizability(problem: NetworkLocalizationProblem, positions=None) -> RigidityReport:
    """Can the network localize? Rigidity of the points (R³, attitudes known) on its graph.

    ``positions`` (default: the anchors' known positions and, for the rest, any point
    consistent with the bearings — the centralized solution needs the answer first, so give
    the true or a nominal configuration when you have it).

    Raises
    ------
    NotRigidError
        When the framework is not infinitesimally bearing rigid (the report's reason says why)
        or fewer than two anchors are at distinct positions (the scale and the translation
        would be free).
    """
    if len(problem.anchors) < 2 or np.ptp(problem.anchor_positions, axis=0).max(
            initial=0.0) <= 1e-12:
        raise NotRigidError(
            f"{len(problem.anchors)} anchor(s) at distinct positions: bearing-only localization "
            "needs at least 2 (bearings leave the translation and the scale free); "
            "localize_up_to_trivial solves it up to those motions and localizability_summary "
            "says which stay undetermined")
    if positions is None:
        raise InvalidConfigError("localizability needs positions (true or nominal) to test "
                                 "the rigidity of the sensing framework")
    p = np.asarray(positions, dtype=float)
    if p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    graph = SensingGraph.undirected(problem.n, problem.edges.tolist())
    fw = GeneralizedFramework.homogeneous("R3", graph, p)
    rep = analyze(fw)
    if not rep.infinitesimally_rigid:
        raise NotRigidError(
            f"the sensing graph cannot localize the network from bearings: the framework is "
            f"not infinitesimally bearing rigid ({rep.reason}); add sensing edges")
    return rep


def centralized_solution(problem: NetworkLocalizationProblem) -> np.ndarray:
    """Least-squares positions (n, 3): ``L_ff p_f = -L_fa p_a`` solved by sparse LU.

    Raises
    ------
    NotRigidError
        If ``L_ff`` is singular (the network cannot localize).
    """
    L = bearing_laplacian(problem).tocsc()
    f, a = problem.free, problem.anchors
    fi = (3 * f[:, None] + np.arange(3)).ravel()
    ai = (3 * a[:, None] + np.arange(3)).ravel()
    out = np.zeros((problem.n, 3))
    out[a] = problem.anchor_positions
    if f.size == 0:
        return out
    try:
        lu = spla.splu(L[fi][:, fi].tocsc())
        x = lu.solve(-(L[fi][:, ai] @ problem.anchor_positions.ravel()))
    except RuntimeError as err:
        raise NotRigidError(
            "the bearing Laplacian of the free agents is singular: the network cannot "
            "localize from these bearings and anchors") from err
    if not np.all(np.isfinite(x)):
        raise NotRigidError("the bearing Laplacian of the free agents is singular")
    out[f] = x.reshape(-1, 3)
    return out


class LocalizationOperator:
    """The distributed update of :func:`localization_step`, built once: ``op(x)`` maps the
    stacked estimates ``x`` (3n,) to the next ones with one sparse product (``L`` has the
    graph's sparsity, so each agent's row reads its neighbours only).

    Raises
    ------
    NotRigidError
        When a free agent has no sensing neighbour.
    """

    def __init__(self, problem: NetworkLocalizationProblem) -> None:
        self.L = bearing_laplacian(problem)
        deg = np.bincount(problem.edges.ravel(), minlength=problem.n).astype(float)
        if np.any(deg[problem.free] == 0):
            k = int(problem.free[np.flatnonzero(deg[problem.free] == 0)[0]])
            raise NotRigidError(f"agent {k} has no sensing neighbour and is not an anchor; it "
                                "cannot localize")
        step = np.where(deg > 0, 1.0 / (2.0 * np.maximum(deg, 1.0)), 0.0)
        step[problem.anchors] = 0.0  # anchors keep their known positions
        self.step = np.repeat(step, 3)

    def __call__(self, x: np.ndarray) -> np.ndarray:
        return x - self.step * (self.L @ x)


def localization_step(problem: NetworkLocalizationProblem, estimate) -> np.ndarray:
    """One distributed iteration (every free agent updates from its neighbours), (n, 3)."""
    x = np.asarray(estimate, dtype=float)
    if x.shape != (problem.n, 3):
        raise InvalidInputError(f"estimate must be shaped ({problem.n}, 3), got {x.shape}")
    return LocalizationOperator(problem)(x.ravel()).reshape(-1, 3)


@dataclass(frozen=True)
class NetworkLocalizationResult:
    """Positions (n, 3) [m], iterations used, whether the update fell below ``tol``, and the
    last update's size [m]."""

    positions: np.ndarray
    iterations: int
    converged: bool
    last_step: float


def localize_network(problem: NetworkLocalizationProblem, initial=None, tol: float = 1e-12,
                     max_iter: int = 200_000) -> NetworkLocalizationResult:
    """Run the distributed law until the largest update is ``<= tol · scale``.

    ``initial`` (n, 3) defaults to the anchors' centroid for every free agent (anchors always
    start at their known positions). ``scale`` is the anchors' extent (at least 1 m).
    """
    op = LocalizationOperator(problem)
    n = problem.n
    x = np.empty((n, 3))
    x[:] = problem.anchor_positions.mean(axis=0) if initial is None else np.asarray(
        initial, dtype=float).reshape(n, 3)
    x[problem.anchors] = problem.anchor_positions
    scale = max(float(np.ptp(problem.anchor_positions, axis=0).max(initial=0.0)), 1.0)
    v = x.ravel()
    last = np.inf
    for k in range(1, max_iter + 1):
        nv = op(v)
        last = float(np.abs(nv - v).max())
        v = nv
        if last <= tol * scale:
            return NetworkLocalizationResult(v.reshape(n, 3).copy(), k, True, last)
    return NetworkLocalizationResult(v.reshape(n, 3).copy(), max_iter, False, last)


class BearingLocalizer:
    """A ``relative_state`` hook for :func:`hmas.sim.systems.formation.simulate`: the SA law
    gets distances from bearing-only self-localization instead of the true ones.

    At every control period it measures the bearings of ``edges`` from the true state with
    noise ``noise_std`` [rad] from ``rng``, runs ``iterations`` distributed updates warm-started
    from its last estimate, and returns the estimated distances of the control edges and the
    relative attitudes ``R_i^T R_j`` (attitudes are known to their agents and shared).

    Parameters
    ----------
    edges : array_like of int, shape (m, 2)
        Sensing pairs used for localization.
    anchors : array_like of int
        Agents that know their positions (at least 2).
    rng : numpy.random.Generator
    noise_std : float
        Bearing noise [rad].
    iterations : int
        Distributed updates per control period.
    """

    def __init__(self, edges, anchors, rng: np.random.Generator, noise_std: float = 0.0,
                 iterations: int = 50) -> None:
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError("rng must be a numpy.random.Generator")
        if isinstance(iterations, bool) or not isinstance(iterations, int) or iterations < 1:
            raise InvalidConfigError(f"iterations must be a positive integer, got {iterations!r}")
        self.edges = np.asarray(edges, dtype=np.int64).reshape(-1, 2)
        self.anchors = np.asarray(anchors, dtype=np.int64).reshape(-1)
        self.rng, self.noise_std, self.iterations = rng, float(noise_std), iterations
        self.estimate: np.ndarray | None = None
        self.errors: list[float] = []

    def __call__(self, positions, quaternions, src, dst):
        from hmas.geometry.quaternion import quat_to_rotation

        prob = problem_from_positions(positions, self.edges, self.anchors, self.rng,
                                      self.noise_std)
        op = LocalizationOperator(prob)
        x = (np.repeat(prob.anchor_positions.mean(axis=0)[None], prob.n, axis=0)
             if self.estimate is None else self.estimate.copy())
        x[prob.anchors] = prob.anchor_positions
        v = x.ravel()
        for _ in range(self.iterations):
            v = op(v)
        self.estimate = v.reshape(-1, 3)
        self.errors.append(float(np.linalg.norm(self.estimate - np.asarray(positions),
                                                axis=1).max()))
        d = np.linalg.norm(self.estimate[dst] - self.estimate[src], axis=1)
        R = quat_to_rotation(np.asarray(quaternions, dtype=float))
        return np.maximum(d, 1e-9), np.einsum("kji,kjl->kil", R[src], R[dst])


GAUGES = {
    0: "centroid at the origin, root-mean-square distance to the centroid 1 m, bearings "
       "pointing from i to j (sum of g_ij . (p_j - p_i) > 0)",
    1: "the anchor at its known position, root-mean-square distance to the anchor 1 m, "
       "bearings pointing from i to j",
}
"""Normalisation of :func:`localize_up_to_trivial` by number of anchors (0 or 1)."""


def _anchor_count(problem: NetworkLocalizationProblem) -> int:
    """Anchors that count: 0, 1, or 2 when at least two are at distinct positions."""
    a = len(problem.anchors)
    if a >= 2 and np.ptp(problem.anchor_positions, axis=0).max(initial=0.0) > 1e-12:
        return 2
    return min(a, 1)


def undetermined_motions(problem: NetworkLocalizationProblem) -> tuple[str, ...]:
    """What bearings and anchors leave free (on an infinitesimally rigid graph): translations
    and scaling with 0 anchors, scaling about the anchor with 1, nothing with 2 or more at
    distinct positions (anchors at one position count as one)."""
    k = _anchor_count(problem)
    if k == 0:
        return ("translation x", "translation y", "translation z", "scaling")
    if k == 1:
        return (f"scaling about anchor {int(problem.anchors[0])}",)
    return ()


def localizability_summary(problem: NetworkLocalizationProblem, positions) -> dict:
    """Rigidity verdict and what stays undetermined, for any number of anchors.

    Returns ``{"infinitesimally_rigid", "anchors", "undetermined", "gauge", "reason"}``:
    ``undetermined`` lists the trivial motions the anchors leave free
    (:func:`undetermined_motions`), ``gauge`` how :func:`localize_up_to_trivial` fixes them
    (None with two or more anchors).
    """
    graph = SensingGraph.undirected(problem.n, problem.edges.tolist())
    p = np.asarray(positions, dtype=float)
    if p.ndim == 2 and p.shape[1] == 2:
        p = np.column_stack([p, np.zeros(len(p))])
    rep = analyze(GeneralizedFramework.homogeneous("R3", graph, p))
    k = _anchor_count(problem)
    return {"infinitesimally_rigid": bool(rep.infinitesimally_rigid),
            "anchors": int(len(problem.anchors)),
            "undetermined": list(undetermined_motions(problem)),
            "gauge": GAUGES.get(k), "reason": rep.reason}


@dataclass(frozen=True)
class TrivialLocalization:
    """Positions (n, 3) [m] in the gauge ``gauge`` (:data:`GAUGES`; None when the anchors fix
    everything) and the motions left ``undetermined``."""

    positions: np.ndarray
    undetermined: tuple[str, ...]
    gauge: str | None


DENSE_EIGEN_MAX = 900
"""Up to this many unknowns :func:`localize_up_to_trivial` uses a dense eigensolver, beyond
it sparse shift-invert Lanczos (``scipy.sparse.linalg.eigsh``)."""


def _smallest_eigvecs(A: sp.spmatrix, k: int) -> np.ndarray:
    """Eigenvectors (N, k) of the ``k`` smallest eigenvalues of the PSD matrix ``A``."""
    N = A.shape[0]
    if N <= DENSE_EIGEN_MAX or k >= N - 1:
        _, V = np.linalg.eigh(A.toarray())
        return V[:, :k]
    shift = 1e-8 * max(float(abs(A).sum(axis=1).max()), 1e-300)
    _, V = spla.eigsh(A.tocsc(), k=k, sigma=-shift, which="LM")
    return V


def _orient(problem: NetworkLocalizationProblem, x: np.ndarray) -> np.ndarray:
    """``x`` or ``-x``: the one whose edges point along their bearings."""
    e, g = problem.edges, problem.world_bearings
    return x if np.einsum("ki,ki->", g, x[e[:, 1]] - x[e[:, 0]]) >= 0 else -x


def localize_up_to_trivial(problem: NetworkLocalizationProblem) -> TrivialLocalization:
    """Least-squares configuration from bearings with any number of anchors.

    With two or more anchors (at distinct positions) it is :func:`centralized_solution`.
    With 0 or 1 it minimises ``Σ_edges ‖P(g_ij)(x_j - x_i)‖²`` in the gauge of
    :data:`GAUGES`: the eigenvector of the smallest eigenvalue of the bearing Laplacian on
    the centred configurations (0 anchors; translations are exact null vectors of ``L``, so
    the centred subspace is invariant) or of ``L_ff`` (1 anchor), scaled to a root-mean-square
    radius of 1 m and oriented along the bearings. Centralized (an eigensolver), unlike
    :func:`localize_network`. Check the graph with :func:`localizability_summary` first: on a
    flexible graph the result is one of many minimisers.

    Raises
    ------
    NotRigidError
        With 2+ anchors, when ``L_ff`` is singular (see :func:`centralized_solution`).
    InvalidInputError
        With fewer than 2 agents to localize.
    """
    k = _anchor_count(problem)
    if k == 2:
        return TrivialLocalization(centralized_solution(problem), (), None)
    n = problem.n
    if n < 2:
        raise InvalidInputError("localization up to the trivial motions needs at least 2 "
                                "agents")
    L = bearing_laplacian(problem).tocsr()
    if k == 0:
        V = _smallest_eigvecs(L, 4).reshape(n, 3, 4)
        V = V - V.mean(axis=0, keepdims=True)  # project out the translations
        U, _, _ = np.linalg.svd(V.reshape(3 * n, 4), full_matrices=False)
        x = U[:, 0].reshape(n, 3)
        x = x - x.mean(axis=0)
        x *= np.sqrt(n) / np.linalg.norm(x)
        return TrivialLocalization(_orient(problem, x), undetermined_motions(problem),
                                   GAUGES[0])
    a = int(problem.anchors[0])
    pa = problem.anchor_positions[0]
    free = np.setdiff1d(np.arange(n), [a])
    fi = (3 * free[:, None] + np.arange(3)).ravel()
    y = _smallest_eigvecs(L[fi][:, fi], 1)[:, 0]
    y *= np.sqrt(n) / np.linalg.norm(y)
    x = np.zeros((n, 3))
    x[free] = y.reshape(-1, 3)
    x = _orient(problem, x) + pa
    x[a] = pa
    return TrivialLocalization(x, undetermined_motions(problem), GAUGES[1])


def aligned_error(estimate, truth, anchors=()) -> float:
    """Largest per-agent distance [m] between ``estimate`` and ``truth`` (n, 3) after the
    least-squares trivial motion the anchors leave free: translation + scaling (0 anchors),
    scaling about the anchor (1 anchor), none (2 or more).

    The scale factor is kept ``>= 0`` (bearings fix the orientation), so an estimate mirrored
    through its centre (or the anchor) is not aligned away: its error stays large.
    """
    x = np.asarray(estimate, dtype=float)
    p = np.asarray(truth, dtype=float)
    if x.shape != p.shape or x.ndim != 2:
        raise InvalidInputError(f"estimate and truth must have the same (n, 3) shape, got "
                                f"{x.shape} and {p.shape}")
    a = np.asarray(anchors, dtype=np.int64).reshape(-1)
    if len(a) >= 2:
        return float(np.linalg.norm(x - p, axis=1).max())
    cx, cp = (x.mean(axis=0), p.mean(axis=0)) if len(a) == 0 else (x[a[0]], p[a[0]])
    dx, dp = x - cx, p - cp
    nx = float(np.sum(dx * dx))
    s = max(float(np.sum(dx * dp)) / nx, 0.0) if nx > 0 else 0.0
    return float(np.linalg.norm(cp + s * dx - p, axis=1).max())
