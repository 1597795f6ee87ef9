"""Shared pieces of the formation controllers: edge topology, relative geometry, sensing.

The controllers of this package see the formation only through per-edge quantities:

* measured bearings ``b_ij`` (m, 3) in the sensing agent's frame (2.8), possibly noisy;
* inter-agent distances ``d_ij`` (m,) [m];
* relative orientations ``R_ij = R_i^T R_j`` (m, 3, 3).

The thesis (§2.6) notes that the last two are not bearings: they must be estimated (e.g. by
distributed consensus). :func:`relative_geometry` provides them from the true state — this is
what the simulator passes by default, and the one place to plug an estimator in.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp

from hmas.errors import DegenerateGeometryError, InvalidInputError
from hmas.geometry.noise import isotropic_cov, perturb_bearings
from hmas.geometry.quaternion import quat_to_rotation
from hmas.models.kinematics import dot3, einsum_rows, sinc
from hmas.rigidity.graph import SensingGraph

__all__ = [
    "EdgeTopology",
    "edge_topology",
    "relative_geometry",
    "true_bearings",
    "measure_bearings",
    "measure_bearings_batch",
    "NoiseBlocks",
    "measure_bearings3",
    "check_distinct",
]

_DENSE_LIMIT = 200_000  # use dense incidence matrices while n * m stays below this

try:  # ``np.einsum(..., optimize=False)`` is exactly this call, minus two Python wrappers
    from numpy._core.multiarray import c_einsum as _einsum
except ImportError:  # pragma: no cover - other numpy layouts
    _einsum = np.einsum


@dataclass(frozen=True)
class EdgeTopology:
    """Edge lists and incidence operators of a directed sensing graph.

    Attributes
    ----------
    n, m : int
        Agents and directed edges.
    src, dst : ndarray of int, shape (m,)
        Edge ``k = (src[k], dst[k])``: agent ``src`` measures agent ``dst``.
    out_op, in_op : ndarray or scipy.sparse matrix, shape (n, m)
        ``out_op @ X`` sums per-edge rows ``X`` (m, k) over each agent's outgoing edges,
        ``in_op @ X`` over its incoming edges (dense for small graphs, CSR for large ones).
    """

    n: int
    m: int
    src: np.ndarray
    dst: np.ndarray
    out_op: object
    in_op: object

    @property
    def edges(self) -> np.ndarray:
        """Edges as an (m, 2) array."""
        return np.column_stack([self.src, self.dst])


def edge_topology(graph: SensingGraph) -> EdgeTopology:
    """Precompute the :class:`EdgeTopology` of ``graph`` (once per controller)."""
    n, m = graph.n, graph.m
    if m == 0:
        raise InvalidInputError("the sensing graph has no edges: nothing to control with")
    src = graph.edges[:, 0].copy()
    dst = graph.edges[:, 1].copy()
    k = np.arange(m)
    out_op = sp.csr_matrix((np.ones(m), (src, k)), shape=(n, m))
    in_op = sp.csr_matrix((np.ones(m), (dst, k)), shape=(n, m))
    if n * m <= _DENSE_LIMIT:
        out_op, in_op = out_op.toarray(), in_op.toarray()
    for a in (src, dst):
        a.setflags(write=False)
    return EdgeTopology(n, m, src, dst, out_op, in_op)


def check_distinct(positions: np.ndarray, tol: float = 1e-9) -> None:
    """Raise :class:`DegenerateGeometryError` naming two agents that start at the same point."""
    p = np.asarray(positions, dtype=float)
    d = np.linalg.norm(p[:, None, :] - p[None, :, :], axis=-1)
    d[np.diag_indices(len(p))] = np.inf
    i, j = np.unravel_index(np.argmin(d), d.shape)
    if d[i, j] <= tol:
        raise DegenerateGeometryError(
            f"agents {min(i, j)} and {max(i, j)} are at the same position "
            f"{p[i].round(6).tolist()}; bearings between them are undefined, start the agents "
            "at distinct points"
        )


def true_bearings(topo: EdgeTopology, positions: np.ndarray, rotations: np.ndarray
                  ) -> tuple[np.ndarray, np.ndarray]:
    """Noiseless local bearings ``b_ij = R_i^T (p_j - p_i)/d_ij`` (m, 3) and ``d_ij`` (m,).

    Raises
    ------
    DegenerateGeometryError
        If the endpoints of an edge coincide (a collision).
    """
    diff = positions[topo.dst] - positions[topo.src]
    d = np.sqrt(np.einsum("ki,ki->k", diff, diff))
    if np.min(d) <= 1e-12:
        k = int(np.argmin(d))
        raise DegenerateGeometryError(
            f"agents {topo.src[k]} and {topo.dst[k]} are at the same position; the bearing of "
            f"edge ({topo.src[k]}, {topo.dst[k]}) is undefined"
        )
    b = np.einsum("kji,kj->ki", rotations[topo.src], diff) / d[:, None]
    return b, d


def relative_geometry(topo: EdgeTopology, positions: np.ndarray, quaternions: np.ndarray
                      ) -> tuple[np.ndarray, np.ndarray]:
    """Distances ``d_ij`` (m,) and relative orientations ``R_i^T R_j`` (m, 3, 3) of every edge
    from the true state (the simulator's default input to the controllers)."""
    R = quat_to_rotation(quaternions)
    diff = positions[topo.dst] - positions[topo.src]
    d = np.linalg.norm(diff, axis=1)
    rel = np.einsum("kji,kjl->kil", R[topo.src], R[topo.dst])
    return d, rel


def measure_bearings(b_true: np.ndarray, sigma: float, rng: np.random.Generator,
                     model: str = "exp") -> np.ndarray:
    """Noisy bearings (k, 3): tangent-space Gaussian noise of std ``sigma`` [rad] per axis.

    Equivalent to ``perturb_bearings(b_true, isotropic_cov(sigma), rng, model)`` (same draws
    from ``rng``, same result up to rounding); the exp-map model (3.7) — the thesis default —
    has a fast path without the generic covariance factorisation. ``sigma = 0`` returns the
    input unchanged and draws nothing.
    """
    if sigma == 0:
        return b_true
    if model != "exp":
        return perturb_bearings(b_true, isotropic_cov(sigma), rng, model)
    n = sigma * rng.standard_normal(b_true.shape)
    v = n - np.einsum("ki,ki->k", n, b_true)[:, None] * b_true
    v = v - np.einsum("ki,ki->k", v, b_true)[:, None] * b_true  # as sphere_exp does
    t = np.sqrt(np.einsum("ki,ki->k", v, v))[:, None]
    out = np.cos(t) * b_true + np.sinc(t / np.pi) * v
    return out / np.sqrt(np.einsum("ki,ki->k", out, out))[:, None]


def measure_bearings_batch(b_true: np.ndarray, sigma: float, rngs, active: np.ndarray,
                           model: str = "exp") -> np.ndarray:
    """:func:`measure_bearings` for ``B`` worlds, each with its own generator.

    Parameters
    ----------
    b_true : ndarray, shape (B, k, 3)
        True unit bearings of every world.
    sigma : float
        Noise std per tangent axis [rad].
    rngs : sequence of numpy.random.Generator, length B
    active : ndarray of bool, shape (B,)
        Worlds that measure now: only their generators draw, in the order and amount of the
        one-world :func:`measure_bearings` (inactive worlds get their true bearings).

    Returns
    -------
    ndarray, shape (B, k, 3)
    """
    if sigma == 0:
        return b_true
    idx = np.flatnonzero(active)
    if model != "exp":
        out = b_true.copy()
        for b in idx:
            out[b] = perturb_bearings(b_true[b], isotropic_cov(sigma), rngs[b], model)
        return out
    z = np.zeros(b_true.shape)
    shape = b_true.shape[1:]
    for b in idx:
        z[b] = rngs[b].standard_normal(shape)
    n = sigma * z
    v = n - einsum_rows("ki,ki->k", n, b_true)[..., None] * b_true
    v = v - einsum_rows("ki,ki->k", v, b_true)[..., None] * b_true
    t = np.sqrt(einsum_rows("ki,ki->k", v, v))[..., None]
    out = np.cos(t) * b_true + np.sinc(t / np.pi) * v
    return out / np.sqrt(einsum_rows("ki,ki->k", out, out))[..., None]


class NoiseBlocks:
    """Standard normal draws of ``B`` generators, ``block`` steps at a time.

    A batched loop draws, at each step, one array of ``shape`` from the generator of every
    running world. Calling each generator at each step costs one Python call per world and
    step; here each generator fills ``block`` steps in one call (numpy's normal sampler
    fills an array value by value from the bit stream, so the values are those of the
    step-by-step calls, in order) and the steps are served from the buffer.
    :meth:`finish` puts every generator back in the state the step-by-step calls would have
    left (the draws beyond those consumed are undone by restoring the state saved before the
    block and drawing only what was used), so a generator used after the loop continues as
    after the one-world loop.

    Parameters
    ----------
    rngs : sequence of numpy.random.Generator, length B
    shape : (int, int)
        Shape ``(m, c)`` of one step's draw of one world, e.g. ``(m, 3)`` for ``m`` bearings.
    block : int
        Steps drawn per generator call.
    """

    def __init__(self, rngs, shape: tuple, block: int = 64) -> None:
        self.rngs = list(rngs)
        self.shape = tuple(int(v) for v in shape)
        if len(self.shape) != 2:
            raise InvalidInputError(f"NoiseBlocks draws (m, c) arrays per step, got shape "
                                    f"{shape!r}")
        self.block = int(block)
        B = len(self.rngs)
        # buffer (block, 3, B, m) for shape (m, 3): a step's draw is component-first
        self._buf = np.empty((self.block, self.shape[-1], B) + self.shape[:-1])
        self._pos = np.full(B, self.block, dtype=np.int64)
        self._used = np.zeros(B, dtype=np.int64)
        self._saved: list = [None] * B
        # fast path: the same worlds (the same index array) as the last draw, all at one
        # block position; their _pos/_used advance lazily (``_lazy`` draws not yet counted)
        self._last: np.ndarray | None = None
        self._at = 0
        self._lazy = 0

    def _flush(self) -> None:
        if self._lazy:
            self._pos[self._last] += self._lazy
            self._used[self._last] += self._lazy
            self._lazy = 0
        self._last = None

    def draw3(self, idx: np.ndarray) -> np.ndarray:
        """The next draw of the worlds ``idx`` (k,), component-first: ``(c, k, m)`` (a new
        array). ``idx`` must not be modified after a call: a call with the very same array
        object takes a fast path (no per-world bookkeeping until the worlds change)."""
        if idx is self._last and self._at + 1 < self.block:
            self._at += 1
            self._lazy += 1
            z = self._buf[self._at]
            return z.copy() if len(idx) == z.shape[1] else z[:, idx]
        self._flush()
        pos = self._pos[idx]
        for b in idx[pos >= self.block]:
            r = self.rngs[b]
            self._saved[b] = r.bit_generator.state
            z = r.standard_normal((self.block,) + self.shape)
            self._buf[:, :, b] = z.transpose(0, 2, 1)
            self._pos[b] = 0
            self._used[b] = 0
        pos = self._pos[idx]
        if len(idx) and (pos == pos[0]).all():
            out = self._buf[pos[0]][:, idx]
            self._last, self._at = idx, int(pos[0])  # the next draw of idx may be lazy
        else:
            out = self._buf[pos, :, idx].transpose(1, 0, 2)
        self._pos[idx] += 1
        self._used[idx] += 1
        return np.ascontiguousarray(out)

    def finish(self) -> None:
        """Leave every generator as if it had drawn only the consumed steps, one by one."""
        self._flush()
        n1 = int(np.prod(self.shape))
        for b, st in enumerate(self._saved):
            if st is not None:
                r = self.rngs[b]
                r.bit_generator.state = st
                r.standard_normal(int(self._used[b]) * n1)
                self._saved[b] = None
        self._pos[:] = self.block


def measure_bearings3(b_true: np.ndarray, sigma: float, z: np.ndarray) -> np.ndarray:
    """:func:`measure_bearings` (exp model) on component-first bearings ``(3, ...)`` with the
    standard normal draws ``z`` of the same layout (those the generator would give
    ``measure_bearings``): the same arithmetic element by element, so the same bits."""
    n = sigma * z
    v = n - dot3(n, b_true) * b_true
    v = v - dot3(v, b_true) * b_true
    t = np.sqrt(dot3(v, v))
    out = np.cos(t) * b_true + sinc(t / np.pi) * v
    return out / np.sqrt(dot3(out, out))
