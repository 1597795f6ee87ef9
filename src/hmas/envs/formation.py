"""A PettingZoo ``ParallelEnv`` for heterogeneous bearing formations (thesis ch. 2).

One agent per robot of a :class:`~hmas.sim.systems.formation.Team` (default: the 4-UGV /
3-UAV team of §2.5, :func:`~hmas.sim.systems.formation.thesis_team`). One
:meth:`BearingFormationEnv.step` is one control period ``dt`` = one plant step of a
:class:`hmas.sim.engine.Simulation` with the exact pose flow of the held body velocities
(:class:`~hmas.sim.systems.formation.PosePlant`), as in the library's own closed loop
(:func:`hmas.sim.systems.formation.simulate`).

Action of agent ``i`` (``Box`` float32 in [-1, 1], shape ``(c_p,i + c_o,i,)``, derived from
its selection matrices ``S_p,i`` (3 x c_p), ``S_o,i`` (3 x c_o) of (2.7)): the command
``δ_p,i = max_speed * a[:c_p]`` [m/s] and ``δ_o,i = max_rate * a[c_p:]`` [rad/s], i.e. the body
velocities ``v_i = S_p,i δ_p,i``, ``ω_i = S_o,i δ_o,i``. A UGV (SE(2)) has 3 entries (planar
velocity ``v_x, v_y`` and yaw rate), a ``uav_4dof`` 4 (velocity and yaw rate), a fully actuated
``uav`` 6 (velocity and body rates), a point agent 2 or 3. Out-of-range values are clipped.

Observation of agent ``i`` (``Dict``), on its own sensing edges ``(i, j)``, ``j ∈ N_i``, in the
edge order of the team's graph (:meth:`BearingFormationEnv.out_edges`)::

    "bearings"            (k_i, 3)     its measured unit bearings b_ij, body frame, with the
                                       tangent-space Gaussian noise of SimSettings.sigma [rad]
    "distances"           (k_i,)       d_ij [m]            (observe_relative_state=True)
    "relative_rotations"  (k_i, 3, 3)  R_i^T R_j           (observe_relative_state=True)

The distances and relative attitudes are the true ones, as the thesis assumes for the SA
law (and as the library's closed loop gives them); set ``observe_relative_state=False`` for
bearings only.

Reward (shared by all agents, cooperative): ``-α dt`` per step, with α (2.30) [rad] the mean
angle between the true and desired bearings on the team's edges; ``-collision_penalty`` on a
collision: two agents (any pair, sensing each other or not) closer than ``collision_radius``
[m], or meeting at one point (where a bearing is undefined; the only collision when
``collision_radius`` is 0, the default, as in the thesis, whose agents are points).
Termination (all agents): *settled* — α and, for a team with planar and non-planar agents,
the ``ground`` and ``aerial`` group α have each gone below ``SimSettings.threshold`` (the
library's ``settled`` event) — or a collision; truncation at ``SimSettings.horizon``.
``infos[agent]`` carry ``t`` [s], ``alpha`` [rad] (None after a collision where the bearings
are undefined), ``t_s`` (first time α went below the threshold, or None), ``t_s_groups`` (the
same per group) and ``phase`` (``"running"``, ``"settled"`` or ``"collision"``). The
observation returned with a collision is the true one when the agents are still apart
(``collision_radius`` > 0), else the last observation before it (deterministic).

Randomness: ``reset(seed=...)`` seeds the env's generator, which draws the start
(:func:`~hmas.sim.systems.formation.sample_start` with ``start_kwargs``) and then the bearing
noise, in the order the library's closed loop draws them: ``reset(seed=s)`` reproduces
``simulate(team, ctrl, sample_start(team, rng), rng)`` with ``rng = default_rng(s)``.
"""

from __future__ import annotations

import math

import numpy as np

from hmas.envs import CachedStage, require_backend

require_backend("gymnasium")
require_backend("pettingzoo")
from gymnasium import spaces  # noqa: E402
from gymnasium.utils import seeding  # noqa: E402
from pettingzoo import ParallelEnv  # noqa: E402

from hmas.control.formation.common import measure_bearings  # noqa: E402
from hmas.control.formation.sa import SAController  # noqa: E402
from hmas.errors import InvalidConfigError, InvalidInputError  # noqa: E402
from hmas.models.kinematics import commands_to_body, rotations  # noqa: E402
from hmas.sim.engine import Event, Simulation  # noqa: E402
from hmas.sim.systems.formation import (  # noqa: E402
    Held,
    PosePlant,
    SimSettings,
    Team,
    check_start,
    sa_controller,
    sample_start,
    thesis_team,
)

__all__ = ["BearingFormationEnv", "SAFormationPolicy", "BodyCommand"]


class BodyCommand:
    """Held body velocities of all agents: ``v`` (n, 3) [m/s], ``w`` (n, 3) [rad/s] and the
    padded commands ``delta_p``, ``delta_o`` (n, 3) they come from."""

    def __init__(self, delta_p: np.ndarray, delta_o: np.ndarray, v: np.ndarray,
                 w: np.ndarray) -> None:
        self.delta_p, self.delta_o, self.v, self.w = delta_p, delta_o, v, w


class _Hold:
    """Engine controller ``formation``: the env's actions of this period."""

    name = "formation"

    def __init__(self, period: float) -> None:
        self.period = period
        self.command: Held | None = None

    def step(self, t: float, signals: dict) -> Held | None:
        return self.command


class BearingFormationEnv(ParallelEnv):
    """Heterogeneous bearing formation, one agent per robot (see the module docstring).

    Parameters
    ----------
    team : Team, optional
        Kinds, sensing graph and desired configuration; None: ``thesis_team()``.
    settings : SimSettings, optional
        ``dt`` (control period = plant step) [s], ``horizon`` [s], bearing noise ``sigma``
        [rad] and ``noise_model``, settling ``threshold`` [rad]. ``stop_at_settle`` and
        ``record`` are not used (the env always ends an episode at settling).
    max_speed : float
        [m/s] command of an action entry of 1 on a translational column.
    max_rate : float
        [rad/s] command of an action entry of 1 on a rotational column.
    observe_relative_state : bool
        Add distances and relative attitudes of the agent's edges to its observation.
    collision_penalty : float
        Reward of the step that ends in a collision, negated (>= 0).
    collision_radius : float
        [m] two agents closer than this collide (>= 0; 0: only agents meeting at one point).
        Give ``start_kwargs={"min_separation": ...}`` at least this, so that no episode
        starts in a collision.
    start_kwargs : dict, optional
        Passed to :func:`~hmas.sim.systems.formation.sample_start` (``half_width``,
        ``yaw0_deg``, ``min_separation``, ``height``).

    Raises
    ------
    InvalidConfigError
        A bad option; an agent without any sensing edge (its bearing observation would be
        empty).
    """

    metadata = {"render_modes": [], "name": "hmas_bearing_formation_v0", "is_parallelizable": True}

    def __init__(self, team: Team | None = None, settings: SimSettings | None = None, *,
                 max_speed: float = 1.0, max_rate: float = 1.0,
                 observe_relative_state: bool = True, collision_penalty: float = 10.0,
                 collision_radius: float = 0.0, start_kwargs: dict | None = None,
                 render_mode: str | None = None) -> None:
        team = thesis_team() if team is None else team
        if not isinstance(team, Team):
            raise InvalidConfigError("BearingFormationEnv team must be a hmas Team "
                                     "(Team.build(...), Team.from_file(...), thesis_team())")
        st = settings or SimSettings()
        if not isinstance(st, SimSettings):
            raise InvalidConfigError("BearingFormationEnv settings must be a SimSettings")
        for name, v in (("max_speed", max_speed), ("max_rate", max_rate),
                        ("collision_penalty", collision_penalty),
                        ("collision_radius", collision_radius)):
            if not (isinstance(v, (int, float)) and not isinstance(v, bool)
                    and math.isfinite(v) and v >= 0
                    and (v > 0 or name.startswith("collision"))):
                raise InvalidConfigError(
                    f"BearingFormationEnv {name} = {v!r}; accepted: a finite number > 0 "
                    "(>= 0 for collision_penalty and collision_radius)")
        if render_mode is not None:
            raise InvalidConfigError(f"render_mode {render_mode!r}: this env has no rendering; "
                                     "accepted: None")
        self.render_mode = None
        self.team = team
        self.settings = st
        self.max_speed, self.max_rate = float(max_speed), float(max_rate)
        self.observe_relative_state = bool(observe_relative_state)
        self.collision_penalty = float(collision_penalty)
        self.collision_radius = float(collision_radius)
        self._pairs = np.triu_indices(team.n, 1)  # every pair (i < j) for the radius check
        self._last_obs: dict | None = None
        self.start_kwargs = dict(start_kwargs or {})
        act = team.desired.actuation
        self.possible_agents = list(team.desired.names)
        self._index = {a: i for i, a in enumerate(self.possible_agents)}
        edges = team.graph.edges
        self.src, self.dst = edges[:, 0].astype(np.int64), edges[:, 1].astype(np.int64)
        self._out = [np.flatnonzero(self.src == i) for i in range(team.n)]
        lonely = [self.possible_agents[i] for i in range(team.n) if self._out[i].size == 0]
        if lonely:
            raise InvalidConfigError(f"agent(s) {lonely} measure no bearing (no outgoing "
                                     "edge); every agent of the env needs at least one")
        self.c_p = np.array([a.c_p for a in act])
        self.c_o = np.array([a.c_o for a in act])
        self._sel = SAController(team.graph, act, team.b_star).sel
        self.b_star = team.b_star
        groups = team.agent_groups()
        self._edge_groups = team.edge_groups() if len(groups) == 2 else {}
        self._act_spaces = {a: spaces.Box(-1.0, 1.0, (int(self.c_p[i] + self.c_o[i]),),
                                          dtype=np.float32)
                            for a, i in self._index.items()}
        self._obs_spaces = {}
        for a, i in self._index.items():
            k = int(self._out[i].size)
            d = {"bearings": spaces.Box(-1.0, 1.0, (k, 3), dtype=np.float64)}
            if self.observe_relative_state:
                d["distances"] = spaces.Box(0.0, np.inf, (k,), dtype=np.float64)
                d["relative_rotations"] = spaces.Box(-1.0, 1.0, (k, 3, 3), dtype=np.float64)
            self._obs_spaces[a] = spaces.Dict(d)
        self.agents: list[str] = []
        self._sim: Simulation | None = None
        self._np_random, _ = seeding.np_random(None)

    # ------------------------------------------------------------------ spaces
    def observation_space(self, agent: str) -> spaces.Dict:
        """Observation space of ``agent`` (module docstring)."""
        return self._obs_spaces[self._check_agent(agent)]

    def action_space(self, agent: str) -> spaces.Box:
        """Action space of ``agent``: ``(c_p + c_o,)`` normalised commands."""
        return self._act_spaces[self._check_agent(agent)]

    def _check_agent(self, agent: str) -> str:
        if agent not in self._index:
            raise InvalidInputError(f"unknown agent {agent!r}; agents: "
                                    f"{', '.join(self.possible_agents)}")
        return agent

    def out_edges(self, agent: str) -> np.ndarray:
        """Indices into ``team.graph.edges`` of the edges ``(i, j)`` that ``agent`` measures,
        in the order of its observation rows."""
        return self._out[self._index[self._check_agent(agent)]].copy()

    # ------------------------------------------------------------------ conversions
    def actions_to_command(self, actions: dict) -> tuple[np.ndarray, np.ndarray]:
        """Padded ``(δ_p, δ_o)`` (n, 3) of the agents' normalised actions (clipped)."""
        n = self.team.n
        dp, do = np.zeros((n, 3)), np.zeros((n, 3))
        unknown = sorted(set(actions) - set(self.agents))
        if unknown:
            raise InvalidInputError(f"actions for {unknown}, which are not live agents; live: "
                                    f"{', '.join(self.agents)}")
        for a in self.agents:
            if a not in actions:
                raise InvalidInputError(f"no action for agent {a!r}: every live agent acts")
            i = self._index[a]
            u = np.asarray(actions[a], dtype=float)
            cp, co = int(self.c_p[i]), int(self.c_o[i])
            if u.shape != (cp + co,) or not np.all(np.isfinite(u)):
                raise InvalidInputError(f"action of {a!r} must be {cp + co} finite numbers in "
                                        f"[-1, 1] ({cp} velocity, {co} rate), got shape "
                                        f"{u.shape}")
            u = np.clip(u, -1.0, 1.0)
            dp[i, :cp] = self.max_speed * u[:cp]
            do[i, :co] = self.max_rate * u[cp:]
        return dp, do

    def command_to_actions(self, delta_p: np.ndarray, delta_o: np.ndarray) -> dict:
        """The agents' normalised actions (float32, clipped) of padded commands (n, 3)."""
        out = {}
        for a in self.possible_agents:
            i = self._index[a]
            cp, co = int(self.c_p[i]), int(self.c_o[i])
            u = np.concatenate([np.asarray(delta_p[i, :cp]) / self.max_speed,
                                np.asarray(delta_o[i, :co]) / self.max_rate])
            out[a] = np.clip(u, -1.0, 1.0).astype(np.float32)
        return out

    # ------------------------------------------------------------------ the loop
    def _geometry(self, t: float, x: np.ndarray, signals: dict) -> dict:
        p, q = x[:, :3], x[:, 3:]
        R = rotations(q)
        diff = p[self.dst] - p[self.src]
        d = np.sqrt(np.einsum("ki,ki->k", diff, diff))
        if np.min(d) <= 1e-9:
            k = int(np.argmin(d))
            return {"collided": f"agents {self.src[k]} and {self.dst[k]} met"}
        b = np.einsum("kji,kj->ki", R[self.src], diff) / d[:, None]
        collided = None
        if self.collision_radius > 0:
            i, j = self._pairs
            dd = np.linalg.norm(p[j] - p[i], axis=1)
            k = int(np.argmin(dd))
            if dd[k] < self.collision_radius:
                collided = (f"agents {i[k]} and {j[k]} came within {dd[k]:.4g} m "
                            f"(collision_radius {self.collision_radius:g} m)")
        return {"R": R, "d": d, "b": b, "collided": collided}

    def _bearings(self, t: float, x: np.ndarray, signals: dict) -> np.ndarray | None:
        g = signals["geometry"]
        if "b" not in g:  # agents met: no bearing is defined
            return None
        return measure_bearings(g["b"], self.settings.sigma, self._np_random,
                                self.settings.noise_model)

    def _alpha(self, g: dict) -> tuple[float, dict]:
        err = np.arccos(np.clip(np.einsum("ki,ki->k", g["b"], self.b_star), -1.0, 1.0))
        return float(err.mean()), {k: float(err[v].mean()) for k, v in self._edge_groups.items()}

    def _observe(self) -> tuple[dict, float | None]:
        sim = self._sim
        t, x, s = sim.t, sim.x, sim.signals
        for st in self._stages:
            s[st.name] = st.measure(t, x, s)
        g = s["geometry"]
        if "b" not in g:  # agents met: no bearing is defined, keep the last observation
            return {a: {k: v.copy() for k, v in self._last_obs[a].items()}
                    for a in self.agents}, None
        b = s["bearings"]
        rel = np.einsum("kji,kjl->kil", g["R"][self.src], g["R"][self.dst]) \
            if self.observe_relative_state else None
        obs = {}
        for a in self.agents:
            k = self._out[self._index[a]]
            o = {"bearings": np.clip(b[k], -1.0, 1.0)}
            if rel is not None:
                o["distances"] = g["d"][k].copy()
                o["relative_rotations"] = np.clip(rel[k], -1.0, 1.0)
            obs[a] = o
        self._last_obs = obs
        alpha, ga = self._alpha(g)
        if self.t_s is None and alpha < self.settings.threshold:
            self.t_s = t
        for k, v in ga.items():
            if self._t_g[k] is None and v < self.settings.threshold:
                self._t_g[k] = t
        return obs, alpha

    def reset(self, seed: int | None = None, options: dict | None = None
              ) -> tuple[dict, dict]:
        """A new episode from a random start (:func:`sample_start`); returns
        ``(observations, infos)``. ``options`` may give ``{"start": Start}`` to start from a
        given pose instead (other keys are ignored, as PettingZoo's API test expects)."""
        if seed is not None:
            self._np_random, _ = seeding.np_random(seed)
        start = (options or {}).get("start")
        if start is None:
            start = sample_start(self.team, self._np_random, **self.start_kwargs)
        p, _ = check_start(self.team, start)
        q = np.asarray(start.quaternions, float)
        q = q / np.linalg.norm(q, axis=1, keepdims=True)
        dt = self.settings.dt
        self._stages = [CachedStage("geometry", dt, self._geometry),
                        CachedStage("bearings", dt, self._bearings)]
        self._hold = _Hold(dt)
        self._sim = Simulation(
            PosePlant(dt, self._sel.planar), np.concatenate([p, q], axis=1),
            stages=self._stages, controllers=[self._hold],
            events=[Event("collision", lambda t, x, s: s["geometry"]["collided"],
                          when="sample")])
        self.agents = list(self.possible_agents)
        self.t_s: float | None = None
        self._t_g: dict = {k: None for k in self._edge_groups}
        obs, alpha = self._observe()
        if alpha is None:  # check_start refuses agents at one point: not expected
            raise InvalidConfigError("the start has two agents at one point")
        info = {"t": 0.0, "alpha": alpha, "t_s": self.t_s, "phase": "running",
                "t_s_groups": dict(self._t_g)}
        return obs, {a: dict(info) for a in self.agents}

    def step(self, actions: dict) -> tuple[dict, dict, dict, dict, dict]:
        """Hold the agents' actions for one period ``dt``; returns PettingZoo's
        ``(observations, rewards, terminations, truncations, infos)``."""
        if self._sim is None or not self.agents:
            raise InvalidConfigError("call reset() before step() (or after the episode ended)")
        dp, do = self.actions_to_command(actions)
        v, w = commands_to_body(self._sel, dp, do)
        sim = self._sim
        self._hold.command = Held(BodyCommand(dp, do, v, w),
                                  sim.signals["geometry"]["R"])
        sim.tick()
        obs, alpha = self._observe()
        st = self.settings
        collided = bool(sim.signals["geometry"]["collided"])
        if collided:
            r, term, phase = -self.collision_penalty, True, "collision"
        else:
            settled = self.t_s is not None and all(v is not None for v in self._t_g.values())
            r, term, phase = -alpha * st.dt, settled, ("settled" if settled else "running")
        trunc = (not term) and sim.t >= st.horizon - 1e-9
        info = {"t": sim.t, "alpha": alpha, "t_s": self.t_s, "phase": phase,
                "t_s_groups": dict(self._t_g)}
        agents = self.agents
        out = (obs, {a: float(r) for a in agents}, {a: bool(term) for a in agents},
               {a: bool(trunc) for a in agents}, {a: dict(info) for a in agents})
        if term or trunc:
            self.agents = []
        return out

    def state(self) -> np.ndarray:
        """The global state ``[p | q]`` (n, 7) of the engine (positions [m], quaternions)."""
        if self._sim is None:
            raise InvalidConfigError("call reset() first")
        return np.array(self._sim.x)

    def close(self) -> None:
        """Nothing to release."""


class SAFormationPolicy:
    """The SA law (2.13)/(2.25) as a (centralised) policy of :class:`BearingFormationEnv`.

    Agent ``i``'s command uses its own edges and those of the agents that measure it, so the
    policy assembles the bearings of all agents' observations (as a team exchanging its
    measurements would) and needs ``observe_relative_state=True``.

    Parameters
    ----------
    env : BearingFormationEnv
    k_c : float
        Gain of the law.
    scaling : {"inverse", "distance"}
        Edge weights (see :mod:`hmas.control.formation.sa`).

    Attributes
    ----------
    clipped : int
        Number of steps whose command did not fit the action box (and was clipped).
    """

    def __init__(self, env: BearingFormationEnv, k_c: float = 1.0,
                 scaling: str = "inverse") -> None:
        if not isinstance(env, BearingFormationEnv):
            raise InvalidInputError("SAFormationPolicy needs a BearingFormationEnv")
        if not env.observe_relative_state:
            raise InvalidConfigError("the SA law needs distances and relative attitudes: "
                                     "build the env with observe_relative_state=True")
        self.env = env
        self.controller = sa_controller(env.team, k_c=k_c, scaling=scaling)
        self.clipped = 0

    def act(self, observations: dict) -> dict:
        """Actions of the live agents for their observations."""
        env = self.env
        m = env.team.graph.m
        b, d, rel = np.zeros((m, 3)), np.ones(m), np.tile(np.eye(3), (m, 1, 1))
        for a, o in observations.items():
            k = env.out_edges(a)
            b[k], d[k], rel[k] = o["bearings"], o["distances"], o["relative_rotations"]
        cmd = self.controller.command(b, d, rel)
        if (np.abs(cmd.delta_p).max() > env.max_speed
                or np.abs(cmd.delta_o).max() > env.max_rate):
            self.clipped += 1
        acts = env.command_to_actions(cmd.delta_p, cmd.delta_o)
        return {a: acts[a] for a in observations}
