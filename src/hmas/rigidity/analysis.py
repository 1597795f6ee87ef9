"""Infinitesimal bearing rigidity (Def. 2.12), trivial and flexible motions, equivalence.

Two rank methods, chosen by problem size (``method="auto"``):

* ``dense`` (``auto`` up to :data:`DENSE_MAX_COLUMNS` command dofs): SVD of ``B_G`` and
  the kernel of ``B_K`` (the complete graph's matrix, from its Gram matrix); the literal
  comparison of Def. 2.12 (``ker B_K = ker B_G`` iff ``rk B_G = rk B_K`` since
  ``ker B_K ⊆ ker B_G``, Thm. 2.4). Rank tolerance ``σ_max · max(rows, cols) · eps``.
  ``B_K`` is built only up to :data:`DENSE_MAX_AGENTS_FOR_BK` agents; above, the trivial
  motions come from the closed form below.
* ``sparse``: for large frameworks (``B_K`` has ``3 n (n-1)`` rows). The trivial motions
  are computed in closed form: for a non-degenerate configuration the kernel of ``B_K`` in
  body-velocity space is the 7-dimensional similarity algebra (common translation, scaling,
  common rotation), so ``ker B_K = {δ : S δ ∈ span T}``. The kernel of ``B_G`` is found from
  the smallest eigenvalues of the sparse ``B_G^T B_G`` by deflated shift-invert Lanczos;
  an eigenvalue counts as zero when below ``rel_tol · λ_max`` (``rel_tol = 1e-10`` by default,
  i.e. singular values below ``1e-5 σ_max``). ``B^T B + s I`` is factorised once (SuperLU,
  symmetric mode, minimum-degree ordering); small problems (``c <=``
  :data:`SPARSE_DENSE_FALLBACK`) are diagonalised densely with the same tolerance.

The two methods use different thresholds (``~1e-12 σ_max`` and ``1e-5 σ_max``): they agree
on any framework whose smallest non-trivial singular value is far from both, which the test
suite checks on random heterogeneous frameworks; ``RigidityReport.rigidity_index`` says how
far a framework is from losing rigidity.

Def. 2.12 read with the errata: a framework is reported IBR only if it is also
non-degenerate (Def. 2.2); the report says which condition failed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

from hmas.errors import (
    DegenerateGeometryError,
    InvalidConfigError,
    InvalidInputError,
    NotRigidError,
    SolverError,
)
from hmas.rigidity.framework import GeneralizedFramework, coincident_pair, is_collinear
from hmas.rigidity.matrix import bearings, command_labels, command_offsets, rigidity_matrix

__all__ = [
    "RigidityReport",
    "analyze",
    "trivial_motions",
    "ambient_trivial_basis",
    "is_infinitesimally_rigid",
    "require_rigid",
    "bearing_equivalent",
    "bearing_congruent",
    "AMBIENT_LABELS",
    "DENSE_MAX_COLUMNS",
    "DENSE_MAX_AGENTS_FOR_BK",
    "SPARSE_DENSE_FALLBACK",
    "SHIFT_REL",
    "LANCZOS_MAX_BLOCK",
]

AMBIENT_LABELS = (
    "translation x", "translation y", "translation z", "scaling",
    "rotation x", "rotation y", "rotation z",
)
DENSE_MAX_COLUMNS = 600  # dense SVD: 0.5 s at c = 600, 4.5 s at c = 1200 (sparse: 0.05, 0.13 s)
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


def _null_space(A: np.ndarray, atol: float) -> np.ndarray:
    """Orthonormal basis of ``{x : A x ≈ 0}``: right singular vectors with ``σ <= atol``.

    A thin SVD is enough (``A`` is tall, ``(6n, 7)``); the threshold is absolute, so a matrix
    that is zero up to rounding has a full null space (scipy's ``null_space`` uses a threshold
    relative to ``σ_max``, which misreads such a matrix).
    """
    if A.size == 0:
        return np.eye(A.shape[1])
    _, s, Vt = np.linalg.svd(A, full_matrices=False)
    rank = int(np.sum(s > atol))
    return Vt[rank:].T.copy()


def _selection_pinv(S: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """``(S^+, I - S S^+)`` of a 3 x c selection matrix (``c`` may be 0)."""
    if S.shape[1] == 0:
        return np.zeros((0, 3)), np.eye(3)
    Sp = np.linalg.pinv(S)
    return Sp, np.eye(3) - S @ Sp


def trivial_motions(fw: GeneralizedFramework) -> tuple[np.ndarray, np.ndarray]:
    """Trivial infinitesimal motions admissible for every agent's actuation.

    Returns
    -------
    delta_basis : ndarray, shape (c, t)
        Orthonormal basis of trivial motions in command space (columns of ``δ``).
    coeffs : ndarray, shape (7, t)
        The same motions as combinations of the ambient similarity motions
        (:data:`AMBIENT_LABELS`), orthonormal columns.

    Notes
    -----
    Valid for non-degenerate configurations (Def. 2.2), where the trivial motions of the
    fully actuated framework are exactly the similarities. A similarity ``T a`` is admissible
    when every agent's body velocity lies in the range of its selection matrices,
    ``(I - S S^+) T_i a = 0`` (to ``1e-9 ||T||``); then ``δ = S^+ T a``.
    """
    n = fw.n
    T = ambient_trivial_basis(fw)
    off_p, off_o = command_offsets(fw)
    cache: dict[int, tuple] = {}
    Q = np.empty_like(T)
    D = np.zeros((fw.c, 7))
    for i, a in enumerate(fw.actuation):
        key = id(a)
        if key not in cache:
            cache[key] = (_selection_pinv(a.S_p), _selection_pinv(a.S_o))
        (Pp, Np), (Po, No) = cache[key]
        Tp, To = T[3 * i:3 * i + 3], T[3 * n + 3 * i:3 * n + 3 * i + 3]
        Q[3 * i:3 * i + 3] = Np @ Tp
        Q[3 * n + 3 * i:3 * n + 3 * i + 3] = No @ To
        D[off_p[i]:off_p[i] + Pp.shape[0]] = Pp @ Tp
        D[off_o[i]:off_o[i] + Po.shape[0]] = Po @ To
    scale = max(float(np.linalg.norm(T, 2)), 1.0)
    A = _null_space(Q, atol=1e-9 * scale)
    Dt = D @ A
    if Dt.shape[1]:
        Qd, _ = np.linalg.qr(Dt)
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
    rest = coeffs.shape[1] - len(out)
    if rest > 0:  # e.g. a screw motion: a rotation bound to a translation
        out.append(f"{rest} combined similarity motion(s)")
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
    command_labels: tuple[str, ...] = field(default=(), repr=False)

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
            d["command_labels"] = list(self.command_labels)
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
            shown = min(self.flexible_dim, self.flexible_basis.shape[1], 3)
            lines.append("flexible motions (largest command components, unit-norm basis"
                         + (f", first {shown} of {self.flexible_dim}" if shown < self.flexible_dim
                            else "") + "):")
            labels = self.command_labels
            for k in range(shown):
                v = self.flexible_basis[:, k]
                top = np.argsort(-np.abs(v), kind="stable")[:4]
                lines.append(f"  {k + 1}: " + ", ".join(
                    f"{labels[t] if t < len(labels) else f'[{t}]'} {v[t]:+.3f}" for t in top))
        return "\n".join(lines)


def _dense_kernel(B: np.ndarray) -> tuple[int, np.ndarray, float, float]:
    """Rank, kernel basis (c, c - rank), σ threshold and ``σ_min+ / σ_max`` of a dense matrix."""
    r, c = B.shape
    if r == 0 or not np.any(B):
        return 0, np.eye(c), 0.0, 0.0
    # Vt must be complete (c x c); U only needs to be when there are fewer rows than columns
    _, s, Vt = np.linalg.svd(B, full_matrices=r < c)
    tol = float(s[0] * max(B.shape) * np.finfo(float).eps)
    rank = int(np.sum(s > tol))
    return rank, Vt[rank:].T.copy(), tol, (float(s[rank - 1] / s[0]) if rank else 0.0)


def _gram_kernel(BK: sp.csr_matrix, rel_tol: float = 1e-12) -> tuple[int, np.ndarray]:
    """Rank and kernel of the complete graph's ``B_K`` from its ``c x c`` Gram matrix.

    ``B_K`` has ``3 n (n - 1)`` rows, so its SVD costs ``O(n^2 c^2)`` (seconds at n = 70);
    ``B_K^T B_K`` is assembled sparsely and diagonalised in ``O(c^3)``. Eigenvalues below
    ``rel_tol · λ_max`` (singular values below ``1e-6 σ_max``) count as zero. Resolving
    singular values this small is enough here: the trivial motions of a non-degenerate
    framework are exact zeros, and the complete graph's other singular values are O(σ_max).
    """
    G = (BK.T @ BK).toarray()
    c = G.shape[0]
    if c == 0 or not np.any(G):
        return 0, np.eye(c)
    w, V = np.linalg.eigh(G)
    nz = int(np.sum(w < rel_tol * w[-1]))
    return c - nz, V[:, :nz].copy()


SPARSE_DENSE_FALLBACK = 300
"""Below this many command dofs the sparse method diagonalises ``B^T B`` densely."""

SHIFT_REL = 1e-9
"""Shift ``s / λ_max`` of the factorised ``B^T B + s I``: small enough that eigenvalues near
the zero threshold (``1e-10 λ_max``) are well separated from the kernel after inversion
(with 1e-7 a framework with eigenvalues there took 5 s instead of 1.2 s at n = 1000), large
enough (>> c · eps) that the factorisation without pivoting stays positive definite."""

LANCZOS_MAX_BLOCK = 256
"""Above this many wanted eigenpairs per round the sparse method diagonalises densely
(ARPACK's cost grows with the square of the Krylov basis; a kernel this large means a very
flexible framework)."""


def _largest_eigenvalue(M: sp.csc_matrix) -> float:
    """``λ_max`` of the symmetric PSD ``M`` by Lanczos (the 1-norm bound if that fails)."""
    bound = float(spla.norm(M, 1))
    try:
        v0 = np.random.default_rng(1).standard_normal(M.shape[0])
        lam = spla.eigsh(M, k=1, which="LA", tol=1e-8, v0=v0, return_eigenvectors=False)
        return float(max(lam[0], 1e-300)) if lam[0] > 0 else bound
    except spla.ArpackNoConvergence:  # pragma: no cover - Lanczos on PSD rarely fails
        return bound


def _deflated_lanczos(solve, c: int, shift: float, tol: float, t: int
                      ) -> tuple[np.ndarray | None, float]:
    """Kernel of ``M`` from the largest eigenvalues ``ν = 1 / (λ + s)`` of ``(M + s I)^-1``.

    Lanczos (ARPACK) finds a repeated eigenvalue only once in exact arithmetic and may miss
    copies of it in floating point: on flexible frameworks with a kernel of dimension ~60
    it returned 44. So the search is repeated on the operator deflated by the kernel vectors
    found so far, ``(I - V V^T) (M + s I)^-1 (I - V V^T)``, until a round finds no eigenvalue
    below ``tol``; the remaining kernel vectors, if any, would be its dominant eigenvectors.

    Returns the kernel basis ``V`` (orthonormal, ``c x nz``) and the smallest eigenvalue seen
    above ``tol``; ``V`` is None when the kernel exceeds half the space or needs rounds of
    more than :data:`LANCZOS_MAX_BLOCK` eigenpairs (then the caller diagonalises densely).
    """
    rng = np.random.default_rng(0)
    V = np.zeros((c, 0))
    k = min(max(t + 4, 8), c - 1)
    lam_above = np.inf
    while True:
        def matvec(x, V=V):
            x = np.ravel(x)
            if V.shape[1]:
                x = x - V @ (V.T @ x)
            y = solve(x)
            return y - V @ (V.T @ y) if V.shape[1] else y

        op = spla.LinearOperator((c, c), matvec=matvec, dtype=float)
        v0 = rng.standard_normal(c)
        v0 -= V @ (V.T @ v0)
        try:
            nu, vecs = spla.eigsh(op, k=k, which="LA", v0=v0, tol=1e-12)
        except spla.ArpackNoConvergence as err:  # pragma: no cover
            raise SolverError(
                f"Lanczos did not converge for {k} eigenpairs of (B^T B + s I)^-1; try "
                "method='dense' for frameworks of up to a few thousand command dofs"
            ) from err
        with np.errstate(divide="ignore"):
            lam = np.where(nu > 1e-300, 1.0 / np.maximum(nu, 1e-300) - shift, np.inf)
        zero = lam < tol
        pos = lam[~zero]
        if pos.size:
            lam_above = min(lam_above, float(pos.min()))
        if not zero.any():
            return V, lam_above
        new = vecs[:, zero]
        new -= V @ (V.T @ new)
        new, _ = np.linalg.qr(new)
        V = np.hstack([V, new])
        # all wanted eigenvalues were zero: more may follow, ask for more; otherwise a small
        # confirmation round (a missed kernel vector would be the dominant eigenvector)
        k = min(2 * k, c - 1) if zero.all() else min(2, c - 1)
        if V.shape[1] > c // 2 or k > LANCZOS_MAX_BLOCK:
            return None, lam_above


def _sparse_kernel(B: sp.csr_matrix, t: int, rel_tol: float
                   ) -> tuple[int, np.ndarray, float, float]:
    """Rank and kernel of a sparse ``B`` from the smallest eigenpairs of ``M = B^T B``.

    ``M + s I`` (``s =`` :data:`SHIFT_REL` ``λ_max``) is symmetric positive definite, so it
    is factorised without pivoting in symmetric mode with a minimum-degree ordering of ``M``
    (SuperLU's ``MMD_AT_PLUS_A``): on the 1000-agent benchmark this is ~20x faster than the default
    COLAMD column ordering, which ignores the symmetry. Lanczos on ``(M + s I)^-1``, deflated
    round after round (:func:`_deflated_lanczos`), returns the eigenvalues nearest ``-s``; the
    kernel is the eigenvectors with ``λ < rel_tol · λ_max``.
    Returns the rank, the kernel basis, the singular-value threshold ``sqrt(rel_tol λ_max)``
    and the rigidity index ``sqrt(λ_min+ / λ_max)``.
    """
    c = B.shape[1]
    M = (B.T @ B).tocsc()
    M.eliminate_zeros()
    if M.nnz == 0:
        return 0, np.eye(c), 0.0, 0.0
    if c <= SPARSE_DENSE_FALLBACK:
        vals, vecs = np.linalg.eigh(M.toarray())
        lam_max = float(vals[-1])
        tol = rel_tol * lam_max
    else:
        lam_max = _largest_eigenvalue(M)
        tol = rel_tol * lam_max
        shift = SHIFT_REL * lam_max
        try:
            lu = spla.splu((M + shift * sp.identity(c, format="csc")).tocsc(),
                           permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                           options={"SymmetricMode": True})
        except RuntimeError as err:  # pragma: no cover - SPD matrices factorise
            raise SolverError(f"sparse factorisation of B^T B failed: {err}") from err
        V, lam_above = _deflated_lanczos(lu.solve, c, shift, tol, t)
        if V is not None:
            index = float(np.sqrt(max(lam_above, 0.0) / lam_max)) if np.isfinite(
                lam_above) else 0.0
            return c - V.shape[1], V, float(np.sqrt(tol)), index
        vals, vecs = np.linalg.eigh(M.toarray())  # huge kernel: the dense route is safer
    nz = int(np.sum(vals < tol))
    above = vals[vals >= tol]
    index = float(np.sqrt(max(above[0], 0.0) / lam_max)) if above.size else 0.0
    return c - nz, vecs[:, :nz].copy(), float(np.sqrt(tol)), index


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
        Relative eigenvalue tolerance of the sparse method (eigenvalues of ``B^T B`` below
        ``rel_tol · λ_max`` count as zero).

    Returns
    -------
    RigidityReport
        ``tolerance`` is the singular-value threshold used for the rank; ``rigidity_index``
        is ``σ_min+ / σ_max`` of ``B_G`` (smallest non-zero over largest singular value).

    Raises
    ------
    DisconnectedGraphError
        If the sensing graph is not (weakly) connected (Def. 2.1).
    DegenerateGeometryError
        If two agents coincide (bearings undefined).
    """
    if method not in ("auto", "dense", "sparse"):
        raise InvalidConfigError(f"unknown rank method {method!r}; accepted: auto, dense, sparse")
    if not (np.isfinite(rel_tol) and 0.0 < rel_tol < 1.0):
        raise InvalidConfigError(f"rel_tol must be in (0, 1), got {rel_tol!r}")
    fw.graph.require_connected()
    pair = coincident_pair(fw.positions)
    if pair is not None:
        i, j = pair
        raise DegenerateGeometryError(
            f"agents {i} ({fw.names[i]}) and {j} ({fw.names[j]}) are at the same position "
            f"{np.round(fw.positions[i], 6).tolist()}; bearings need distinct positions "
            "(Def. 2.2)"
        )
    reason = []
    nondeg = not is_collinear(fw.positions)
    if not nondeg:
        reason.append("degenerate: fewer than 3 agents (Def. 2.13)" if fw.n < 3 else
                      "degenerate: all agents collinear (Def. 2.2)")
    B = rigidity_matrix(fw)
    Tb, coeffs = trivial_motions(fw)
    t = Tb.shape[1]
    use_dense = method == "dense" or (method == "auto" and fw.c <= DENSE_MAX_COLUMNS)
    rank_k = None
    if use_dense:
        rank, K, tol, index = _dense_kernel(B.toarray())
        if fw.n <= DENSE_MAX_AGENTS_FOR_BK:
            rank_k, KK = _gram_kernel(rigidity_matrix(fw, fw.graph.complete()))
            Tb = KK  # the literal kernel of B_K
            t = KK.shape[1]
        mname = "dense"
    else:
        rank, K, tol, index = _sparse_kernel(B, t, rel_tol)
        mname = "sparse"
    kdim = fw.c - rank
    nflex = max(kdim - t, 0)
    if nflex and K.shape[1]:
        # the part of ker B_G orthogonal to the trivial motions
        F = K - Tb @ (Tb.T @ K) if t else K
        u, _, _ = np.linalg.svd(F, full_matrices=False)
        F = u[:, :nflex].copy()
    else:
        F = np.zeros((fw.c, 0))
    rigid_rank = kdim == t
    if kdim > t:
        reason.append(f"{kdim - t} non-trivial infinitesimal motion(s)")
    elif kdim < t:  # cannot happen in exact arithmetic (ker B_K ⊆ ker B_G)
        reason.append(f"numerically inconsistent: dim ker B_G = {kdim} < {t} trivial motions "
                      "(ill-conditioned framework; try method='dense')")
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
        trivial_labels=tuple(_describe(coeffs)) + (
            (f"{t - coeffs.shape[1]} more of the degenerate configuration",)
            if t > coeffs.shape[1] else ()),
        reason="; ".join(reason),
        rank_complete=rank_k,
        command_labels=command_labels(fw),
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


def _check_same_agents(a: GeneralizedFramework, b: GeneralizedFramework) -> None:
    if a.n != b.n:
        raise InvalidInputError(
            f"bearing equivalence/congruence compares frameworks on the same agents; got "
            f"{a.n} and {b.n} agents"
        )


def bearing_equivalent(a: GeneralizedFramework, b: GeneralizedFramework,
                       atol: float = 1e-9) -> bool:
    """Def. 2.4: same bearings on ``a``'s graph, ``b_G(x) = b_G(x')`` (local frames).

    ``b`` is evaluated on ``a.graph`` whatever its own graph is.
    """
    _check_same_agents(a, b)
    return bool(np.allclose(bearings(a), bearings(b, a.graph), atol=atol))


def bearing_congruent(a: GeneralizedFramework, b: GeneralizedFramework,
                      atol: float = 1e-9) -> bool:
    """Def. 2.5: same complete-graph bearings ``b_K(x) = b_K(x')`` (the same shape)."""
    _check_same_agents(a, b)
    K = a.graph.complete()
    return bool(np.allclose(bearings(a, K), bearings(b, K), atol=atol))
