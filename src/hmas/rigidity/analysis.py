"""Infinitesimal bearing rigidity (Def. 2.12), trivial and flexible motions, equivalence.

Two rank methods, chosen by problem size (``method="auto"``):

* ``dense``: SVD of ``B_G`` and of ``B_K`` (the complete graph's matrix); the literal
  comparison of Def. 2.12 (``ker B_K = ker B_G`` iff ``rk B_G = rk B_K`` since
  ``ker B_K ⊆ ker B_G``, Thm. 2.4). Rank tolerance ``σ_max · max(rows, cols) · eps``.
* ``sparse``: for large frameworks (``B_K`` has ``3 n (n-1)`` rows). The trivial motions
  are computed in closed form: for a non-degenerate configuration the kernel of ``B_K`` in
  body-velocity space is the 7-dimensional similarity algebra (common translation, scaling,
  common rotation), so ``ker B_K = {δ : S δ ∈ span T}``. The kernel of ``B_G`` is found from
  the smallest eigenvalues of the sparse ``B_G^T B_G`` by shift-invert Lanczos (``eigsh``);
  an eigenvalue counts as zero when below ``rel_tol · λ_max`` (``rel_tol = 1e-10`` by default,
  i.e. singular values below ``1e-5 σ_max``).

Def. 2.12 read with the errata: a framework is reported IBR only if it is also
non-degenerate (Def. 2.2); the report says which condition failed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.linalg as sla
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from hmas.errors import DegenerateGeometryError, InvalidConfigError, NotRigidError
from hmas.rigidity.framework import GeneralizedFramework, check_nondegenerate
from hmas.rigidity.matrix import bearings, command_offsets, rigidity_matrix

__all__ = [
    "RigidityReport",
    "analyze",
    "trivial_motions",
    "ambient_trivial_basis",
    "is_infinitesimally_rigid",
    "require_rigid",
    "bearing_equivalent",
    "bearing_congruent",
]

AMBIENT_LABELS = (
    "translation x", "translation y", "translation z", "scaling",
    "rotation x", "rotation y", "rotation z",
)
DENSE_MAX_COLUMNS = 1200
DENSE_MAX_AGENTS_FOR_BK = 80


def ambient_trivial_basis(fw: GeneralizedFramework) -> np.ndarray:
    """The 7 similarity motions as body velocities ``u`` (6n, 7), world axes, about the centroid.

    Columns: translations along world x, y, z; scaling; rotations about world x, y, z.
    """
    n = fw.n
    R = fw.rotations
    Rt = np.swapaxes(R, 1, 2)
    r = fw.positions - fw.positions.mean(axis=0)
    T = np.zeros((6 * n, 7))
    v = T[: 3 * n].reshape(n, 3, 7)
    w = T[3 * n:].reshape(n, 3, 7)
    v[:, :, 0:3] = Rt
    v[:, :, 3] = np.einsum("nij,nj->ni", Rt, r)
    for k in range(3):
        e = np.zeros(3)
        e[k] = 1.0
        v[:, :, 4 + k] = np.einsum("nij,nj->ni", Rt, np.cross(e, r))
        w[:, :, 4 + k] = Rt[:, :, k]
    return T


def _null_space(A: np.ndarray, rtol: float = 1e-9) -> np.ndarray:
    if A.size == 0:
        return np.eye(A.shape[1])
    return sla.null_space(A, rcond=rtol)


def trivial_motions(fw: GeneralizedFramework) -> tuple[np.ndarray, np.ndarray]:
    """Trivial infinitesimal motions admissible for every agent's actuation.

    Returns
    -------
    delta_basis : ndarray, shape (c, t)
        Orthonormal basis of trivial motions in command space (columns of ``δ``).
    coeffs : ndarray, shape (7, t)
        The same motions as combinations of the ambient similarity motions
        (:data:`AMBIENT_LABELS`).

    Notes
    -----
    Valid for non-degenerate configurations (Def. 2.2), where the trivial motions of the
    fully actuated framework are exactly the similarities.
    """
    n = fw.n
    T = ambient_trivial_basis(fw)
    off_p, off_o = command_offsets(fw)
    rows_q = []
    pinv_blocks = []
    for i, a in enumerate(fw.actuation):
        for S, r0 in ((a.S_p, 3 * i), (a.S_o, 3 * n + 3 * i)):
            Ti = T[r0:r0 + 3]
            if S.shape[1]:
                Sp = np.linalg.pinv(S)
                rows_q.append(Ti - S @ (Sp @ Ti))
                pinv_blocks.append(Sp @ Ti)
            else:
                rows_q.append(Ti)
                pinv_blocks.append(np.zeros((0, 7)))
    Q = np.vstack(rows_q)
    scale = max(np.linalg.norm(T, 2), 1.0)
    A = _null_space(Q / scale, rtol=1e-9)
    # δ = S^+ T A, gathered in the command order [δ_p..., δ_o...]
    D = np.zeros((fw.c, 7))
    for i in range(n):
        bp, bo = pinv_blocks[2 * i], pinv_blocks[2 * i + 1]
        D[off_p[i]:off_p[i] + bp.shape[0]] = bp
        D[off_o[i]:off_o[i] + bo.shape[0]] = bo
    Dt = D @ A
    if Dt.shape[1]:
        Qd, Rd = np.linalg.qr(Dt)
        return Qd, A
    return Dt, A


def _describe(coeffs: np.ndarray) -> list[str]:
    """Names of the ambient motions that are admissible on their own, and scaling about some
    point if a trivial motion has a scaling component."""
    out = []
    if coeffs.shape[1] == 0:
        return out
    P = coeffs @ np.linalg.pinv(coeffs)
    for k, lab in enumerate(AMBIENT_LABELS):
        e = np.zeros(7)
        e[k] = 1.0
        if np.linalg.norm(P @ e - e) < 1e-8:
            out.append(lab)
    if "scaling" not in out and np.linalg.norm(coeffs[3]) > 1e-8:
        out.append("scaling (about a point other than the centroid)")
    return out


@dataclass(frozen=True)
class RigidityReport:
    """Result of :func:`analyze`. ``to_dict()`` is what ``hmas rigidity --json`` prints."""

    infinitesimally_rigid: bool
    rank: int
    kernel_dim: int
    trivial_dim: int
    n_agents: int
    n_edges: int
    n_commands: int
    nondegenerate: bool
    connected: bool
    method: str
    tolerance: float
    rigidity_index: float
    trivial_basis: np.ndarray = field(repr=False)
    flexible_basis: np.ndarray = field(repr=False)
    trivial_labels: tuple[str, ...] = ()
    reason: str = ""
    rank_complete: int | None = None

    @property
    def flexible_dim(self) -> int:
        """Number of independent non-trivial infinitesimal motions."""
        return int(self.kernel_dim - self.trivial_dim)

    def to_dict(self, with_motions: bool = False) -> dict:
        """JSON-serialisable summary (motions included only if asked)."""
        d = {
            "infinitesimally_rigid": bool(self.infinitesimally_rigid),
            "rank": int(self.rank),
            "kernel_dim": int(self.kernel_dim),
            "trivial_dim": int(self.trivial_dim),
            "flexible_dim": self.flexible_dim,
            "n_agents": int(self.n_agents),
            "n_edges": int(self.n_edges),
            "n_commands": int(self.n_commands),
            "nondegenerate": bool(self.nondegenerate),
            "connected": bool(self.connected),
            "method": self.method,
            "tolerance": float(self.tolerance),
            "rigidity_index": float(self.rigidity_index),
            "trivial_motions": list(self.trivial_labels),
            "reason": self.reason,
        }
        if self.rank_complete is not None:
            d["rank_complete"] = int(self.rank_complete)
        if with_motions:
            d["trivial_basis"] = self.trivial_basis.T.tolist()
            d["flexible_basis"] = self.flexible_basis.T.tolist()
        return d

    def summary(self) -> str:
        """Human-readable multi-line summary."""
        verdict = "infinitesimally bearing RIGID" if self.infinitesimally_rigid else (
            "infinitesimally bearing FLEXIBLE")
        lines = [
            f"framework: {self.n_agents} agents, {self.n_edges} directed edges, "
            f"{self.n_commands} command dofs",
            f"verdict:   {verdict}" + (f" ({self.reason})" if self.reason else ""),
            f"rank B_G = {self.rank}, dim ker B_G = {self.kernel_dim}, "
            f"trivial motions = {self.trivial_dim}, flexible motions = {self.flexible_dim}",
            f"trivial:   {', '.join(self.trivial_labels) or 'none'}",
            f"method:    {self.method} (tolerance {self.tolerance:.2e}), "
            f"rigidity index {self.rigidity_index:.3e}",
        ]
        if self.flexible_dim > 0 and self.flexible_basis.size:
            lines.append("flexible motions (largest components, command index: value):")
            for k in range(min(self.flexible_dim, 3)):
                v = self.flexible_basis[:, k]
                top = np.argsort(-np.abs(v))[:4]
                lines.append("  " + ", ".join(f"[{t}]: {v[t]:+.3f}" for t in top))
        return "\n".join(lines)


def _dense_kernel(B: np.ndarray) -> tuple[int, np.ndarray, float, float]:
    if B.shape[0] == 0:
        return 0, np.eye(B.shape[1]), 0.0, 0.0
    U, s, Vt = np.linalg.svd(B, full_matrices=True)
    tol = (s[0] if s.size else 0.0) * max(B.shape) * np.finfo(float).eps
    rank = int(np.sum(s > tol))
    return rank, Vt[rank:].T, float(tol), (float(s[rank - 1] / s[0]) if rank else 0.0)


def _sparse_kernel(B: sp.csr_matrix, t: int, rel_tol: float) -> tuple[int, np.ndarray, float,
                                                                        float]:
    c = B.shape[1]
    M = (B.T @ B).tocsc()
    lam_max = spla.norm(M, 1)  # upper bound on λ_max, cheap
    if lam_max == 0:
        return c, np.eye(c), 0.0, 0.0
    shift = 1e-7 * lam_max
    tol = rel_tol * lam_max
    k = min(t + 4, c - 1)
    lu = spla.splu((M + shift * sp.identity(c, format="csc")).tocsc())
    op = spla.LinearOperator((c, c), matvec=lu.solve, dtype=float)
    rng = np.random.default_rng(0)
    v0 = rng.standard_normal(c)
    while True:
        vals, vecs = spla.eigsh(M, k=k, sigma=-shift, which="LM", OPinv=op, v0=v0, tol=1e-12)
        order = np.argsort(vals)
        vals, vecs = vals[order], vecs[:, order]
        nz = int(np.sum(vals < tol))
        if nz < k or k >= c - 1:
            break
        k = min(2 * k, c - 1)
    above = vals[vals >= tol]
    index = float(np.sqrt(max(above[0], 0.0) / lam_max)) if above.size else 0.0
    return c - nz, vecs[:, :nz], float(tol), index


def analyze(
    fw: GeneralizedFramework, method: str = "auto", rel_tol: float = 1e-10
) -> RigidityReport:
    """Infinitesimal bearing rigidity analysis of a generalized framework.

    Parameters
    ----------
    fw : GeneralizedFramework
    method : {"auto", "dense", "sparse"}
        Rank method (see module docstring); ``auto`` is dense up to
        :data:`DENSE_MAX_COLUMNS` command dofs.
    rel_tol : float
        Relative eigenvalue tolerance of the sparse method.

    Raises
    ------
    DisconnectedGraphError
        If the sensing graph is not (weakly) connected (Def. 2.1).
    DegenerateGeometryError
        If two agents coincide (bearings undefined).
    """
    if method not in ("auto", "dense", "sparse"):
        raise InvalidConfigError(f"unknown rank method {method!r}; accepted: auto, dense, sparse")
    fw.graph.require_connected()
    reason = []
    nondeg = True
    try:
        check_nondegenerate(fw.positions)
    except DegenerateGeometryError as err:
        if "same position" in str(err):
            raise
        nondeg = False
        reason.append("degenerate: all agents collinear (Def. 2.2)")
    B = rigidity_matrix(fw)
    Tb, coeffs = trivial_motions(fw)
    t = Tb.shape[1]
    use_dense = method == "dense" or (method == "auto" and fw.c <= DENSE_MAX_COLUMNS)
    rank_k = None
    if use_dense:
        rank, K, tol, index = _dense_kernel(B.toarray())
        if fw.n <= DENSE_MAX_AGENTS_FOR_BK:
            BK = rigidity_matrix(fw, fw.graph.complete(), dense=True)
            rank_k, KK, _, _ = _dense_kernel(BK)
            Tb = KK  # the literal kernel of B_K
            t = KK.shape[1]
        mname = "dense"
    else:
        rank, K, tol, index = _sparse_kernel(B, t, rel_tol)
        mname = "sparse"
    kdim = fw.c - rank
    if K.shape[1] and t:
        F = K - Tb @ (Tb.T @ K)
        u, s, _ = np.linalg.svd(F, full_matrices=False)
        F = u[:, s > 1e-8]
    else:
        F = K
    rigid_rank = kdim == t
    if not rigid_rank:
        reason.append(f"{kdim - t} non-trivial infinitesimal motion(s)")
    return RigidityReport(
        infinitesimally_rigid=bool(rigid_rank and nondeg),
        rank=int(rank),
        kernel_dim=int(kdim),
        trivial_dim=int(t),
        n_agents=fw.n,
        n_edges=fw.graph.m,
        n_commands=fw.c,
        nondegenerate=nondeg,
        connected=True,
        method=mname,
        tolerance=tol,
        rigidity_index=index,
        trivial_basis=Tb,
        flexible_basis=F,
        trivial_labels=tuple(_describe(coeffs)),
        reason="; ".join(reason),
        rank_complete=rank_k,
    )


def is_infinitesimally_rigid(fw: GeneralizedFramework, method: str = "auto") -> bool:
    """Shorthand for ``analyze(fw, method).infinitesimally_rigid``."""
    return analyze(fw, method).infinitesimally_rigid


def require_rigid(fw: GeneralizedFramework, what: str = "framework") -> RigidityReport:
    """Analyse and raise :class:`NotRigidError` (saying why) unless IBR."""
    rep = analyze(fw)
    if not rep.infinitesimally_rigid:
        raise NotRigidError(
            f"the {what} is not infinitesimally bearing rigid: {rep.reason}; add sensing edges "
            "or move agents out of the degenerate configuration"
        )
    return rep


def bearing_equivalent(a: GeneralizedFramework, b: GeneralizedFramework,
                       atol: float = 1e-9) -> bool:
    """Def. 2.4: same graph bearings ``b_G(x) = b_G(x')``."""
    return bool(np.allclose(bearings(a), bearings(b, a.graph), atol=atol))


def bearing_congruent(a: GeneralizedFramework, b: GeneralizedFramework,
                      atol: float = 1e-9) -> bool:
    """Def. 2.5: same complete-graph bearings ``b_K(x) = b_K(x')``."""
    K = a.graph.complete()
    return bool(np.allclose(bearings(a, K), bearings(b, K), atol=atol))
