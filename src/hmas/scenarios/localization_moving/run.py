"""The runs of the ``localization_moving`` experiment and its ``results.json``.

Campaign ``localization_moving`` (stream :data:`~.config.STREAM`): run ``i`` runs the four
:data:`~.config.CASES` from the same seed (so the arms with and without active sensing are
paired), each an engine run of :func:`hmas.sim.systems.tracking.run_tracking`.
"""

from __future__ import annotations

import time

import numpy as np

from hmas.campaign import run_campaign, to_jsonable
from hmas.campaign.stats import paired_test
from hmas.estimation.tracking import nees_band
from hmas.models.target import MovingTarget3D
from hmas.scenarios.config import to_dict
from hmas.scenarios.localization_moving.config import CASES, START, STREAM, TARGET, MovingConfig
from hmas.scenarios.registry import ExperimentContext
from hmas.sim.systems.tracking import TrackingParams, run_tracking

__all__ = ["ALPHA", "one_run", "aggregate", "compute"]

ALPHA = 0.05
"""Level of the NEES band and of the paired tests."""


def _model(config: dict, motion: str) -> tuple[MovingTarget3D, float]:
    if motion == "constant_velocity":
        return MovingTarget3D(motion, q=config["q_target"]), config["q_target"]
    return (MovingTarget3D(motion, a_max=config["a_max"], hold_s=config["hold_s"]),
            config["q_filter_maneuvering"])


def one_run(config: dict, index: int, seed: int) -> dict:
    """Campaign run: the four cases from ``seed``; per case the error [m] and NEES series."""
    out: dict = {"seed": int(seed)}
    sigma = float(np.deg2rad(config["sigma_deg"]))
    for motion, active in CASES:
        model, q = _model(config, motion)
        p = TrackingParams(period=config["period"], duration=config["duration"], active=active,
                           gain=config["gain"], q_filter=max(q, 1e-9),
                           v_sigma=config["v_sigma"])
        r = run_tracking(np.asarray(START), np.asarray(TARGET), config["velocity"], model,
                         sigma, seed, p)
        out[f"{motion}/{int(active)}"] = {"error_m": r.error_m.tolist(), "nees": r.nees.tolist(),
                                          "cond_true": r.cond_true.tolist()}
    out["t"] = r.t.tolist()
    return out


def aggregate(cfg: dict, metrics: list) -> tuple[list, dict, dict]:
    """``cases`` (issue-17 schema plus details), the per-time series and the paired tests."""
    ms = [m for m in metrics if m is not None]
    t = np.asarray(ms[0]["t"])
    late = t >= cfg["burn_in_s"] - 1e-9
    M = len(ms)
    lo, hi = nees_band(6, M, ALPHA)
    cases, series, per_run = [], {"t": t}, {}
    for motion, active in CASES:
        k = f"{motion}/{int(active)}"
        E = np.array([m[k]["error_m"] for m in ms])
        N = np.array([m[k]["nees"] for m in ms])
        avg_nees = N.mean(axis=0)
        inside = (avg_nees >= lo) & (avg_nees <= hi)
        per_run[k] = np.sqrt(np.mean(E[:, late] ** 2, axis=1))
        series[k] = {"rmse_m": np.sqrt(np.mean(E**2, axis=0)), "nees_mean": avg_nees,
                     "cond_true_median": np.median(np.array([m[k]["cond_true"] for m in ms]),
                                                   axis=0)}
        cases.append({
            "target_motion": motion, "active_sensing": bool(active),
            "rmse_m": float(np.sqrt(np.mean(E[:, late] ** 2))),
            "nees_mean": float(np.mean(N[:, late])), "nees_band": [lo, hi],
            "nees_final_mean": float(avg_nees[-1]),
            "nees_final_inside_band": bool(inside[-1]),
            "nees_fraction_of_times_inside_band": float(np.mean(inside[late])),
            "track_loss_rate": float(np.mean(np.any(E[:, late] > cfg["loss_threshold_m"],
                                                    axis=1))),
            "runs": M,
        })
    tests = {motion: paired_test(per_run[f"{motion}/1"], per_run[f"{motion}/0"], "less", ALPHA,
                                 labels=("active", "follow")).to_dict()
             for motion in ("constant_velocity", "maneuvering")}
    return cases, series, tests


def compute(cfg: MovingConfig, ctx: ExperimentContext) -> dict:
    """The whole experiment for seed ``ctx.seed`` (campaign into ``ctx.out / "campaign.db"``,
    options ``ctx.campaign``): the ``results.json`` content without ``figures`` (``cases``
    empty if fewer than two runs succeeded)."""
    c, seed = to_dict(cfg), ctx.seed
    t0 = time.perf_counter()
    res = run_campaign("localization_moving", one_run, c, runs=cfg.runs, seed=seed,
                       store=ctx.out / "campaign.db", options=ctx.campaign, stream=STREAM)
    wall = time.perf_counter() - t0
    if res.n_ok < 2:
        return to_jsonable({"seed": int(seed), "config": c, "cases": [], "series": {},
                            "tests": {}, "failed_runs": res.n_failed,
                            "errors": {str(k): v for k, v in list(res.errors.items())[:5]},
                            "wall_time_s": wall})
    cases, series, tests = aggregate(c, res.metrics)
    return to_jsonable({"seed": int(seed), "config": c, "alpha": ALPHA, "cases": cases,
                        "series": series, "tests": tests, "failed_runs": res.n_failed,
                        "errors": {str(k): v for k, v in list(res.errors.items())[:5]},
                        "wall_time_s": wall})
