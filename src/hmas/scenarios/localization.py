"""Experiment "localization": thesis §3.5, bearing-only target localization and active sensing.

Part 1 (Fig. 3.2, Fig. 3.3): the seeker configurations S_a, S_b, S_c (positions reconstructed in
REFERENCE.md), target at the origin, σ = 1° (``Σ_v̄ = (π/180)² I``, errata), ``N`` noisy trials
each, bearings drawn with the exp-map model (3.3), Algorithm 1 with ε = 1e-4 m through the
batched solver :func:`hmas.estimation.localization.localize_batch`. Reported per scenario:
θ_M (3.26), J (3.20)/(3.24) and c_Σ of the theoretical covariance at the true target, the
empirical mean and covariance (3.27), the theoretical covariance (3.19)

* ``theoretical_cov``: evaluated at the **true target** p_t (a property of the geometry);
* ``theoretical_cov_at_estimates``: the **mean over trials** of (3.19) evaluated at each
  trial's estimate (what a user of the estimator gets),

and the iteration counts (every update counted, the last one below ε included).

Part 2 (Fig. 3.4, Fig. 3.5): active sensing from S_a, T = 0.1 s, k = 0.002, reward det Σ^-1,
for ``duration`` seconds (:func:`hmas.control.active_sensing.run_active_sensing`).

``traces.json`` holds the active-sensing time series decimated to at most 200 samples (seeker
positions, estimates, bearings, J(t), c_Σ(t), (3.19) at the estimate) for ``hmas media``.

Seeds: scenario ``j`` (0, 1, 2 for S_a, S_b, S_c) draws all its trials from
``default_rng(derive_seed(seed, j, STREAM))``; the active-sensing loop uses index 3.
"""

from __future__ import annotations

import json
import time
from collections.abc import Mapping
from pathlib import Path

import numpy as np

from hmas.campaign.seeds import derive_seed
from hmas.campaign.store import to_jsonable
from hmas.control.active_sensing import REWARDS
from hmas.errors import InvalidConfigError
from hmas.estimation.localization import (
    bearing_function,
    condition_number,
    information_matrix,
    localize_batch,
    reward_J_closed_form,
    theta_M,
)
from hmas.geometry import NOISE_MODELS, isotropic_cov, perturb_bearings
from hmas.report import Row, Section
from hmas.scenarios.registry import Experiment, ExperimentContext, register
from hmas.sim.systems.active_sensing import ActiveSensingParams, run_active_sensing

__all__ = ["SCENARIOS", "STREAM", "check_config", "run_validation", "active_traces", "run",
           "report"]

SCENARIOS: dict[str, tuple[tuple[float, float, float], ...]] = {
    "S_a": ((-15.0, 0.0, 0.0), (-15.0, 3.0, 0.0), (-15.0, 0.0, -1.0)),
    "S_b": ((0.0, 15.0, 0.0), (-15.0, -1.0, 0.0), (-15.0, 0.0, 0.0)),
    "S_c": ((0.0, 15.0, 0.0), (-15.0, 3.0, 0.0), (0.0, 0.0, 15.0)),
}
"""Seeker positions [m] of Fig. 3.2 as reconstructed in REFERENCE.md (chapter 3 table)."""

STREAM = 3
"""``derive_seed`` stream of this experiment (keeps its draws apart from other experiments)."""

TARGET = (0.0, 0.0, 0.0)

# thesis / REFERENCE values (chapter 3 table of REFERENCE.md), used only in report()
_THESIS = {
    "S_a": {"theta_M": 0.16, "J": 0.755e3, "J_printed": "0.755e3", "cond": 105.0,
            "mean": (0.12, 0.0, 0.0)},
    "S_b": {"theta_M": 1.05, "J": 18.6e3, "J_printed": "18e3 (18.6e3 computed)", "cond": 3.0,
            "mean": (0.0, 0.0, 0.0)},
    "S_c": {"theta_M": 1.47, "theta_M_ref": 1.50, "J": 23.7e3,
            "J_printed": "24e3 (23.7e3 computed)", "cond": 1.2, "mean": (0.0, 0.0, 0.0)},
}

DEFAULTS = {
    "runs": 1000,  # Monte Carlo trials per scenario (thesis N = 1000)
    "sigma_deg": 1.0,  # bearing noise standard deviation [deg]
    "eps": 1e-4,  # Algorithm 1 stopping threshold [m]
    "max_iter": 50,  # Algorithm 1 iteration cap
    "noise_model": "exp",  # (3.3)
    "active_sensing": {
        "gain": 0.002,  # k of (3.21)
        "period": 0.1,  # T [s]
        "duration": 30.0,  # [s]
        "reward": "det",
    },
}
QUICK = {"runs": 200}


def run_validation(runs: int, seed: int, sigma: float, eps: float = 1e-4, max_iter: int = 50,
                   noise_model: str = "exp") -> dict:
    """Monte Carlo validation of §3.5.1-3.5.2 for S_a, S_b, S_c (one batched call each).

    Returns the ``scenarios`` part of ``results.json`` plus the estimates (key ``_estimates``,
    arrays, not stored) and the wall time.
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
            "_estimates": res.estimate,
        }
    out["_wall_time_s"] = time.perf_counter() - t0
    return out


def _ellipsoid(C: np.ndarray, c: np.ndarray, scale: float, m: int = 24):
    w, V = np.linalg.eigh(C)
    u, v = np.meshgrid(np.linspace(0, 2 * np.pi, m), np.linspace(0, np.pi, m // 2))
    xyz = np.stack([np.cos(u) * np.sin(v), np.sin(u) * np.sin(v), np.cos(v)], axis=-1)
    pts = (xyz * (scale * np.sqrt(np.clip(w, 0, None)))) @ V.T + c
    return pts[..., 0], pts[..., 1], pts[..., 2]


def _figures(out: Path, scen: dict, act, sigma: float) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    files = []
    pt = np.asarray(TARGET)
    # Fig. 3.2: ellipsoids (3-sigma) theoretical (at p_t) vs empirical, with the bearings
    fig = plt.figure(figsize=(15, 5))
    for k, name in enumerate(SCENARIOS):
        r = scen[name]
        ax = fig.add_subplot(1, 3, k + 1, projection="3d")
        Ct, Ce = np.asarray(r["theoretical_cov"]), np.asarray(r["empirical_cov"])
        half = 3.2 * float(np.sqrt(max(np.linalg.eigvalsh(Ct)[-1], np.linalg.eigvalsh(Ce)[-1])))
        ax.plot_wireframe(*_ellipsoid(Ct, pt, 3.0), color="goldenrod", lw=0.5,
                          label="theoretical (3.19) at p_t")
        ax.plot_wireframe(*_ellipsoid(Ce, np.asarray(r["empirical_mean"]), 3.0),
                          color="tab:blue", lw=0.5, label="empirical (3.27)")
        for p in np.asarray(r["seekers"]):
            bvec = (pt - p) / np.linalg.norm(pt - p)
            seg = np.stack([pt - 2 * half * bvec, pt + 0.3 * half * bvec])
            ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], "k-", lw=1)
        ax.set_xlim(-half, half)
        ax.set_ylim(-half, half)
        ax.set_zlim(-half, half)
        ax.set_title(f"{name}: θ_M={r['theta_M']:.2f} rad, J={r['J']:.3g}, c={r['cond']:.3g}",
                     fontsize=9)
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
        if k == 0:
            ax.legend(fontsize=7, loc="upper left")
    fig.suptitle("Fig. 3.2: 3σ covariance ellipsoids, bearings in black (towards p_t)")
    f = out / "fig3_2_ellipsoids.png"
    fig.savefig(f, dpi=90)
    plt.close(fig)
    files.append(f.name)
    # Fig. 3.3: iterations
    fig, ax = plt.subplots(figsize=(6, 4))
    wbar = 0.27
    for k, name in enumerate(SCENARIOS):
        h = np.asarray(scen[name]["iterations_histogram"])
        ax.bar(np.arange(h.size) + (k - 1) * wbar, h, width=wbar, label=name)
    ax.set_xlabel("iterations of Algorithm 1 (last update below ε included)")
    ax.set_ylabel("trials")
    ax.legend()
    ax.set_title("Fig. 3.3: iterations of Algorithm 1")
    f = out / "fig3_3_iterations.png"
    fig.savefig(f, dpi=90)
    plt.close(fig)
    files.append(f.name)
    if act is None:
        return files
    # Fig. 3.4: J and c_Σ over time
    fig, (a1, a2) = plt.subplots(2, 1, figsize=(7, 6), sharex=True)
    a1.plot(act.t, act.J_estimate, lw=0.8, alpha=0.7, label="at the estimate (controller)")
    a1.plot(act.t, act.J_true, lw=1.5, label="at the true target")
    a1.set_ylabel("J = det Σ⁻¹")
    a1.legend()
    a2.plot(act.t, act.cond_estimate, lw=0.8, alpha=0.7, label="at the estimate")
    a2.plot(act.t, act.cond_true, lw=1.5, label="at the true target")
    a2.set_yscale("log")
    a2.set_ylabel("c_Σ")
    a2.set_xlabel("t [s]")
    a2.legend()
    fig.suptitle("Fig. 3.4: estimation reward and condition number")
    f = out / "fig3_4_reward.png"
    fig.savefig(f, dpi=90)
    plt.close(fig)
    files.append(f.name)
    # Fig. 3.5: trajectories
    fig = plt.figure(figsize=(11, 5))
    ax = fig.add_subplot(1, 2, 1, projection="3d")
    for i in range(act.seekers.shape[1]):
        tr = act.seekers[:, i]
        ax.plot(tr[:, 0], tr[:, 1], tr[:, 2], lw=1.5, label=f"seeker {i}")
        ax.scatter(*tr[0], marker="o", s=15)
        ax.scatter(*tr[-1], marker="^", s=25)
        seg = np.stack([tr[-1], act.estimates[-1]])
        ax.plot(seg[:, 0], seg[:, 1], seg[:, 2], "k--", lw=0.6)
    ax.scatter(*pt, color="r", marker="*", s=60, label="target")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(fontsize=7)
    ax.set_title("Fig. 3.5: seeker trajectories (final bearings dashed)", fontsize=9)
    a2 = fig.add_subplot(1, 2, 2)
    for i in range(act.seekers.shape[1]):
        a2.plot(act.t, act.distance_to_estimate[:, i], lw=0.8, label=f"{i}: to estimate")
        a2.plot(act.t, act.distance_to_target[:, i], "--", lw=1.2, label=f"{i}: to target")
    a2.set_xlabel("t [s]")
    a2.set_ylabel("distance [m]")
    a2.legend(fontsize=7)
    fig.tight_layout()
    f = out / "fig3_5_trajectories.png"
    fig.savefig(f, dpi=90)
    plt.close(fig)
    files.append(f.name)
    return files


def active_traces(act, sigma: float, max_samples: int = 200) -> dict:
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



def check_config(config: dict) -> None:
    """Value checks of a merged ``localization`` configuration (ranges, choices), run by
    ``hmas reproduce`` before anything is created and again at the start of :func:`run`.

    Accepted: ``runs`` an integer >= 2 (the empirical covariance (3.27) uses ``N - 1``),
    ``0 < sigma_deg <= 180`` (the information matrix (3.18) divides by σ²; a standard deviation
    above 180° has no meaning on the sphere), ``eps > 0`` [m], ``max_iter >= 1``,
    ``noise_model`` one of :data:`hmas.geometry.NOISE_MODELS`, and in ``[active_sensing]``:
    ``gain > 0``, ``period > 0`` [s], ``duration >= period`` [s] (at least one control step),
    ``reward`` one of :data:`hmas.control.active_sensing.REWARDS`.

    Raises
    ------
    InvalidConfigError
        Naming the key, the bad value and what is accepted.
    """
    def num(table: dict, key: str, where: str, lo: float, lo_open: bool,
            integer: bool = False, hi: float | None = None) -> float:
        v = table[key]
        kind = "an integer" if integer else "a number"
        if isinstance(v, bool) or not isinstance(v, int if integer else (int, float)) \
                or not np.isfinite(v):
            raise InvalidConfigError(f"{where} {key}: expected {kind}, got {v!r}")
        if (v <= lo if lo_open else v < lo) or (hi is not None and v > hi):
            rng = f"{'>' if lo_open else '>='} {lo:g}" + ("" if hi is None else f" and <= {hi:g}")
            raise InvalidConfigError(f"{where} {key}: got {v!r}; accepted: {kind} {rng}")
        return v

    def choice(table: dict, key: str, where: str, accepted) -> None:
        if table[key] not in accepted:
            raise InvalidConfigError(f"{where} {key}: unknown value {table[key]!r}; "
                                     f"accepted: {', '.join(accepted)}")

    w = "[localization]"
    num(config, "runs", w, 2, False, integer=True)
    num(config, "sigma_deg", w, 0, True, hi=180)
    num(config, "eps", w, 0, True)
    num(config, "max_iter", w, 1, False, integer=True)
    choice(config, "noise_model", w, NOISE_MODELS)
    ac = config["active_sensing"]
    wa = "[localization.active_sensing]"
    if not isinstance(ac, Mapping):
        raise InvalidConfigError(f"{wa}: expected a table, got {ac!r}")
    num(ac, "gain", wa, 0, True)
    period = num(ac, "period", wa, 0, True)
    duration = num(ac, "duration", wa, 0, True)
    if duration < period:
        raise InvalidConfigError(f"{wa} duration: got {duration!r} with period = {period!r}; "
                                 "accepted: duration >= period (at least one control step)")
    choice(ac, "reward", wa, REWARDS)


def run(ctx: ExperimentContext) -> dict:
    """Run both parts, write ``results.json``, ``traces.json`` (the decimated active-sensing
    time series, :func:`active_traces`) and the figures into ``ctx.out``."""
    cfg = ctx.config
    check_config(cfg)
    sigma = float(np.deg2rad(cfg["sigma_deg"]))
    runs = int(cfg["runs"])
    scen = run_validation(runs, ctx.seed, sigma, cfg["eps"], cfg["max_iter"], cfg["noise_model"])
    wall_val = scen.pop("_wall_time_s")
    for v in scen.values():
        v.pop("_estimates")
    ac = cfg["active_sensing"]
    params = ActiveSensingParams(gain=ac["gain"], period=ac["period"], duration=ac["duration"],
                                 reward=ac["reward"], noise_model=cfg["noise_model"],
                                 eps=cfg["eps"], max_iter=cfg["max_iter"])
    a_seed = derive_seed(ctx.seed, len(SCENARIOS), STREAM)
    t0 = time.perf_counter()
    act = run_active_sensing(np.asarray(SCENARIOS["S_a"]), np.asarray(TARGET),
                             np.random.default_rng(a_seed), sigma=sigma, params=params,
                             seed=a_seed)
    wall_act = time.perf_counter() - t0
    n_tail = max(1, int(round(5.0 / params.period)))  # last 5 s
    final_b = (np.asarray(TARGET) - act.seekers[-1]) / act.distance_to_target[-1][:, None]
    active = {
        "start": "S_a",
        "params": {"gain": params.gain, "period": params.period, "duration": params.duration,
                   "reward": params.reward},
        "seed": a_seed,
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
            for i in range(3) for j in range(i + 1, 3)],
        "max_iterations": int(act.iterations.max()),
        "all_converged": bool(act.converged.all()),
        "series": {"t": act.t, "J_true": act.J_true, "J_estimate": act.J_estimate,
                   "cond_true": act.cond_true, "cond_estimate": act.cond_estimate,
                   "distance_to_estimate": act.distance_to_estimate,
                   "distance_to_target": act.distance_to_target, "seekers": act.seekers},
        "wall_time_s": wall_act,
    }
    results = {
        "trials": runs,
        "seed": int(ctx.seed),
        "sigma_rad": sigma,
        "eps": cfg["eps"],
        "iteration_convention": "every update counted, the last one (|Δp| <= eps) included",
        "theoretical_cov_note": "theoretical_cov: (3.19) at the true target; "
                                "theoretical_cov_at_estimates: mean over trials of (3.19) at "
                                "each trial's estimate",
        "validation_wall_time_s": wall_val,
        "scenarios": scen,
        "active_sensing": active,
    }
    results["figures"] = _figures(ctx.out, scen, act, sigma)
    (ctx.out / "traces.json").write_text(json.dumps(to_jsonable(active_traces(act, sigma))))
    results = to_jsonable(results)
    (ctx.out / "results.json").write_text(json.dumps(results, indent=2))
    return results


# ---------------------------------------------------------------------------------------------
# report
# ---------------------------------------------------------------------------------------------


def _fmt(x) -> str:
    return "n/a" if x is None else f"{x:.3g}"


def _within(x, ref: float, tol: float) -> str:
    if x is None or not np.isfinite(x):
        return "differs"
    return "reproduced" if abs(x - ref) <= tol else "differs"


def report(results: dict, out: Path) -> Section:
    """Thesis (REFERENCE chapter 3) vs. this run, from ``results.json`` only."""
    N = results["trials"]
    rows: list[Row] = []
    sc = results["scenarios"]
    for name, th in _THESIS.items():
        r = sc[name]
        src = "Fig. 3.2" + {"S_a": "a", "S_b": "b", "S_c": "c"}[name]
        rows.append(Row(f"{name} θ_M", th["theta_M"], r["theta_M"], "rad", "±0.005 (2 digits)",
                        _within(r["theta_M"], th["theta_M"], 0.005),
                        "REFERENCE: the reconstructed positions give 1.50; the printed 1.47 is "
                        "not consistent with the J and c_Σ of the same figure"
                        if name == "S_c" else "", src))
        if "theta_M_ref" in th:
            rows.append(Row(f"{name} θ_M (REFERENCE computed)", th["theta_M_ref"], r["theta_M"],
                            "rad", "±0.005", _within(r["theta_M"], th["theta_M_ref"], 0.005),
                            "", "REFERENCE ch. 3"))
        jt = th["J"]
        tol_j = 0.5 * 10 ** (np.floor(np.log10(jt)) - 2)  # three significant digits
        rows.append(Row(f"{name} J = det Σ⁻¹ (3.24) at p_t", th["J_printed"], r["J"], "1/m⁶",
                        f"±{tol_j:g} (3 digits of {jt:g})", _within(r["J"], jt, tol_j),
                        "", src))
        c = th["cond"]
        tol_c = 0.5 if c >= 3 else 0.05
        rows.append(Row(f"{name} c_Σ at p_t", c, r["cond"], "", f"±{tol_c:g} (printed digits)",
                        _within(r["cond"], c, tol_c), "", src))
        m = np.asarray(r["empirical_mean"])
        se = np.asarray(r["empirical_mean_se"])
        if name == "S_a":
            rows.append(Row("S_a empirical mean x (bias)", 0.12, float(m[0]), "m",
                            f"±3 SE = ±{3 * se[0]:.3g} (N = {N})",
                            _within(float(m[0]), 0.12, 3 * se[0]),
                            f"REFERENCE: ≈ 0.14 m with N = 20000; z = mean/SE = "
                            f"{m[0] / se[0]:.2f}", src))
            ang = float(np.degrees(np.arctan2(np.linalg.norm(m[1:]), m[0])))
            rows.append(Row("S_a biased along x (mean_x > 2 SE, mean within 15° of +x)",
                            "biased", f"{m.round(3).tolist()}", "m", "",
                            "holds" if (m[0] > 2 * se[0] and ang < 15.0) else "fails",
                            f"angle of the mean to +x: {ang:.3g}°; S_a is not symmetric in y, "
                            "a small y bias shows at large N", src))
        else:
            unb = bool(np.all(np.abs(m) < 3 * se))
            rows.append(Row(f"{name} empirical mean ≈ 0 (|mean_k| < 3 SE)", "(0, 0, 0)",
                            f"{m.round(4).tolist()}", "m",
                            f"3 SE = {np.round(3 * se, 4).tolist()}",
                            "holds" if unb else "fails", "", src))
        te, se_t = r["trace_empirical"], r["trace_empirical_se"]
        tt, tm = r["trace_theoretical"], r["trace_theoretical_at_estimates"]
        rows.append(Row(f"{name} tr Σ empirical (3.27)", "", te, "m²",
                        f"SE ≈ {se_t:.3g} (Gaussian)", "info", "", src))
        if name == "S_a":
            rows.append(Row("S_a tr (3.19) at p_t / tr empirical", "2.49/2.65 = 0.94 "
                            "(REFERENCE, N = 20000)", tt / te, "", f"±{2 * se_t / te:.2g} "
                            "(2 SE)", _within(tt / te, 2.49 / 2.65, 2 * se_t / te),
                            "at the true target (3.19) is below the empirical trace", src))
            rows.append(Row("S_a mean (3.19) at estimates / tr empirical",
                            "2.74/2.65 = 1.03 (REFERENCE, N = 20000)", tm / te, "",
                            f"±{2 * se_t / te:.2g} (2 SE)",
                            _within(tm / te, 2.74 / 2.65, 2 * se_t / te), "", src))
        over = tm >= te - 2 * se_t
        rows.append(Row(f"{name} theoretical over-approximates empirical (traces; (3.19) "
                        "averaged over the trial estimates)", "holds",
                        f"{tm:.4g} vs {te:.4g}", "m²", "not below by more than 2 SE",
                        "holds" if over else "fails",
                        "" if name == "S_a" else "REFERENCE: S_b, S_c agree within 1 %; at "
                        "this N the difference is within sampling error", src))
        rows.append(Row(f"{name} max iterations of Algorithm 1", "≤ 4", r["max_iterations"], "",
                        "", "holds" if r["max_iterations"] <= 4 else "differs",
                        "every update counted, last one included; REFERENCE: a few S_a trials "
                        "need 5 at N = 20000", "Fig. 3.3"))
        if r["failed"]:
            rows.append(Row(f"{name} failed / unconverged trials", 0, len(r["failed"]), "", "",
                            "differs", str(list(r["failed"].values())[:3]), ""))
    a = results["active_sensing"]
    rows.append(Row("active sensing: J(0) at p_t (S_a)", "0.755e3", a["J_initial"], "1/m⁶", "",
                    "info", "", "Fig. 3.4"))
    rows.append(Row("active sensing: steady J", "≈ 23e3", a["J_final"], "1/m⁶", "±5 %",
                    _within(a["J_final"], 23e3, 0.05 * 23e3),
                    f"J at the true target at t_end; mean J at the estimate over the last 5 s: "
                    f"{a['J_estimate_final_mean_5s']:.4g}", "Fig. 3.4"))
    rows.append(Row("active sensing: time to reach steady J", "≈ 15 s", a["time_to_95pct_J"], "s",
                    "±5 s (read from the figure)",
                    _within(a["time_to_95pct_J"], 15.0, 5.0),
                    f"first t with J ≥ 95 % of final; 99 %: {_fmt(a['time_to_99pct_J'])} s",
                    "Fig. 3.4"))
    rows.append(Row("active sensing: final c_Σ", 1.02, a["cond_final"], "", "±0.03",
                    _within(a["cond_final"], 1.02, 0.03), "at the true target", "Fig. 3.4"))
    pair = a["final_bearing_pairwise_deg"]
    orth = all(abs(x - 90.0) < 10.0 for x in pair)
    rows.append(Row("active sensing: final bearings nearly orthogonal", "holds",
                    f"{np.round(pair, 1).tolist()} deg", "deg", "within 10° of 90°",
                    "holds" if orth else "fails", "", "Fig. 3.5"))
    rows.append(Row("active sensing: no seeker's distance to the estimate decreases",
                    "holds", a["min_distance_change"], "m", "≥ -1e-9 m",
                    "holds" if a["min_distance_change"] >= -1e-9 else "fails",
                    "change caused by the motion, w.r.t. the estimate it was computed from; "
                    "w.r.t. the next (noisy) estimate the distance changes by down to "
                    f"{a['min_distance_change_to_new_estimate']:.3g} m", "§3.5.3"))
    rows.append(Row("validation wall time (3 scenarios, batched)", "",
                    results["validation_wall_time_s"], "s", "target < 1 s for N = 1000", "info",
                    "", ""))
    figs = [out / f for f in results.get("figures", []) if (out / f).is_file()]
    return Section("localization", "Ch. 3: bearing-only target localization and active sensing",
                   rows=rows, figures=figs,
                   text=f"N = {N} trials per scenario, σ = 1° (Σ_v̄ = (π/180)² I), target at the "
                        f"origin, seed {results['seed']}. Theoretical covariance (3.19) reported "
                        "both at the true target and averaged over the trial estimates. "
                        f"Iterations: {results['iteration_convention']}.",
                   params={"trials": N, "seed": results["seed"]})


register(Experiment(
    name="localization",
    title="Ch. 3: bearing-only target localization and active sensing",
    run=run,
    report=report,
    defaults=DEFAULTS,
    quick=QUICK,
    chapter="3",
    check=check_config,
))
