"""Infinitesimal bearing rigidity (Def. 2.12), trivial and flexible motions, equivalence.

One tolerance
-------------
Every numerical decision uses one relative tolerance ``rel_tol`` (default
:data:`RANK_RTOL` ``= 1e-7``), made absolute and scale-aware with the largest singular value
of ``B_G`` (bearing rigidity matrices scale as 1 / distance, so the verdict does not change
when the framework is scaled):

* rank of ``B_G``: singular values ``σ <= τ = rel_tol · σ_max(B_G)`` are zero;
* trivial motions: the kernel of the complete graph's ``B_K`` with the *same absolute* ``τ``
  (``method="dense"``, up to :data:`DENSE_MAX_AGENTS_FOR_BK` agents), else the similarity
  motions in closed form (exact for a non-degenerate framework, see :func:`trivial_motions`);
* degeneracy (Def. 2.2): the agents are collinear when the second singular value of their
  centred positions is ``<= rel_tol`` times the first (:func:`collinearity_ratio`), or when
  ``B_K`` has more than the similarity motions in its kernel at ``τ``.

The trivial motions are removed exactly before the rank of ``B_G`` is counted (the SVD of
``B_G (I - T T^T)``, or Lanczos deflated by ``T``), so ``kernel_dim >= trivial_dim`` always
(also: rows of ``B_G`` are rows of ``B_K``, so ``σ_k(B_G) <= σ_k(B_K)`` and with one absolute
``τ`` the two counts cannot cross). ``sv_margin`` is the factor by which the deciding
singular values (the smallest counted non-zero, the largest counted zero beyond the
trivial motions, those of ``B_K``) and the collinearity ratio stay away from the threshold;
``near_degenerate`` is True when it is below :data:`NEAR_FACTOR` ``= 100``: the verdict may then
change with a small change of the positions or of ``rel_tol``. Example: R² points (0, 0),
(1, 0), (2, 3e-6) are non-degenerate at ``rel_tol = 1e-7`` (trivial_dim 3: two translations
and the scaling) but near-degenerate (margin 8.7); at 1e-8 off the line they are collinear.

Two rank methods, chosen by problem size (``method="auto"``):

* ``dense`` (``auto`` up to :data:`DENSE_MAX_COLUMNS` command dofs, accepted up to
  :data:`DENSE_METHOD_MAX_COLUMNS`): SVD of ``B_G (I - T T^T)``; with ``B_K`` built, the literal
  comparison of Def. 2.12.
* ``sparse``: dense SVD up to :data:`SPARSE_DENSE_FALLBACK` command dofs, else the smallest
  eigenvalues of ``B_G^T B_G`` (eigenvalue threshold ``τ²``) by deflated shift-invert Lanczos
  on a SuperLU factorisation of ``B^T B + s I``. Squaring limits what it resolves to about
  ``3e-8 σ_max`` (the default ``τ`` is three times larger). Its cost grows with the fill-in of
  the factorisation: about linearly on near-neighbour sensing graphs (10^4 agents in ~20 s),
  about as ``c^2.7`` on random graphs (4 s at 6 000 command dofs, 85 s at 18 000). On
  degenerate frameworks the sparse method counts only the similarity motions as trivial (the
  verdict, "degenerate", is the same).
* ``certificate`` (tried first by ``sparse``/``auto`` from :data:`CERTIFICATE_MIN_COLUMNS`
  command dofs, bearings only, all agents fully actuated): a local proof of rigidity in
  ``O(m)`` (:func:`_local_certificate`: rigid seed clusters grown agent by agent and merged,
  every local rank test at a threshold at least the global ``τ``). Sufficient, not
  necessary: without local rigid structure (random graphs) it gives no verdict and the global
  method runs; a flexible framework always goes to the global method. It does not compute
  the global smallest singular value (``rigidity_index`` is NaN). Frameworks the certificate
  does not prove are refused above :data:`SPARSE_MAX_COLUMNS` command dofs, and every
  framework above :data:`CERTIFICATE_MAX_COLUMNS`, with a message that names the limit.

Def. 2.12 read with the errata: a framework is reported IBR only if it is also
non-degenerate (Def. 2.2); the report says which condition failed.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp
import scipy.sparse.csgraph  # noqa: F401 - sp.csgraph
import scipy.sparse.linalg as spla

from hmas.errors import (
    DegenerateGeometryError,
    DisconnectedGraphError,
    InvalidConfigError,
    InvalidInputError,
    NotRigidError,
    SolverError,
)
from hmas.geometry.so3 import skew
from hmas.rigidity.framework import GeneralizedFramework, coincident_pair
from hmas.rigidity.matrix import (
    _actuation_groups,
    bearings,
    command_labels,
    command_offsets,
    edge_geometry,
    rigidity_matrix,
)

__all__ = [
    "RigidityReport",
    "admissible_motions",
    "analyze",
    "trivial_motions",
    "ambient_trivial_basis",
    "is_infinitesimally_rigid",
    "require_rigid",
    "bearing_equivalent",
    "bearing_congruent",
    "AMBIENT_LABELS",
    "RANK_RTOL",
    "NEAR_FACTOR",
    "collinearity_ratio",
    "check_problem_size",
    "DENSE_MAX_COLUMNS",
    "DENSE_METHOD_MAX_COLUMNS",
    "SPARSE_MAX_COLUMNS",
    "DENSE_MAX_AGENTS_FOR_BK",
    "SPARSE_DENSE_FALLBACK",
    "SHIFT_REL",
    "LANCZOS_MAX_BLOCK",
    "CERTIFICATE_MIN_COLUMNS",
    "CERTIFICATE_MAX_COLUMNS",
    "CERTIFICATE_SEED_MAX",
    "CERTIFICATE_SEED_TRIES",
]

AMBIENT_LABELS = (
    "translation x", "translation y", "translation z", "scaling",
    "rotation x", "rotation y", "rotation z",
)
RANK_RTOL = 1e-7
"""The one relative tolerance of the analysis (see the module docstring)."""

NEAR_FACTOR = 100.0
"""``near_degenerate`` when a deciding quantity is within this factor of the tolerance."""

DENSE_MAX_COLUMNS = 600  # dense SVD: 0.5 s at c = 600, 4.5 s at c = 1200 (sparse: 0.05, 0.13 s)
DENSE_MAX_AGENTS_FOR_BK = 80


def _require_framework(fw, where: str) -> None:
    if not isinstance(fw, GeneralizedFramework):
        raise InvalidInputError(f"{where} needs a GeneralizedFramework, got {type(fw).__name__}")


def ambient_trivial_basis(fw: GeneralizedFramework) -> np.ndarray:
    """The 7 similarity motions as body velocities ``u`` (6n, 7), world axes, about the centroid.

    Columns: translations along world x, y, z; scaling; rotations about world x, y, z.
    """
    _require_framework(fw, "ambient_trivial_basis")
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


def collinearity_ratio(positions: np.ndarray) -> float:
    """``σ_2 / σ_1`` of the centred ``(n, 3)`` positions: 0 on a line, scale-free.

    The agents count as collinear (degenerate, Def. 2.2) when it is ``<= RANK_RTOL``.
    """
    p = np.asarray(positions, dtype=float)
    if len(p) < 3:
        return 0.0
    s = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
    return float(s[1] / s[0]) if s[0] > 0 else 0.0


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
    _require_framework(fw, "trivial_motions")
    return admissible_motions(fw, ambient_trivial_basis(fw))


def admissible_motions(fw: GeneralizedFramework, T: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """The motions in the span of the body velocities ``T`` (6n, t0) that every agent's
    selection matrices admit.

    Returns an orthonormal basis ``(c, t)`` of them in command space and their coefficients
    ``(t0, t)`` on the columns of ``T`` (orthonormal columns); see :func:`trivial_motions`.
    """
    n = fw.n
    off_p, off_o = command_offsets(fw)
    t0 = T.shape[1]
    Q = np.empty_like(T)
    D = np.zeros((fw.c, t0))
    Tp, To = T[:3 * n].reshape(n, 3, t0), T[3 * n:].reshape(n, 3, t0)
    Qp, Qo = Q[:3 * n].reshape(n, 3, t0), Q[3 * n:].reshape(n, 3, t0)
    for a, idx in _actuation_groups(fw):  # one einsum per actuation, not per agent
        (Pp, Np), (Po, No) = _selection_pinv(a.S_p), _selection_pinv(a.S_o)
        Qp[idx] = np.einsum("rk,nkt->nrt", Np, Tp[idx])
        Qo[idx] = np.einsum("rk,nkt->nrt", No, To[idx])
        for P_, off, Tx in ((Pp, off_p, Tp), (Po, off_o, To)):
            if P_.shape[0]:
                rows = (off[idx][:, None] + np.arange(P_.shape[0])[None, :]).ravel()
                D[rows] = np.einsum("rk,nkt->nrt", P_, Tx[idx]).reshape(-1, t0)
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
    rel_tol: float = 0.0
    sv_margin: float = float("inf")
    rows_by_measure: dict = field(default_factory=dict)
    framework: GeneralizedFramework | None = field(default=None, repr=False, compare=False)

    def redundant_edges(self) -> list[dict] | None:
        """Measurements whose removal keeps the framework infinitesimally rigid.

        Each entry is ``{"measure": "bearing" | "distance" | "angle", "agents": [i, j(, k)]}``;
        ``[]`` when the framework is not rigid (nothing can be removed). Computed on first call
        by re-analysing the framework without each measurement in turn (same method and
        tolerance), then cached; None when that is too costly (more than
        :data:`REDUNDANT_MAX_MEASUREMENTS` measurements or more than
        :data:`DENSE_MAX_COLUMNS` command dofs) or the report has no framework attached.
        """
        cached = self.__dict__.get("_redundant_cache", False)
        if cached is not False:
            return cached
        out = _redundant_measurements(self)
        object.__setattr__(self, "_redundant_cache", out)
        return out

    @property
    def near_degenerate(self) -> bool:
        """True when the verdict is within a factor :data:`NEAR_FACTOR` of the tolerance: a
        deciding singular value (or the collinearity ratio) lies between ``τ / NEAR_FACTOR``
        and ``τ · NEAR_FACTOR``, so a small change of the positions or of ``rel_tol`` may
        change the verdict."""
        return bool(self.sv_margin < NEAR_FACTOR)

    @property
    def flexible_dim(self) -> int:
        """Number of independent non-trivial infinitesimal motions."""
        return int(self.kernel_dim - self.trivial_dim)

    def to_dict(self, with_motions: bool = False) -> dict:
        """JSON-serialisable summary (motions included only if asked).

        ``rows_by_measure`` gives the rows of the (generalized) rigidity matrix each
        measurement kind contributes; ``redundant_edges`` is :meth:`redundant_edges`.
        """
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
            "rigidity_index": (float(self.rigidity_index) if np.isfinite(self.rigidity_index)
                               else None),
            "rel_tol": float(self.rel_tol),
            "near_degenerate": self.near_degenerate,
            "sv_margin": None if not np.isfinite(self.sv_margin) else float(self.sv_margin),
            "trivial_motions": list(self.trivial_labels),
            "reason": self.reason,
            "rows_by_measure": {k: int(v) for k, v in self.rows_by_measure.items()},
            "redundant_edges": self.redundant_edges(),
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
        kinds = [k for k, v in self.rows_by_measure.items() if v] or ["bearing"]
        what = "bearing" if kinds == ["bearing"] else " + ".join(kinds)
        verdict = f"infinitesimally {what} RIGID" if self.infinitesimally_rigid else (
            f"infinitesimally {what} FLEXIBLE")
        lines = [
            f"framework: {self.n_agents} agents, {self.n_edges} directed edges, "
            f"{self.n_commands} command dofs",
            f"verdict:   {verdict}" + (f" ({self.reason})" if self.reason else ""),
            f"rank B_G = {self.rank}, dim ker B_G = {self.kernel_dim}, "
            f"trivial motions = {self.trivial_dim}, flexible motions = {self.flexible_dim}",
            f"trivial:   {', '.join(self.trivial_labels) or 'none'}",
            f"method:    {self.method} (tolerance {self.tolerance:.2e} = {self.rel_tol:.0e} "
            f"sigma_max), rigidity index " + (
                f"{self.rigidity_index:.3e}" if np.isfinite(self.rigidity_index) else
                "not computed (local certificate)"),
        ]
        if self.near_degenerate:
            lines.append(
                f"WARNING:   near-degenerate: a deciding singular value is within a factor "
                f"{self.sv_margin:.3g} of the tolerance (< {NEAR_FACTOR:g}); the verdict may "
                "change with small changes of the positions")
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


def check_problem_size(n_agents: int, n_commands: int, method: str = "auto") -> bool:
    """Refuse, before any work, a problem larger than ``method`` accepts.

    Returns True when ``method`` (``auto`` resolved by size) is the dense one. ``hmas
    rigidity`` calls it on the counts of a file before building the framework.

    Raises
    ------
    InvalidConfigError
        Above :data:`DENSE_METHOD_MAX_COLUMNS` (dense) or :data:`SPARSE_MAX_COLUMNS` command
        dofs, naming the limit and the reason.
    """
    use_dense = method == "dense" or (method == "auto" and n_commands <= DENSE_MAX_COLUMNS)
    if use_dense and n_commands > DENSE_METHOD_MAX_COLUMNS:
        raise InvalidConfigError(
            f"method='dense' on {n_commands} command dofs: accepted up to "
            f"{DENSE_METHOD_MAX_COLUMNS} (the c x c SVD needs "
            f"~{3 * 8 * n_commands**2 / 1e9:.1f} GB and O(c^3) time); use method='sparse' or "
            "'auto'")
    if not use_dense and n_commands > CERTIFICATE_MAX_COLUMNS:
        raise InvalidConfigError(
            f"{n_agents} agents with {n_commands} command dofs is too large: the rigidity "
            f"analysis accepts up to {CERTIFICATE_MAX_COLUMNS} command dofs with the local "
            f"certificate (about {CERTIFICATE_MAX_COLUMNS // 6} fully actuated agents) and up "
            f"to {SPARSE_MAX_COLUMNS} with the global sparse method, whose factorisation of "
            "B^T B fills in; analyse sub-formations separately")
    return use_dense


def _too_large_for_global(n: int, c: int, why: str) -> str:
    """Message of the refusal of a framework the certificate did not prove (``why``)."""
    return (f"{n} agents with {c} command dofs: the local certificate gives no verdict "
            f"({why}; it needs bearings only, fully actuated agents and local rigid "
            f"structure such as near-neighbour sensing), and the global sparse method accepts "
            f"up to {SPARSE_MAX_COLUMNS} command dofs (its factorisation of B^T B fills in); "
            "analyse sub-formations separately")


def _svd_kernel(A: np.ndarray, tau: float) -> tuple[int, np.ndarray, np.ndarray]:
    """Rank (singular values above the absolute ``tau``), kernel basis and all singular values
    (descending, length ``c``) of a dense matrix."""
    r, c = A.shape
    if r == 0 or not np.any(A):
        return 0, np.eye(c), np.zeros(c)
    if r > 2 * c:  # tall (B_K): the SVD of the triangular factor has the same values, cheaper
        A = np.linalg.qr(A, mode="r")
    _, s, Vt = np.linalg.svd(A, full_matrices=True)
    s = np.concatenate([s, np.zeros(c - s.size)])
    rank = int(np.sum(s > tau))
    return rank, Vt[rank:].T.copy(), s


def _margin(sv: np.ndarray, tau: float, skip: int = 0) -> float:
    """Factor by which the singular values ``sv`` (all of them, any order) stay away from the
    threshold ``tau``: ``min(σ_nonzero,min / τ, τ / σ_zero,max)``, ignoring the ``skip``
    smallest (motions deflated exactly, e.g. the trivial ones). ``inf`` if nothing is near."""
    v = np.sort(np.asarray(sv, dtype=float))[skip:]
    if tau <= 0 or v.size == 0:
        return float("inf")
    above, below = v[v > tau], v[v <= tau]
    m = float("inf")
    if above.size:
        m = min(m, float(above[0]) / tau)
    if below.size and below[-1] > 0:
        m = min(m, tau / float(below[-1]))
    return m


SPARSE_DENSE_FALLBACK = 300
"""Below this many command dofs the sparse method uses the dense SVD (same tolerance)."""

SHIFT_REL = 1e-9
"""Shift ``s / λ_max`` of the factorised ``B^T B + s I``: small enough that eigenvalues near
the zero threshold are well separated from the kernel after inversion (with 1e-7 a framework
with eigenvalues there took 5 s instead of 1.2 s at n = 1000), large enough (>> c · eps)
that the factorisation without pivoting stays positive definite."""

LANCZOS_MAX_BLOCK = 256
"""Above this many wanted eigenpairs per round the sparse method diagonalises densely
(ARPACK's cost grows with the square of the Krylov basis; a kernel this large means a very
flexible framework)."""

SPARSE_MAX_COLUMNS = 100_000
"""Largest number of command dofs the global sparse method accepts (about 16 000 fully
actuated agents). Its cost is the fill-in of the factorisation of ``B^T B``: on sensing
graphs between near neighbours it grows faster than linearly (10^4 agents with 6 nearest
neighbours, 60 000 dofs: about 80 s on a loaded 2-core machine, where the local certificate
needs seconds), on random graphs without small separators about as ``c^2.7`` (4 s at 6 000
dofs, 85 s at 18 000). Larger frameworks are analysed only when the local certificate proves
them rigid; otherwise they are refused (10^5 agents would need hours and far more than 2 GB
here)."""

DENSE_METHOD_MAX_COLUMNS = 3000
"""Largest ``method="dense"`` problem: its SVD takes O(rows c^2) time and the dense ``B``
``3 m c`` doubles (about 10 s and 1 GB at c = 3000)."""


def _largest_eigenvalue(M: sp.csc_matrix) -> float:
    """``λ_max`` of the symmetric PSD ``M`` by Lanczos (the 1-norm bound if that fails)."""
    bound = float(spla.norm(M, 1))
    try:
        v0 = np.random.default_rng(1).standard_normal(M.shape[0])
        lam = spla.eigsh(M, k=1, which="LA", tol=1e-8, v0=v0, return_eigenvectors=False)
        return float(max(lam[0], 1e-300)) if lam[0] > 0 else bound
    except spla.ArpackNoConvergence:  # pragma: no cover - Lanczos on PSD rarely fails
        return bound


def _deflated_lanczos(solve, c: int, shift: float, tol: float, V0: np.ndarray
                      ) -> tuple[np.ndarray | None, float, float]:
    """Kernel of ``M`` beyond ``V0`` from the largest eigenvalues ``ν = 1 / (λ + s)`` of
    ``(M + s I)^-1``.

    ``V0`` (orthonormal) are kernel vectors known exactly (the trivial motions); the search
    runs on the operator deflated by them and by the kernel vectors found so far,
    ``(I - V V^T) (M + s I)^-1 (I - V V^T)``. Lanczos (ARPACK) finds a repeated eigenvalue
    only once in exact arithmetic and may miss copies of it in floating point (on flexible
    frameworks with a kernel of dimension ~60 it returned 44), so rounds repeat until one
    finds no eigenvalue below ``tol``.

    Returns the found kernel basis ``V`` (orthonormal, orthogonal to ``V0``), the smallest
    eigenvalue seen above ``tol`` and the largest one counted as zero; ``V`` is None when the
    kernel exceeds half the space or needs rounds of more than :data:`LANCZOS_MAX_BLOCK`
    eigenpairs (then the caller diagonalises densely).
    """
    rng = np.random.default_rng(0)
    t = V0.shape[1]
    V = V0.copy()
    k = min(8, c - 1 - t)
    lam_above, lam_zero = np.inf, 0.0
    if k < 1:
        return None, lam_above, lam_zero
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
                f"Lanczos did not converge for {k} eigenpairs of (B^T B + s I)^-1 (c = {c} "
                "command dofs)") from err
        with np.errstate(divide="ignore"):
            lam = np.where(nu > 1e-300, 1.0 / np.maximum(nu, 1e-300) - shift, np.inf)
        zero = lam < tol
        pos = lam[~zero]
        if pos.size:
            lam_above = min(lam_above, float(pos.min()))
        if not zero.any():
            return V[:, t:], lam_above, lam_zero
        lam_zero = max(lam_zero, float(lam[zero].max()))
        new = vecs[:, zero]
        new -= V @ (V.T @ new)
        new, _ = np.linalg.qr(new)
        V = np.hstack([V, new])
        # all wanted eigenvalues were zero: more may follow, ask for more; otherwise a small
        # confirmation round (a missed kernel vector would be the dominant eigenvector)
        k = min(2 * k, c - 1 - V.shape[1]) if zero.all() else min(2, c - 1 - V.shape[1])
        if V.shape[1] - t > c // 2 or k > LANCZOS_MAX_BLOCK or k < 1:
            return None, lam_above, lam_zero


def _sparse_kernel(B: sp.csr_matrix, Tb: np.ndarray, rtol: float
                   ) -> tuple[int, np.ndarray, float, float, float]:
    """Rank and kernel of a sparse ``B`` whose kernel contains the orthonormal ``Tb``.

    Up to :data:`SPARSE_DENSE_FALLBACK` command dofs: the dense SVD of ``B (I - T T^T)``.
    Above: ``M = B^T B``; ``M + s I`` (``s =`` :data:`SHIFT_REL` ``λ_max``) is symmetric
    positive definite, so it is factorised without pivoting in symmetric mode with a
    minimum-degree ordering (SuperLU's ``MMD_AT_PLUS_A``; ~20x faster than COLAMD on the
    1000-agent benchmark); deflated Lanczos on ``(M + s I)^-1`` (:func:`_deflated_lanczos`)
    starting from ``Tb`` returns the other eigenvectors with ``λ <= τ²``, ``τ = rtol σ_max``.

    Returns the rank, a kernel basis (``Tb`` and the others), ``τ``, the rigidity index
    ``σ_min+ / σ_max`` and the singular-value margin (see :func:`_margin`).
    """
    c = B.shape[1]
    t = Tb.shape[1]
    if c <= SPARSE_DENSE_FALLBACK:
        Bd = B.toarray()
        smax = float(np.linalg.norm(Bd, 2)) if Bd.size else 0.0
        tau = rtol * smax
        rank, K, sv = _svd_kernel(_project_out(Bd, Tb), tau)
        pos = sv[sv > tau]
        index = float(pos[-1] / smax) if pos.size and smax > 0 else 0.0
        return rank, K, tau, index, _margin(sv, tau, skip=t)
    M = (B.T @ B).tocsc()
    M.eliminate_zeros()
    if M.nnz == 0:
        return 0, np.eye(c), 0.0, 0.0, float("inf")
    lam_max = _largest_eigenvalue(M)
    tau = rtol * float(np.sqrt(lam_max))
    tol = tau * tau
    shift = SHIFT_REL * lam_max
    try:
        lu = spla.splu((M + shift * sp.identity(c, format="csc")).tocsc(),
                       permc_spec="MMD_AT_PLUS_A", diag_pivot_thresh=0.0,
                       options={"SymmetricMode": True})
    except (RuntimeError, MemoryError) as err:  # pragma: no cover - SPD matrices factorise
        raise SolverError(f"sparse factorisation of B^T B failed ({c} command dofs): "
                          f"{err}") from err
    V, lam_above, lam_zero = _deflated_lanczos(lu.solve, c, shift, tol, Tb)
    if V is not None:
        index = float(np.sqrt(max(lam_above, 0.0) / lam_max)) if np.isfinite(
            lam_above) else 0.0
        margin = float("inf")
        if np.isfinite(lam_above):
            margin = min(margin, float(np.sqrt(max(lam_above, 0.0))) / tau)
        if lam_zero > 0:
            margin = min(margin, tau / float(np.sqrt(lam_zero)))
        return c - t - V.shape[1], np.hstack([Tb, V]), tau, index, margin
    if c > DENSE_METHOD_MAX_COLUMNS:
        raise SolverError(
            f"the kernel of this framework is too large for the sparse search (more than "
            f"{LANCZOS_MAX_BLOCK} flexible motions per round) and {c} command dofs are too "
            f"many for the dense fallback (<= {DENSE_METHOD_MAX_COLUMNS}); the framework is "
            "far from rigid: add sensing edges")
    Bd = _project_out(B, Tb)  # huge kernel: the dense route is safer
    rank, K, sv = _svd_kernel(Bd, tau)
    pos = sv[sv > tau]
    smax = float(np.sqrt(lam_max))
    index = float(pos[-1] / smax) if pos.size else 0.0
    return rank, K, tau, index, _margin(sv, tau, skip=t)


def _project_out(B, Tb: np.ndarray) -> np.ndarray:
    """Dense ``B (I - T T^T)``: ``B`` with the (orthonormal) trivial motions ``T`` removed, so
    that they are exact kernel vectors whatever the tolerance (``dim ker >= t`` always)."""
    Bd = B.toarray() if sp.issparse(B) else np.asarray(B)
    if Tb.shape[1] == 0:
        return Bd
    return Bd - (Bd @ Tb) @ Tb.T


def _distinct_and_nondegenerate(fw: GeneralizedFramework, rtol: float, need: str
                                ) -> tuple[bool, list[float]]:
    """Raise on coincident agents; return (not collinear, [collinearity margin])."""
    pair = coincident_pair(fw.positions)
    if pair is not None:
        i, j = pair
        raise DegenerateGeometryError(
            f"agents {i} ({fw.names[i]}) and {j} ({fw.names[j]}) are at the same position "
            f"{np.round(fw.positions[i], 6).tolist()}; {need} distinct positions (Def. 2.2)")
    col_ratio = collinearity_ratio(fw.positions)
    nondeg = fw.n >= 3 and col_ratio > rtol
    margins = [col_ratio / rtol if col_ratio > rtol else (
        rtol / col_ratio if col_ratio > 0 else float("inf"))] if fw.n >= 3 else []
    return nondeg, margins


# --------------------------------------------------------------------------- local certificate

CERTIFICATE_MIN_COLUMNS = 3000
"""``method="sparse"`` (and ``auto``) tries the local certificate first from this many
command dofs (below it the global method is fast enough)."""

CERTIFICATE_MAX_COLUMNS = 1_200_000
"""Largest problem (command dofs) the local certificate accepts (2 x 10^5 fully actuated
agents); above :data:`SPARSE_MAX_COLUMNS` only frameworks it certifies can be analysed."""

CERTIFICATE_SEED_MAX = 60
"""Largest seed sub-framework (agents) analysed densely by the certificate."""

CERTIFICATE_SEED_TRIES = 8
"""The certificate gives up after ``4 x`` this many seeds that are not rigid."""


def _certificate_applies(fw: GeneralizedFramework) -> bool:
    """Bearing-only sensing and every agent fully actuated (``c_p = c_o = 3``)."""
    if fw.sensing is not None and not fw.sensing.empty:
        return False
    return all(a.c_p == 3 and a.c_o == 3 for a, _ in _actuation_groups(fw))


def _edge_blocks(fw: GeneralizedFramework) -> tuple[np.ndarray, np.ndarray]:
    """Rows of ``B_G`` edge by edge on the commands of each endpoint: ``(blk_i, blk_j)``,
    each (m, 3, 6) (``[δ_p, δ_o]`` of the sensing agent ``i`` / the sensed agent ``j``), the
    blocks of :func:`hmas.rigidity.matrix.rigidity_matrix` without building the matrix.
    Fully actuated agents only."""
    E = fw.graph.edges
    i, j = E[:, 0], E[:, 1]
    R = fw.rotations
    b, d = edge_geometry(E, fw.positions, R)
    Pd = (np.eye(3) - b[:, :, None] * b[:, None, :]) / d[:, None, None]
    Sp = np.empty((fw.n, 3, 3))
    So = np.empty((fw.n, 3, 3))
    for a, idx in _actuation_groups(fw):
        Sp[idx], So[idx] = a.S_p, a.S_o
    blk_i = np.zeros((len(E), 3, 6))
    blk_j = np.zeros((len(E), 3, 6))
    blk_i[:, :, :3] = -Pd @ Sp[i]
    blk_i[:, :, 3:] = skew(b) @ So[i]
    blk_j[:, :, :3] = Pd @ (np.swapaxes(R[i], 1, 2) @ R[j]) @ Sp[j]
    return blk_i, blk_j


def _sigma_max_bound(fw: GeneralizedFramework, blk_i: np.ndarray, blk_j: np.ndarray) -> float:
    """``sqrt(||B||_1 ||B||_inf) >= σ_max(B_G)`` from the edge blocks (O(m))."""
    E = fw.graph.edges
    col = np.zeros((fw.n, 6))
    np.add.at(col, E[:, 0], np.abs(blk_i).sum(axis=1))
    np.add.at(col, E[:, 1], np.abs(blk_j).sum(axis=1))
    row = np.abs(blk_i).sum(axis=2) + np.abs(blk_j).sum(axis=2)
    return float(np.sqrt(col.max() * row.max())) if len(E) else 0.0


def _group_sv(E: np.ndarray, blk_i: np.ndarray, blk_j: np.ndarray, members: np.ndarray,
              n: int, edges: np.ndarray) -> np.ndarray:
    """Singular values (ascending, missing rows counted as zeros) of the rows of ``edges`` on
    the commands of ``members`` (the other agents' commands held at zero)."""
    loc = np.full(n, -1)
    loc[members] = np.arange(members.size)
    A = np.zeros((3 * edges.size, 6 * members.size))
    r = 3 * np.arange(edges.size)
    for blk, end in ((blk_i, E[edges, 0]), (blk_j, E[edges, 1])):
        li = loc[end]
        for k in np.flatnonzero(li >= 0):
            A[r[k]:r[k] + 3, 6 * li[k]:6 * li[k] + 6] = blk[edges[k]]
    sv = np.linalg.svd(A, compute_uv=False) if A.size else np.zeros(0)
    return np.sort(np.concatenate([sv, np.zeros(max(A.shape[1] - sv.size, 0))]))


def _incident(E: np.ndarray, n: int) -> tuple[np.ndarray, np.ndarray]:
    """CSR-like incidence: edges touching agent ``a`` are ``eid[ptr[a]:ptr[a + 1]]``."""
    ends = np.concatenate([E[:, 0], E[:, 1]])
    eid = np.concatenate([np.arange(len(E))] * 2)
    order = np.argsort(ends, kind="stable")
    ptr = np.concatenate([[0], np.cumsum(np.bincount(ends, minlength=n))])
    return eid[order], ptr


def _seed_piece(E: np.ndarray, eid: np.ndarray, ptr: np.ndarray, s: int, n: int,
                free: np.ndarray) -> np.ndarray:
    """Free agents near ``s``: its neighbours and the agents with >= 3 edges into them,
    pruned of agents with fewer than 2 out-edges or 3 edges inside (at most
    :data:`CERTIFICATE_SEED_MAX`)."""
    def nbrs(a):
        e = eid[ptr[a]:ptr[a + 1]]
        o = np.where(E[e, 0] == a, E[e, 1], E[e, 0])
        return o[free[o]]

    ball = np.unique(np.concatenate([[s], nbrs(s)]))
    inb = np.zeros(n, bool)
    inb[ball] = True
    near = np.concatenate([nbrs(a) for a in ball])
    cnt = np.bincount(near[~inb[near]], minlength=n)
    extra = np.flatnonzero(cnt >= 3)
    extra = extra[np.argsort(-cnt[extra], kind="stable")][:max(CERTIFICATE_SEED_MAX - ball.size,
                                                               0)]
    inp = inb.copy()
    inp[extra] = True
    while True:
        inside = inp[E[:, 0]] & inp[E[:, 1]]
        outd = np.bincount(E[inside, 0], minlength=n)
        deg = outd + np.bincount(E[inside, 1], minlength=n)
        bad = inp & ((outd < 2) | (deg < 3))
        if not bad.any():
            return np.flatnonzero(inp)
        inp[bad] = False


def _grow(E, eid, ptr, Gi, Gj, cl, k, start, tau2, Gacc) -> float:
    """Add to cluster ``k`` (labels ``cl``, -1 = no cluster) every free agent whose edges into
    it have full column rank on its own commands (6 x 6 Gram eigenvalue ``> τ²``), starting
    from the members ``start``; returns the smallest accepted ``sqrt(λ) / τ``."""
    n = cl.size
    touched: list[np.ndarray] = []
    margin = np.inf
    new = start
    while new.size:
        mark = np.zeros(n, bool)
        mark[new] = True
        e = (np.unique(np.concatenate([eid[ptr[a]:ptr[a + 1]] for a in new]))
             if new.size < 64 else np.flatnonzero(mark[E[:, 0]] | mark[E[:, 1]]))
        ci, cj = cl[E[e, 0]], cl[E[e, 1]]
        to_j = e[(ci == k) & (cj < 0)]  # sensed agent j free, sensing agent i in k
        to_i = e[(cj == k) & (ci < 0)]
        np.add.at(Gacc, E[to_j, 1], Gj[to_j])
        np.add.at(Gacc, E[to_i, 0], Gi[to_i])
        cand = np.unique(np.concatenate([E[to_j, 1], E[to_i, 0]]))
        touched.append(cand)
        if cand.size == 0:
            break
        lam = np.linalg.eigvalsh(Gacc[cand])[:, 0]
        ok = lam > tau2
        new = cand[ok]
        if new.size:
            margin = min(margin, float(np.sqrt(lam[ok].min() / tau2)))
            cl[new] = k
    for t in touched:  # reset for the next cluster
        Gacc[t] = 0.0
    return margin


def _enough_equations(E: np.ndarray, piece: np.ndarray) -> bool:
    """At least 3 agents and ``2 m >= 6 a - 7`` on the edges inside ``piece`` (``a`` agents)."""
    if piece.size < 3:
        return False
    inp = np.zeros(int(max(E.max(), piece.max())) + 1, bool)
    inp[piece] = True
    return 2 * int(np.sum(inp[E[:, 0]] & inp[E[:, 1]])) >= 6 * piece.size - 7


def _local_certificate(fw: GeneralizedFramework, rtol: float
                       ) -> tuple[float, float, int] | None:
    """Prove infinitesimal rigidity by local rank tests, or return None (no verdict).

    Clusters are grown and merged; each is a set ``C`` of agents on which every motion of
    the framework is a similarity:

    * a *seed* (a few dozen agents, :data:`CERTIFICATE_SEED_MAX`) whose dense rigidity
      matrix has exactly the 7 similarity motions in its kernel;
    * an agent joins ``C`` when the rows of its edges into ``C``, on its own commands, have
      full column rank. Proof: all agents are fully actuated, so every similarity is a motion
      of the whole framework; subtract from a motion ``δ`` the similarity it has on ``C``;
      the rest vanishes on ``C``, so the rows of the edges between ``C`` and the new agent
      act on the new agent's commands alone, and full column rank forces them to zero;
    * two clusters merge when the rows of the edges between them have full column rank on
      the 7 similarity parameters of one of them (relative to the other), same argument.

    When one cluster holds every agent, every motion is a similarity: the framework is IBR
    (non-degeneracy is checked separately). Rank decisions use ``τ = rel_tol ·
    sqrt(||B||_1 ||B||_∞)``, a bound above ``rel_tol σ_max(B_G)``, so each local test is at
    least as strict as the global threshold on its block (single agents: the eigenvalues of
    the 6 x 6 Gram matrix of their rows, ``> τ²``). The certificate is sufficient, not
    necessary: on frameworks without local rigid structure (random expander graphs) it stops
    and returns None, and the caller runs the global method.

    Returns ``(τ, margin, clusters merged)`` or None.
    """
    n = fw.n
    E = fw.graph.edges
    if n < 3 or len(E) == 0:
        return None
    eid, ptr = _incident(E, n)
    deg = np.diff(ptr)
    # structural pre-test, before any numerics: some seed of the best connected agents must
    # have at least as many bearing equations (2 per edge) as non-trivial unknowns (6 a - 7)
    free0 = np.ones(n, bool)
    if not any(_enough_equations(E, _seed_piece(E, eid, ptr, int(s), n, free0))
               for s in np.argsort(-deg, kind="stable")[:CERTIFICATE_SEED_TRIES]):
        return None
    blk_i, blk_j = _edge_blocks(fw)
    tau = rtol * _sigma_max_bound(fw, blk_i, blk_j)
    if tau <= 0:
        return None
    Gi = Gj = Gacc = None  # built when the first seed is rigid (random graphs have none)
    tau2 = tau * tau
    cl = np.full(n, -1)
    margin = np.inf
    k = 0
    tried = np.zeros(n, bool)
    fails = 0
    while (cl < 0).any() and fails < 4 * CERTIFICATE_SEED_TRIES:
        free = np.flatnonzero((cl < 0) & ~tried)
        if free.size == 0:
            break
        s = int(free[np.argmax(deg[free])])
        tried[s] = True
        piece = _seed_piece(E, eid, ptr, s, n, cl < 0)
        if piece.size < 3 or collinearity_ratio(fw.positions[piece]) <= rtol:
            fails += 1
            continue
        inp = np.zeros(n, bool)
        inp[piece] = True
        edges = np.flatnonzero(inp[E[:, 0]] & inp[E[:, 1]])
        sv = _group_sv(E, blk_i, blk_j, piece, n, edges)
        if not (sv.size > 7 and sv[6] <= tau < sv[7]):
            fails += 1
            continue
        cl[piece] = k
        margin = min(margin, sv[7] / tau)
        if Gi is None:
            Gi = np.swapaxes(blk_i, 1, 2) @ blk_i
            Gj = np.swapaxes(blk_j, 1, 2) @ blk_j
            Gacc = np.zeros((n, 6, 6))
        margin = min(margin, _grow(E, eid, ptr, Gi, Gj, cl, k, piece, tau2, Gacc))
        k += 1
    if (cl < 0).any() or k == 0:
        return None
    merged = _merge_clusters(fw, E, blk_i, blk_j, cl, k, tau)
    if merged is None:
        return None
    return tau, float(min(margin, merged[0])), merged[1]


def _merge_clusters(fw: GeneralizedFramework, E: np.ndarray, blk_i: np.ndarray,
                    blk_j: np.ndarray, cl: np.ndarray, k: int, tau: float
                    ) -> tuple[float, int] | None:
    """Merge the ``k`` clusters of ``cl`` (see :func:`_local_certificate`) into one, or None."""
    if k == 1:
        return np.inf, 0
    n = fw.n
    T = ambient_trivial_basis(fw)  # body velocities = commands (S = I for "uav"); general S:
    Tag = np.concatenate([T[:3 * n].reshape(n, 3, 7), T[3 * n:].reshape(n, 3, 7)], axis=1)
    for a, idx in _actuation_groups(fw):  # δ = S^-1 u for invertible 3 x 3 selections
        Tag[idx, :3] = np.linalg.solve(a.S_p, Tag[idx, :3])
        Tag[idx, 3:] = np.linalg.solve(a.S_o, Tag[idx, 3:])
    parent = np.arange(k)
    margin = np.inf
    merges = 0
    changed = True
    while changed:
        changed = False
        root = parent[cl]
        ci, cj = root[E[:, 0]], root[E[:, 1]]
        cross = np.flatnonzero(ci != cj)
        if cross.size == 0:
            break
        pairs = np.unique(np.column_stack([np.minimum(ci[cross], cj[cross]),
                                           np.maximum(ci[cross], cj[cross])]), axis=0)
        for a, b in pairs:
            if parent[a] != a or parent[b] != b:
                continue  # merged in this pass already; retried in the next
            members = np.flatnonzero(root == b)
            Q, _ = np.linalg.qr(Tag[members].reshape(-1, 7))  # orthonormal similarities on b
            loc = np.full(n, -1)
            loc[members] = np.arange(members.size)
            e = cross[((ci[cross] == a) & (cj[cross] == b)) | ((ci[cross] == b) &
                                                                (cj[cross] == a))]
            Qa = Q.reshape(members.size, 6, 7)
            on_j = cj[e] == b  # the sensed agent is in b: its block is blk_j
            A = np.where(on_j[:, None, None], blk_j[e] @ Qa[loc[E[e, 1]].clip(0)],
                         blk_i[e] @ Qa[loc[E[e, 0]].clip(0)]).reshape(-1, 7)
            sv = np.linalg.svd(A, compute_uv=False)
            if sv.size == 7 and sv[-1] > tau:
                parent[b] = a
                margin = min(margin, float(sv[-1] / tau))
                merges += 1
                changed = True
        parent = parent[parent]  # one level suffices: roots only point to roots here
        while np.any(parent[parent] != parent):
            parent = parent[parent]
    roots = np.unique(parent[cl])
    return (margin, merges) if roots.size == 1 else None


def _flexible_basis(K: np.ndarray, Tb: np.ndarray, nflex: int, c: int) -> np.ndarray:
    """Orthonormal ``(c, nflex)`` basis of the kernel ``K`` beyond the trivial motions ``Tb``."""
    if nflex <= 0:
        return np.zeros((c, 0))
    F = K - Tb @ (Tb.T @ K) if Tb.shape[1] else K
    u, _, _ = np.linalg.svd(F, full_matrices=False)
    return u[:, :nflex].copy()


def analyze(
    fw: GeneralizedFramework, method: str = "auto", rel_tol: float | None = None
) -> RigidityReport:
    """Infinitesimal bearing rigidity analysis of a generalized framework.

    Parameters
    ----------
    fw : GeneralizedFramework
    method : {"auto", "dense", "sparse"}
        Rank method (see module docstring); ``auto`` is dense up to
        :data:`DENSE_MAX_COLUMNS` command dofs.
    rel_tol : float, optional
        The one relative tolerance (default :data:`RANK_RTOL`): a singular value of ``B_G``
        or ``B_K`` counts as zero when ``σ <= rel_tol · σ_max(B_G)``, and the agents are
        collinear (degenerate) when the second singular value of their centred positions is
        ``<= rel_tol`` times the first.

    Returns
    -------
    RigidityReport
        ``tolerance`` is the absolute singular-value threshold ``τ``; ``rigidity_index`` is
        ``σ_min+ / σ_max`` of ``B_G`` beyond the trivial motions; ``sv_margin`` the factor by
        which the deciding singular values (and the collinearity ratio) stay away from the
        threshold, and ``near_degenerate`` is True when it is below :data:`NEAR_FACTOR`.

    Raises
    ------
    DisconnectedGraphError
        If the sensing graph is not (weakly) connected (Def. 2.1).
    DegenerateGeometryError
        If two agents coincide (bearings undefined).
    InvalidInputError
        If ``fw`` is not a :class:`GeneralizedFramework`.
    InvalidConfigError
        On an unknown method, a tolerance outside (0, 1e-2], or a problem larger than the
        method accepts (:data:`DENSE_METHOD_MAX_COLUMNS`, :data:`SPARSE_MAX_COLUMNS`).
    """
    _require_framework(fw, "analyze")
    if method not in ("auto", "dense", "sparse"):
        raise InvalidConfigError(f"unknown rank method {method!r}; accepted: auto, dense, sparse")
    rtol = RANK_RTOL if rel_tol is None else rel_tol
    if isinstance(rtol, bool) or not isinstance(rtol, (int, float, np.floating)) or not (
            np.isfinite(rtol) and 0.0 < rtol <= 1e-2):
        raise InvalidConfigError(f"rel_tol must be a number in (0, 1e-2], got {rel_tol!r}")
    rtol = float(rtol)
    c = fw.c
    use_dense = check_problem_size(fw.n, c, method)
    if fw.sensing is not None and not fw.sensing.empty:
        if not use_dense and c > SPARSE_MAX_COLUMNS:
            raise InvalidConfigError(_too_large_for_global(fw.n, c, "distance/angle sensing"))
        return _analyze_mixed(fw, use_dense, rtol)
    fw.graph.require_connected()
    reason: list[str] = []
    nondeg, margins = _distinct_and_nondegenerate(fw, rtol, "bearings need")
    cert = None
    if not use_dense and nondeg and c >= CERTIFICATE_MIN_COLUMNS and \
            _certificate_applies(fw):
        cert = _local_certificate(fw, rtol)
    if cert is None and not use_dense and c > SPARSE_MAX_COLUMNS:
        raise InvalidConfigError(_too_large_for_global(fw.n, c, "no proof found"))
    Tb, coeffs = trivial_motions(fw)
    rank_k = None
    if cert is not None:
        tau, cmargin, _ = cert
        t = Tb.shape[1]
        return RigidityReport(
            infinitesimally_rigid=True, rank=c - t, kernel_dim=t, trivial_dim=t,
            n_agents=fw.n, n_edges=fw.graph.m, n_commands=c, nondegenerate=True,
            connected=True, method="certificate", tolerance=float(tau),
            rigidity_index=float("nan"), trivial_basis=Tb, flexible_basis=np.zeros((c, 0)),
            trivial_labels=tuple(_describe(coeffs)), reason="", rank_complete=None,
            command_labels=command_labels(fw), rel_tol=rtol,
            sv_margin=float(min(margins + [cmargin])), rows_by_measure={"bearing": 3 * fw.graph.m},
            framework=fw)
    B = rigidity_matrix(fw)
    if use_dense:
        Bd = B.toarray()
        smax = float(np.linalg.norm(Bd, 2)) if Bd.size else 0.0
        tau = rtol * smax
        if fw.n <= DENSE_MAX_AGENTS_FOR_BK:
            # the literal kernel of B_K, with the same absolute threshold as B_G: rows of B_G
            # are rows of B_K, so σ_k(B_G) <= σ_k(B_K) and the counts can never cross
            rank_k, KK, sK = _svd_kernel(rigidity_matrix(fw, fw.graph.complete(), dense=True),
                                         tau)
            margins.append(_margin(sK, tau, skip=coeffs.shape[1]))
            if KK.shape[1] > Tb.shape[1] and nondeg:
                nondeg = False
                reason.append("degenerate: B_K has more than the similarity motions in its "
                              "kernel at this tolerance (nearly collinear agents, Def. 2.2)")
            Tb = KK
        t = Tb.shape[1]
        rank, K, sv = _svd_kernel(_project_out(Bd, Tb), tau)
        margins.append(_margin(sv, tau, skip=t))
        pos = sv[sv > tau]
        index = float(pos[-1] / smax) if pos.size and smax > 0 else 0.0
        mname = "dense"
    else:
        t = Tb.shape[1]
        rank, K, tau, index, margin = _sparse_kernel(B, Tb, rtol)
        margins.append(margin)
        mname = "sparse"
    if not nondeg and not reason:
        reason.append("degenerate: fewer than 3 agents (Def. 2.13)" if fw.n < 3 else
                      "degenerate: all agents collinear (Def. 2.2)")
    kdim = c - rank
    nflex = kdim - t  # >= 0 by construction: the trivial motions are removed exactly
    F = _flexible_basis(K, Tb, nflex, c)
    if nflex > 0:
        reason.append(f"{nflex} non-trivial infinitesimal motion(s)")
    margin = float(min(margins)) if margins else float("inf")
    return RigidityReport(
        infinitesimally_rigid=bool(nflex == 0 and nondeg),
        rank=int(rank),
        kernel_dim=int(kdim),
        trivial_dim=int(t),
        n_agents=fw.n,
        n_edges=fw.graph.m,
        n_commands=c,
        nondegenerate=bool(nondeg),
        connected=True,
        method=mname,
        tolerance=float(tau),
        rigidity_index=float(index),
        trivial_basis=Tb,
        flexible_basis=F,
        trivial_labels=tuple(_describe(coeffs)) + (
            (f"{t - coeffs.shape[1]} more of the degenerate configuration",)
            if t > coeffs.shape[1] else ()),
        reason="; ".join(reason),
        rank_complete=rank_k,
        command_labels=command_labels(fw),
        rel_tol=rtol,
        sv_margin=margin,
        rows_by_measure={"bearing": 3 * fw.graph.m},
        framework=fw,
    )


REDUNDANT_MAX_MEASUREMENTS = 200
"""Above this many measurements :meth:`RigidityReport.redundant_edges` is not computed."""


def _redundant_measurements(rep: RigidityReport) -> list[dict] | None:
    from hmas.rigidity.mixed import measurement_list, sensing_of, without_measurement

    fw = rep.framework
    if fw is None:
        return None
    if not rep.infinitesimally_rigid:
        return []
    meas = measurement_list(fw)
    if len(meas) > REDUNDANT_MAX_MEASUREMENTS or fw.c > DENSE_MAX_COLUMNS:
        return None
    from hmas.rigidity.mixed import mixed_rigidity_matrix

    s = sensing_of(fw)
    rows = {"bearing": fw.graph.edges, "distance": s.distance_edges, "angle": s.angle_edges,
            "heading": s.heading_edges}
    counts = {"bearing": fw.graph.m, "distance": s.m_distance, "angle": s.m_angle,
              "heading": s.m_heading}
    # Removing rows keeps the rank iff the self-stresses (left kernel W of B (I - T T^T) at
    # the report's tolerance) restricted to those rows have full row rank: rank(B_-e) =
    # rank(B) - |e| + rank(W_e). While the kinds present (so the trivial motions) stay the
    # same, the same rank means still rigid (rigid implies connected).
    M, sl = mixed_rigidity_matrix(fw, dense=True)
    U, sv, _ = np.linalg.svd(_project_out(M, rep.trivial_basis), full_matrices=True)
    W = U[:, int(np.sum(sv > rep.tolerance)):]
    width = {"bearing": 3, "distance": 1, "angle": 1, "heading": 1}
    out = []
    for kind, k in meas:
        if counts[kind] > 1:
            r0 = sl[kind].start + width[kind] * k
            We = W[r0:r0 + width[kind]]
            ok = bool(We.shape[1] >= We.shape[0] and
                      np.linalg.svd(We, compute_uv=False).min() > np.sqrt(rep.rel_tol))
        else:
            try:
                ok = analyze(without_measurement(fw, kind, k), method=rep.method,
                             rel_tol=rep.rel_tol).infinitesimally_rigid
            except (DisconnectedGraphError, InvalidConfigError):
                ok = False  # e.g. the last edge to an agent, or no measurement left
        if ok:
            out.append({"measure": kind, "agents": [int(v) for v in rows[kind][k]]})
    return out


def _analyze_mixed(fw: GeneralizedFramework, use_dense: bool, rtol: float) -> RigidityReport:
    """:func:`analyze` of a framework with distance and/or angle measurements (same tolerance
    rules; trivial motions of :func:`hmas.rigidity.mixed.mixed_trivial_motions`)."""
    from hmas.rigidity.mixed import (
        _ambient_mixed_basis,
        measurement_list,
        measures_present,
        mixed_rigidity_matrix,
        union_graph,
    )

    union_graph(fw).require_connected()
    reason: list[str] = []
    nondeg, margins = _distinct_and_nondegenerate(fw, rtol,
                                                  "bearings, distances and angles need")
    B, rows = mixed_rigidity_matrix(fw)
    kinds = measures_present(fw)
    Tb, coeffs = admissible_motions(fw, _ambient_mixed_basis(fw, kinds))
    t = Tb.shape[1]
    if use_dense:
        Bd = B.toarray()
        smax = float(np.linalg.norm(Bd, 2)) if Bd.size else 0.0
        tau = rtol * smax
        rank, K, sv = _svd_kernel(_project_out(Bd, Tb), tau)
        margins.append(_margin(sv, tau, skip=t))
        pos = sv[sv > tau]
        index = float(pos[-1] / smax) if pos.size and smax > 0 else 0.0
        mname = "dense"
    else:
        rank, K, tau, index, margin = _sparse_kernel(B, Tb, rtol)
        margins.append(margin)
        mname = "sparse"
    if not nondeg:
        reason.append("degenerate: fewer than 3 agents (Def. 2.13)" if fw.n < 3 else
                      "degenerate: all agents collinear (Def. 2.2)")
    kdim = fw.c - rank
    nflex = kdim - t
    F = _flexible_basis(K, Tb, nflex, fw.c)
    if nflex > 0:
        reason.append(f"{nflex} non-trivial infinitesimal motion(s)")
    keep = [0, 1, 2] + ([] if "distance" in kinds else [3]) + [4, 5, 6]
    if "bearing" in kinds:
        c7 = np.zeros((7, coeffs.shape[1]))
        c7[keep] = coeffs
        labels = _describe(c7)
    else:  # positions move rigidly (or by a similarity); every attitude is free
        Tpos = ambient_trivial_basis(fw)[:, keep]
        Tpos[3 * fw.n:] = 0.0
        _, cpos = admissible_motions(fw, Tpos)
        c7 = np.zeros((7, cpos.shape[1]))
        c7[keep] = cpos
        labels = [f"{lab} (positions)" for lab in _describe(c7)]
        n_att = t - cpos.shape[1]
        if n_att and "heading" in kinds:
            labels.append(f"{n_att} common rotation(s) of the frames (headings, no bearings)")
        elif n_att:
            labels.append(f"{n_att} attitude rotation(s) of single agents (no bearings)")
    return RigidityReport(
        infinitesimally_rigid=bool(nflex == 0 and nondeg),
        rank=int(rank),
        kernel_dim=int(kdim),
        trivial_dim=int(t),
        n_agents=fw.n,
        n_edges=len(measurement_list(fw)),
        n_commands=fw.c,
        nondegenerate=bool(nondeg),
        connected=True,
        method=mname,
        tolerance=float(tau),
        rigidity_index=float(index),
        trivial_basis=Tb,
        flexible_basis=F,
        trivial_labels=tuple(labels),
        reason="; ".join(reason),
        rank_complete=None,
        command_labels=command_labels(fw),
        rel_tol=rtol,
        sv_margin=float(min(margins)) if margins else float("inf"),
        rows_by_measure={k: rows[k].stop - rows[k].start for k in rows},
        framework=fw,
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
    _require_framework(a, "bearing equivalence/congruence")
    _require_framework(b, "bearing equivalence/congruence")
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
