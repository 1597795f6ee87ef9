"""The runs of the ``localization_distributed`` experiment and its ``results.json``.

Monte Carlo (campaign ``localization_distributed``, stream :data:`~.config.STREAM`): run ``i``
is trial ``i // C`` of case ``i % C`` (cases: S_a, S_b, S_c on the complete and the path graph,
then every ``n_seekers`` x ``graphs``). A run draws its seekers (S_x: fixed; else uniform on the
shell) and one set of bearings from ``default_rng(seed)``, and solves with the centralized
Algorithm 1 (:func:`hmas.estimation.localization.localize`, the reference) and the distributed
one (:func:`hmas.estimation.distributed.distributed_localize`, ``rounds`` per consensus).

Active sensing: the six seekers of :data:`~.config.ACTIVE_START`, centralized
(:func:`hmas.sim.systems.active_sensing.run_active_sensing`) and distributed
(:func:`hmas.sim.systems.distributed_sensing.run_distributed_sensing`), same seed.
"""

from __future__ import annotations

import time

import numpy as np

from hmas.campaign import derive_seed, run_campaign, to_jsonable
from hmas.estimation.distributed import distributed_localize, make_graph
from hmas.estimation.localization import bearing_function, localize
from hmas.geometry import isotropic_cov, perturb_bearings
from hmas.scenarios.config import to_dict
from hmas.scenarios.localization_distributed.config import (
    ACTIVE_START,
    SCENARIOS,
    SMALL_GRAPHS,
    STREAM,
    TARGET,
    DistributedConfig,
)
from hmas.scenarios.registry import ExperimentContext
from hmas.sim.systems.active_sensing import ActiveSensingParams, run_active_sensing
from hmas.sim.systems.distributed_sensing import (
    DistributedSensingParams,
    run_distributed_sensing,
)

__all__ = ["cases", "trial", "aggregate", "rounds_study", "run_active", "compute"]

STUDY_ROUNDS = (1, 3, 10, 30, 100, 300, 1000)
"""Consensus rounds per sum of :func:`rounds_study`."""


def cases(cfg: dict) -> list[tuple[str, int, str, bool]]:
    """``(team, n_seekers, graph, partial)`` of every case, in run order (team ``"S_a"``...
    or ``"shell"``; ``partial``: a random ``blind_fraction`` of the seekers do not see the
    target)."""
    out = [(name, 3, g, False) for name in SCENARIOS for g in SMALL_GRAPHS]
    out += [("shell", int(n), g, False) for n in cfg["n_seekers"] for g in cfg["graphs"]]
    if cfg["blind_fraction"] > 0 and cfg["n_seekers"]:
        out += [("shell", int(cfg["n_seekers"][0]), g, True) for g in ("ring", "complete")]
    return out


def trial(config: dict, index: int, seed: int) -> dict:
    """Campaign run: one trial of case ``index % len(cases)`` (module docstring)."""
    cs = cases(config)
    team, n, graph, partial = cs[index % len(cs)]
    rng = np.random.default_rng(seed)
    pt = np.asarray(TARGET)
    if team == "shell":
        u = rng.normal(size=(n, 3))
        P = pt + config["shell_radius_m"] * u / np.linalg.norm(u, axis=1, keepdims=True)
    else:
        P = np.asarray(SCENARIOS[team])
    sigma = float(np.deg2rad(config["sigma_deg"]))
    B = perturb_bearings(bearing_function(pt, P), isotropic_cov(sigma), rng)
    g = make_graph(graph, P, radius=config["radio_range_m"], k=min(config["knn_k"], n - 1))
    vis = np.ones(n, dtype=bool)
    if partial:  # at least 2 seekers see it; the others only relay
        vis = rng.uniform(size=n) >= config["blind_fraction"]
        vis[rng.choice(n, 2, replace=False)] = True
    c = localize(P[vis], B[vis], sigma=sigma, eps=config["eps"], max_iter=config["max_iter"])
    d = distributed_localize(P, B, g, sigma=sigma, visible=vis, rounds=config["rounds"],
                             eps=config["eps"], max_iter=config["max_iter"])
    ok = d.ok
    diff = float(np.max(np.abs(d.estimates[ok] - c.estimate))) if ok.all() else None
    cov_diff = float(np.max(np.abs(d.covariances[ok] - c.covariance))
                     / np.max(np.abs(c.covariance))) if ok.all() else None
    return {"case": index % len(cs), "graph": graph, "team": team, "n_seekers": n,
            "partial_sensing": partial, "seeing": int(vis.sum()),
            "algebraic_connectivity": g.algebraic_connectivity, "connected": g.connected,
            "status": d.status, "rounds": d.rounds, "messages": d.messages,
            "iterations": d.iterations, "iterations_centralized": c.iterations,
            "max_abs_diff_to_centralized_m": diff, "cov_rel_diff_to_centralized": cov_diff,
            "sq_err_centralized_m2": float(np.sum((c.estimate - pt) ** 2)),
            "sq_err_m2": float(np.mean(np.sum((d.estimates[ok] - pt) ** 2, axis=1)))
            if ok.any() else None}


def _rmse_and_se(sq: np.ndarray) -> tuple[float, float]:
    """RMSE [m] and its standard error by the delta method, ``se(MSE) / (2 RMSE)``."""
    m = float(np.mean(sq))
    se = float(np.std(sq, ddof=1) / np.sqrt(sq.size)) if sq.size > 1 else float("nan")
    r = float(np.sqrt(m))
    return r, se / (2 * r) if r > 0 else float("nan")


def aggregate(cfg: dict, metrics: list) -> list[dict]:
    """One row per case: the ``cases`` of ``results.json`` (schema of issue 17, plus the
    centralized reference and the counts)."""
    out = []
    for k, (team, n, graph, partial) in enumerate(cases(cfg)):
        ms = [m for m in metrics if m is not None and m["case"] == k]
        good = [m for m in ms if m["max_abs_diff_to_centralized_m"] is not None]
        sq = np.array([m["sq_err_m2"] for m in good])
        sq_c = np.array([m["sq_err_centralized_m2"] for m in good])
        rmse, rmse_se = _rmse_and_se(sq) if sq.size else (None, None)
        rmse_c, rmse_c_se = _rmse_and_se(sq_c) if sq_c.size else (None, None)
        diffs = [m["max_abs_diff_to_centralized_m"] for m in good]
        out.append({
            "graph": graph, "team": team, "n_seekers": n, "partial_sensing": partial,
            "seeing_mean": float(np.mean([m["seeing"] for m in ms])) if ms else None,
            "algebraic_connectivity": float(np.mean([m["algebraic_connectivity"] for m in ms]))
            if ms else None,
            "rounds": float(np.mean([m["rounds"] for m in good])) if good else None,
            "messages": float(np.mean([m["messages"] for m in good])) if good else None,
            "iterations": float(np.mean([m["iterations"] for m in good])) if good else None,
            "max_abs_diff_to_centralized_m": float(np.max(diffs)) if diffs else None,
            "cov_rel_diff_to_centralized": float(np.max([m["cov_rel_diff_to_centralized"]
                                                         for m in good])) if good else None,
            "rmse_m": rmse, "rmse_se_m": rmse_se,
            "rmse_centralized_m": rmse_c, "rmse_centralized_se_m": rmse_c_se,
            "trials": len(ms), "trials_with_estimate": len(good),
            "statuses": sorted({m["status"] for m in ms}),
        })
    return out


def rounds_study(cfg: DistributedConfig, seed: int) -> dict:
    """Tolerance against rounds: one bearing set of the first team size on the ring and the
    knn graph, solved with each of :data:`STUDY_ROUNDS` rounds per sum; the difference to the
    centralized estimate beside the consensus bound ``ρ^r``."""
    n = int(cfg.n_seekers[0])
    rng = np.random.default_rng(derive_seed(seed, 1, STREAM + 1))
    u = rng.normal(size=(n, 3))
    pt = np.asarray(TARGET)
    P = pt + cfg.shell_radius_m * u / np.linalg.norm(u, axis=1, keepdims=True)
    sigma = float(np.deg2rad(cfg.sigma_deg))
    B = perturb_bearings(bearing_function(pt, P), isotropic_cov(sigma), rng)
    c = localize(P, B, sigma=sigma, eps=cfg.eps, max_iter=cfg.max_iter)
    out: dict = {"n_seekers": n, "rounds": list(STUDY_ROUNDS)}
    for kind in ("ring", "knn"):
        g = make_graph(kind, P, k=min(cfg.knn_k, n - 1))
        diffs, status = [], []
        for r in STUDY_ROUNDS:
            d = distributed_localize(P, B, g, sigma=sigma, rounds=r, eps=cfg.eps,
                                     max_iter=cfg.max_iter)
            diffs.append(float(np.max(np.abs(d.estimates - c.estimate))) if d.ok.all()
                         else None)
            status.append(d.status)
        out[kind] = {"algebraic_connectivity": g.algebraic_connectivity,
                     "mixing_rate": g.mixing_rate, "max_abs_diff_m": diffs, "status": status,
                     "bound": [g.mixing_rate ** r for r in STUDY_ROUNDS]}
    return out


def run_active(cfg: DistributedConfig, seed: int) -> tuple:
    """Centralized and distributed active sensing from :data:`ACTIVE_START`, one seed."""
    a_seed = derive_seed(seed, 0, STREAM + 1)
    sigma = float(np.deg2rad(cfg.sigma_deg))
    P0, pt = np.asarray(ACTIVE_START), np.asarray(TARGET)
    cen = run_active_sensing(P0, pt, np.random.default_rng(a_seed), sigma=sigma,
                             params=ActiveSensingParams(gain=cfg.active_gain,
                                                        duration=cfg.active_duration,
                                                        eps=cfg.eps, max_iter=cfg.max_iter),
                             seed=a_seed)
    dis = run_distributed_sensing(
        P0, pt, np.random.default_rng(a_seed), sigma=sigma,
        params=DistributedSensingParams(gain=cfg.active_gain, duration=cfg.active_duration,
                                        graph=cfg.active_graph,
                                        radius=cfg.radio_range_m, k=min(cfg.knn_k, 5),
                                        consensus_tol=cfg.active_consensus_tol, eps=cfg.eps,
                                        max_iter=cfg.max_iter), seed=a_seed)
    return cen, dis


def _active_summary(cen, dis) -> dict:
    return {
        "seed": cen.seed, "n_seekers": int(cen.seekers.shape[1]),
        "J_initial": float(cen.J_true[0]),
        "J_final_centralized": float(cen.J_true[-1]), "J_final_distributed": float(dis.J_true[-1]),
        "cond_final_centralized": float(cen.cond_true[-1]),
        "cond_final_distributed": float(dis.cond_true[-1]),
        "messages_total": int(dis.messages.sum()), "rounds_total": int(dis.rounds.sum()),
        "max_disagreement_m": float(np.max(dis.disagreement_m)),
        "max_seeker_gap_m": float(np.max(np.linalg.norm(cen.seekers - dis.seekers, axis=2))),
        "series": {"t": cen.t, "J_centralized": cen.J_true, "J_distributed": dis.J_true,
                   "cond_centralized": cen.cond_true, "cond_distributed": dis.cond_true,
                   "seekers_centralized": cen.seekers, "seekers_distributed": dis.seekers},
    }


def compute(cfg: DistributedConfig, ctx: ExperimentContext) -> dict:
    """The whole experiment for seed ``ctx.seed`` (campaign into ``ctx.out / "campaign.db"``,
    options ``ctx.campaign``): the ``results.json`` content without ``figures``."""
    c, seed = to_dict(cfg), ctx.seed
    n_cases = len(cases(c))
    t0 = time.perf_counter()
    res = run_campaign("localization_distributed", trial, c, runs=cfg.runs * n_cases,
                       seed=seed, store=ctx.out / "campaign.db", options=ctx.campaign,
                       stream=STREAM)
    wall = time.perf_counter() - t0
    study = rounds_study(cfg, seed)
    t1 = time.perf_counter()
    cen, dis = run_active(cfg, seed)
    return to_jsonable({
        "seed": int(seed), "config": c, "trials": cfg.runs, "sigma_rad": np.deg2rad(cfg.sigma_deg),
        "cases": aggregate(c, res.metrics), "failed_runs": res.n_failed,
        "errors": {str(k): v for k, v in list(res.errors.items())[:5]},
        "monte_carlo_wall_time_s": wall, "rounds_study": study,
        "active_sensing": {**_active_summary(cen, dis), "graph": cfg.active_graph,
                           "wall_time_s": time.perf_counter() - t1},
    })
