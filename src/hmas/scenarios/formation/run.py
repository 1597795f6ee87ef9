"""The ``formation`` experiment's runs: one pure per-run function and the aggregation.

* :func:`run_one` ``(config, run_index, seed) -> metrics``: one closed loop of the §2.5 team
  (:func:`hmas.sim.systems.formation.thesis_team`) from a seeded random start. The seed
  spawns two streams, initial state and bearing noise, so SA and MA runs with the same index
  start from the same configuration and see the same noise draws (paired runs).
* :func:`run_experiment`: the MA batch, then for each test the SA gain ``k_c`` tuned so that
  the SA mean of the matched metric (``E_s``, ``t_s`` or ``E2_s``) equals the MA one
  (:func:`tune_gain`, a bracketed secant search in ``log k_c``), on the first ``n_cal`` seeds
  and then refined on all runs; every batch is a campaign (:func:`hmas.campaign.run_campaign`)
  on one shared executor.
"""

from __future__ import annotations

import math
from functools import lru_cache

import numpy as np

from hmas.campaign import run_campaign, shared_executor
from hmas.control.formation.ma import MAParams, PIDGains
from hmas.errors import InvalidConfigError
from hmas.scenarios.formation.config import SCENARIO_KEYS, FormationConfig
from hmas.sim.systems.formation import (
    FormationRun,
    SimSettings,
    Team,
    ma_controller,
    run_closed_loop,
    sa_controller,
    sample_start,
    thesis_team,
)

__all__ = ["run_config", "run_one", "simulate_run", "batch_stats", "tune_gain",
           "run_experiment", "team_of"]


def run_config(cfg: FormationConfig | dict, controller: str, gain: float) -> dict:
    """The campaign config of one batch: ``{"controller", "gain", "scenario": {...}}``."""
    c = cfg if isinstance(cfg, dict) else vars(cfg)
    return {"controller": controller, "gain": float(gain),
            "scenario": {k: c[k] for k in SCENARIO_KEYS}}


@lru_cache(maxsize=8)
def _team(ugv_side: float, uav_radius: float, uav_height: float, ugv_graph: str) -> Team:
    return thesis_team(ugv_side, uav_radius, uav_height, ugv_graph)


def team_of(s: dict) -> Team:
    """The §2.5 team of a scenario mapping (cached per process)."""
    return _team(s["ugv_side"], s["uav_radius"], s["uav_height"], s["ugv_graph"])


def _controller(s: dict, team: Team, which: str, gain: float):
    if which == "SA":
        return sa_controller(team, gain, s["sa_scaling"])
    if which == "MA":
        pid = PIDGains(s["ma_kp"], s["ma_ki"], s["ma_kd"], s["ma_i_limit"])
        return ma_controller(team, MAParams(s["ma_k_ugv"], s["ma_k_uav"], pid, pid, pid,
                                            gain, s["ma_ugv_law"]), check_rigidity=False)
    raise InvalidConfigError(f"unknown controller {which!r}; accepted: SA, MA")


def simulate_run(config: dict, seed: int, record: bool = False) -> tuple[FormationRun, int]:
    """One closed loop of ``config`` (see :func:`run_config`): ``(run, redraws)``."""
    s = config["scenario"]
    team = team_of(s)
    rng_init, rng_noise = (np.random.default_rng(x)
                           for x in np.random.SeedSequence(seed).spawn(2))
    start = sample_start(team, rng_init, s["init_half_width"], s["yaw0_deg"],
                         s["min_separation"])
    st = SimSettings(dt=s["dt"], horizon=s["horizon"], sigma=math.radians(s["sigma_deg"]),
                     noise_model=s["noise_model"], threshold=math.radians(s["threshold_deg"]),
                     record=record)
    ctl = _controller(s, team, config["controller"], float(config["gain"]))
    groups = team.edge_groups()
    res = run_closed_loop(ctl, start.positions, start.quaternions, team.graph, team.b_star,
                          rng_noise, st, {"ugv": groups["ground"], "uav": groups["aerial"]},
                          {"ugv": team.agent_groups()["ground"],
                           "uav": team.agent_groups()["aerial"]})
    return res, start.redraws


def run_one(config: dict, run_index: int, seed: int) -> dict:
    """Campaign run function: one closed-loop run -> JSON metrics (times [s], energies)."""
    res, redraws = simulate_run(config, seed)
    eg = res.E_s_groups
    return {
        "t_s": res.t_s, "E_s": res.E_s, "E_total": res.E_total,
        "E2_s": res.E2_s, "E2_total": res.E2_total,
        "t_s_uav": res.t_s_groups.get("uav"), "t_s_ugv": res.t_s_groups.get("ugv"),
        "E_s_uav": eg.get("uav"), "E_s_ugv": eg.get("ugv"),
        "collided": res.collided, "steps": res.steps, "redraws": redraws,
        "alpha_end_deg": float(np.degrees(res.alpha[-1])),
    }


def batch_stats(metrics: list, gain: float) -> dict:
    """Means, medians, counts and the per-run lists of one batch (None/NaN: unsettled)."""
    ok = [m for m in metrics if m is not None]

    def col(k):
        return np.array([np.nan if m.get(k) is None else m[k] for m in ok], dtype=float)

    def agg(f, k):
        v = col(k)
        return float(f(v)) if np.isfinite(v).any() else None

    out: dict = {"gain": float(gain), "n": len(ok), "failed": len(metrics) - len(ok),
                 "unsettled": int(np.sum(~np.isfinite(col("t_s")))) + len(metrics) - len(ok),
                 "collided": int(np.sum(col("collided") > 0))}
    for k in ("t_s", "E_s", "E2_s"):
        out[f"{k}_mean"], out[f"{k}_median"] = agg(np.nanmean, k), agg(np.nanmedian, k)
        out[k] = col(k).tolist()
    for g in ("uav", "ugv"):
        out[f"t_s_mean_{g}"], out[f"t_s_median_{g}"] = (agg(np.nanmean, f"t_s_{g}"),
                                                        agg(np.nanmedian, f"t_s_{g}"))
        out[f"E_s_mean_{g}"] = agg(np.nanmean, f"E_s_{g}")
        out[f"unsettled_{g}"] = int(np.sum(~np.isfinite(col(f"t_s_{g}"))))
        out[f"t_s_{g}_all"], out[f"E_s_{g}_all"] = (col(f"t_s_{g}").tolist(),
                                                    col(f"E_s_{g}").tolist())
    return out


def tune_gain(evaluate, target: float, k0: float, k_min: float, k_max: float, tol: float,
              max_iter: int, slope_guess: float) -> dict:
    """Find a gain ``k`` with ``evaluate(k) ≈ target`` (relative ``tol``).

    ``evaluate`` must be monotone in ``k``; ``slope_guess`` is the expected
    ``d log v / d log k`` (its sign says whether the quantity grows with the gain). ``None``
    (no run settled) counts as "too large". A bracketed secant search on ``(log k, log v)``,
    bisection whenever the secant leaves the bracket; before a bracket exists, steps of
    ``|residual / slope|`` clipped to [×1.25, ×4].

    Returns
    -------
    dict
        ``gain`` and ``value`` of the evaluation closest to the target, its relative
        ``mismatch``, ``converged`` (within ``tol``), ``history`` [(k, value)].
    """
    if not (target is not None and np.isfinite(target) and target > 0):
        return {"gain": float(k0), "value": None, "mismatch": None, "converged": False,
                "history": [], "reason": "no valid target"}
    sgn = 1.0 if slope_guess > 0 else -1.0
    slope = float(slope_guess)
    hist: list[tuple[float, float | None]] = []
    lo = hi = None  # (log k, h) with h = sgn * residual < 0 / > 0
    k = float(np.clip(k0, k_min, k_max))
    for _ in range(max_iter):
        v = evaluate(k)
        v = None if v is None or not np.isfinite(v) or v <= 0 else float(v)
        hist.append((k, v))
        r = math.inf if v is None else math.log(v / target)
        if v is not None and abs(v / target - 1.0) <= tol:
            break
        x = math.log(k)
        h = sgn * r if math.isfinite(r) else (math.inf if sgn > 0 else -math.inf)
        if h < 0:
            lo = (x, h)
        else:
            hi = (x, h)
        if lo is not None and hi is not None:
            if math.isfinite(lo[1]) and math.isfinite(hi[1]) and hi[1] != lo[1]:
                nxt = lo[0] - lo[1] * (hi[0] - lo[0]) / (hi[1] - lo[1])
                if not min(lo[0], hi[0]) < nxt < max(lo[0], hi[0]):
                    nxt = 0.5 * (lo[0] + hi[0])
            else:
                nxt = 0.5 * (lo[0] + hi[0])
        else:
            fin = [(math.log(kk), math.log(vv)) for kk, vv in hist if vv is not None]
            if len(fin) >= 2 and fin[-1][0] != fin[-2][0]:
                est = (fin[-1][1] - fin[-2][1]) / (fin[-1][0] - fin[-2][0])
                if est * sgn > 0 and abs(est) > 1e-3:
                    slope = est
            step = abs(r / slope) if math.isfinite(r) else math.log(2.0)
            step = min(max(step, math.log(1.25)), math.log(4.0))
            nxt = x + step if h < 0 else x - step
        k_new = float(np.clip(math.exp(nxt), k_min, k_max))
        if abs(k_new - k) <= 1e-9 * k:
            break  # stuck at a bound: the target is out of reach
        k = k_new
    valid = [(kk, vv) for kk, vv in hist if vv is not None]
    if not valid:
        return {"gain": k, "value": None, "mismatch": None, "converged": False,
                "history": hist}
    kb, vb = min(valid, key=lambda t: abs(t[1] / target - 1.0))
    mis = vb / target - 1.0
    return {"gain": kb, "value": vb, "mismatch": mis, "converged": abs(mis) <= tol,
            "history": hist}


SLOPES = {"t_s": -1.0, "E_s": 0.05, "E2_s": 1.0}
"""Expected ``d log(metric) / d log k_c`` of each matched metric (sign: direction)."""


def run_experiment(c: FormationConfig, seed: int, store, campaign) -> tuple[dict, dict, dict]:
    """Both (or three) Monte Carlo tests: ``(tests, tuning, wall_times)``."""
    N = int(c.runs)
    n_cal = N if c.n_cal <= 0 or c.n_cal >= N else int(c.n_cal)

    def batch(name, which, gain, runs):
        return run_campaign(f"formation/{name}", run_one, run_config(c, which, gain), runs,
                            seed, store, campaign, stream=0)

    tests: dict = {}
    tuning: dict = {}
    with shared_executor(campaign):
        ma = batch("MA", "MA", 1.0, N)
        ma_stats, ma_cal = batch_stats(ma.metrics, 1.0), batch_stats(ma.metrics[:n_cal], 1.0)
        wall = {"MA": ma.wall_time_s}
        plan = [("same_effort", "E_s"), ("same_settling", "t_s")]
        if c.squared_effort_test:
            plan.append(("same_effort_squared", "E2_s"))
        for test, key in plan:
            cache: dict = {}

            def evaluate(k, runs, key=key, test=test, cache=cache):
                if (k, runs) not in cache:
                    cache[(k, runs)] = batch(f"{test}/SA/n={runs}/k={k:.6g}", "SA", k, runs)
                return batch_stats(cache[(k, runs)].metrics, k)[f"{key}_mean"]

            tune = tune_gain(lambda k: evaluate(k, n_cal), ma_cal[f"{key}_mean"], c.k_c_init,
                             c.k_c_min, c.k_c_max, c.match_tol, c.max_iter, SLOPES[key])
            stages = [{**tune, "runs": n_cal, "target": ma_cal[f"{key}_mean"]}]
            if n_cal < N:  # refine on the whole test batch, from the calibrated gain
                tune = tune_gain(lambda k: evaluate(k, N), ma_stats[f"{key}_mean"],
                                 tune["gain"], c.k_c_min, c.k_c_max, c.match_tol,
                                 c.max_refine, SLOPES[key])
                stages.append({**tune, "runs": N, "target": ma_stats[f"{key}_mean"]})
            k_best = tune["gain"]
            evaluate(k_best, N)
            tuning[test] = {"gain": k_best, "converged": tune["converged"], "stages": stages}
            wall[f"{test}/SA"] = float(sum(r.wall_time_s for r in cache.values()))
            sa_stats = batch_stats(cache[(k_best, N)].metrics, k_best)
            a, b = sa_stats[f"{key}_mean"], ma_stats[f"{key}_mean"]
            tests[test] = {"SA": sa_stats, "MA": ma_stats, "matched": key,
                           "mismatch": None if a is None or b is None else float(a / b - 1.0)}
    return tests, tuning, wall
