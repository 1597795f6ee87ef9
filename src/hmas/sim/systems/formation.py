"""Bearing formation control of any team on the closed-loop engine (thesis ch. 2, §2.5).

Use it for your own robots::

    from hmas.sim.systems.formation import Team, sample_start, sa_controller, simulate
    team = Team.build(["ugv", "ugv", "ugv", "uav", "uav"],
                      positions=[[0, 0, 0], [4, 0, 0], [2, 3, 0], [1, 1, 2], [3, 1, 2]],
                      edges="complete")
    rng = np.random.default_rng(1)
    start = sample_start(team, rng)
    run = simulate(team, sa_controller(team, k_c=2.0), start, rng)
    run.t_s, run.E_s, run.engine.records["alpha"]

Parts
-----
:class:`Team`
    ``n`` agents of any kinds (``uav``, ``uav_4dof``, ``ugv``, ``point2``, ``point3`` or
    explicit selection matrices), a directed sensing graph and the desired configuration
    ``x*`` (positions and attitudes, whose bearings are the controller's ``b*``). Built in a
    few lines (:meth:`Team.build`) or read from a framework file of ``hmas rigidity``
    (:meth:`Team.from_file`).
:func:`sample_start`
    A random start that respects each kind: planar agents (``ugv``, ``point2``) on the ground
    plane ``z = 0`` and level, agents without rotational actuation keep their desired
    attitude, the others get a random yaw.
:func:`sa_controller`, :func:`ma_controller`
    The single-action law (2.13) on the whole graph, and the hierarchical multi-action
    baseline whose two sub-formations are derived from the kinds (planar agents: the
    ``ground`` group; the others: the ``aerial`` group).
:func:`simulate`
    The closed loop (below) on :mod:`hmas.sim.engine`; returns a :class:`FormationRun` with
    the metrics of §2.5.2 and the engine's :class:`~hmas.sim.engine.SimResult` (recorder
    arrays ``alpha``, ``alpha_<group>``, ``norm``, ``norm_<group>``, optionally ``positions``
    and ``quaternions``).

The closed loop (one control period ``dt`` = one plant step)
------------------------------------------------------------
* plant: the exact pose flow of the held body velocities
  (:func:`hmas.models.kinematics.step_poses`), state ``x = [p | q]`` shaped ``(n, 7)``;
* stage ``geometry``: true bearings, distances and rotations on the union of the control
  graph and the *metric* graph (on which α (2.30) is evaluated);
* stage ``bearings``: the controller's bearings with tangent-space Gaussian noise
  (:func:`hmas.control.formation.common.measure_bearings`) from the run's generator;
* controller ``formation``: the SA or MA law; distances and relative attitudes are the true
  ones (as the thesis assumes) unless ``relative_state`` gives an estimator;
* probes: α and per-group α [rad], ``‖δ‖`` and per-agent-group ``‖δ‖`` of the command;
* events: ``settled`` (α and every group α below the threshold; terminal with
  ``stop_at_settle``), ``collision`` (two agents of an edge at the same point: terminal, the
  run is unsettled with ``collided = True``).

Energies are sums of the recorded ``‖δ_k‖ dt`` over the applied commands (exact for the
zero-order hold), accumulated sequentially (``numpy.cumsum``).
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from functools import cached_property
from pathlib import Path
from types import SimpleNamespace
from typing import Any, NamedTuple

import numpy as np

from hmas.control.formation.common import (
    NoiseBlocks,
    check_distinct,
    measure_bearings,
    measure_bearings3,
    measure_bearings_batch,
)
from hmas.control.formation.ma import MAController, MAParams
from hmas.control.formation.sa import SAController, SAParams
from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.geometry.noise import NOISE_MODELS
from hmas.geometry.quaternion import quat_from_axis_angle, quat_multiply
from hmas.models.kinematics import (
    dot3,
    matTmat3,
    matTvec3,
    rotations,
    rotations3,
    selection_arrays,
    step_poses,
    step_poses3,
)
from hmas.rigidity.analysis import require_rigid
from hmas.rigidity.framework import GeneralizedFramework, actuation_of
from hmas.rigidity.graph import SensingGraph
from hmas.rigidity.io import framework_from_dict, load_framework
from hmas.rigidity.matrix import bearings
from hmas.sim.engine import WORLDS_KEY, Event, Probe, SimResult
from hmas.sim.engine import simulate as engine_simulate
from hmas.sim.engine import simulate_batch as engine_simulate_batch
from hmas.sim.systems import formation_kernels as kernels

__all__ = [
    "Team",
    "Start",
    "SimSettings",
    "FormationRun",
    "sample_start",
    "check_start",
    "sa_controller",
    "ma_controller",
    "simulate",
    "run_closed_loop",
    "run_closed_loop_batch",
    "simulate_batch",
    "warm_up_kernels",
    "BatchCommand",
    "PosePlant",
    "Held",
    "THESIS_GRAPHS",
    "thesis_edges",
    "thesis_team",
]

GROUPS = ("ground", "aerial")
"""Sub-formations of a team derived from the kinds: planar agents / all the others."""


def _read_only(a: np.ndarray) -> np.ndarray:
    """A read-only copy of ``a`` (a cached value callers cannot change by accident)."""
    a = np.array(a)
    a.flags.writeable = False
    return a


def _level(q: np.ndarray) -> np.ndarray:
    """Which attitudes keep the body z axis vertical (yaw-only), per agent."""
    return np.abs(rotations(q)[:, 2, 2] - 1.0) <= 1e-9


@dataclass(frozen=True)
class Team:
    """A team of agents, its sensing graph and its desired configuration.

    Attributes
    ----------
    desired : GeneralizedFramework
        Graph ``G`` (directed, ``i`` measures ``j``), desired positions (n, 3) [m] and
        attitudes (n, 4) (scalar-first, body to world), one actuation per agent.

    Notes
    -----
    Planar agents (``ugv``, ``point2``: :attr:`hmas.models.kinematics.Selection.planar`) can
    neither climb nor tilt, so their desired positions must be on the ground plane ``z = 0``
    and their desired attitudes level (checked, :class:`~hmas.errors.InvalidInputError`).
    """

    desired: GeneralizedFramework

    def __post_init__(self) -> None:
        if not isinstance(self.desired, GeneralizedFramework):
            raise InvalidInputError("Team.desired must be a GeneralizedFramework; build a team "
                                    "with Team.build(kinds, positions, edges) or Team.from_file")
        pl = self.planar
        bad = np.flatnonzero(pl & ((np.abs(self.desired.positions[:, 2]) > 1e-9)
                                   | ~_level(self.desired.quaternions)))
        if bad.size:
            i = int(bad[0])
            raise InvalidInputError(
                f"agent {i} ({self.desired.actuation[i].kind}) is planar: its desired position "
                f"must be on the ground z = 0 with a level (yaw-only) attitude, got "
                f"z = {self.desired.positions[i, 2]:.6g}")

    # ------------------------------------------------------------------ builders
    @classmethod
    def build(cls, kinds: Sequence[Any], positions: Any, edges: Any = "complete", *,
              quaternions: Any = None, yaw: Any = None, names: Sequence[str] | None = None,
              undirected: bool = False) -> Team:
        """A team from its kinds, desired positions and sensing edges.

        Parameters
        ----------
        kinds : sequence, length n
            Agent kinds (``"uav"``, ``"uav_4dof"``, ``"ugv"``, ``"point2"``, ``"point3"``, a
            domain name such as ``"SE2"``) or ``{"S_p": 3 x c_p, "S_o": 3 x c_o}`` matrices.
        positions : array_like, shape (n, 3)
            Desired positions [m] (planar agents at z = 0).
        edges : "complete" or array_like of (i, j)
            Directed sensing edges (``i`` measures ``j``), or every ordered pair.
        quaternions : array_like, shape (n, 4), optional
            Desired attitudes ``[w, x, y, z]``; default: ``yaw`` about z, or identity.
        yaw : array_like, shape (n,), optional
            Desired yaw angles [rad] (when ``quaternions`` is not given).
        names : sequence of str, optional
        undirected : bool
            Add the reverse of every listed edge.

        Raises
        ------
        InvalidConfigError
            Unknown kind (listing the accepted ones).
        InvalidInputError
            Wrong shapes, NaN, an edge to a missing agent, a self loop or duplicate edge, a
            planar agent off the ground.
        """
        act = tuple(actuation_of(k) for k in kinds)
        n = len(act)
        p = np.asarray(positions, dtype=float)
        if p.shape != (n, 3):
            raise InvalidInputError(f"positions must be shaped (n, 3) = ({n}, 3) for {n} "
                                    f"kinds, got {p.shape}")
        if isinstance(edges, str):
            if edges != "complete":
                raise InvalidConfigError(f"edges {edges!r}: accepted 'complete' or a list of "
                                         "(i, j) pairs")
            e = [(i, j) for i in range(n) for j in range(n) if i != j]
        else:
            raw = [tuple(pair) for pair in edges]
            frac = [pair for pair in raw if any(isinstance(v, bool) or not isinstance(
                v, (int, np.integer, float, np.floating)) or float(v) != int(v) for v in pair)]
            if frac:
                raise InvalidInputError(f"edge {frac[0]}: agent indices must be integers")
            e = [tuple(int(v) for v in pair) for pair in raw]
            bad = [pair for pair in e if len(pair) != 2 or min(pair) < 0 or max(pair) >= n]
            if bad:
                raise InvalidInputError(f"edge {bad[0]} names a missing agent; agents are "
                                        f"0..{n - 1}")
            if undirected:
                e = e + [(j, i) for i, j in e if (j, i) not in set(e)]
        if quaternions is None:
            y = np.zeros(n) if yaw is None else np.asarray(yaw, dtype=float).reshape(n)
            q = quat_from_axis_angle(np.tile([0.0, 0.0, 1.0], (n, 1)), y) if yaw is not None \
                else np.tile([1.0, 0.0, 0.0, 0.0], (n, 1))
        else:
            q = np.asarray(quaternions, dtype=float)
        fw = GeneralizedFramework(SensingGraph.from_edges(n, e), p, q, act,
                                  tuple(names) if names else ())
        return cls(fw)

    @classmethod
    def from_file(cls, path: str | Path) -> Team:
        """A team read from a framework file (JSON or TOML) of ``hmas rigidity``, or the name
        of a bundled one (:func:`hmas.rigidity.io.load_framework`)."""
        return cls(load_framework(path))

    @classmethod
    def from_dict(cls, data: Mapping) -> Team:
        """A team from the mapping of a framework file (:func:`framework_from_dict`)."""
        return cls(framework_from_dict(data))

    # ------------------------------------------------------------------ derived
    @property
    def n(self) -> int:
        """Number of agents."""
        return self.desired.n

    @property
    def graph(self) -> SensingGraph:
        """The sensing graph ``G``."""
        return self.desired.graph

    @property
    def kinds(self) -> tuple[str, ...]:
        """Kind name of every agent (``"custom"`` for explicit matrices)."""
        return tuple(a.kind for a in self.desired.actuation)

    @cached_property
    def planar(self) -> np.ndarray:
        """Boolean (n,): agents that stay on their plane (``ugv``, ``point2``); read-only,
        computed once per team (every start check reads it)."""
        return _read_only(selection_arrays(self.desired.actuation).planar)

    @cached_property
    def b_star(self) -> np.ndarray:
        """Desired local bearings (m, 3) on the edges of ``G`` (bearings of ``x*``);
        read-only, computed once per team."""
        return _read_only(bearings(self.desired))

    def agent_groups(self) -> dict[str, np.ndarray]:
        """Agent indices of the ``ground`` (planar) and ``aerial`` groups (non-empty ones)."""
        pl = self.planar
        out = {"ground": np.flatnonzero(pl), "aerial": np.flatnonzero(~pl)}
        return {k: v for k, v in out.items() if v.size}

    def edge_groups(self) -> dict[str, np.ndarray]:
        """Indices of the edges of ``G`` inside each agent group (groups with edges only)."""
        e = self.graph.edges
        out = {}
        for g, idx in self.agent_groups().items():
            inside = np.isin(e[:, 0], idx) & np.isin(e[:, 1], idx)
            if inside.any():
                out[g] = np.flatnonzero(inside)
        return out

    def sub_team(self, agents: Sequence[int]) -> GeneralizedFramework:
        """The framework induced by ``agents`` (edges among them, local indices)."""
        agents = [int(a) for a in agents]
        loc = {a: k for k, a in enumerate(agents)}
        edges = [(loc[i], loc[j]) for i, j in self.graph.edges.tolist()
                 if i in loc and j in loc]
        fw = self.desired
        return GeneralizedFramework(SensingGraph.from_edges(len(agents), edges),
                                    fw.positions[agents], fw.quaternions[agents],
                                    tuple(fw.actuation[a] for a in agents),
                                    tuple(fw.names[a] for a in agents))

    def ma_framework(self) -> GeneralizedFramework:
        """``x*`` with the MA graph: the edges of ``G`` inside the ground and aerial groups."""
        grp = self.planar
        e = self.graph.edges
        keep = [tuple(x) for x in e[grp[e[:, 0]] == grp[e[:, 1]]].tolist()]
        fw = self.desired
        return GeneralizedFramework(SensingGraph.from_edges(self.n, keep), fw.positions,
                                    fw.quaternions, fw.actuation, fw.names)

    def leader(self) -> tuple[int, int]:
        """``(ground agent, aerial agent)`` of the first edge of ``G`` joining the groups (the
        pair whose relative attitude the MA orientation PID (2.27) regulates)."""
        pl = self.planar
        for i, j in self.graph.edges.tolist():
            if pl[i] != pl[j]:
                return (i, j) if pl[i] else (j, i)
        raise InvalidInputError("the MA baseline needs an edge between a planar agent and a "
                                "non-planar one (its leader pair); G has none")

    def check_rigid(self, groups: bool = True) -> dict:
        """Require ``G`` (and with ``groups``, for a mixed team, each group's sub-framework,
        which the MA baseline needs) to be infinitesimally bearing rigid at ``x*``.

        Returns
        -------
        dict
            ``name -> report dict`` (:meth:`hmas.rigidity.RigidityReport.to_dict`).

        Raises
        ------
        NotRigidError
            Naming the flexible (sub-)framework and why.
        """
        out = {"G": require_rigid(self.desired, "formation sensing graph G").to_dict()}
        if groups and len(self.agent_groups()) == 2:
            for g, idx in self.agent_groups().items():
                out[g] = require_rigid(self.sub_team(idx), f"{g} sub-formation").to_dict()
        return out


@dataclass(frozen=True)
class Start:
    """A start state: positions (n, 3) [m], unit quaternions (n, 4), and how many draws were
    rejected by the separation rule (``redraws``)."""

    positions: np.ndarray
    quaternions: np.ndarray
    redraws: int = 0


def sample_start(team: Team, rng: np.random.Generator, half_width: float = 6.0,
                 yaw0_deg: float = 30.0, min_separation: float = 0.3,
                 height: tuple[float, float] | None = None, max_redraws: int = 1000) -> Start:
    """A random start that respects each agent's kind.

    Every agent gets an independent uniform horizontal position in ``[-w, w]²`` (``w =
    half_width`` [m]); the draw of all positions is repeated while two agents are closer than
    ``min_separation`` [m] (at most ``max_redraws`` times, then the last draw is kept and
    ``redraws`` says so). Then every agent draws a yaw uniform in ``±yaw0_deg``: agents with
    rotational actuation start at that yaw (composed with their desired attitude when it is
    not the identity), agents without it keep their desired attitude. Heights: planar agents
    at ``z = 0``; the others at 0 too (as in §2.5, UAVs take off from the ground) or, with
    ``height = (lo, hi)``, uniform in it (drawn last).

    Parameters
    ----------
    team : Team
    rng : numpy.random.Generator
    half_width, yaw0_deg, min_separation : float
    height : (float, float), optional
    max_redraws : int

    Returns
    -------
    Start
    """
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError("rng must be a numpy.random.Generator")
    if not (half_width > 0 and 0 <= yaw0_deg <= 180 and min_separation >= 0):
        raise InvalidConfigError("need half_width > 0, 0 <= yaw0_deg <= 180 and "
                                 "min_separation >= 0")
    n = team.n
    redraws = 0
    while True:  # rejection sampling of the start, not a time loop
        p = np.zeros((n, 3))
        p[:, :2] = rng.uniform(-half_width, half_width, (n, 2))
        d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(n) * 1e9
        if d.min() >= min_separation or redraws > max_redraws:
            break
        redraws += 1
    yaw = rng.uniform(-1.0, 1.0, n) * np.deg2rad(yaw0_deg)
    q = quat_from_axis_angle(np.tile([0.0, 0.0, 1.0], (n, 1)), yaw)
    qd = team.desired.quaternions
    ident = np.all(qd == np.array([1.0, 0.0, 0.0, 0.0]), axis=1)
    if not ident.all():
        q[~ident] = quat_multiply(q[~ident], qd[~ident])
    fixed = np.array([a.c_o == 0 for a in team.desired.actuation])
    q[fixed] = qd[fixed]
    if height is not None:
        lo, hi = (float(v) for v in height)
        if not (0 <= lo <= hi):
            raise InvalidConfigError(f"height range {height!r}: need 0 <= lo <= hi [m]")
        air = ~team.planar
        p[air, 2] = rng.uniform(lo, hi, int(air.sum()))
    return Start(p, q, redraws)


def check_start(team: Team, start: Start) -> tuple[np.ndarray, np.ndarray]:
    """Validated copies of a start's positions (n, 3) and unit quaternions (n, 4).

    Raises
    ------
    InvalidInputError
        Wrong shapes, NaN/inf, a zero quaternion, a planar agent off the ground ``z = 0`` or
        not level.
    DegenerateGeometryError
        Two agents at the same point.
    """
    n = team.n
    if not (hasattr(start, "positions") and hasattr(start, "quaternions")):
        raise InvalidInputError(
            f"start must be a Start (positions (n, 3) [m], quaternions (n, 4) [w, x, y, z]), "
            f"e.g. from sample_start; got {type(start).__name__}")
    p = np.array(start.positions, dtype=float)
    q = np.array(start.quaternions, dtype=float)
    if p.shape != (n, 3) or q.shape != (n, 4):
        raise InvalidInputError(f"start must be positions (n, 3) and quaternions (n, 4) with "
                                f"n = {n}, got {p.shape} and {q.shape}")
    if not (np.isfinite(p).all() and np.isfinite(q).all()):
        raise InvalidInputError("start pose contains NaN or inf")
    nq = np.linalg.norm(q, axis=1, keepdims=True)
    if np.any(nq < 1e-9):
        raise InvalidInputError("start quaternions must be nonzero [w, x, y, z]")
    q = q / nq
    pl = team.planar
    bad = np.flatnonzero(pl & ((np.abs(p[:, 2]) > 1e-9) | ~_level(q)))
    if bad.size:
        i = int(bad[0])
        raise InvalidInputError(
            f"agent {i} ({team.kinds[i]}) is planar and must start on the ground z = 0 with a "
            f"level (yaw-only) attitude; got z = {p[i, 2]:.6g}")
    check_distinct(p)
    return p, q


def sa_controller(team: Team, k_c: float = 1.0, scaling: str = "inverse") -> SAController:
    """The SA law (2.13) on ``G`` with ``b*`` the bearings of ``x*``."""
    return SAController(team.graph, team.desired.actuation, team.b_star,
                        SAParams(k_c, scaling))


def ma_controller(team: Team, params: MAParams | None = None,
                  check_rigidity: bool = True) -> MAController:
    """The MA baseline: its sub-formations are the ``ground`` (planar) and ``aerial`` groups
    of the team, its graph the edges of ``G`` inside them, its leader pair
    :meth:`Team.leader`."""
    groups = team.agent_groups()
    if len(groups) != 2:
        raise InvalidInputError("the MA baseline needs planar agents (ugv) and non-planar ones "
                                f"(uav); this team has only {', '.join(groups)} agents")
    return MAController(team.ma_framework(), groups["aerial"], groups["ground"],
                        team.leader(), params, check_rigidity=check_rigidity)


@dataclass(frozen=True)
class SimSettings:
    """Closed-loop settings.

    Attributes
    ----------
    dt : float
        Control period = plant step [s] (commands held, exact flow in between).
    horizon : float
        Longest simulated time [s]; runs not settled by then are *unsettled*.
    sigma : float
        Bearing noise standard deviation per tangent axis [rad] (0.5° in §2.5.2).
    noise_model : str
        ``"exp"`` (3.7), ``"tangent"`` or ``"additive"``.
    threshold : float
        Settling threshold ᾱ on α [rad] (0.75° in §2.5.2).
    stop_at_settle : bool
        Stop once α and every tracked group α have settled.
    record : bool
        Record positions and quaternions at every sample.
    """

    dt: float = 0.05
    horizon: float = 150.0
    sigma: float = float(np.deg2rad(0.5))
    noise_model: str = "exp"
    threshold: float = float(np.deg2rad(0.75))
    stop_at_settle: bool = True
    record: bool = False

    def __post_init__(self) -> None:
        if not (self.dt > 0 and self.horizon > self.dt):
            raise InvalidConfigError(
                f"need dt > 0 and horizon > dt, got dt={self.dt}, horizon={self.horizon}")
        if not (self.sigma >= 0 and self.threshold > 0):
            raise InvalidConfigError("sigma must be >= 0 and threshold > 0")
        if self.noise_model not in NOISE_MODELS:
            raise InvalidConfigError(f"unknown noise_model {self.noise_model!r}; accepted: "
                                     f"{', '.join(NOISE_MODELS)}")


@dataclass
class FormationRun:
    """Outcome of one closed-loop run.

    Attributes
    ----------
    t_s : float or None
        Settling time [s]: first sample with α < ᾱ (None: unsettled).
    E_s, E2_s : float or None
        ``∫_0^{t_s} ‖δ‖ dt`` and ``∫_0^{t_s} ‖δ‖² dt`` (None when unsettled).
    E_total, E2_total : float
        The same integrals over the whole run.
    t_s_groups : dict
        Settling time [s] of α restricted to each tracked edge group (None: unsettled).
    E_s_groups : dict
        ``∫_0^{t_s,group} ‖δ_group‖ dt`` of each agent group's commands (None: unsettled).
    time, alpha : ndarray, shape (K,)
        Sample times [s] and α(t) [rad].
    alpha_groups : dict of ndarray, shape (K,)
    final_positions, final_quaternions : ndarray, shapes (n, 3), (n, 4)
    positions, quaternions : ndarray, shapes (K, n, 3), (K, n, 4), or None
        Trajectories when recorded.
    collided : bool
    steps : int
        Index of the last sample (plant steps taken; one less after a collision).
    engine : SimResult
        The engine's result (recorder arrays, events, stop reason).
    """

    t_s: float | None
    E_s: float | None
    E_total: float
    E2_s: float | None
    E2_total: float
    t_s_groups: dict
    E_s_groups: dict
    time: np.ndarray
    alpha: np.ndarray
    alpha_groups: dict
    final_positions: np.ndarray
    final_quaternions: np.ndarray
    positions: np.ndarray | None = None
    quaternions: np.ndarray | None = None
    collided: bool = False
    steps: int = 0
    engine: SimResult | None = field(default=None, repr=False)


# ---------------------------------------------------------------------- engine parts
@dataclass(frozen=True)
class PosePlant:
    """Exact zero-order-hold flow of held body velocities; state ``[p | q]`` (n, 7)."""

    dt: float
    planar: np.ndarray

    def step(self, x: np.ndarray, u: Any, t: float) -> np.ndarray:
        """``u``: a command with body velocities ``v``, ``w`` (n, 3), or a :class:`Held`."""
        if isinstance(u, Held):
            p, q = step_poses(x[:, :3], x[:, 3:], u.cmd.v, u.cmd.w, self.dt, self.planar, u.R)
        else:
            p, q = step_poses(x[:, :3], x[:, 3:], u.v, u.w, self.dt, self.planar)
        return np.concatenate([p, q], axis=1)


class Held(NamedTuple):
    """The command of one period and the rotations ``R(q)`` (n, 3, 3) of the state it was
    computed at (the plant reuses them instead of recomputing them)."""

    cmd: Any
    R: np.ndarray


@dataclass
class _Geometry:
    """Stage ``geometry``: true bearings on the union of the control and metric edges."""

    src: np.ndarray
    dst: np.ndarray
    name: str = "geometry"
    period: float = 0.05

    def measure(self, t: float, x: np.ndarray, signals: dict) -> dict:
        p, q = x[:, :3], x[:, 3:]
        R = rotations(q)
        diff = p[self.dst] - p[self.src]
        d = np.sqrt(np.einsum("ki,ki->k", diff, diff))
        if np.min(d) <= 1e-9:  # a collision: bearings undefined, the event stops the run
            k = int(np.argmin(d))
            return {"collided": f"agents {self.src[k]} and {self.dst[k]} collided"}
        b = np.einsum("kji,kj->ki", R[self.src], diff) / d[:, None]
        return {"R": R, "d": d, "b": b, "p": p, "q": q, "collided": None}


@dataclass
class _Bearings:
    """Stage ``bearings``: the controller's noisy bearings (draws from the run's RNG)."""

    k_ctl: np.ndarray
    sigma: float
    rng: np.random.Generator
    model: str
    name: str = "bearings"
    period: float = 0.05

    def measure(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray | None:
        if signals["geometry"]["collided"]:
            return None
        return measure_bearings(signals["geometry"]["b"][self.k_ctl], self.sigma, self.rng,
                                self.model)


@dataclass
class _Control:
    """Controller ``formation``: the SA/MA law on measured bearings."""

    controller: Any
    k_ctl: np.ndarray
    c_src: np.ndarray
    c_dst: np.ndarray
    relative_state: Callable | None
    name: str = "formation"
    period: float = 0.05

    def step(self, t: float, signals: dict) -> Any:
        g = signals["geometry"]
        if g["collided"]:
            return None  # never applied: the collision event stops the run first
        if self.relative_state is None:
            d_c = g["d"][self.k_ctl]
            R = g["R"]
            rel = np.einsum("kji,kjl->kil", R[self.c_src], R[self.c_dst])
        else:
            d_c, rel = self.relative_state(g["p"], g["q"], self.c_src, self.c_dst)
        return Held(self.controller.step(signals["bearings"], d_c, rel, g["p"], g["q"],
                                         self.period), g["R"])


class _Settling:
    """Probe of α / group α / command norms, and the ``settled`` event's memory."""

    def __init__(self, k_met, bstar, groups, agent_groups, threshold, record):
        self.k_met, self.bstar, self.groups = k_met, bstar, groups
        self.agent_groups, self.threshold, self.record = agent_groups, threshold, record
        self.n_met = len(k_met)
        self.t_s: float | None = None
        self.k_s: int | None = None
        self.t_g: dict = {g: None for g in groups}
        self.k_g: dict = {g: None for g in groups}
        self.k = 0

    def probe(self, t: float, x: np.ndarray, signals: dict) -> dict | None:
        g = signals["geometry"]
        if g["collided"]:
            return None
        c = np.clip(np.einsum("ki,ki->k", g["b"][self.k_met], self.bstar), -1.0, 1.0)
        err = np.arccos(c)
        a = float(err.sum()) / self.n_met
        out: dict = {"alpha": a}
        if self.t_s is None and a < self.threshold:
            self.t_s, self.k_s = t, self.k
        for name, idx in self.groups.items():
            ag = float(err[idx].sum()) / len(idx)
            out[f"alpha_{name}"] = ag
            if self.t_g[name] is None and ag < self.threshold:
                self.t_g[name], self.k_g[name] = t, self.k
        held = signals.get("formation")
        if held is not None:
            cmd = held.cmd
            out["norm"] = cmd.norm
            for name, idx in self.agent_groups.items():
                out[f"norm_{name}"] = float(np.sqrt(np.sum(cmd.delta_p[idx] ** 2)
                                                    + np.sum(cmd.delta_o[idx] ** 2)))
        if self.record:
            out["positions"], out["quaternions"] = g["p"].copy(), g["q"].copy()
        self.k += 1
        return out

    def settled(self, t: float, x: Any, signals: dict) -> str | None:
        if self.t_s is not None and all(v is not None for v in self.t_g.values()):
            return f"α and every group α below {np.degrees(self.threshold):.4g}°"
        return None


def _edge_union(metric_graph: SensingGraph, control_graph: SensingGraph
                ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Union of the metric and control edges: ``(src, dst, k_met, k_ctl)`` (indices into it)."""
    union: dict = {}
    for e in list(map(tuple, metric_graph.edges)) + list(map(tuple, control_graph.edges)):
        union.setdefault((int(e[0]), int(e[1])), len(union))
    U = np.array(list(union), dtype=np.int64)
    k_met = np.array([union[(int(i), int(j))] for i, j in metric_graph.edges], dtype=np.int64)
    k_ctl = np.array([union[(int(i), int(j))] for i, j in control_graph.edges],
                     dtype=np.int64)
    return U[:, 0], U[:, 1], k_met, k_ctl


def _energy_upto(cum: np.ndarray, k: int | None) -> float | None:
    """Sum of the first ``k`` terms of a cumulative sum (None for None, 0.0 for k = 0)."""
    if k is None:
        return None
    return float(cum[k - 1]) if k > 0 else 0.0


def run_closed_loop(controller: Any, positions0: np.ndarray, quaternions0: np.ndarray,
                    metric_graph: SensingGraph, metric_b_star: np.ndarray,
                    rng: np.random.Generator, settings: SimSettings | None = None,
                    groups: Mapping[str, np.ndarray] | None = None,
                    agent_groups: Mapping[str, np.ndarray] | None = None,
                    relative_state: Callable | None = None) -> FormationRun:
    """Run ``controller`` from ``(positions0, quaternions0)`` on the engine (module docstring).

    Parameters
    ----------
    controller : SAController or MAController
        Anything with ``graph``, ``sel``, ``reset()`` and ``step(b, d, R_rel, p, q, dt)``.
    positions0 : ndarray, shape (n, 3)
    quaternions0 : ndarray, shape (n, 4)
    metric_graph : SensingGraph
        Edges on which α is evaluated (the same for every controller compared).
    metric_b_star : ndarray, shape (m_metric, 3)
        Desired bearings on those edges.
    rng : numpy.random.Generator
        Noise source.
    settings : SimSettings
    groups : mapping name -> edge indices into ``metric_graph``
        Sub-groups whose own α and settling time are tracked.
    agent_groups : mapping name -> agent indices, optional
        For a name also in ``groups``: the energy of those agents' commands up to the group's
        own settling time.
    relative_state : callable, optional
        ``relative_state(positions, quaternions, src, dst) -> (d, R_rel)`` replacing the true
        distances (m,) and relative attitudes ``R_i^T R_j`` (m, 3, 3) of the control edges.

    Raises
    ------
    InvalidInputError
        Wrong shapes or a generator that is not a ``numpy.random.Generator``.
    DegenerateGeometryError
        If two agents start at the same point.
    """
    st = settings or SimSettings()
    if not isinstance(rng, np.random.Generator):
        raise InvalidInputError("rng must be a numpy.random.Generator")
    p = np.array(positions0, dtype=float)
    q = np.array(quaternions0, dtype=float)
    n = metric_graph.n
    if p.shape != (n, 3) or q.shape != (n, 4):
        raise InvalidInputError(
            f"initial state must be positions (n, 3) and quaternions (n, 4) with n={n}, got "
            f"{p.shape} and {q.shape}")
    check_distinct(p)
    q = q / np.linalg.norm(q, axis=1, keepdims=True)
    src, dst, k_met, k_ctl = _edge_union(metric_graph, controller.graph)
    groups = {g: np.asarray(v) for g, v in (groups or {}).items()}
    agent_groups = {g: np.asarray(v) for g, v in (agent_groups or {}).items() if g in groups}
    tracker = _Settling(k_met, np.asarray(metric_b_star, dtype=float), groups, agent_groups,
                        st.threshold, st.record)
    controller.reset()
    dt = st.dt
    res = engine_simulate(
        PosePlant(dt, controller.sel.planar), np.concatenate([p, q], axis=1), st.horizon,
        stages=[_Geometry(src, dst, period=dt),
                _Bearings(k_ctl, st.sigma, rng, st.noise_model, period=dt)],
        controllers=[_Control(controller, k_ctl, src[k_ctl], dst[k_ctl], relative_state,
                              period=dt)],
        probes=[Probe(tracker.probe)],
        events=[Event("settled", tracker.settled, terminal=st.stop_at_settle),
                Event("collision", lambda t, x, sig: sig["geometry"]["collided"])],
        final_sample=True)
    return _finish(res, tracker, dt, groups, agent_groups, st.record)


def _finish(res: SimResult, tracker: Any, dt: float, groups: Mapping, agent_groups: Mapping,
            record: bool) -> FormationRun:
    """The metrics of one world's engine result (``tracker``: ``t_s, k_s, t_g, k_g``)."""
    rec = res.records
    collided = res.stop_reason == "collision"
    applied = res.steps  # commands applied: one per plant step
    nrm = np.asarray(rec.get("norm", np.zeros(0)))[:applied]
    cum = np.cumsum(nrm * dt)
    cum2 = np.cumsum(nrm * nrm * dt)
    e_groups = {}
    for g in agent_groups:
        cg = np.cumsum(dt * np.asarray(rec[f"norm_{g}"])[:applied])
        e_groups[g] = _energy_upto(cg, tracker.k_g[g])
    alpha = np.asarray(rec["alpha"])
    K = len(alpha)
    x = res.x
    return FormationRun(
        t_s=tracker.t_s, E_s=_energy_upto(cum, tracker.k_s),
        E_total=float(cum[-1]) if applied else 0.0,
        E2_s=_energy_upto(cum2, tracker.k_s), E2_total=float(cum2[-1]) if applied else 0.0,
        t_s_groups=dict(tracker.t_g), E_s_groups=e_groups,
        time=np.arange(K) * dt, alpha=alpha,
        alpha_groups={g: np.asarray(rec[f"alpha_{g}"]) for g in groups},
        final_positions=x[:, :3].copy(), final_quaternions=x[:, 3:].copy(),
        positions=np.asarray(rec["positions"]) if record else None,
        quaternions=np.asarray(rec["quaternions"]) if record else None,
        collided=collided, steps=max(applied - 1, 0) if collided else applied, engine=res)


def simulate(team: Team, controller: Any, start: Start, rng: np.random.Generator,
             settings: SimSettings | None = None,
             relative_state: Callable | None = None) -> FormationRun:
    """One closed-loop run of ``controller`` on ``team`` from ``start``.

    α is measured on the edges of ``G`` (whatever graph the controller uses), with the
    ``ground`` and ``aerial`` groups' α and energies tracked when the team has both.

    Parameters
    ----------
    team : Team
    controller : SAController or MAController
        Built for this team (:func:`sa_controller`, :func:`ma_controller`).
    start : Start
        From :func:`sample_start` or your own (checked by :func:`check_start`).
    rng : numpy.random.Generator
        Bearing noise.
    settings : SimSettings, optional
    relative_state : callable, optional
        See :func:`run_closed_loop`.

    Raises
    ------
    InvalidInputError
        A controller for another number of agents, or a bad start (see :func:`check_start`);
        nothing is simulated.
    """
    if getattr(controller, "graph", None) is None or controller.graph.n != team.n:
        raise InvalidInputError(f"the controller is not built for this team of {team.n} agents")
    p, _ = check_start(team, start)  # run_closed_loop normalises the quaternions itself
    eg = team.edge_groups()
    ag = team.agent_groups()
    two = len(ag) == 2
    return run_closed_loop(controller, p, start.quaternions, team.graph, team.b_star, rng,
                           settings, eg if two else None, ag if two else None, relative_state)


# ---------------------------------------------------------------------- batched worlds
class BatchCommand(NamedTuple):
    """Commands of the worlds ``idx`` (k,) of a batch for one period: padded ``delta_p``,
    ``delta_o`` and body velocities ``v``, ``w`` (k, n, 3), and the rotations ``R``
    (k, n, 3, 3) of the state they were computed at. The arrays are views of the batched
    loop's component-first arrays (``delta_p.transpose(2, 0, 1)`` is the contiguous
    (3, k, n) array); :attr:`norms` (k,) is computed on demand."""

    idx: np.ndarray
    delta_p: np.ndarray
    delta_o: np.ndarray
    v: np.ndarray
    w: np.ndarray
    R: np.ndarray

    @property
    def norms(self) -> np.ndarray:
        """‖δ‖ per world (k,), the arithmetic of ``FormationCommand.norm`` row by row."""
        return _command_norms(self.delta_p, self.delta_o)


def _command_norms(dp: np.ndarray, do: np.ndarray) -> np.ndarray:
    """``sqrt(sum(dp_r**2) + sum(do_r**2))`` for each row ``r`` of padded commands
    ``(K, n_a, 3)`` (any layout), each sum numpy's flat sum of that row (bit for bit)."""
    return np.sqrt(_row_sums(dp ** 2) + _row_sums(do ** 2))


def _row_sums(a: np.ndarray) -> np.ndarray:
    """``np.sum`` of each world's whole array, ``(k, ...) -> (k,)``, bit for bit: one
    reduction of the contiguous ``(k, N)`` rows, which numpy sums row by row with the
    pairwise order of its flat sum (checked against ``np.sum`` per row in the tests; one
    call instead of :func:`hmas.models.kinematics.sum_rows`' replay of that order)."""
    a = np.ascontiguousarray(a)
    return np.add.reduce(a.reshape(a.shape[0], -1), axis=1)


def _aos(a: np.ndarray) -> np.ndarray:
    """Component-first (c, k, ...) -> the row-major view (k, ..., c)."""
    return a.transpose(_AOS[a.ndim])


def _soa(a: np.ndarray) -> np.ndarray:
    """Row-major (k, ..., c) -> the component-first view (c, k, ...)."""
    return a.transpose(_SOA[a.ndim])


_AOS = {d: tuple(range(1, d)) + (0,) for d in range(2, 6)}
_SOA = {d: (d - 1,) + tuple(range(d - 1)) for d in range(2, 6)}


@dataclass(frozen=True)
class _BatchPosePlant:
    """:class:`PosePlant` of ``B`` worlds: state (B, n, 7); only the worlds of the
    :class:`BatchCommand` move (the others are stopped: the engine freezes them)."""

    dt: float
    planar: np.ndarray
    cache: dict = field(default_factory=dict, compare=False, repr=False)
    """Component-first states shared with :class:`_BatchGeometry` (same dict): ``"in"`` the
    state the geometry stage read this tick, ``"out"`` the plant's last output, each
    ``(batch state, worlds, (7, k, n) array)``, so neither transposes a state the other has
    just transposed."""
    fused: bool = False
    """Step with the compiled kernel (:mod:`hmas.sim.systems.formation_kernels`, the same
    bits) when the body rates are finite."""

    def step(self, x: np.ndarray, u: BatchCommand, t: float) -> np.ndarray:
        X = _cached_soa(self.cache.get("in"), x, u.idx)  # (7, k, n)
        R = u.R.transpose(2, 3, 0, 1)
        v3, w3 = _soa(u.v), _soa(u.w)
        if self.fused and self.dt > 0 and np.isfinite(w3).all():
            Xn = kernels.step_poses(X, R, v3, w3, self.dt, self.planar)
        else:  # the reference path (raises on non-finite rates)
            p, q = step_poses3(X[:3], X[3:], v3, w3, self.dt,
                               self.planar if self.planar.any() else None, R)
            Xn = np.concatenate([p, q])
        if len(u.idx) == len(x):
            out = np.ascontiguousarray(_aos(Xn))
        else:
            out = x.copy()
            out[u.idx] = _aos(Xn)
        self.cache["out"] = (out, u.idx, Xn)
        return out


def _cached_soa(entry: tuple | None, x: np.ndarray, idx: np.ndarray,
                rows: np.ndarray | None = None) -> np.ndarray:
    """The (7, k, n) component-first states of the worlds ``idx`` of the batch ``x``: the
    cached ``entry`` when it is of this very array and these worlds, else a new copy (of
    ``rows``, the caller's ``x[idx]``, when given)."""
    if entry is not None and entry[0] is x and len(entry[1]) == len(idx) \
            and (entry[1] is idx or np.array_equal(entry[1], idx)):
        return entry[2]
    if rows is None:
        rows = x if len(idx) == len(x) else x[idx]
    return np.ascontiguousarray(_soa(rows))


@dataclass
class _BatchGeometry:
    """:class:`_Geometry` of the running worlds ``idx`` of a batch, component-first: ``R3``
    (3, 3, k, n), ``b3`` (3, k, mu), ``d`` (k, mu), ``X`` the states (7, k, n); ``collided``
    a bool mask (k,) and ``any_collided`` whether any is set, ``reasons`` the collision
    messages per world of the batch (None for the others; None when nothing collided).
    ``R``, ``b``, ``p``, ``q``: row-major views (k, n, 3, 3), (k, mu, 3), (k, n, 3),
    (k, n, 4). ``cache``: the plant's (:class:`_BatchPosePlant`)."""

    src: np.ndarray
    dst: np.ndarray
    name: str = "geometry"
    period: float = 0.05
    cache: dict = field(default_factory=dict, repr=False)
    fused: bool = False  # rotations, distances and bearings by the compiled kernel

    def __post_init__(self) -> None:
        self.src = np.ascontiguousarray(self.src, dtype=np.int64)
        self.dst = np.ascontiguousarray(self.dst, dtype=np.int64)

    def measure(self, t: float, x: np.ndarray, signals: dict) -> dict:
        act = signals["active"]
        last = self.cache.get("active")
        if last is not None and last[0] is act:  # the engine keeps the mask until a stop
            idx = last[1]
        else:
            idx = np.flatnonzero(act)
            self.cache["active"] = (act, idx)
        xa = x if len(idx) == len(x) else x[idx]
        X = _cached_soa(self.cache.get("out"), x, idx, xa)  # xa: gathered once
        self.cache["in"] = (x, idx, X)
        if self.fused:
            R3, d, b3, dmin = kernels.geometry(X, self.src, self.dst)
            coll = dmin <= 1e-9
            if not coll.any():  # collisions (rare) take the reference path below
                return {"idx": idx, "R3": R3, "d": d, "b3": b3, "X": X, "collided": coll,
                        "any_collided": False, "reasons": None,
                        "R": R3.transpose(2, 3, 0, 1), "b": _aos(b3), "p": xa[..., :3],
                        "q": xa[..., 3:]}
        P, Q = X[:3], X[3:]
        R3 = rotations3(Q)
        diff = P[:, :, self.dst] - P[:, :, self.src]
        d = np.sqrt(dot3(diff, diff))
        coll = d.min(axis=1) <= 1e-9
        any_coll = bool(coll.any())
        reasons: list | None = None
        if any_coll:
            reasons = [None] * x.shape[0]
            for c in np.flatnonzero(coll):
                e = int(np.argmin(d[c]))
                reasons[idx[c]] = f"agents {self.src[e]} and {self.dst[e]} collided"
            d = np.where(coll[:, None], 1.0, d)  # placeholder: those worlds stop now
        b3 = matTvec3(R3[:, :, :, self.src], diff) / d
        return {"idx": idx, "R3": R3, "d": d, "b3": b3, "X": X, "collided": coll,
                "any_collided": any_coll, "reasons": reasons, "R": R3.transpose(2, 3, 0, 1),
                "b": _aos(b3), "p": xa[..., :3], "q": xa[..., 3:]}


class _BatchBearings:
    """:class:`_Bearings` of the running worlds, component-first (3, k, m): each world draws
    from its own generator (blocks of steps, :class:`NoiseBlocks`), the draws of the
    one-world run."""

    name = "bearings"

    def __init__(self, k_ctl, sigma, rngs, model, period=0.05, fused=False):
        self.k_ctl, self.sigma, self.rngs, self.model = _as_slice(k_ctl), sigma, list(rngs), model
        self.period = period
        self.blocks = NoiseBlocks(self.rngs, (len(k_ctl), 3)) if model == "exp" else None
        self.fused = fused  # the exp model by the compiled kernel (the same bits)

    def measure(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray:
        g = signals["geometry"]
        bt = g["b3"][:, :, self.k_ctl]
        if self.sigma == 0:
            return bt
        if self.blocks is not None and not g["any_collided"]:
            z = self.blocks.draw3(g["idx"])
            if self.fused:
                return kernels.noisy_bearings(bt, self.sigma, z)
            return measure_bearings3(bt, self.sigma, z)
        live = np.flatnonzero(~g["collided"])
        if self.blocks is None:
            out = measure_bearings_batch(_aos(bt), self.sigma,
                                         [self.rngs[i] for i in g["idx"]], ~g["collided"],
                                         self.model)
            return np.ascontiguousarray(_soa(out))
        if len(live) == len(g["idx"]):
            return measure_bearings3(bt, self.sigma, self.blocks.draw3(g["idx"]))
        out = bt.copy()
        out[:, live] = measure_bearings3(bt[:, live], self.sigma,
                                         self.blocks.draw3(g["idx"][live]))
        return out

    def finish(self) -> None:
        """Generators back to the state of the draws consumed (:meth:`NoiseBlocks.finish`)."""
        if self.blocks is not None:
            self.blocks.finish()


@dataclass
class _BatchControl:
    """:class:`_Control` of the running worlds: one vectorised call of a stateless
    controller with ``step_batch3`` (SA), or one stateful controller per world (MA): all in
    one ``step_many`` call when they share one setup, else stepped world by world."""

    controllers: Sequence[Any]
    k_ctl: np.ndarray
    c_src: np.ndarray
    c_dst: np.ndarray
    name: str = "formation"
    period: float = 0.05
    fused: bool = False  # a plain SA law by the compiled kernel (the same bits)

    def __post_init__(self) -> None:
        self.k_ctl = _as_slice(self.k_ctl)
        self.c_src = np.ascontiguousarray(self.c_src, dtype=np.int64)
        self.c_dst = np.ascontiguousarray(self.c_dst, dtype=np.int64)
        c = self.controllers[0]
        self._law = None
        # stateful controllers of one setup (MA): one vectorised step_many over the worlds
        self._many = (len(self.controllers) > 1 and hasattr(c, "step_many")
                      and all(c.same_setup(o) for o in self.controllers[1:]))
        if self.fused and len(self.controllers) == 1 and _plain_sa(c):
            S_p3, S_o3 = c._sel3()
            n = c.graph.n
            self._law = (kernels.csr_lists(c.topo.dst, n), kernels.csr_lists(c.topo.src, n),
                         np.ascontiguousarray(c.b_star.T), np.ascontiguousarray(S_p3[:, :, 0]),
                         np.ascontiguousarray(S_o3[:, :, 0]), float(c.params.k_c),
                         c.params.scaling == "inverse")

    def step(self, t: float, signals: dict) -> BatchCommand:
        g = signals["geometry"]
        some = g["any_collided"]
        ok = ~g["collided"]
        d_c = g["d"][:, self.k_ctl]
        R3 = g["R3"]
        if self._law is not None and not some:
            ins, outs, bs, S_p, S_o, k_c, inv = self._law
            dp, do, v, w = kernels.sa_law(signals["bearings"], d_c, R3, self.c_src, self.c_dst,
                                          bs, ins, outs, S_p, S_o, k_c, inv)
            return BatchCommand(g["idx"], _aos(dp), _aos(do), _aos(v), _aos(w), g["R"])
        rel3 = matTmat3(R3[:, :, :, self.c_src], R3[:, :, :, self.c_dst])
        bm = signals["bearings"]
        if len(self.controllers) == 1 and hasattr(self.controllers[0], "step_batch3"):
            dp, do, v, w = self.controllers[0].step_batch3(bm, d_c, rel3)
            if some:
                for a in (dp, do, v, w):
                    a[:, ~ok] = 0.0
        elif len(self.controllers) == 1:  # a step_batch of row-major arrays
            out = self.controllers[0].step_batch(
                np.ascontiguousarray(_aos(bm)), d_c,
                np.ascontiguousarray(rel3.transpose(2, 3, 0, 1)))
            dp, do, v, w = (np.ascontiguousarray(_soa(a)) for a in out)
            if not ok.all():
                for a in (dp, do, v, w):
                    a[:, ~ok] = 0.0
        elif self._many:  # row c of step_many is controllers[idx[c]].step(...), bit for bit
            shape = (3,) + R3.shape[2:]
            dp, do, v, w = (np.zeros(shape) for _ in range(4))
            rel = np.ascontiguousarray(rel3.transpose(2, 3, 0, 1))
            bmr = np.ascontiguousarray(_aos(bm))
            rows = np.flatnonzero(ok)
            ctls = [self.controllers[j] for j in g["idx"][rows]]
            out = type(ctls[0]).step_many(ctls, bmr[rows], d_c[rows], rel[rows], g["p"][rows],
                                          g["q"][rows], self.period)
            for a, o in zip((dp, do, v, w), out):
                a[:, rows] = o.transpose(2, 0, 1)
        else:
            shape = (3,) + R3.shape[2:]
            dp, do, v, w = (np.zeros(shape) for _ in range(4))
            rel = np.ascontiguousarray(rel3.transpose(2, 3, 0, 1))
            bmr = np.ascontiguousarray(_aos(bm))
            for c in np.flatnonzero(ok):
                cmd = self.controllers[g["idx"][c]].step(bmr[c], d_c[c], rel[c], g["p"][c],
                                                         g["q"][c], self.period)
                dp[:, c], do[:, c], v[:, c], w[:, c] = cmd.delta_p.T, cmd.delta_o.T, \
                    cmd.v.T, cmd.w.T
        return BatchCommand(g["idx"], _aos(dp), _aos(do), _aos(v), _aos(w), g["R"])


class _BatchSettling:
    """:class:`_Settling` of ``B`` worlds (per-world settling times and sample counters).

    α and the group α are evaluated at every sample (the ``settled`` event needs them).
    The command norms (channels ``norm`` and ``norm_<group>``) are not needed during the
    run: each sample keeps a reference to the held :class:`BatchCommand` and the worlds it
    is valid for, and every ``block`` samples their norms are computed for all rows at once
    (:func:`_command_norms`: each row's sums in numpy's flat order, as the one-world probe);
    :meth:`norms_of` gives a world's series after :meth:`finish_norms`.
    """

    block = 64

    def __init__(self, B, k_met, bstar, groups, agent_groups, threshold, record,
                 fused=False):
        self.B, self.k_met, self.bstar, self.groups = B, k_met, bstar, groups
        self.bstar3 = np.ascontiguousarray(np.asarray(bstar, dtype=float).T[:, None, :])
        self.agent_groups, self.threshold, self.record = agent_groups, threshold, record
        self.n_met = len(k_met)
        self.met = _as_slice(k_met)
        # α sums by the compiled kernel (the same bits) for rows numpy sums in one block
        self.fused = fused and max(len(r) for r in [k_met, *groups.values()]) \
            <= kernels.PAIRWISE_MAX
        self._met_idx = np.ascontiguousarray(k_met, dtype=np.int64)
        self._bstar_t = np.ascontiguousarray(self.bstar3[:, 0])
        rows = [np.arange(self.n_met)] + [np.asarray(e) for e in groups.values()]
        self._glists = (np.cumsum([0] + [len(r) for r in rows]).astype(np.int64),
                        np.concatenate(rows).astype(np.int64))
        # settling times / sample counters of α (row 0) and each group α (rows 1..), NaN/0
        # until settled; t_s, t_g[...] are views of the rows
        self._T = np.full((1 + len(groups), B), np.nan)
        self._K = np.zeros((1 + len(groups), B), dtype=np.int64)
        self.t_s, self.k_s = self._T[0], self._K[0]
        self.t_g = {g: self._T[1 + i] for i, g in enumerate(groups)}
        self.k_g = {g: self._K[1 + i] for i, g in enumerate(groups)}
        self._gsize = np.array([self.n_met] + [len(e) for e in groups.values()], dtype=float)
        self.k = np.zeros(B, dtype=np.int64)
        self._fresh = False  # some α or group α settled at the last sample
        self.names = ["alpha"] + [f"alpha_{name}" for name in groups]
        self.norm_names = ["norm"] + [f"norm_{name}" for name in agent_groups]
        self._cmds: list = []       # (held command, worlds it is recorded for) not reduced yet
        self._reduced: list = []    # (world ids (r,), norms (channels, r)) per block
        self._split: tuple | None = None

    def probe(self, t: float, x: np.ndarray, signals: dict) -> dict:
        g = signals["geometry"]
        idx = g["idx"]
        coll = g["collided"]
        if g["any_collided"]:
            live = idx[~coll]
            ok = np.zeros(self.B, dtype=bool)
            ok[live] = True
        else:  # every running world (the engine's mask, only read)
            live, ok = idx, signals["active"]
        if self.fused:
            sums = kernels.alpha_sums(g["b3"], self._met_idx, self._bstar_t, self._glists,
                                      self._gsize)
            vals, self._fresh = kernels.settle(sums, idx, ok, self.B, self.threshold, t,
                                               self._T, self._K, self.k)
            return self._record(vals, ok, live, x, signals)
        else:
            # C order (the broadcast b* may give the product another layout): the row sums
            # are then numpy's flat sums of each world's errors (as _row_sums)
            err = np.ascontiguousarray(
                np.arccos(np.clip(dot3(g["b3"][:, :, self.met], self.bstar3), -1.0, 1.0)))
            sums = np.empty((len(self.names), len(idx)))
            np.add.reduce(err, axis=1, out=sums[0])
            for i, e_idx in enumerate(self.groups.values()):
                np.add.reduce(np.ascontiguousarray(err[:, e_idx]), axis=1, out=sums[1 + i])
            sums /= self._gsize[:, None]
        if len(idx) == self.B:
            vals = sums
        else:
            vals = np.zeros((len(self.names), self.B))
            vals[:, idx] = sums
        new = (vals < self.threshold) & np.isnan(self._T) & ok
        self._fresh = bool(new.any())
        if self._fresh:
            rows, worlds = np.nonzero(new)
            self._T[rows, worlds], self._K[rows, worlds] = t, self.k[worlds]
        self.k[ok] += 1
        return self._record(vals, ok, live, x, signals)

    def _record(self, vals: np.ndarray, ok: np.ndarray, live: np.ndarray, x: np.ndarray,
                signals: dict) -> dict:
        """The probe's mapping of one sample (α rows, valid worlds, poses when recorded);
        keeps the held command for the norms."""
        held = signals.get("formation")
        if held is not None:
            self._cmds.append((held, live))
            if len(self._cmds) >= self.block:
                self._reduce()
        out: dict = dict(zip(self.names, vals))
        out[WORLDS_KEY] = ok
        if self.record:
            out["positions"], out["quaternions"] = x[..., :3].copy(), x[..., 3:].copy()
        return out

    def _reduce(self) -> None:
        """Norms of the kept samples' commands, for the worlds each sample is valid for."""
        cmds, self._cmds = self._cmds, []
        dps, dos, ids, pos = [], [], [], []
        off, last, base, hidx = 0, None, 0, None
        for held, live in cmds:
            if held is not last:  # the final sample holds the last period's command again
                last, base, hidx = held, off, held.idx
                dps.append(held.delta_p)
                dos.append(held.delta_o)
                off += len(hidx)
            ids.append(live)
            pos.append(base + (np.arange(len(hidx)) if len(live) == len(hidx)
                               else np.searchsorted(hidx, live)))
        DP, DO = np.concatenate(dps), np.concatenate(dos)
        cols = [_command_norms(DP, DO)] + [_command_norms(DP[:, a], DO[:, a])
                                           for a in self.agent_groups.values()]
        self._reduced.append((np.concatenate(ids), np.stack(cols)[:, np.concatenate(pos)]))

    def finish_norms(self) -> None:
        """Reduce what is left and sort the command norms by world (time order kept)."""
        if self._cmds:
            self._reduce()
        if not self._reduced:
            return
        w = np.concatenate([r[0] for r in self._reduced])
        v = np.concatenate([r[1] for r in self._reduced], axis=1)
        order = np.argsort(w, kind="stable")
        self._split = (np.searchsorted(w[order], np.arange(self.B + 1)), v[:, order])
        self._reduced = []

    def norms_of(self, b: int) -> dict:
        """World ``b``'s command-norm channels (empty when no command was recorded)."""
        if self._split is None:
            return {}
        bounds, v = self._split
        lo, hi = bounds[b], bounds[b + 1]
        return {name: v[i, lo:hi] for i, name in enumerate(self.norm_names)}

    def settled(self, t: float, x: Any, signals: dict) -> np.ndarray | None:
        if not self._fresh:  # nothing settled at this sample: no world can become done
            return None
        return ~np.isnan(self._T).any(axis=0)

    def world(self, b: int) -> SimpleNamespace:
        """World ``b``'s settling memory in the form of :class:`_Settling`."""
        def t_of(v):
            return None if np.isnan(v[b]) else float(v[b])

        ts = t_of(self.t_s)
        return SimpleNamespace(
            t_s=ts, k_s=None if ts is None else int(self.k_s[b]),
            t_g={g: t_of(v) for g, v in self.t_g.items()},
            k_g={g: None if np.isnan(self.t_g[g][b]) else int(self.k_g[g][b])
                 for g in self.t_g})


def _plain_sa(c: Any) -> bool:
    """Whether ``c`` is an :class:`SAController` whose batched law is the SA law itself
    (no subclass override), which the compiled kernel evaluates."""
    return isinstance(c, SAController) and type(c).step_batch is SAController.step_batch \
        and type(c).step_batch3 is SAController.step_batch3


def _as_slice(k: np.ndarray) -> np.ndarray | slice:
    """``k`` as a slice when it is a run of consecutive indices (a view instead of a copy)."""
    k = np.asarray(k)
    if len(k) and np.array_equal(k, np.arange(k[0], k[0] + len(k))):
        return slice(int(k[0]), int(k[0]) + len(k))
    return k


def _batch_collisions(t: float, x: Any, signals: dict) -> list | None:
    """The ``collision`` event of a batch: the per-world reasons, None when no world of this
    sample collided (the common case, checked without a per-world loop)."""
    g = signals["geometry"]
    return g["reasons"] if g["any_collided"] else None


def run_closed_loop_batch(controllers: Any, positions0: np.ndarray, quaternions0: np.ndarray,
                          metric_graph: SensingGraph, metric_b_star: np.ndarray,
                          rngs: Sequence[np.random.Generator],
                          settings: SimSettings | None = None,
                          groups: Mapping[str, np.ndarray] | None = None,
                          agent_groups: Mapping[str, np.ndarray] | None = None,
                          fused: bool | None = None) -> list[FormationRun]:
    """:func:`run_closed_loop` of ``B`` worlds in one batched engine run.

    World ``b`` gives the :class:`FormationRun` of ``run_closed_loop(controller_b,
    positions0[b], quaternions0[b], ..., rngs[b], ...)`` (same draws from ``rngs[b]``, the same
    arithmetic per row, so the same metrics bit for bit), with its own stop (settled,
    collision, horizon).

    Parameters
    ----------
    controllers : controller or sequence of B controllers
        One controller with ``step_batch`` (stateless: :class:`SAController`) used for every
        world in one vectorised call, or one controller per world (stateful ones such as
        :class:`MAController`: distinct objects, stepped world by world). All on one graph.
    positions0 : ndarray, shape (B, n, 3)
    quaternions0 : ndarray, shape (B, n, 4)
    metric_graph, metric_b_star, settings, groups, agent_groups
        As :func:`run_closed_loop` (shared by all worlds).
    rngs : sequence of numpy.random.Generator, length B
        Each world's noise source.
    fused : bool, optional
        Evaluate the geometry, noise, SA law, α and plant with the compiled kernels of
        :mod:`hmas.sim.systems.formation_kernels` (the same bits as the numpy path, several
        times faster per step); default: when Numba is installed and not disabled
        (``HMAS_NUMBA=0``). False: the numpy reference path.

    Raises
    ------
    InvalidConfigError
        ``fused=True`` without the kernels (Numba missing or disabled).
    InvalidInputError
        Wrong shapes, generators or controllers (a shared stateful controller).
    DegenerateGeometryError
        If two agents of a world start at the same point.
    """
    st = settings or SimSettings()
    p = np.array(positions0, dtype=float)
    q = np.array(quaternions0, dtype=float)
    n = metric_graph.n
    if p.ndim != 3 or p.shape[1:] != (n, 3) or q.shape != p.shape[:2] + (4,) or len(p) < 1:
        raise InvalidInputError(
            f"batched initial states must be positions (B, {n}, 3) and quaternions "
            f"(B, {n}, 4), got {p.shape} and {q.shape}")
    B = len(p)
    rngs = list(rngs)
    if len(rngs) != B or not all(isinstance(r, np.random.Generator) for r in rngs):
        raise InvalidInputError(f"need one numpy.random.Generator per world ({B})")
    ctls = list(controllers) if isinstance(controllers, (list, tuple)) else [controllers]
    if len(ctls) == 1 and not hasattr(ctls[0], "step_batch"):
        if B > 1:
            raise InvalidInputError(
                "a controller without step_batch (a stateful one, e.g. MA) cannot be shared "
                "by the worlds of a batch: give one controller per world")
    elif len(ctls) not in (1, B) or len({id(c) for c in ctls}) != len(ctls):
        raise InvalidInputError(f"give one controller, or {B} distinct ones (one per world)")
    graph = ctls[0].graph
    if any(c.graph.n != n or not np.array_equal(c.graph.edges, graph.edges) for c in ctls):
        raise InvalidInputError("every controller of a batch must use the same graph")
    for b in range(B):
        check_distinct(p[b])
    q = q / np.linalg.norm(q, axis=2, keepdims=True)
    src, dst, k_met, k_ctl = _edge_union(metric_graph, graph)
    groups = {g: np.asarray(v) for g, v in (groups or {}).items()}
    agent_groups = {g: np.asarray(v) for g, v in (agent_groups or {}).items() if g in groups}
    if fused and not kernels.available():
        raise InvalidConfigError("fused=True needs the optional compiled kernels: install Numba "
                                 "(pip install numba) and do not set HMAS_NUMBA=0; "
                                 "fused=None uses them when available, False never")
    fused = kernels.enabled() if fused is None else bool(fused)
    tracker = _BatchSettling(B, k_met, np.asarray(metric_b_star, dtype=float), groups,
                             agent_groups, st.threshold, st.record, fused)
    for c in ctls:
        c.reset()
    dt = st.dt
    noise = _BatchBearings(k_ctl, st.sigma, rngs, st.noise_model, period=dt, fused=fused)
    plant = _BatchPosePlant(dt, np.asarray(ctls[0].sel.planar, dtype=bool), fused=fused)
    try:
        res = engine_simulate_batch(
            plant, np.concatenate([p, q], axis=2), st.horizon,
            stages=[_BatchGeometry(src, dst, period=dt, cache=plant.cache, fused=fused),
                    noise],
            controllers=[_BatchControl(ctls, k_ctl, src[k_ctl], dst[k_ctl], period=dt,
                                       fused=fused)],
            probes=[Probe(tracker.probe)],
            events=[Event("settled", tracker.settled, terminal=st.stop_at_settle),
                    Event("collision", _batch_collisions)],
            final_sample=True)
    finally:
        noise.finish()
    tracker.finish_norms()
    out = []
    for b in range(B):
        r = res.world(b)
        r.records.update(tracker.norms_of(b))
        out.append(_finish(r, tracker.world(b), dt, groups, agent_groups, st.record))
    return out


def simulate_batch(team: Team, controllers: Any, starts: Sequence[Start],
                   rngs: Sequence[np.random.Generator],
                   settings: SimSettings | None = None) -> list[FormationRun]:
    """:func:`simulate` of ``B = len(starts)`` runs on ``team`` in one batched engine call.

    Parameters
    ----------
    team : Team
    controllers : controller or sequence of B controllers
        See :func:`run_closed_loop_batch` (one :func:`sa_controller` for all worlds, or one
        :func:`ma_controller` per world).
    starts : sequence of Start
    rngs : sequence of numpy.random.Generator
        One noise generator per run.
    settings : SimSettings, optional

    Returns
    -------
    list of FormationRun
        Run ``b`` equals ``simulate(team, controller_b, starts[b], rngs[b], settings)``.
    """
    ctls = list(controllers) if isinstance(controllers, (list, tuple)) else [controllers]
    if any(getattr(c, "graph", None) is None or c.graph.n != team.n for c in ctls):
        raise InvalidInputError(f"the controller is not built for this team of {team.n} agents")
    if len(starts) < 1:
        raise InvalidInputError("need at least one start")
    checked = [check_start(team, s) for s in starts]
    p = np.stack([c[0] for c in checked])
    q = np.stack([np.array(s.quaternions, dtype=float) for s in starts])
    eg = team.edge_groups()
    ag = team.agent_groups()
    two = len(ag) == 2
    return run_closed_loop_batch(controllers, p, q, team.graph, team.b_star, rngs, settings,
                                 eg if two else None, ag if two else None)


def warm_up_kernels() -> bool:
    """Load the compiled kernels of the batched loop in this process (from Numba's disk cache,
    compiling them the first time on a machine: ~0.5 s of import and ~0.7 s of loading), by
    one short batched run of the §2.5 team; worker processes forked afterwards (the campaign's
    process pool) inherit them instead of loading them each. Returns whether the kernels are
    enabled (False, and nothing done, without Numba)."""
    if not kernels.enabled():
        return False
    team = thesis_team()
    rng = np.random.default_rng(0)
    simulate_batch(team, sa_controller(team), [sample_start(team, rng)], [rng],
                   SimSettings(horizon=0.15))
    return True


# ---------------------------------------------------------------------- the §2.5 preset
THESIS_GRAPHS = ("complete", "ring_diagonal", "minimal")
"""Choices of the UGV graph ``G_G`` of :func:`thesis_team` (all IBR in SE(2) at the square)."""


def _bidir(pairs: Sequence[tuple[int, int]]) -> list[tuple[int, int]]:
    out: list[tuple[int, int]] = []
    for i, j in pairs:
        out += [(i, j), (j, i)]
    return out


def thesis_edges(ugv_graph: str = "complete") -> dict[str, list[tuple[int, int]]]:
    """Directed edges of ``G_G``, ``G_A`` and the UAV-UGV cross edges of the §2.5 team.

    ``ugv_graph``: ``"complete"`` (K4, 12 directed edges), ``"ring_diagonal"`` (bidirectional
    ring 0-1-2-3-0 plus the diagonal 0-2, 10 edges) or ``"minimal"`` (the directed cycle
    0→1→2→3→0 plus 1→0, 3→2 and 0↔2: 8 edges, the fewest an IBR framework of 4 agents in
    SE(2) can have, ``3·4 - 4`` constraints of one angle each). ``G_A``: complete on the UAVs
    4-6; cross edges: 4↔{0, 1}, 5↔{1, 2}, 6↔{2, 3}.
    """
    if ugv_graph == "complete":
        gg = _bidir([(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)])
    elif ugv_graph == "ring_diagonal":
        gg = _bidir([(0, 1), (1, 2), (2, 3), (3, 0), (0, 2)])
    elif ugv_graph == "minimal":
        gg = [(0, 1), (1, 2), (2, 3), (3, 0), (1, 0), (3, 2), (0, 2), (2, 0)]
    else:
        raise InvalidConfigError(
            f"unknown ugv_graph {ugv_graph!r}; accepted: {', '.join(THESIS_GRAPHS)}")
    return {"ugv": gg, "uav": _bidir([(4, 5), (5, 6), (6, 4)]),
            "cross": _bidir([(4, 0), (4, 1), (5, 1), (5, 2), (6, 2), (6, 3)])}


def thesis_team(ugv_side: float = 4.0, uav_radius: float = 2.0, uav_height: float = 3.0,
                ugv_graph: str = "complete") -> Team:
    """The 4-UGV / 3-UAV team of §2.5 (Fig. 2.5); sizes and graph are not printed (chosen).

    Agents 0-3: UGVs on the corners of a square of side ``ugv_side`` [m] centred at the
    origin of ``z = 0``, yaw 0; agents 4-6: fully actuated UAVs on a horizontal equilateral
    triangle of circumradius ``uav_radius`` [m] at height ``uav_height`` [m], vertices at
    90°, 210°, 330°, identity attitude. Graph: ``G_G``, ``G_A`` and the cross edges of
    :func:`thesis_edges` (30 directed edges by default; the bundled framework file
    ``formation_sec2_5`` holds the same team).
    """
    e = thesis_edges(ugv_graph)
    h = 0.5 * ugv_side
    pg = [(h, h, 0.0), (-h, h, 0.0), (-h, -h, 0.0), (h, -h, 0.0)]
    ang = np.deg2rad([90.0, 210.0, 330.0])
    pa = [(uav_radius * np.cos(a), uav_radius * np.sin(a), uav_height) for a in ang]
    names = tuple(f"ugv{i}" for i in range(4)) + tuple(f"uav{i}" for i in range(3))
    return Team.build(("ugv",) * 4 + ("uav",) * 3, np.array(pg + pa),
                      e["ugv"] + e["uav"] + e["cross"], names=names)
