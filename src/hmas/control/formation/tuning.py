"""Gain matching for controller comparisons: find the gain at which a measured quantity of a
Monte Carlo batch (mean settling time, mean effort) equals a target.

Used by the formation experiment to give SA the MA baseline's mean effort or settling time
(§2.5.2: "same energy" / "same settling time" tests).
"""

from __future__ import annotations

import math

import numpy as np

__all__ = ["tune_gain", "tune_in_stages"]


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


def tune_in_stages(evaluate, stages, k0: float, k_min: float, k_max: float, tol: float,
                   slope_guess: float) -> dict:
    """:func:`tune_gain` on growing batches: each stage starts from the previous best gain.

    Parameters
    ----------
    evaluate : callable
        ``evaluate(k, runs) -> value`` (the batch statistic at gain ``k`` over ``runs`` runs).
    stages : sequence of (int, float, int)
        ``(runs, target, max_iter)`` per stage (e.g. a calibration batch, then all runs).

    Returns
    -------
    dict
        ``gain``, ``converged`` (of the last stage) and ``stages`` (each :func:`tune_gain`
        result with its ``runs`` and ``target``).
    """
    out: list[dict] = []
    k = k0
    for runs, target, iters in stages:
        tune = tune_gain(lambda g, r=runs: evaluate(g, r), target, k, k_min, k_max, tol, iters,
                         slope_guess)
        out.append({**tune, "runs": runs, "target": target})
        k = tune["gain"]
    return {"gain": k, "converged": out[-1]["converged"], "stages": out}
