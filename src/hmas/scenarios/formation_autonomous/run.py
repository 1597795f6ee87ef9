"""Runs of ``formation_autonomous``: the §2.5 team under the SA law fed either the true
distances (``true``) or the distances of the bearing-only self-localization
(``estimated``, :class:`hmas.estimation.network_localization.BearingLocalizer`). A run's seed
spawns its start, its control-bearing noise and its localization-bearing noise, so the two
controllers of one run index are paired (same start, same control-bearing noise)."""

from __future__ import annotations

import math

import numpy as np

from hmas.campaign import run_campaign, shared_executor
from hmas.control.formation.generalized import GeneralizedSAController
from hmas.control.formation.sa import SAParams
from hmas.estimation.network_localization import (
    BearingLocalizer,
    localizability,
    problem_from_positions,
)
from hmas.scenarios.formation_autonomous.config import AutonomousConfig
from hmas.sim.systems.formation import SimSettings, sa_controller, sample_start, simulate
from hmas.sim.systems.formation import thesis_team as _thesis_team

__all__ = ["DISTANCE_EDGES", "MODES", "check_localizable", "run_experiment", "run_one",
           "scale_error", "simulate_one"]

MODES = ("true", "estimated", "bearing_distance")
"""``true``: SA (2.13) with the true distances; ``estimated``: SA with the distances of the
self-localization; ``bearing_distance``: the generalized law
(:class:`hmas.control.formation.generalized.GeneralizedSAController`, true distances) with
distance terms on the edges :data:`DISTANCE_EDGES` of ``G``."""

DISTANCE_EDGES = (0, 10, 20)
"""Edges of ``G`` (indices) that also measure a distance in mode ``bearing_distance``."""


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
    team = _thesis_team()
    rng_init, rng_noise, rng_loc = (np.random.default_rng(x)
                                    for x in np.random.SeedSequence(seed).spawn(3))
    start = sample_start(team, rng_init, s["init_half_width"], s["yaw0_deg"],
                         s["min_separation"])
    sigma = math.radians(config["sigma_deg"])
    settings = SimSettings(dt=s["dt"], horizon=s["horizon"], sigma=sigma,
                           threshold=math.radians(s["threshold_deg"]), record=record)
    loc = None
    ctl = sa_controller(team, s["k_c"])
    if config["mode"] == "estimated":
        loc = BearingLocalizer(_edges(team), s["anchors"], rng_loc, sigma, s["iterations"])
    elif config["mode"] == "bearing_distance":
        ctl = GeneralizedSAController(team.desired, DISTANCE_EDGES, SAParams(s["k_c"]),
                                      s["k_d"])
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
            "scale_error": scale_error(_thesis_team(), res.final_positions),
            "loc_error_end": None if loc is None or not loc.errors else loc.errors[-1]}


def run_experiment(c: AutonomousConfig, seed: int, store, campaign) -> dict:
    """Both modes at every noise level: ``{sigma: {mode: metrics list}}``."""
    scen = {k: getattr(c, k) for k in ("horizon", "dt", "threshold_deg", "k_c",
                                       "init_half_width", "yaw0_deg", "min_separation",
                                       "iterations", "k_d")}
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
