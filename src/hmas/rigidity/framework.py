"""Agents, actuation (selection matrices) and generalized frameworks (Def. 2.13).

Every agent lives in R³×S³; what it can do is given by its selection matrices
``S_p ∈ R^{3×c_p}`` (body linear velocity ``v = S_p δ_p``) and ``S_o ∈ R^{3×c_o}`` (body
angular velocity ``ω = S_o δ_o``), (2.7). The classic domains of Fig. 2.2 are special cases:

========  ==============  ==================  ===================
domain    kind            S_p                 S_o
========  ==============  ==================  ===================
R2        ``point2``      [e1 e2]             (none)
SE2       ``ugv``         [e1 e2]             e3     (Example 2.1)
R3        ``point3``      I3                  (none)
R3xS1     ``uav_4dof``    I3                  e3     (Example 2.2)
R3xS3     ``uav``         I3                  I3     (fully actuated)
========  ==============  ==================  ===================
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from scipy.spatial import cKDTree

from hmas.errors import DegenerateGeometryError, InvalidConfigError, InvalidInputError
from hmas.geometry.quaternion import is_unit_quaternion, quat_from_axis_angle, quat_to_rotation
from hmas.rigidity.graph import MixedSensing, SensingGraph

__all__ = [
    "AGENT_KINDS",
    "DOMAIN_KINDS",
    "Actuation",
    "GeneralizedFramework",
    "MAX_COORDINATE",
    "actuation_of",
    "check_nondegenerate",
    "coincident_pair",
    "is_collinear",
]

_I3 = np.eye(3)
_E12 = np.eye(3)[:, :2]
_E3 = np.eye(3)[:, 2:]
_NONE = np.zeros((3, 0))

#: Largest accepted |coordinate| of a position [m]: squared distances stay finite in float64.
MAX_COORDINATE = 1e100


@dataclass(frozen=True)
class Actuation:
    """Selection matrices of one agent: ``v = S_p δ_p``, ``ω = S_o δ_o`` (body frame)."""

    S_p: np.ndarray
    S_o: np.ndarray
    kind: str = "custom"

    def __post_init__(self) -> None:
        for name in ("S_p", "S_o"):
            S = np.asarray(getattr(self, name), dtype=float)
            if S.ndim == 1:
                S = S.reshape(3, -1) if S.size else np.zeros((3, 0))
            if S.ndim != 2 or S.shape[0] != 3 or S.shape[1] > 3:
                raise InvalidInputError(
                    f"{name} must be a 3 x c matrix with 0 <= c <= 3, got shape {S.shape}"
                )
            if not np.all(np.isfinite(S)):
                raise InvalidInputError(f"{name} contains NaN or inf")
            if S.shape[1] and np.linalg.matrix_rank(S) < S.shape[1]:
                raise InvalidInputError(f"{name} must have full column rank (independent columns)")
            S.setflags(write=False)
            object.__setattr__(self, name, S)
        if self.S_p.shape[1] == 0:
            raise InvalidInputError("S_p needs at least one column: an agent must be able to move")

    @property
    def c_p(self) -> int:
        """Translational controllable dofs."""
        return int(self.S_p.shape[1])

    @property
    def c_o(self) -> int:
        """Rotational controllable dofs."""
        return int(self.S_o.shape[1])


AGENT_KINDS: dict[str, Actuation] = {
    "point2": Actuation(_E12, _NONE, "point2"),
    "ugv": Actuation(_E12, _E3, "ugv"),
    "point3": Actuation(_I3, _NONE, "point3"),
    "uav_4dof": Actuation(_I3, _E3, "uav_4dof"),
    "uav": Actuation(_I3, _I3, "uav"),
}
"""Named actuation models; see the module docstring."""

DOMAIN_KINDS: dict[str, str] = {
    "R2": "point2",
    "SE2": "ugv",
    "R2xS1": "ugv",
    "R3": "point3",
    "R3xS1": "uav_4dof",
    "R3xS3": "uav",
    "SE3": "uav",
}
"""Domain names of Fig. 2.2 and the agent kind that realises each."""


def actuation_of(spec: str | Actuation | Mapping) -> Actuation:
    """Resolve an agent kind name, a domain name, an :class:`Actuation` or ``{"S_p", "S_o"}``."""
    if isinstance(spec, Actuation):
        return spec
    if isinstance(spec, str):
        key = DOMAIN_KINDS.get(spec, spec)
        if key not in AGENT_KINDS:
            raise InvalidConfigError(
                f"unknown agent kind {spec!r}; accepted kinds: {sorted(AGENT_KINDS)}, "
                f"domains: {sorted(DOMAIN_KINDS)}, or explicit S_p/S_o matrices"
            )
        return AGENT_KINDS[key]
    if isinstance(spec, Mapping):
        unknown = sorted(set(map(str, spec)) - {"S_p", "S_o"})
        if unknown:
            raise InvalidConfigError(
                f"unknown key(s) {unknown} in a custom agent; accepted: 'S_p' (3 x c_p) and "
                "'S_o' (3 x c_o), or give a kind name instead of the mapping")
        if "S_p" not in spec:
            raise InvalidConfigError("a custom agent needs an 'S_p' matrix (3 x c_p); 'S_o' "
                                     "alone is not accepted")
        mats = {}
        for key in ("S_p", "S_o"):
            try:
                mats[key] = np.asarray(spec.get(key, np.zeros((3, 0))), dtype=float)
            except (TypeError, ValueError) as err:
                raise InvalidConfigError(
                    f"{key} must be a 3 x c matrix of numbers (a list of 3 rows), got "
                    f"{spec.get(key)!r}"
                ) from err
        if mats["S_o"].size == 0:
            mats["S_o"] = np.zeros((3, 0))
        return Actuation(mats["S_p"], mats["S_o"], "custom")
    raise InvalidConfigError(f"cannot interpret agent actuation {spec!r}")


def _scale(p: np.ndarray) -> float:
    return max(float(np.max(np.ptp(p, axis=0))) if len(p) else 0.0, 1.0)


def coincident_pair(positions, tol: float = 1e-9) -> tuple[int, int] | None:
    """The first pair ``(i, j)``, ``i < j``, of agents closer than ``tol · scale``, or None.

    ``scale`` is the largest coordinate extent of the configuration (at least 1 m). Uses a
    k-d tree (nearest neighbour of every agent), so it costs ``O(n log n)``.

    Parameters
    ----------
    positions : array_like, shape (n, 3)
        Agent positions [m].
    tol : float
        Relative distance below which two agents count as coincident.
    """
    p = np.asarray(positions, dtype=float)
    n = len(p)
    if n < 2:
        return None
    dist, idx = cKDTree(p).query(p, k=2)
    close = np.flatnonzero(dist[:, 1] <= tol * _scale(p))
    if close.size == 0:
        return None
    i = int(close[0])
    # with exact duplicates the tree may list the twin first and the point itself second
    j = int(idx[i, 1]) if int(idx[i, 1]) != i else int(idx[i, 0])
    return (min(i, j), max(i, j))


def is_collinear(positions, tol: float = 1e-9) -> bool:
    """True if all agents lie on one line (centred position matrix of rank <= 1, Def. 2.2).

    The second singular value of the centred ``(n, 3)`` position matrix is compared with
    ``tol`` times the first.
    """
    p = np.asarray(positions, dtype=float)
    if len(p) < 3:
        return True
    s = np.linalg.svd(p - p.mean(axis=0), compute_uv=False)
    return bool(s[1] <= tol * max(s[0], 1e-300))


def check_nondegenerate(positions: np.ndarray, tol: float = 1e-9) -> None:
    """Def. 2.2: agents at distinct positions and not all collinear.

    Raises
    ------
    DegenerateGeometryError
        Naming the two coincident agents, or saying that all are collinear.
    """
    p = np.asarray(positions, dtype=float)
    pair = coincident_pair(p, tol)
    if pair is not None:
        i, j = pair
        raise DegenerateGeometryError(
            f"agents {i} and {j} are at the same position {p[i].round(6).tolist()}; a "
            "non-degenerate formation needs distinct positions (Def. 2.2)"
        )
    if len(p) >= 2 and is_collinear(p, tol):
        raise DegenerateGeometryError(
            "all agents are collinear (position matrix of rank 1); a non-degenerate "
            "formation needs agents not all on one line (Def. 2.2)"
        )


@dataclass(frozen=True)
class GeneralizedFramework:
    """A generalized framework ``(G, x, H)`` of Def. 2.13.

    Parameters
    ----------
    graph : SensingGraph
        Directed sensing graph.
    positions : ndarray, shape (n, 3)
        Agent positions ``p_i`` in the world frame [m].
    quaternions : ndarray, shape (n, 4)
        Unit quaternions ``q_i = [w, x, y, z]`` of body frame w.r.t. world.
    actuation : tuple of Actuation, length n
        Selection matrices of each agent (its instantaneous variation domain).
    names : tuple of str, optional
        Agent labels used in messages and reports.
    sensing : MixedSensing, optional
        Distance, angle and relative-heading measurements beside the bearings of ``graph``
        (heterogeneous sensing, :mod:`hmas.rigidity.mixed`); None (the default) means
        bearings only. A heading edge on an agent without rotational dof raises
        :class:`~hmas.errors.InvalidInputError`.
    """

    graph: SensingGraph
    positions: np.ndarray
    quaternions: np.ndarray
    actuation: tuple[Actuation, ...]
    names: tuple[str, ...] = field(default=())
    sensing: MixedSensing | None = None

    def __post_init__(self) -> None:
        n = self.graph.n
        p = np.asarray(self.positions, dtype=float)
        if p.ndim != 2 or p.shape[1] not in (2, 3) or p.shape[0] != n:
            raise InvalidInputError(
                f"positions must be shaped (n, 3) (or (n, 2) for planar agents) with n={n}, "
                f"got {p.shape}"
            )
        if p.shape[1] == 2:
            p = np.column_stack([p, np.zeros(n)])
        if not np.all(np.isfinite(p)):
            raise InvalidInputError("positions contain NaN or inf")
        if np.abs(p).max(initial=0.0) > MAX_COORDINATE:
            raise InvalidInputError(
                f"positions up to {np.abs(p).max():.3g} m in magnitude; accepted: "
                f"|coordinate| <= {MAX_COORDINATE:g} m (distances and their squares must stay "
                "finite in float64)"
            )
        q = np.asarray(self.quaternions, dtype=float)
        if q.shape != (n, 4):
            raise InvalidInputError(f"quaternions must be shaped (n, 4) with n={n}, got {q.shape}")
        if not np.all(np.isfinite(q)):
            raise InvalidInputError("quaternions contain NaN or inf")
        bad = np.flatnonzero(~is_unit_quaternion(q, 1e-6))
        if bad.size:
            k = int(bad[0])
            raise InvalidInputError(
                f"quaternion of agent {k} has norm {np.linalg.norm(q[k]):.6g}; unit quaternions "
                "[w, x, y, z] are required (normalise them first)"
            )
        act = tuple(actuation_of(a) for a in self.actuation)
        if len(act) != n:
            raise InvalidInputError(f"need one actuation per agent: {n} agents, {len(act)} given")
        names = tuple(self.names) if self.names else tuple(f"agent{i}" for i in range(n))
        if len(names) != n:
            raise InvalidInputError(f"need one name per agent: {n} agents, {len(names)} names")
        p.setflags(write=False)
        q = q.copy()
        q.setflags(write=False)
        object.__setattr__(self, "positions", p)
        object.__setattr__(self, "quaternions", q)
        object.__setattr__(self, "actuation", act)
        object.__setattr__(self, "names", names)
        if self.sensing is not None:
            if not isinstance(self.sensing, MixedSensing):
                raise InvalidInputError(
                    f"sensing must be a MixedSensing (distance/angle edges) or None, got "
                    f"{type(self.sensing).__name__}")
            if self.sensing.n != n:
                raise InvalidInputError(
                    f"the distance/angle measurements are on {self.sensing.n} agents but the "
                    f"framework has {n}")
            h = self.sensing.heading_edges
            if h.size:
                c_o = np.array([a.c_o for a in act])
                bad = np.flatnonzero((c_o[h] == 0).any(axis=1))
                if bad.size:
                    i, j = (int(v) for v in h[bad[0]])
                    k = i if c_o[i] == 0 else j
                    raise InvalidInputError(
                        f"heading measurement ({i}, {j}): agent {k} ({names[k]}, "
                        f"{act[k].kind}) has no orientation (no rotational dof); a relative "
                        "heading needs agents with orientation (SE2 / ugv, R3xS1 / uav_4dof, "
                        "R3xS3 / uav, or a custom S_o)")

    # ------------------------------------------------------------------ constructors
    @classmethod
    def homogeneous(
        cls,
        domain: str,
        graph: SensingGraph,
        positions,
        headings=None,
        quaternions=None,
    ) -> GeneralizedFramework:
        """A framework in one of the domains of Fig. 2.2 (``R2``, ``SE2``, ``R3``, ``R3xS1``,
        ``R3xS3``). Planar positions may be given as ``(n, 2)``; ``headings`` [rad] give the
        yaw of SE2 / R3xS1 agents; ``quaternions`` the attitude of R3xS3 agents."""
        n = graph.n
        act = actuation_of(domain)
        if quaternions is None:
            yaw = np.zeros(n) if headings is None else np.asarray(headings, dtype=float)
            if yaw.shape != (n,):
                raise InvalidInputError(f"headings must have shape ({n},), got {yaw.shape}")
            quaternions = quat_from_axis_angle(np.tile([0.0, 0.0, 1.0], (n, 1)), yaw)
        return cls(graph, positions, quaternions, (act,) * n)

    # ------------------------------------------------------------------ properties
    @property
    def n(self) -> int:
        """Number of agents."""
        return self.graph.n

    @property
    def rotations(self) -> np.ndarray:
        """Rotation matrices ``R_i`` (body to world), shape (n, 3, 3)."""
        return quat_to_rotation(self.quaternions)

    @property
    def c_p(self) -> np.ndarray:
        """Translational dofs per agent, shape (n,)."""
        return np.array([a.c_p for a in self.actuation], dtype=np.int64)

    @property
    def c_o(self) -> np.ndarray:
        """Rotational dofs per agent, shape (n,)."""
        return np.array([a.c_o for a in self.actuation], dtype=np.int64)

    @property
    def c(self) -> int:
        """Dimension of the instantaneous variation domain (columns of ``B_G``)."""
        return int(self.c_p.sum() + self.c_o.sum())

    def with_configuration(self, positions, quaternions=None) -> GeneralizedFramework:
        """Same graph and actuation, another configuration."""
        q = self.quaternions if quaternions is None else quaternions
        return GeneralizedFramework(self.graph, positions, q, self.actuation, self.names,
                                    self.sensing)

    def with_graph(self, graph: SensingGraph) -> GeneralizedFramework:
        """Same configuration and actuation, another graph (e.g. the complete one)."""
        return GeneralizedFramework(graph, self.positions, self.quaternions, self.actuation,
                                    self.names, self.sensing)

    def with_sensing(self, sensing: MixedSensing | None) -> GeneralizedFramework:
        """Same bearing graph and configuration, other distance/angle measurements."""
        return GeneralizedFramework(self.graph, self.positions, self.quaternions,
                                    self.actuation, self.names, sensing)

    def check_nondegenerate(self) -> None:
        """Raise :class:`DegenerateGeometryError` unless Def. 2.2 holds."""
        check_nondegenerate(self.positions)

