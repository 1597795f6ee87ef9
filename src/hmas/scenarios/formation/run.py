"""The ``formation`` runs: a pure per-run function :func:`run_one` (one closed loop of the §2.5
team, :class:`hmas.sim.systems.formation_runs.PairedRuns`: its seed spawns the start and the
noise streams, so SA and MA runs of one index are paired) and the aggregation
:func:`run_experiment` (the MA batch, then the SA gain tuned per test on campaigns sharing one
executor)."""

from __future__ import annotations

import numpy as np

from hmas.campaign import run_campaign, shared_executor
from hmas.campaign.batching import batched_options
from hmas.campaign.stats import column, finite_stat
from hmas.control.formation.tuning import tune_in_stages
from hmas.scenarios.formation.config import SCENARIO_KEYS, FormationConfig
from hmas.sim.systems import formation as fsys
from hmas.sim.systems.formation_runs import PairedRuns

__all__ = ["run_config", "run_one", "run_batch", "simulate_run", "batch_stats", "run_experiment",
           "team_of"]


def run_config(cfg: FormationConfig | dict, controller: str, gain: float) -> dict:
    """The campaign config of one batch: ``{"controller", "gain", "scenario": {...}}``."""
    c = cfg if isinstance(cfg, dict) else vars(cfg)
    return {"controller": controller, "gain": float(gain),
            "scenario": {k: c[k] for k in SCENARIO_KEYS}}


def team_of(s: dict) -> fsys.Team:
    """The §2.5 team of a scenario mapping (cached per process)."""
    return PairedRuns(**s).team()


def simulate_run(config: dict, seed: int, record: bool = False) -> tuple[fsys.FormationRun, int]:
    """One closed loop of ``config`` (see :func:`run_config`): ``(run, redraws)``."""
    res, start = PairedRuns(**config["scenario"]).run(config["controller"],
                                                      float(config["gain"]), seed, record)
    return res, start.redraws


def _metrics(res: fsys.FormationRun, redraws: int) -> dict:
    eg = res.E_s_groups
    return {
        "t_s": res.t_s, "E_s": res.E_s, "E_total": res.E_total,
        "E2_s": res.E2_s, "E2_total": res.E2_total,
        "t_s_uav": res.t_s_groups.get("aerial"), "t_s_ugv": res.t_s_groups.get("ground"),
        "E_s_uav": eg.get("aerial"), "E_s_ugv": eg.get("ground"),
        "collided": res.collided, "steps": res.steps, "redraws": redraws,
        "alpha_end_deg": float(np.degrees(res.alpha[-1])),
    }


def run_one(config: dict, run_index: int, seed: int) -> dict:
    """Campaign run function: one closed-loop run -> JSON metrics (times [s], energies)."""
    res, redraws = simulate_run(config, seed)
    return _metrics(res, redraws)


def run_batch(config: dict, items) -> list[dict]:
    """Batch entry point of :func:`run_one` (``run_one.batch``): the runs ``(index, seed)``
    of ``items`` in one batched engine call (:meth:`PairedRuns.run_batch`); entry ``b`` equals
    ``run_one(config, *items[b])`` (same starts, noise draws and arithmetic: bit for bit)."""
    runs = PairedRuns(**config["scenario"]).run_batch(
        config["controller"], float(config["gain"]), [int(sd) for _, sd in items])
    return [_metrics(r, st.redraws) for r, st in runs]


run_one.batch = run_batch  # type: ignore[attr-defined]


def batch_stats(metrics: list, gain: float) -> dict:
    """Means, medians, counts and the per-run lists of one batch (None/NaN: unsettled)."""
    ok = [m for m in metrics if m is not None]

    def col(k):
        return column(ok, k)

    def agg(f, k):
        return finite_stat(f, col(k))

    out: dict = {"gain": float(gain), "n": len(ok), "failed": len(metrics) - len(ok),
                 "unsettled": int(np.sum(~np.isfinite(col("t_s")))) + len(metrics) - len(ok),
                 "collided": int(np.sum(col("collided") > 0))}
    for k in ("t_s", "E_s", "E2_s"):
        out |= {f"{k}_mean": agg(np.nanmean, k), f"{k}_median": agg(np.nanmedian, k),
                k: col(k).tolist()}
    for g in ("uav", "ugv"):
        t, e = f"t_s_{g}", f"E_s_{g}"
        out |= {f"t_s_mean_{g}": agg(np.nanmean, t), f"t_s_median_{g}": agg(np.nanmedian, t),
                f"E_s_mean_{g}": agg(np.nanmean, e), f"{t}_all": col(t).tolist(),
                f"unsettled_{g}": int(np.sum(~np.isfinite(col(t)))), f"{e}_all": col(e).tolist()}
    return out


SLOPES = {"t_s": -1.0, "E_s": 0.05, "E2_s": 1.0}
"""Expected ``d log(metric) / d log k_c`` of each matched metric (sign: direction)."""


def run_experiment(c: FormationConfig, seed: int, store, campaign) -> tuple[dict, dict, dict]:
    """Both (or three) Monte Carlo tests: ``(tests, tuning, wall_times)``."""
    N = int(c.runs)
    n_cal = N if c.n_cal <= 0 or c.n_cal >= N else int(c.n_cal)

    def batch(name, which, gain, runs):
        return run_campaign(f"formation/{name}", run_one, run_config(c, which, gain), runs,
                            seed, store, batched_options(campaign, runs), stream=0)

    tests: dict = {}
    tuning: dict = {}
    fsys.warm_up_kernels()  # optional compiled kernels, loaded before the workers fork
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

            plan_t = [(n_cal, ma_cal[f"{key}_mean"], c.max_iter)] + (
                [(N, ma_stats[f"{key}_mean"], c.max_refine)] if n_cal < N else [])
            tuning[test] = tune_in_stages(evaluate, plan_t, c.k_c_init, c.k_c_min, c.k_c_max,
                                          c.match_tol, SLOPES[key])
            k_best = tuning[test]["gain"]
            evaluate(k_best, N)
            wall[f"{test}/SA"] = float(sum(r.wall_time_s for r in cache.values()))
            sa_stats = batch_stats(cache[(k_best, N)].metrics, k_best)
            a, b = sa_stats[f"{key}_mean"], ma_stats[f"{key}_mean"]
            tests[test] = {"SA": sa_stats, "MA": ma_stats, "matched": key,
                           "mismatch": None if a is None or b is None else float(a / b - 1.0)}
    return tests, tuning, wall
