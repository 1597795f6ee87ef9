"""The runs of the ``localization`` experiment (thesis §3.5) and its ``results.json``.

Validation (Fig. 3.2, 3.3): :meth:`SeekerTeam.monte_carlo` for S_a, S_b, S_c, scenario ``j``
drawing from ``default_rng(derive_seed(seed, j, STREAM))``, plus the one-sample tests of the
report's claims. Active sensing (Fig. 3.4, 3.5) from S_a on the engine, seed index 3.
"""

from __future__ import annotations

import time

import numpy as np

from hmas.campaign.seeds import derive_seed
from hmas.campaign.stats import one_sample_test
from hmas.campaign.store import to_jsonable
from hmas.scenarios.config import from_mapping, to_dict
from hmas.scenarios.localization.config import SCENARIOS, STREAM, TARGET, LocalizationConfig
from hmas.scenarios.registry import ExperimentContext, write_results
from hmas.sim.systems import active_sensing as sensing

__all__ = ["ALPHA", "run_validation", "run_active", "active_traces",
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
    """Monte Carlo validation of §3.5.1-3.5.2: :meth:`SeekerTeam.monte_carlo` for S_a, S_b, S_c
    (σ [rad]); the trials' estimates under ``_estimates`` (not stored) and ``_wall_time_s``."""
    t0 = time.perf_counter()
    out: dict = {}
    for j, (name, pos) in enumerate(SCENARIOS.items()):
        rng = np.random.default_rng(derive_seed(seed, j, STREAM))
        r = sensing.SeekerTeam(pos, sigma=sigma).monte_carlo(TARGET, rng, runs, eps=eps,
                                                     max_iter=max_iter, model=noise_model)
        out[name] = {**r, "_estimates": r.pop("estimates")}
    out["_wall_time_s"] = time.perf_counter() - t0
    return out


def _params(cfg: LocalizationConfig) -> sensing.ActiveSensingParams:
    ac = cfg.active
    return sensing.ActiveSensingParams(gain=ac.gain, period=ac.period, duration=ac.duration,
                               reward=ac.reward, noise_model=cfg.noise_model, eps=cfg.eps,
                               max_iter=cfg.max_iter)


def run_active(cfg: LocalizationConfig, seed: int) -> sensing.ActiveSensingResult:
    """The §3.5.3 active-sensing run from S_a (seed index 3 of the experiment seed)."""
    a_seed = derive_seed(seed, len(SCENARIOS), STREAM)
    return sensing.run_active_sensing(np.asarray(SCENARIOS["S_a"]), np.asarray(TARGET),
                              np.random.default_rng(a_seed), sigma=np.deg2rad(cfg.sigma_deg),
                              params=_params(cfg), seed=a_seed)


def active_traces(act: sensing.ActiveSensingResult, sigma: float,
                  max_samples: int = 200) -> dict:
    """``traces.json``: ``act.traces(max_samples)`` plus ``target`` (3,) [m] and ``sigma_rad``."""
    return {**act.traces(max_samples), "target": np.asarray(TARGET), "sigma_rad": sigma}


def compute(cfg: LocalizationConfig, seed: int) -> tuple[dict, sensing.ActiveSensingResult]:
    """The whole experiment for one seed, without writing anything.

    Returns
    -------
    results : dict
        The content of ``results.json`` (JSON-able; without ``figures``).
    act : hmas.sim.systems.active_sensing.ActiveSensingResult
        The active-sensing run (for the figures and ``traces.json``).
    """
    sigma = float(np.deg2rad(cfg.sigma_deg))
    scen = run_validation(cfg.runs, seed, sigma, cfg.eps, cfg.max_iter, cfg.noise_model)
    wall_val = scen.pop("_wall_time_s")
    for v in scen.values():  # the claim tests of the report rows, from the trials' estimates
        E = v.pop("_estimates")
        v["tests"] = _tests(E[np.all(np.isfinite(E), axis=1)], v["trace_theoretical"],
                            v["trace_theoretical_at_estimates"])
    t0 = time.perf_counter()
    act = run_active(cfg, seed)
    p = _params(cfg)
    active = {"start": "S_a", "params": {k: getattr(p, k) for k in ("gain", "period",
                                                                     "duration", "reward")},
              "seed": act.seed, **act.summary(TARGET),
              "series": {k: getattr(act, k) for k in (
                  "t", "J_true", "J_estimate", "cond_true", "cond_estimate",
                  "distance_to_estimate", "distance_to_target", "seekers")},
              "wall_time_s": time.perf_counter() - t0}
    results = {
        "trials": cfg.runs, "seed": int(seed), "config": to_dict(cfg), "sigma_rad": sigma,
        "eps": cfg.eps, "alpha": ALPHA,
        "iteration_convention": "every update counted, the last one (|Δp| <= eps) included",
        "theoretical_cov_note": "theoretical_cov: (3.19) at the true target; "
                                "theoretical_cov_at_estimates: mean over trials of (3.19) at "
                                "each trial's estimate",
        "validation_wall_time_s": wall_val, "scenarios": scen, "active_sensing": active}
    return to_jsonable(results), act


def run_experiment(ctx: ExperimentContext) -> dict:
    """Registry ``run``: check the configuration, compute, write ``traces.json``
    (:func:`active_traces`) and ``results.json`` (``figures`` empty: ``hmas reproduce`` draws
    them from these files, :mod:`hmas.report.experiments.localization`) into ``ctx.out``."""
    cfg = from_mapping(LocalizationConfig, ctx.config, "localization")
    results, act = compute(cfg, ctx.seed)
    results["figures"] = []
    write_results(ctx.out, active_traces(act, results["sigma_rad"]), indent=None,
                  name="traces.json")
    return write_results(ctx.out, results, indent=2)
