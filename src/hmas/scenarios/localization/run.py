"""The runs of the ``localization`` experiment: validation Monte Carlo, active sensing, results.

Part 1 (Fig. 3.2, Fig. 3.3): scenarios S_a, S_b, S_c, target at the origin, ``runs`` noisy trials
each (bearings drawn with the exp-map model (3.3)), Algorithm 1 batched over the trials
(:func:`hmas.estimation.localization.localize_batch`). Per scenario: θ_M (3.26), J (3.20)/(3.24)
and c_Σ at the true target, the empirical mean and covariance (3.27), the theoretical covariance
(3.19) at the true target (``theoretical_cov``) and averaged over the trials' estimates
(``theoretical_cov_at_estimates``), iteration counts (every update counted, the last one below ε
included), and the one-sample tests the report rows use (``tests``).

Part 2 (Fig. 3.4, Fig. 3.5): active sensing from S_a on the engine
(:func:`hmas.sim.systems.active_sensing.run_active_sensing`).

Seeds: scenario ``j`` (0, 1, 2 for S_a, S_b, S_c) draws all its trials from
``default_rng(derive_seed(seed, j, STREAM))``; the active-sensing loop uses index 3.
"""

from __future__ import annotations

import json
import time

import numpy as np

from hmas.campaign.seeds import derive_seed
from hmas.campaign.store import to_jsonable
from hmas.estimation.localization import (
    bearing_function,
    condition_number,
    information_matrix,
    localize_batch,
    reward_J_closed_form,
    theta_M,
)
from hmas.geometry import isotropic_cov, perturb_bearings
from hmas.scenarios.comparison import one_sample_test
from hmas.scenarios.config import from_mapping, to_dict
from hmas.scenarios.localization.config import SCENARIOS, STREAM, TARGET, LocalizationConfig
from hmas.scenarios.registry import ExperimentContext
from hmas.sim.systems.active_sensing import (
    ActiveSensingParams,
    ActiveSensingResult,
    run_active_sensing,
)

__all__ = ["ALPHA", "run_validation", "run_active", "active_summary", "active_traces",
           "compute", "run_experiment"]

ALPHA = 0.05
"""Significance level of the one-sample tests stored for the report's claim rows."""


def _tests(E: np.ndarray, tr_target: float, tr_est: float) -> dict:
    """One-sample t-tests on the trials' estimates ``E`` (N, 3) [m].

    * ``bias_x``: the mean x of the estimates is > 0 (S_a biased along +x, §3.5.2);
    * ``over_at_target`` / ``over_at_estimates``: the per-trial ratio
      ``r_k = N/(N-1) |p̂_k - mean|² / tr(3.19)`` (mean: tr(3.27) / tr(3.19)) is < 1, i.e. the
      theoretical covariance over-approximates the empirical one (§3.5.1), with (3.19) at the
      true target / averaged over the trials' estimates.
    """
    N = E.shape[0]
    q = np.sum((E - E.mean(axis=0)) ** 2, axis=1) * (N / (N - 1))
    return {"bias_x": one_sample_test(E[:, 0], 0.0, "greater", ALPHA).to_dict(),
            "over_at_target": one_sample_test(q / tr_target, 1.0, "less", ALPHA).to_dict(),
            "over_at_estimates": one_sample_test(q / tr_est, 1.0, "less", ALPHA).to_dict()}


def run_validation(runs: int, seed: int, sigma: float, eps: float = 1e-4, max_iter: int = 50,
                   noise_model: str = "exp") -> dict:
    """Monte Carlo validation of §3.5.1-3.5.2 for S_a, S_b, S_c (one batched call each).

    Parameters
    ----------
    runs : int
        Trials per scenario (>= 2).
    seed : int
        Experiment seed (per-scenario streams, see the module docstring).
    sigma : float
        Bearing noise standard deviation [rad].
    eps, max_iter, noise_model
        Algorithm 1 threshold [m] and cap; perturbation model.

    Returns
    -------
    dict
        ``name -> statistics`` (the ``scenarios`` part of ``results.json``, arrays; each also
        holds the trials' estimates (runs, 3) under ``_estimates``, not stored) and
        ``_wall_time_s``.
    """
    t0 = time.perf_counter()
    pt = np.asarray(TARGET)
    cov_bar = isotropic_cov(sigma)
    out: dict = {}
    for j, (name, pos) in enumerate(SCENARIOS.items()):
        P = np.asarray(pos, dtype=float)
        rng = np.random.default_rng(derive_seed(seed, j, STREAM))
        b = bearing_function(pt, P)
        B = perturb_bearings(np.broadcast_to(b, (runs,) + b.shape), cov_bar, rng, noise_model)
        res = localize_batch(P, B, sigma=sigma, eps=eps, max_iter=max_iter)
        ok = res.ok
        E = res.estimate[ok]
        mean = E.mean(axis=0)
        Ce = np.cov(E.T, ddof=1)  # (3.27)
        H = information_matrix(pt, P, sigma=sigma)
        Ct = np.linalg.inv(H)  # (3.19) at the true target
        Cm = res.covariance[ok].mean(axis=0)  # mean of (3.19) at each estimate
        its = res.iterations[ok]
        se_mean = np.sqrt(np.diag(Ce) / E.shape[0])
        # standard error of tr(Ĉ) for Gaussian data: sqrt(2 tr(C²) / (N - 1))
        se_tr = float(np.sqrt(2.0 * np.trace(Ce @ Ce) / (E.shape[0] - 1)))
        out[name] = {
            "seekers": P,
            "theta_M": float(theta_M(b)),
            "J": float(np.linalg.det(H)),
            "J_closed_form": float(reward_J_closed_form(pt, P, sigma)),
            "cond": float(condition_number(Ct)),
            "empirical_mean": mean,
            "empirical_mean_se": se_mean,
            "empirical_cov": Ce,
            "theoretical_cov": Ct,
            "theoretical_cov_at_estimates": Cm,
            "trace_empirical": float(np.trace(Ce)),
            "trace_empirical_se": se_tr,
            "trace_theoretical": float(np.trace(Ct)),
            "trace_theoretical_at_estimates": float(np.trace(Cm)),
            "eig_empirical": np.linalg.eigvalsh(Ce),
            "eig_theoretical": np.linalg.eigvalsh(Ct),
            "eig_theoretical_at_estimates": np.linalg.eigvalsh(Cm),
            "cond_empirical": float(condition_number(Ce)),
            "max_iterations": int(its.max()) if its.size else None,
            "mean_iterations": float(its.mean()) if its.size else None,
            "iterations_histogram": np.bincount(its, minlength=1).tolist(),
            "converged": int(np.sum(res.converged)),
            "failed": {str(k): v for k, v in res.errors().items()},
            "tests": _tests(E, float(np.trace(Ct)), float(np.trace(Cm))) if E.shape[0] > 1
            else {},
            "_estimates": res.estimate,
        }
    out["_wall_time_s"] = time.perf_counter() - t0
    return out


def _params(cfg: LocalizationConfig) -> ActiveSensingParams:
    ac = cfg.active
    return ActiveSensingParams(gain=ac.gain, period=ac.period, duration=ac.duration,
                               reward=ac.reward, noise_model=cfg.noise_model, eps=cfg.eps,
                               max_iter=cfg.max_iter)


def run_active(cfg: LocalizationConfig, seed: int) -> ActiveSensingResult:
    """The §3.5.3 active-sensing run from S_a (seed index 3 of the experiment seed)."""
    a_seed = derive_seed(seed, len(SCENARIOS), STREAM)
    return run_active_sensing(np.asarray(SCENARIOS["S_a"]), np.asarray(TARGET),
                              np.random.default_rng(a_seed), sigma=np.deg2rad(cfg.sigma_deg),
                              params=_params(cfg), seed=a_seed)


def active_summary(act: ActiveSensingResult, params: ActiveSensingParams) -> dict:
    """The ``active_sensing`` part of ``results.json`` (arrays, not yet JSON-able)."""
    n_tail = max(1, int(round(5.0 / params.period)))  # last 5 s
    final_b = (np.asarray(TARGET) - act.seekers[-1]) / act.distance_to_target[-1][:, None]
    n = final_b.shape[0]
    return {
        "start": "S_a",
        "params": {"gain": params.gain, "period": params.period, "duration": params.duration,
                   "reward": params.reward},
        "seed": act.seed,
        "J_initial": float(act.J_true[0]),
        "J_final": float(act.J_true[-1]),
        "J_estimate_final_mean_5s": float(act.J_estimate[-n_tail:].mean()),
        "cond_initial": float(act.cond_true[0]),
        "cond_final": float(act.cond_true[-1]),
        "cond_estimate_final_mean_5s": float(act.cond_estimate[-n_tail:].mean()),
        "time_to_95pct_J": act.time_to_fraction(0.95, "J_true"),
        "time_to_99pct_J": act.time_to_fraction(0.99, "J_true"),
        # most negative change of a seeker's distance to the estimate its motion was computed
        # from (the thesis's claim; >= 0 by construction up to rounding)
        "min_distance_change": float(act.motion_distance_change.min()),
        # change of the distance to the *current* estimate from one sample to the next (this
        # includes the estimation noise of the new sample; not covered by the thesis's claim)
        "min_distance_change_to_new_estimate": float(np.diff(act.distance_to_estimate,
                                                             axis=0).min()),
        "distance_to_target_initial": act.distance_to_target[0],
        "distance_to_target_final": act.distance_to_target[-1],
        "theta_M_final": float(theta_M(final_b)),
        "final_bearings": final_b,
        "final_bearing_pairwise_deg": [
            float(np.degrees(np.arccos(np.clip(final_b[i] @ final_b[j], -1, 1))))
            for i in range(n) for j in range(i + 1, n)],
        "max_iterations": int(act.iterations.max()),
        "all_converged": bool(act.converged.all()),
        "series": {"t": act.t, "J_true": act.J_true, "J_estimate": act.J_estimate,
                   "cond_true": act.cond_true, "cond_estimate": act.cond_estimate,
                   "distance_to_estimate": act.distance_to_estimate,
                   "distance_to_target": act.distance_to_target, "seekers": act.seekers},
    }


def active_traces(act: ActiveSensingResult, sigma: float, max_samples: int = 200) -> dict:
    """Decimated time series of the active-sensing run for animations / logs (``traces.json``).

    At most ``max_samples`` evenly spread samples (first and last kept) of: ``t`` [s],
    ``seekers`` (T, n, 3) [m], ``estimates`` (T, 3) [m], measured ``bearings`` (T, n, 3),
    ``J_true`` / ``J_estimate`` [1/m⁶], ``cond_true`` / ``cond_estimate``, and
    ``covariance`` (T, 3, 3) [m²]: (3.19) evaluated at the estimate (None where singular);
    plus the ``target`` (3,) [m], ``sigma_rad`` and the kept sample indices ``index``.
    """
    K = len(act.t)
    idx = np.unique(np.round(np.linspace(0, K - 1, min(K, max_samples))).astype(int))
    cov = []
    for k in idx:
        try:
            cov.append(np.linalg.inv(information_matrix(act.estimates[k], act.seekers[k],
                                                        sigma=sigma)))
        except np.linalg.LinAlgError:
            cov.append(None)
    return {
        "t": act.t[idx], "index": idx, "target": np.asarray(TARGET), "sigma_rad": sigma,
        "seekers": act.seekers[idx], "estimates": act.estimates[idx],
        "bearings": act.bearings[idx], "J_true": act.J_true[idx],
        "J_estimate": act.J_estimate[idx], "cond_true": act.cond_true[idx],
        "cond_estimate": act.cond_estimate[idx], "covariance": cov,
    }


def compute(cfg: LocalizationConfig, seed: int) -> tuple[dict, ActiveSensingResult]:
    """The whole experiment for one seed, without writing anything.

    Returns
    -------
    results : dict
        The content of ``results.json`` (JSON-able; without ``figures``).
    act : ActiveSensingResult
        The active-sensing run (for the figures and ``traces.json``).
    """
    sigma = float(np.deg2rad(cfg.sigma_deg))
    scen = run_validation(cfg.runs, seed, sigma, cfg.eps, cfg.max_iter, cfg.noise_model)
    wall_val = scen.pop("_wall_time_s")
    for v in scen.values():
        v.pop("_estimates")
    t0 = time.perf_counter()
    act = run_active(cfg, seed)
    active = active_summary(act, _params(cfg))
    active["wall_time_s"] = time.perf_counter() - t0
    results = {
        "trials": cfg.runs,
        "seed": int(seed),
        "config": to_dict(cfg),
        "sigma_rad": sigma,
        "eps": cfg.eps,
        "alpha": ALPHA,
        "iteration_convention": "every update counted, the last one (|Δp| <= eps) included",
        "theoretical_cov_note": "theoretical_cov: (3.19) at the true target; "
                                "theoretical_cov_at_estimates: mean over trials of (3.19) at "
                                "each trial's estimate",
        "validation_wall_time_s": wall_val,
        "scenarios": scen,
        "active_sensing": active,
    }
    return to_jsonable(results), act


def run_experiment(ctx: ExperimentContext) -> dict:
    """Registry ``run``: check the configuration, compute, write ``results.json``,
    ``traces.json`` (:func:`active_traces`) and the figures into ``ctx.out``."""
    from hmas.scenarios.localization.figures import figures

    cfg = from_mapping(LocalizationConfig, ctx.config, "localization")
    results, act = compute(cfg, ctx.seed)
    results["figures"] = figures(ctx.out, results["scenarios"], act)
    (ctx.out / "traces.json").write_text(json.dumps(to_jsonable(
        active_traces(act, results["sigma_rad"]))))
    (ctx.out / "results.json").write_text(json.dumps(results, indent=2))
    return results
