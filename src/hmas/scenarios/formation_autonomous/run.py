"""Runs of ``formation_autonomous``: the §2.5 team under the SA law fed either the true
distances (``true``) or the distances of the bearing-only self-localization
(``estimated``, :class:`hmas.estimation.network_localization.BearingLocalizer`). A run's seed
spawns its start, its control-bearing noise and its localization-bearing noise, so the two
controllers of one run index are paired (same start, same control-bearing noise).

The team-size study (:func:`run_scale_study`) compares the bearing-only SA with the
generalized law with a few distances (``bearing_distance``) on teams of 7 (§2.5) and 20
agents (:func:`team_20`) from perturbed starts (:func:`perturbed_start`): random square
starts fold the 20-agent near-neighbour formation into undesired equilibria of the SA law
(in exploratory runs with 3 to 8 neighbours per agent, most random square starts left α
stuck between 10° and 20° for the whole horizon), so both team sizes start from the desired
formation scaled, moved and perturbed instead."""

from __future__ import annotations

import math
from functools import cache

import numpy as np

from hmas.campaign import run_campaign, shared_executor
from hmas.control.formation.generalized import GeneralizedSAController
from hmas.control.formation.sa import SAParams
from hmas.errors import InvalidConfigError
from hmas.estimation.network_localization import (
    BearingLocalizer,
    localizability,
    problem_from_positions,
)
from hmas.geometry.quaternion import quat_from_axis_angle
from hmas.scenarios.formation_autonomous.config import AutonomousConfig
from hmas.sim.systems.formation import (
    SimSettings,
    Start,
    Team,
    sa_controller,
    sample_start,
    simulate,
)
from hmas.sim.systems.formation import thesis_team as _thesis_team

__all__ = ["DISTANCE_EDGES", "MODES", "SCALE_MODES", "SCENARIO_KEYS", "TEAM_SIZES",
           "check_localizable", "distance_edges_of", "perturbed_start", "run_experiment", "run_one",
           "run_scale_study", "scale_error", "simulate_one", "team_20", "team_of"]

MODES = ("true", "estimated", "bearing_distance")
"""``true``: SA (2.13) with the true distances; ``estimated``: SA with the distances of the
self-localization; ``bearing_distance``: the generalized law
(:class:`hmas.control.formation.generalized.GeneralizedSAController`, true distances) with
distance terms on the edges :data:`DISTANCE_EDGES` of ``G``."""

DISTANCE_EDGES = (0, 10, 20)
"""Edges of the §2.5 team's ``G`` (indices) that also measure a distance in mode
``bearing_distance`` (:func:`distance_edges_of` of that team)."""

TEAM_SIZES = (7, 20)
"""Team sizes of the team-size study: the §2.5 team and :func:`team_20`."""

SCALE_MODES = ("true", "bearing_distance")
"""Modes of the team-size study: bearing-only SA and SA with a few distances."""


def team_20() -> Team:
    """20 agents: 12 UGVs on a circle of radius 5 m at ``z = 0`` (every 30°), 8 fully
    actuated UAVs on a circle of radius 3 m (every 45° from 22.5°) at heights 3 / 3.5 m
    alternately; every agent senses its 4 nearest agents and is sensed back (94 directed
    edges; infinitesimally bearing rigid, checked by the tests)."""
    a = np.deg2rad(np.arange(12) * 30.0)
    pg = np.column_stack([5.0 * np.cos(a), 5.0 * np.sin(a), np.zeros(12)])
    b = np.deg2rad(22.5 + np.arange(8) * 45.0)
    pa = np.column_stack([3.0 * np.cos(b), 3.0 * np.sin(b), 3.0 + 0.5 * (np.arange(8) % 2)])
    p = np.vstack([pg, pa])
    d = np.linalg.norm(p[:, None] - p[None], axis=2) + np.eye(20) * 1e9
    near = np.argsort(d, axis=1, kind="stable")[:, :4]
    pairs = {(i, int(j)) for i in range(20) for j in near[i]}
    pairs |= {(j, i) for i, j in pairs}
    names = tuple(f"ugv{i}" for i in range(12)) + tuple(f"uav{i}" for i in range(8))
    return Team.build(("ugv",) * 12 + ("uav",) * 8, p, sorted(pairs), names=names)


@cache
def team_of(n: int) -> Team:
    """The team of ``n`` agents (:data:`TEAM_SIZES`)."""
    if n == 7:
        return _thesis_team()
    if n == 20:
        return team_20()
    raise InvalidConfigError(f"no formation_autonomous team of {n!r} agents; accepted: "
                             f"{list(TEAM_SIZES)}")


def distance_edges_of(team: Team) -> tuple[int, ...]:
    """Three edges of ``G`` spread over its edge list, ``(0, m // 3, 2 m // 3)``, that also
    measure a distance in mode ``bearing_distance`` (:data:`DISTANCE_EDGES` for §2.5)."""
    m = team.graph.m
    return (0, m // 3, 2 * m // 3)


def perturbed_start(team: Team, rng: np.random.Generator, scale: tuple[float, float],
                    perturbation: float, yaw0_deg: float) -> Start:
    """The desired formation scaled about its centroid by ``U(scale)``, every agent moved by
    ``U(±perturbation)`` [m] per axis (planar agents kept at ``z = 0``), yaws ``U(±yaw0_deg)``
    for agents with rotational actuation (the desired attitudes are level: identity or yaw)."""
    p = team.desired.positions
    n = team.n
    c = p.mean(axis=0)
    x = c + rng.uniform(*scale) * (p - c) + rng.uniform(-perturbation, perturbation, (n, 3))
    x[team.planar, 2] = 0.0
    yaw = rng.uniform(-1.0, 1.0, n) * np.deg2rad(yaw0_deg)
    q = quat_from_axis_angle(np.tile([0.0, 0.0, 1.0], (n, 1)), yaw)
    fixed = np.array([a.c_o == 0 for a in team.desired.actuation])
    q[fixed] = team.desired.quaternions[fixed]
    return Start(x, q)


def _edges(team) -> np.ndarray:
    return team.graph.edges


def check_localizable(c: AutonomousConfig) -> dict:
    """Rigidity report (dict) of the localization framework at the desired formation; raises
    :class:`~hmas.errors.NotRigidError` before anything runs when it cannot localize."""
    team = _thesis_team()
    p = team.desired.positions
    return localizability(problem_from_positions(p, _edges(team), list(c.anchors)),
                          p).to_dict()


def simulate_one(config: dict, seed: int, record: bool = False):
    """One closed loop: ``(FormationRun, localizer or None)``."""
    s = config["scenario"]
    team = team_of(int(config.get("team", 7)))
    rng_init, rng_noise, rng_loc = (np.random.default_rng(x)
                                    for x in np.random.SeedSequence(seed).spawn(3))
    if config.get("start", "square") == "perturbed":
        start = perturbed_start(team, rng_init, tuple(s["start_scale"]),
                                s["init_perturbation"], s["yaw0_deg"])
    else:
        start = sample_start(team, rng_init, s["init_half_width"], s["yaw0_deg"],
                             s["min_separation"])
    sigma = math.radians(config["sigma_deg"])
    study = config.get("start") == "perturbed"  # team-size study: fixed simulated time
    settings = SimSettings(dt=s["dt"], horizon=s["scale_horizon"] if study else s["horizon"],
                           sigma=sigma, threshold=math.radians(s["threshold_deg"]),
                           record=record, stop_at_settle=not study)
    loc = None
    ctl = sa_controller(team, s["k_c"])
    if config["mode"] == "estimated":
        loc = BearingLocalizer(_edges(team), s["anchors"], rng_loc, sigma, s["iterations"])
    elif config["mode"] == "bearing_distance":
        ctl = GeneralizedSAController(team.desired, distance_edges_of(team),
                                      SAParams(s["k_c"]), s["k_d"])
    res = simulate(team, ctl, start, rng_noise, settings, relative_state=loc)
    return res, loc


def scale_error(team, positions: np.ndarray) -> float:
    """``median_ij |d_ij / d*_ij - 1|`` over the edges of ``G`` (0 at the desired scale)."""
    e = _edges(team)
    p, q = np.asarray(positions), team.desired.positions
    d = np.linalg.norm(p[e[:, 1]] - p[e[:, 0]], axis=1)
    return float(np.median(np.abs(d / np.linalg.norm(q[e[:, 1]] - q[e[:, 0]], axis=1) - 1.0)))


def run_one(config: dict, run_index: int, seed: int) -> dict:
    """Campaign run function: settling time [s], effort, final α [deg], localization error."""
    res, loc = simulate_one(config, seed)
    return {"t_s": res.t_s, "E_s": res.E_s, "E_total": res.E_total, "collided": res.collided,
            "alpha_end_deg": float(np.degrees(res.alpha[-1])),
            "scale_error": scale_error(team_of(int(config.get("team", 7))),
                                       res.final_positions),
            "loc_error_end": None if loc is None or not loc.errors else loc.errors[-1]}


SCENARIO_KEYS = ("horizon", "dt", "threshold_deg", "k_c", "init_half_width", "yaw0_deg",
                 "min_separation", "iterations", "k_d", "anchors")
"""Settings of one closed loop (the ``scenario`` of :func:`simulate_one`)."""


def run_experiment(c: AutonomousConfig, seed: int, store, campaign) -> dict:
    """Both modes at every noise level: ``{sigma: {mode: metrics list}}``."""
    scen = {k: getattr(c, k) for k in SCENARIO_KEYS if k != "anchors"}
    scen["anchors"] = list(c.anchors)
    out: dict = {}
    with shared_executor(campaign):
        for sig in c.sigma_deg:
            out[f"{float(sig):g}"] = {
                m: run_campaign(f"formation_autonomous/sigma={float(sig):g}/{m}", run_one,
                                {"mode": m, "sigma_deg": float(sig), "scenario": scen},
                                c.runs, seed, store, campaign, stream=0).metrics
                for m in MODES}
    return out


def run_scale_study(c: AutonomousConfig, seed: int, store, campaign) -> dict:
    """Bearing-only SA vs SA with a few distances (weight ``c.scale_k_d``) on every team size
    of ``c.scale_teams`` at noise ``c.scale_sigma_deg``, perturbed starts, every run
    simulated for ``c.scale_horizon`` (no stop at settling): ``{n: {mode: metrics}}``."""
    scen = {k: getattr(c, k) for k in ("dt", "threshold_deg", "k_c", "yaw0_deg",
                                       "init_perturbation", "scale_horizon")}
    scen["k_d"] = c.scale_k_d
    scen["start_scale"] = list(c.start_scale)
    sig = float(c.scale_sigma_deg)
    out: dict = {}
    with shared_executor(campaign):
        for n in c.scale_teams:
            out[str(int(n))] = {
                m: run_campaign(f"formation_autonomous/team={int(n)}/sigma={sig:g}/{m}",
                                run_one, {"mode": m, "sigma_deg": sig, "scenario": scen,
                                          "team": int(n), "start": "perturbed"},
                                c.runs, seed, store, campaign, stream=1).metrics
                for m in SCALE_MODES}
    return out
