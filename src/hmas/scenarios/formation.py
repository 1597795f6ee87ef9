"""Experiment ``formation``: SA vs MA heterogeneous formation control, Monte Carlo (§2.5).

Formation (choices where the thesis is silent are stated here and in ``results.json``):

* agents 0-3: UGVs (``S_p = [e1 e2]``, ``S_o = e3``) on the corners of a square of side
  ``ugv_side`` (4 m) centred at the origin of the ground plane ``z = 0``, yaw 0;
* agents 4-6: fully actuated UAVs (``S_p = S_o = I3``) on a horizontal equilateral triangle of
  circumradius ``uav_radius`` (2 m) at height ``uav_height`` (3 m), vertices at 90°, 210°,
  330° about the z axis (the fixed alignment between the two shapes), identity attitude;
* sensing graph ``G`` (30 directed edges by default, all bidirectional): ``G_G`` = complete
  graph on the UGVs (12 edges; other IBR choices with ``ugv_graph``, see
  :func:`graph_edges`), ``G_A`` = complete graph on the UAVs (6), and each UAV ↔ two UGVs:
  4↔{0, 1}, 5↔{1, 2}, 6↔{2, 3} (12). ``G``, ``G_G`` (in SE(2)) and ``G_A`` (in R³×S³) are
  checked infinitesimally bearing rigid at the desired configuration
  (:func:`hmas.rigidity.require_rigid`). The MA controller uses ``G_G ∪ G_A`` only; its
  leader pair (UGV 0, UAV 4) is the green edge of Fig. 2.5. The same desired framework is
  shipped as ``data/frameworks/formation_sec2_5.toml``;
* start: every agent at an independent uniform position in ``[-w, w]²`` on the plane
  ``z = 0`` (``w = init_half_width`` = 6 m; UAVs start on the ground too), yaw uniform in
  ``±yaw0_deg`` (30°), other attitude angles zero. A run whose agents start closer than
  ``min_separation`` is redrawn (documented in the run's metrics as ``redraws``).

Noise: every measured bearing, every control period, is perturbed by the exp-map model (3.7)
with ``σ = 0.5°`` per tangent axis from the run's RNG. Metrics: α(t) (2.30) on the true
bearings of ``G`` (the same edges for both controllers), ``t_s`` = first sample with
α < 0.75° within ``horizon`` (unsettled runs report ``t_s = E_s = None``, are counted in
``unsettled`` and left out of the means and medians), ``E_s = ∫_0^{t_s} ‖δ‖ dt``, and for
both controllers the settling time of the UAV (``G_A`` edges) and UGV (``G_G`` edges) parts.

Why the UAVs are not ten times faster than the UGVs in MA (issue 3 follow-up; seed 2024,
20 runs each, MA gains as in ``DEFAULTS`` unless stated; ratio = mean t_s(UGV) / t_s(UAV)):

* ``ugv_graph="complete"`` (default): t_s UAV 20.6 s, UGV 29.3 s, ratio 1.4; with the
  angle-form Zelazo law instead of the chordal one: 1.1 (8 of 20 UGV runs trapped);
* ``"ring_diagonal"`` (10 edges): ratio 1.8, but 9 of 20 UGV runs never settle: they all
  stop at the same spurious equilibrium of the law on this graph (α_G ≈ 43.6°, edge errors
  19° on two ring sides, 71° on the other two, 38° on the diagonal);
* ``"minimal"`` (8 edges, a directed cycle plus what IBR needs): UAV 19.4 s, UGV 119 s,
  ratio 6.1 (two other minimal IBR graphs with the directed cycle: 7.3 and 7.1, with 2 of 20
  UGV runs unsettled at 300 s); the ratio does not depend on a common MA gain (all MA gains
  ×4: UAV 5.2 s, UGV 31.1 s, ratio 6.0, MA t_s 36.2 s, close to the 32.6 s of Table 2.1).

* MA gains: the leader-follower PIDs move the UAVs by trivial motions only, so they change
  the MA t_s (alignment: 49.3 / 33.2 / 30.5 s for k_p, k_i ×0.25 / ×1 / ×4; k_d = 0.3:
  33.5 s) but not the sub-formation times (ratio 1.42-1.45); ``ma_k_uav`` ×2 halves the UAV
  time (ratio 2.9), an obvious knob that we do not turn (both laws share one gain);
* sizes: the UGV laws are scale-free (t_s UGV = 29.3 s whatever ``ugv_side``), but the scale
  PID (2.28) makes the UAV distances ρ* = r*_A / r*_G times the UGV ones and bearing rates go
  like 1/d²: complete G_G with ``uav_radius`` 1 / 1.5 / 2 / 3 m gives UAV 8.1 / 12.3 / 20.6 /
  43.2 s, ratio 3.6 / 2.4 / 1.4 / 0.7 (``ugv_side`` 8 m = ``uav_radius`` 1 m); minimal G_G with
  ``uav_radius`` 1 / 1.5 m: ratio 14.7 / 10.0.

So the topology is indeed what separates the two sub-formations (G_A on three UAVs must be
complete to be IBR: 5 directed edges give 10 < 11 constraints; G_G need not be), as the
thesis says, and with the sizes kept no IBR G_G we tried gives 10x. The pair (minimal G_G,
1.5 m triangle) does, but only the ratio motivates it, so it is not the default.
The minimal graph was *not* made the default: with it the MA path is longer (E_s is a path
length, see below), and the same-effort test cannot be matched any more (20 runs, MA gains
×4: the SA E_s is 30.3 / 33.7 / 33.9 at k_c = 2 / 8 / 8.8 and 2098 at 11.3 (the 20 Hz loop
is unstable there), against 43.7 for MA; the closest SA is 18-22 % cheaper, and 3x faster).
Choose it with ``ugv_graph = "minimal"`` (the bundled TOML file holds the default graph).

Energy vs gain: for the noiseless continuous law ``ẋ = D S δ`` with ``δ = k_c f(x)``,
``E_s = ∫‖δ‖dt`` is the length of the command path, which a gain only re-times, so E_s is
independent of ``k_c``. Measured (8 SA runs, k_c = 1 / 4 / 10 / 20): with ``dt = 0.01`` s
E_s = 26.0 / 26.2 / 26.5 / 27.1; with ``dt = 0.05`` s 26.2 / 27.1 / 39.3 (k_c = 10 is near
the 20 Hz loop's limit). A smaller step therefore makes the same-effort tuning *less*
well-posed (the only gain dependence left is the discretisation error), so ``dt`` stays
0.05 s. The printed Table 2.1 energies instead grow with the gain (SA: E_s 1220 -> 829 when
t_s 22.1 -> 30.9 s, E_s t_s nearly constant), which an energy quadratic in δ would do; the
thesis's exact energy is not recoverable from the text, and we keep the printed definition.
Every run also reports ``E2_s = ∫_0^{t_s} ‖δ‖² dt`` (linear in a common gain), and a
supplementary test ``same_effort_squared`` matches it (``squared_effort_test``). Full size
(``hmas reproduce formation``, N = 100, seed 2024, 147 s on 2 workers): with ``E_s`` the match
needs k_c = 8.14 (-2.8 %), t_s(SA)/t_s(MA) = 8.93 / 36.2 s = 0.25 (Table 2.1: 0.68), and at equal
settling (k_c = 1.85) E_s(SA)/E_s(MA) = 0.87 (0.68); with ``E2_s`` the match is at
k_c = 3.40 (-1.8 %), t_s ratio 20.0 / 36.2 s = 0.55 and at equal settling E2_s ratio 0.52.
Both claims hold with both efforts; the scale-free ratios are closer to the thesis with E2_s
(20 runs: 0.64 and 0.62) but still differ by more than 0.1 at N = 100.

Tests: the MA gains are fixed (``ma_*`` settings); the SA gain ``k_c`` is tuned automatically
so that the SA mean ``E_s`` (test ``same_effort``) or mean ``t_s`` (test ``same_settling``)
matches the MA mean on a calibration batch (the first ``n_cal`` test seeds; all of them when
``n_cal = 0``): a bracketed secant search in ``log k_c`` (bisection when the secant leaves the
bracket), at most ``max_iter`` batches, then at most ``max_refine`` more on all ``runs`` if the
calibration batch was smaller. SA and MA runs with the same index start from the same
configuration and see the same noise draws; the achieved mismatch on all runs is reported.
"""

from __future__ import annotations

import json
import math
from functools import lru_cache
from pathlib import Path

import numpy as np

from hmas.campaign import make_executor, run_campaign
from hmas.control.formation.closed_loop import SimSettings, simulate
from hmas.control.formation.ma import MAController, MAParams, PIDGains
from hmas.control.formation.metrics import ecdf
from hmas.control.formation.sa import SCALINGS, SAController, SAParams
from hmas.errors import InvalidConfigError
from hmas.geometry.noise import NOISE_MODELS
from hmas.geometry.quaternion import quat_from_axis_angle
from hmas.report.types import Row, Section
from hmas.rigidity.framework import GeneralizedFramework
from hmas.rigidity.graph import SensingGraph
from hmas.rigidity.matrix import bearings
from hmas.scenarios.registry import Experiment, ExperimentContext, register

__all__ = [
    "UGV",
    "UAV",
    "UGV_GRAPHS",
    "LEADER",
    "DEFAULTS",
    "QUICK",
    "UGV_LAWS",
    "check_config",
    "graph_edges",
    "desired_framework",
    "initial_state",
    "run_one",
    "tune_gain",
    "run",
    "report",
]

UGV = (0, 1, 2, 3)
UAV = (4, 5, 6)
LEADER = (0, 4)
"""(UGV, UAV) pair of the leader-follower orientation PID (green edge of Fig. 2.5)."""

THESIS = {  # Table 2.1 (averages over N = 100 runs)
    "same_effort": {"SA": {"t_s": 22.1, "E_s": 1220.0}, "MA": {"t_s": 32.6, "E_s": 1212.0}},
    "same_settling": {"SA": {"t_s": 30.9, "E_s": 829.0}},
}

DEFAULTS: dict = {
    "runs": 100,
    "n_cal": 40,               # calibration runs (first n_cal test seeds); 0 = all runs
    "max_refine": 5,           # extra tuning batches on all runs if n_cal < runs
    "horizon": 300.0,          # s
    "dt": 0.05,                # s, control period (ZOH, exact kinematics in between)
    "sigma_deg": 0.5,          # deg, bearing noise per tangent axis
    "noise_model": "exp",
    "threshold_deg": 0.75,     # deg, settling threshold on alpha
    "ugv_side": 4.0,           # m
    "uav_radius": 2.0,         # m
    "uav_height": 3.0,         # m
    "init_half_width": 6.0,    # m
    "yaw0_deg": 30.0,          # deg
    "min_separation": 0.3,     # m
    "sa_scaling": "inverse",   # "distance": (2.25) as printed; gains then scale like 1/d^2
    "k_c_init": 2.0,
    "k_c_min": 0.2,
    "k_c_max": 10.0,
    "ma_k_ugv": 2.0,
    "ma_k_uav": 2.0,
    "ma_kp": 0.6,
    "ma_ki": 0.04,
    "ma_kd": 0.0,
    "ma_i_limit": 2.0,
    "ma_ugv_law": "chordal",
    "ugv_graph": "complete",
    "match_tol": 0.03,
    "max_iter": 8,
    "figure_runs": 3,
    "squared_effort_test": True,  # also match the quadratic effort E2_s = ∫‖δ‖² dt
}
QUICK: dict = {"runs": 8, "n_cal": 0, "max_iter": 6, "horizon": 150.0, "figure_runs": 2}


# ----------------------------------------------------------------------------- formation
def _bidir(pairs) -> list[tuple[int, int]]:
    out = []
    for i, j in pairs:
        out += [(i, j), (j, i)]
    return out


UGV_GRAPHS = ("complete", "ring_diagonal", "minimal")
"""Choices of the UGV sensing graph ``G_G`` (all IBR in SE(2) at the desired square)."""


def graph_edges(ugv_graph: str = "complete") -> dict[str, list[tuple[int, int]]]:
    """Directed edges of ``G_G``, ``G_A`` and the UAV-UGV cross edges (global indices).

    ``ugv_graph`` selects ``G_G``: ``"complete"`` (K4, 12 directed edges), ``"ring_diagonal"``
    (bidirectional ring 0-1-2-3-0 plus the diagonal 0-2, 10 edges) or ``"minimal"`` (the
    directed cycle 0→1→2→3→0 plus 1→0, 3→2 and 0↔2: 8 edges, the fewest an IBR framework of
    4 agents in SE(2) can have, ``3·4 - 4`` constraints of one angle each).
    """
    if ugv_graph == "complete":
        gg = _bidir([(0, 1), (1, 2), (2, 3), (3, 0), (0, 2), (1, 3)])
    elif ugv_graph == "ring_diagonal":
        gg = _bidir([(0, 1), (1, 2), (2, 3), (3, 0), (0, 2)])
    elif ugv_graph == "minimal":
        gg = [(0, 1), (1, 2), (2, 3), (3, 0), (1, 0), (3, 2), (0, 2), (2, 0)]
    else:
        raise InvalidConfigError(
            f"unknown ugv_graph {ugv_graph!r}; accepted: {', '.join(UGV_GRAPHS)}")
    ga = _bidir([(4, 5), (5, 6), (6, 4)])
    cross = _bidir([(4, 0), (4, 1), (5, 1), (5, 2), (6, 2), (6, 3)])
    return {"ugv": gg, "uav": ga, "cross": cross}


def desired_positions(ugv_side: float = 4.0, uav_radius: float = 2.0,
                      uav_height: float = 3.0) -> np.ndarray:
    """Desired positions (7, 3) [m]: UGV square corners, then the UAV triangle."""
    h = 0.5 * ugv_side
    pg = [(h, h, 0.0), (-h, h, 0.0), (-h, -h, 0.0), (h, -h, 0.0)]
    ang = np.deg2rad([90.0, 210.0, 330.0])
    pa = [(uav_radius * np.cos(a), uav_radius * np.sin(a), uav_height) for a in ang]
    return np.array(pg + pa)


def desired_framework(config: dict | None = None, which: str = "full") -> GeneralizedFramework:
    """The desired framework ``x*`` with graph ``G`` (``which="full"``) or the MA graph
    ``G_G ∪ G_A`` (``"ma"``)."""
    c = {**DEFAULTS, **(config or {})}
    e = graph_edges(c["ugv_graph"])
    edges = e["ugv"] + e["uav"] + (e["cross"] if which == "full" else [])
    if which not in ("full", "ma"):
        raise InvalidConfigError(f"unknown graph {which!r}; accepted: full, ma")
    g = SensingGraph.from_edges(7, edges)
    p = desired_positions(c["ugv_side"], c["uav_radius"], c["uav_height"])
    q = np.tile([1.0, 0.0, 0.0, 0.0], (7, 1))
    names = tuple(f"ugv{i}" for i in UGV) + tuple(f"uav{i - 4}" for i in UAV)
    return GeneralizedFramework(g, p, q, ("ugv",) * 4 + ("uav",) * 3, names)


def sub_framework(fw: GeneralizedFramework, agents) -> GeneralizedFramework:
    """The sub-framework induced by ``agents`` (edges among them only, local indices)."""
    agents = list(agents)
    loc = {a: k for k, a in enumerate(agents)}
    edges = [(loc[i], loc[j]) for i, j in fw.graph.edges.tolist() if i in loc and j in loc]
    return GeneralizedFramework(SensingGraph.from_edges(len(agents), edges),
                                fw.positions[agents], fw.quaternions[agents],
                                tuple(fw.actuation[a] for a in agents),
                                tuple(fw.names[a] for a in agents))


def initial_state(rng: np.random.Generator, half_width: float = 6.0, yaw0_deg: float = 30.0,
                  min_separation: float = 0.3, n: int = 7) -> tuple[np.ndarray, np.ndarray, int]:
    """Random start on the plane z = 0 (see the module docstring): ``(p0, q0, redraws)``."""
    redraws = 0
    while True:
        p = np.zeros((n, 3))
        p[:, :2] = rng.uniform(-half_width, half_width, (n, 2))
        d = np.linalg.norm(p[:, None] - p[None], axis=-1) + np.eye(n) * 1e9
        if d.min() >= min_separation or redraws > 1000:
            break
        redraws += 1
    yaw = rng.uniform(-1.0, 1.0, n) * np.deg2rad(yaw0_deg)
    q = quat_from_axis_angle(np.tile([0.0, 0.0, 1.0], (n, 1)), yaw)
    return p, q, redraws


def _ma_params(c: dict, scale: float = 1.0) -> MAParams:
    pid = PIDGains(c["ma_kp"], c["ma_ki"], c["ma_kd"], c["ma_i_limit"])
    return MAParams(k_ugv=c["ma_k_ugv"], k_uav=c["ma_k_uav"], pid_v=pid, pid_q=pid, pid_rho=pid,
                    gain_scale=scale, ugv_law=c["ma_ugv_law"])


@lru_cache(maxsize=8)
def _setup(cfg_json: str) -> dict:
    """Per-process cache of everything a run needs that does not depend on the run."""
    c = json.loads(cfg_json)
    full = desired_framework(c, "full")
    ma = desired_framework(c, "ma")
    e = full.graph.edges.tolist()
    groups = {
        "ugv": np.array([k for k, (i, j) in enumerate(e) if i in UGV and j in UGV]),
        "uav": np.array([k for k, (i, j) in enumerate(e) if i in UAV and j in UAV]),
    }
    return {"full": full, "ma": ma, "b_star": bearings(full), "groups": groups,
            "agent_groups": {"ugv": np.array(UGV), "uav": np.array(UAV)}}


def _settings(c: dict, record: bool = False, stop: bool = True,
              horizon: float | None = None) -> SimSettings:
    return SimSettings(dt=c["dt"], horizon=c["horizon"] if horizon is None else horizon,
                       sigma=math.radians(c["sigma_deg"]), noise_model=c["noise_model"],
                       threshold=math.radians(c["threshold_deg"]), stop_at_settle=stop,
                       record=record)


def _controller(c: dict, setup: dict, which: str, gain: float):
    if which == "SA":
        return SAController.from_framework(setup["full"], SAParams(gain, c["sa_scaling"]),
                                           check_rigidity=False)  # checked once in run()
    if which == "MA":
        return MAController(setup["ma"], UAV, UGV, LEADER, _ma_params(c, gain),
                            check_rigidity=False)
    raise InvalidConfigError(f"unknown controller {which!r}; accepted: SA, MA")


def _simulate_run(config: dict, seed: int, record: bool = False, stop: bool = True,
                  horizon: float | None = None):
    c = {**DEFAULTS, **config["scenario"]}
    setup = _setup(json.dumps(config["scenario"], sort_keys=True))
    ss = np.random.SeedSequence(seed)
    rng_init, rng_noise = (np.random.default_rng(s) for s in ss.spawn(2))
    p0, q0, redraws = initial_state(rng_init, c["init_half_width"], c["yaw0_deg"],
                                    c["min_separation"])
    ctl = _controller(c, setup, config["controller"], float(config["gain"]))
    res = simulate(ctl, p0, q0, setup["full"].graph, setup["b_star"], rng_noise,
                   _settings(c, record, stop, horizon), setup["groups"], setup["agent_groups"])
    return res, redraws


def run_one(config: dict, run_index: int, seed: int) -> dict:
    """Campaign run function: one closed-loop run -> JSON metrics.

    ``config = {"controller": "SA" | "MA", "gain": k_c or MA gain scale, "scenario": {...}}``.
    The run's seed spawns two streams: initial conditions and bearing noise, so SA and MA runs
    with the same index start from the same configuration.
    """
    res, redraws = _simulate_run(config, seed)
    eg = res.extra["E_s_groups"]
    return {
        "t_s": res.t_s, "E_s": res.E_s, "E_total": res.E_total,
        "E2_s": res.E2_s, "E2_total": res.E2_total,
        "t_s_uav": res.t_s_groups.get("uav"), "t_s_ugv": res.t_s_groups.get("ugv"),
        "E_s_uav": eg.get("uav"), "E_s_ugv": eg.get("ugv"),
        "collided": res.collided, "steps": res.steps, "redraws": redraws,
        "alpha_end_deg": float(np.degrees(res.alpha[-1])),
    }


# ----------------------------------------------------------------------------- statistics
def _stats(metrics: list, gain: float) -> dict:
    ok = [m for m in metrics if m is not None]

    def col(k):
        return np.array([np.nan if m.get(k) is None else m[k] for m in ok], dtype=float)

    def mean(k):
        v = col(k)
        return float(np.nanmean(v)) if np.isfinite(v).any() else None

    def median(k):
        v = col(k)
        return float(np.nanmedian(v)) if np.isfinite(v).any() else None

    return {
        "gain": float(gain), "n": len(ok), "failed": len(metrics) - len(ok),
        "unsettled": int(np.sum(~np.isfinite(col("t_s")))) + (len(metrics) - len(ok)),
        "t_s_mean": mean("t_s"), "t_s_median": median("t_s"),
        "E_s_mean": mean("E_s"), "E_s_median": median("E_s"),
        "E2_s_mean": mean("E2_s"), "E2_s_median": median("E2_s"),
        "t_s_mean_uav": mean("t_s_uav"), "t_s_mean_ugv": mean("t_s_ugv"),
        "t_s_median_uav": median("t_s_uav"), "t_s_median_ugv": median("t_s_ugv"),
        "E_s_mean_uav": mean("E_s_uav"), "E_s_mean_ugv": mean("E_s_ugv"),
        "unsettled_uav": int(np.sum(~np.isfinite(col("t_s_uav")))),
        "unsettled_ugv": int(np.sum(~np.isfinite(col("t_s_ugv")))),
        "collided": int(np.sum(col("collided") > 0)),
        "t_s": col("t_s").tolist(), "E_s": col("E_s").tolist(), "E2_s": col("E2_s").tolist(),
        "t_s_uav_all": col("t_s_uav").tolist(), "t_s_ugv_all": col("t_s_ugv").tolist(),
        "E_s_uav_all": col("E_s_uav").tolist(), "E_s_ugv_all": col("E_s_ugv").tolist(),
    }


def tune_gain(evaluate, target: float, k0: float, k_min: float, k_max: float, tol: float,
              max_iter: int, slope_guess: float) -> dict:
    """Find a gain ``k`` with ``evaluate(k) ≈ target`` (relative ``tol``).

    ``evaluate`` must be monotone in ``k``; ``slope_guess`` is the expected
    ``d log v / d log k`` (its sign says whether the quantity grows with the gain; e.g. -1 for
    a settling time, a small positive number for the energy). ``evaluate`` returning ``None``
    (no run settled) counts as "too large". A bracketed secant search on
    ``(log k, log v)``, bisection whenever the secant leaves the bracket; before a bracket
    exists, steps of ``|residual / slope|`` clipped to [×1.25, ×4].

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


# ----------------------------------------------------------------------------- experiment
def _scenario_cfg(c: dict) -> dict:
    keys = ("horizon", "dt", "sigma_deg", "noise_model", "threshold_deg", "ugv_side",
            "uav_radius", "uav_height", "init_half_width", "yaw0_deg", "min_separation",
            "sa_scaling", "ma_k_ugv", "ma_k_uav", "ma_kp", "ma_ki", "ma_kd", "ma_i_limit",
            "ma_ugv_law", "ugv_graph")
    return {k: c[k] for k in keys}


def _check_rigidity(c: dict) -> dict:
    from hmas.rigidity.analysis import require_rigid

    full = desired_framework(c, "full")
    rep = require_rigid(full, "formation sensing graph G")
    rep_g = require_rigid(sub_framework(full, UGV), "UGV sub-formation G_G (SE(2))")
    rep_a = require_rigid(sub_framework(full, UAV), "UAV sub-formation G_A (R3xS3)")
    return {"G": rep.to_dict(), "G_G": rep_g.to_dict(), "G_A": rep_a.to_dict()}


UGV_LAWS = ("angle", "chordal")
"""Accepted ``ma_ugv_law`` values (:class:`hmas.control.formation.ma.MAParams`)."""


def check_config(config: dict) -> None:
    """Value checks of a merged ``formation`` configuration (ranges, choices, cross-key
    constraints), run by ``hmas reproduce`` before anything is created and again at the start
    of :func:`run`.

    Raises
    ------
    InvalidConfigError
        Naming the key, the bad value and what is accepted.

    Notes
    -----
    Bounds that are not plain "positive"/"non-negative" are explained here:

    * ``dt < horizon``: :class:`~hmas.control.formation.closed_loop.SimSettings` needs at
      least one control period in the horizon.
    * ``0 < threshold_deg < 180`` and ``0 <= yaw0_deg <= 180``: angles on the circle/sphere.
    * ``min_separation <= init_half_width / 2``: the start is redrawn until all 21 pairs of the
      7 agents are at least ``min_separation`` apart, but :func:`initial_state` silently gives
      up after 1000 redraws. With ``s = w / 2`` the expected number of close pairs in a square
      of side ``2w`` is about ``21·π·s²/(2w)² ≈ 4``, so a draw succeeds with probability
      ≈ e⁻⁴ ≈ 2 % and 1000 redraws suffice; at ``s = w`` it is ≈ 1e-7 and the limit would be
      hit (a start violating the separation, not an error).
    * ``0 < match_tol < 1``: a relative tolerance of the gain matching.
    """
    where = "[formation]"

    def num(key: str, lo: float | None = None, hi: float | None = None, lo_open: bool = False,
            hi_open: bool = False, integer: bool = False) -> float:
        v = config[key]
        kind = "an integer" if integer else "a number"
        if isinstance(v, bool) or not isinstance(v, int if integer else (int, float)) \
                or not math.isfinite(v):
            raise InvalidConfigError(f"{where} {key}: expected {kind}, got {v!r}")
        bad_lo = lo is not None and (v <= lo if lo_open else v < lo)
        bad_hi = hi is not None and (v >= hi if hi_open else v > hi)
        if bad_lo or bad_hi:
            parts = []
            if lo is not None:
                parts.append(f"{'>' if lo_open else '>='} {lo:g}")
            if hi is not None:
                parts.append(f"{'<' if hi_open else '<='} {hi:g}")
            raise InvalidConfigError(
                f"{where} {key}: got {v!r}; accepted: {kind} {' and '.join(parts)}")
        return v

    def choice(key: str, accepted: tuple[str, ...]) -> None:
        if config[key] not in accepted:
            raise InvalidConfigError(f"{where} {key}: unknown value {config[key]!r}; "
                                     f"accepted: {', '.join(accepted)}")

    num("runs", 1, integer=True)
    num("n_cal", 0, integer=True)  # 0 (or >= runs) = calibrate on all runs
    num("max_refine", 0, integer=True)
    num("max_iter", 1, integer=True)
    num("figure_runs", 0, integer=True)
    horizon = num("horizon", 0, lo_open=True)
    dt = num("dt", 0, lo_open=True)
    if dt >= horizon:
        raise InvalidConfigError(f"{where} dt: got {dt!r} with horizon = {horizon!r}; accepted: "
                                 "0 < dt < horizon (at least one control period)")
    num("sigma_deg", 0)  # 0 = noise-free bearings
    num("threshold_deg", 0, 180, lo_open=True, hi_open=True)
    choice("noise_model", NOISE_MODELS)
    for key in ("ugv_side", "uav_radius", "uav_height", "init_half_width"):
        num(key, 0, lo_open=True)
    num("yaw0_deg", 0, 180)
    sep = num("min_separation", 0)
    w = config["init_half_width"]
    if sep > 0.5 * w:
        raise InvalidConfigError(
            f"{where} min_separation: got {sep!r} with init_half_width = {w!r}; accepted: "
            "0 <= min_separation <= init_half_width / 2 (else the random start cannot be drawn)")
    choice("sa_scaling", SCALINGS)
    kmin = num("k_c_min", 0, lo_open=True)
    kmax = num("k_c_max", 0, lo_open=True)
    kinit = num("k_c_init", 0, lo_open=True)
    if kmin > kmax:
        raise InvalidConfigError(f"{where} k_c_min: got {kmin!r} > k_c_max = {kmax!r}; "
                                 "accepted: 0 < k_c_min <= k_c_init <= k_c_max")
    if not kmin <= kinit <= kmax:
        raise InvalidConfigError(
            f"{where} k_c_init: got {kinit!r} outside [k_c_min, k_c_max] = [{kmin!r}, "
            f"{kmax!r}]; accepted: 0 < k_c_min <= k_c_init <= k_c_max")
    num("ma_k_ugv", 0, lo_open=True)
    num("ma_k_uav", 0, lo_open=True)
    for key in ("ma_kp", "ma_ki", "ma_kd", "ma_i_limit"):
        num(key, 0)
    choice("ma_ugv_law", UGV_LAWS)
    choice("ugv_graph", UGV_GRAPHS)
    num("match_tol", 0, 1, lo_open=True, hi_open=True)
    if not isinstance(config["squared_effort_test"], bool):
        raise InvalidConfigError(f"{where} squared_effort_test: expected true or false, got "
                                 f"{config['squared_effort_test']!r}")


def run(ctx: ExperimentContext) -> dict:
    """Run both Monte Carlo tests (see the module docstring) and write results + figures."""
    c = {**DEFAULTS, **ctx.config}
    check_config(c)
    rig = _check_rigidity(c)
    scen = _scenario_cfg(c)
    store = ctx.out / "campaign.db"
    executor, close = make_executor(ctx.campaign)
    seed = int(ctx.seed)
    try:
        def batch(name, which, gain, runs, stream):
            res = run_campaign(f"formation/{name}", run_one,
                               {"controller": which, "gain": float(gain), "scenario": scen},
                               runs, seed, store, ctx.campaign, stream=stream,
                               executor=executor)
            return res

        N = int(c["runs"])
        n_cal = N if c["n_cal"] <= 0 or c["n_cal"] >= N else int(c["n_cal"])
        ma = batch("MA", "MA", 1.0, N, 0)
        ma_stats = _stats(ma.metrics, 1.0)
        ma_cal_stats = _stats(ma.metrics[:n_cal], 1.0)
        tests = {}
        tuning = {}
        wall = {"MA": ma.wall_time_s}
        plan = [("same_effort", "E_s"), ("same_settling", "t_s")]
        if c["squared_effort_test"]:
            plan.append(("same_effort_squared", "E2_s"))
        for test, key in plan:
            cache: dict = {}

            def evaluate(k, runs, key=key, test=test, cache=cache):
                if (k, runs) not in cache:
                    r = batch(f"{test}/SA/n={runs}/k={k:.6g}", "SA", k, runs, 0)
                    cache[(k, runs)] = r
                return _stats(cache[(k, runs)].metrics, k)[f"{key}_mean"]

            slope = {"t_s": -1.0, "E_s": 0.05, "E2_s": 1.0}[key]
            stages = []
            tune = tune_gain(lambda k: evaluate(k, n_cal), ma_cal_stats[f"{key}_mean"],
                             c["k_c_init"], c["k_c_min"], c["k_c_max"], c["match_tol"],
                             c["max_iter"], slope_guess=slope)
            stages.append({**tune, "runs": n_cal, "target": ma_cal_stats[f"{key}_mean"]})
            if n_cal < N:  # refine on the whole test batch, starting from the calibrated gain
                tune = tune_gain(lambda k: evaluate(k, N), ma_stats[f"{key}_mean"],
                                 tune["gain"], c["k_c_min"], c["k_c_max"], c["match_tol"],
                                 c["max_refine"], slope_guess=slope)
                stages.append({**tune, "runs": N, "target": ma_stats[f"{key}_mean"]})
            k_best = tune["gain"]
            evaluate(k_best, N)
            sa = cache[(k_best, N)]
            tuning[test] = {"gain": k_best, "converged": tune["converged"], "stages": stages}
            wall[f"{test}/SA"] = float(sum(r.wall_time_s for r in cache.values()))
            sa_stats = _stats(sa.metrics, k_best)
            a, b = sa_stats[f"{key}_mean"], ma_stats[f"{key}_mean"]
            tests[test] = {
                "SA": sa_stats, "MA": ma_stats, "matched": key,
                "mismatch": None if a is None or b is None else float(a / b - 1.0),
            }
    finally:
        close()
    results = {
        "runs": int(c["runs"]), "seed": seed,
        "graph_rigid": all(r["infinitesimally_rigid"] for r in rig.values()),
        "rigidity": rig, "tests": tests, "tuning": tuning, "wall_time_s": wall,
        "config": c, "thesis": THESIS,
        "choices": {
            "ugv": list(UGV), "uav": list(UAV), "leader": list(LEADER),
            "edges": graph_edges(c["ugv_graph"]), "alpha_on": "true bearings of G (all edges)",
            "unsettled": "t_s = E_s = None; excluded from means/medians, counted in 'unsettled'",
            "tuning": ("MA gains fixed; SA k_c tuned on the first n_cal test seeds, then refined "
                       "on all runs"),
        },
    }
    results["figures"] = _figures(ctx.out, c, scen, seed, tests)
    (ctx.out / "results.json").write_text(json.dumps(_jsonable(results), indent=2))
    return results


def _jsonable(x):
    if isinstance(x, dict):
        return {str(k): _jsonable(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_jsonable(v) for v in x]
    if isinstance(x, (np.floating, float)):
        return None if not np.isfinite(x) else float(x)
    if isinstance(x, np.integer):
        return int(x)
    if isinstance(x, np.ndarray):
        return _jsonable(x.tolist())
    return x


# ----------------------------------------------------------------------------- figures
def _figures(out: Path, c: dict, scen: dict, seed: int, tests: dict) -> list[str]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hmas.campaign import derive_seed

    figs = []
    k_sa = tests["same_effort"]["SA"]["gain"]
    # Fig. 2.6: trajectories of run 0 for each controller
    fig = plt.figure(figsize=(11, 5))
    sims = {}
    for k, (which, gain) in enumerate((("SA", k_sa), ("MA", 1.0))):
        res, _ = _simulate_run({"controller": which, "gain": gain, "scenario": scen},
                               derive_seed(seed, 0, 0), record=True, stop=True)
        sims[which] = res
        ax = fig.add_subplot(1, 2, k + 1, projection="3d")
        P = res.positions
        for i in range(7):
            col = "tab:blue" if i in UAV else "black"
            ax.plot(P[:, i, 0], P[:, i, 1], P[:, i, 2], color=col, lw=1)
        ax.scatter(*P[0].T, color="grey", s=15)
        ax.scatter(*P[-1].T, color="black", s=15)
        ts = "unsettled" if res.t_s is None else f"t_s = {res.t_s:.1f} s"
        ax.set_title(f"({'ab'[k]}) {which}" + (f" k_c = {gain:.3g}" if which == "SA" else "")
                     + f", {ts}")
        ax.set_xlabel("x [m]")
        ax.set_ylabel("y [m]")
        ax.set_zlabel("z [m]")
    fig.tight_layout()
    # the two recorded runs, at most 200 evenly spread samples (first and last kept), for
    # animations / logs (hmas.interop.results_media)
    traces = {}
    for which, res in sims.items():
        T = len(res.time)
        sl = np.unique(np.round(np.linspace(0, T - 1, min(T, 200))).astype(int))
        traces[which] = {"t": res.time[sl].tolist(), "positions": res.positions[sl].tolist(),
                         "quaternions": res.quaternions[sl].tolist(),
                         "alpha_deg": np.degrees(res.alpha[sl]).tolist(), "t_s": res.t_s}
    traces["edges"] = desired_framework(c).graph.edges.tolist()
    traces["ugv_graph"] = c["ugv_graph"]
    traces["reference"] = desired_framework(c).positions.tolist()
    traces["kinds"] = ["ugv"] * 4 + ["uav"] * 3
    (out / "traces.json").write_text(json.dumps(_jsonable(traces)))
    p = out / "fig2_6_trajectories.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    figs.append(p.name)
    # Fig. 2.7: ECDFs
    shown = [k for k in ("same_effort", "same_settling", "same_effort_squared") if k in tests]
    fig, axes = plt.subplots(len(shown), 2, figsize=(11, 4 * len(shown)), squeeze=False)
    for r, test in enumerate(shown):
        t = tests[test]
        ekey = "E2_s" if test == "same_effort_squared" else "E_s"
        for col, (key, lab) in enumerate((("t_s", "settling time t_s [s]"),
                                          (ekey, "quadratic effort E2_s = ∫‖δ‖²dt"
                                           if ekey == "E2_s" else "energy E_s"))):
            ax = axes[r, col]
            for data, name, style in (
                    (t["SA"][key], "SA", dict(color="tab:blue")),
                    (t["MA"][key], "MA", dict(color="tab:red")),
                    (t["MA"].get(f"{key}_uav_all", []), "MA: UAVs",
                     dict(color="gold", ls="--")),
                    (t["MA"].get(f"{key}_ugv_all", []), "MA: UGVs",
                     dict(color="purple", ls="--"))):
                x, F = ecdf(data)
                if len(x):
                    ax.step(np.r_[0.0, x], np.r_[0.0, F], where="post", label=name, **style)
            ax.set_xlabel(lab)
            ax.set_ylabel("ECDF")
            ax.set_title(f"{test.replace('_', ' ')} (matched {t['matched']})")
            ax.grid(alpha=0.3)
            ax.legend(loc="lower right", fontsize=8)
    fig.tight_layout()
    p = out / "fig2_7_ecdf.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    figs.append(p.name)
    # alpha(t) for a few runs
    fig, ax = plt.subplots(figsize=(8, 4.5))
    for i in range(int(c["figure_runs"])):
        for which, gain, col in (("SA", k_sa, "tab:blue"), ("MA", 1.0, "tab:red")):
            if i == 0:
                res = sims[which]
            else:
                res, _ = _simulate_run({"controller": which, "gain": gain, "scenario": scen},
                                       derive_seed(seed, i, 0), stop=True)
            ax.semilogy(res.time, np.degrees(res.alpha), color=col, lw=1,
                        label=which if i == 0 else None)
    ax.axhline(c["threshold_deg"], color="k", ls=":", label="ᾱ")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("α(t) [deg]")
    ax.set_title("mean bearing error (2.30), same-effort gains")
    ax.legend()
    ax.grid(alpha=0.3, which="both")
    fig.tight_layout()
    p = out / "alpha_runs.png"
    fig.savefig(p, dpi=110)
    plt.close(fig)
    figs.append(p.name)
    return figs


# ----------------------------------------------------------------------------- report
def _fmt(x, nd=3):
    return None if x is None else float(f"{x:.{nd}g}")


def _energy_note() -> str:
    """How the printed SA energies scale with the printed SA settling times (Table 2.1)."""
    a, b = THESIS["same_effort"]["SA"], THESIS["same_settling"]["SA"]
    e_ratio, t_ratio = a["E_s"] / b["E_s"], b["t_s"] / a["t_s"]
    return (f"In Table 2.1 the SA energy grows with the gain (E_s ratio {e_ratio:.2f} for a "
            f"t_s ratio {t_ratio:.2f}), i.e. E_s ∝ 1/t_s, as an energy quadratic in δ would, "
            "unlike the path length ∫‖δ‖dt used here (the printed definition).")


def report(results: dict, out: Path) -> Section:
    """Table 2.1 vs this run, and the three claims of §2.5.2 (from stored results only)."""
    tests = results["tests"]
    se, ss = tests["same_effort"], tests["same_settling"]
    rows: list[Row] = []
    note_abs = ("absolute values depend on unprinted choices (formation size, gains, control "
                "period, initial spread); compared with ±25 % only for completeness")
    rows.append(Row("graph G, G_G, G_A infinitesimally bearing rigid", "yes",
                    "yes" if results.get("graph_rigid") else "no", verdict="holds"
                    if results.get("graph_rigid") else "fails", source="§2.5.1"))

    def num_row(q, thesis, ours, unit, src):
        if ours is None:
            rows.append(Row(q, thesis, None, unit, "±25 %", "differs",
                            "no settled run", src))
            return
        ok = abs(ours / thesis - 1.0) <= 0.25
        rows.append(Row(q, thesis, _fmt(ours), unit, "±25 %", "reproduced" if ok else "differs",
                        note_abs, src))

    th = THESIS
    num_row("same effort: SA mean t_s", th["same_effort"]["SA"]["t_s"], se["SA"]["t_s_mean"],
            "s", "Table 2.1")
    num_row("same effort: MA mean t_s", th["same_effort"]["MA"]["t_s"], se["MA"]["t_s_mean"],
            "s", "Table 2.1")
    num_row("same effort: SA mean E_s", th["same_effort"]["SA"]["E_s"], se["SA"]["E_s_mean"],
            "", "Table 2.1")
    num_row("same effort: MA mean E_s", th["same_effort"]["MA"]["E_s"], se["MA"]["E_s_mean"],
            "", "Table 2.1")
    num_row("same settling: SA mean t_s", th["same_settling"]["SA"]["t_s"],
            ss["SA"]["t_s_mean"], "s", "Table 2.1")
    num_row("same settling: SA mean E_s", th["same_settling"]["SA"]["E_s"],
            ss["SA"]["E_s_mean"], "", "Table 2.1")

    def ratio(a, b):
        return None if a is None or b is None else a / b

    # scale-free ratios
    for q, thv, ours in (
            ("same effort: t_s(SA) / t_s(MA)", 22.1 / 32.6,
             ratio(se["SA"]["t_s_mean"], se["MA"]["t_s_mean"])),
            ("same settling: E_s(SA) / E_s(MA)", 829.0 / 1212.0,
             ratio(ss["SA"]["E_s_mean"], ss["MA"]["E_s_mean"]))):
        if ours is None:
            rows.append(Row(q, round(thv, 3), None, "", "±0.1", "differs", "no settled run",
                            "Table 2.1"))
            continue
        ok = abs(ours - thv) <= 0.1
        rows.append(Row(q, round(thv, 3), _fmt(ours), "", "±0.1 absolute",
                        "reproduced" if ok else "differs",
                        "scale-free comparison; the MA E_s of the same-settling test is the "
                        "same-effort MA value (MA gains fixed in both tests; the thesis cell is "
                        "lost)", "Table 2.1"))
    tuning = results.get("tuning", {})
    for test, name in (("same_effort", "same effort"), ("same_settling", "same settling")):
        t = tests[test]
        mis = t["mismatch"]
        hist = [h for st in tuning.get(test, {}).get("stages", []) for h in st["history"]
                if h[1] is not None]
        hs = ", ".join(f"{k:.3g}->{v:.3g}" for k, v in hist[:8])
        rows.append(Row(f"{name}: matched {t['matched']} mismatch SA vs MA", "0 (matched)",
                        None if mis is None else f"{100 * mis:+.1f} %", "", "3 %",
                        "holds" if mis is not None and abs(mis) <= 0.03 else "fails",
                        f"SA k_c tuned automatically to {t['SA']['gain']:.4g} (k_c -> mean "
                        f"{t['matched']}: {hs}); mismatch on all test runs", "§2.5.2"))
    # claims
    a, b = se["SA"]["t_s_mean"], se["MA"]["t_s_mean"]
    rows.append(Row("claim: at equal effort SA settles faster than MA", "holds",
                    None if a is None or b is None else f"{a:.3g} s vs {b:.3g} s",
                    verdict="holds" if a is not None and b is not None and a < b else "fails",
                    source="Fig. 2.7a"))
    a, b = ss["SA"]["E_s_mean"], ss["MA"]["E_s_mean"]
    rows.append(Row("claim: at equal settling SA needs less energy than MA", "holds",
                    None if a is None or b is None else f"{a:.3g} vs {b:.3g}",
                    verdict="holds" if a is not None and b is not None and a < b else "fails",
                    source="Fig. 2.7b"))
    tu, tg = se["MA"]["t_s_mean_uav"], se["MA"]["t_s_mean_ugv"]
    r = ratio(tg, tu)
    rows.append(Row("claim: in MA the UAVs settle ~10x faster than the UGVs",
                    "≈ 10", None if r is None else f"{r:.2g}x ({tu:.3g} s vs {tg:.3g} s)",
                    "", "≥ 5x", "holds" if r is not None and r >= 5 else "fails",
                    "mean settling of α restricted to G_A vs G_G edges; both sub-formation laws "
                    "use the same gain here; G_G = "
                    f"{results['config'].get('ugv_graph', 'complete')} (see the section text "
                    "for the topology study)", "Fig. 2.7a"))
    sq = tests.get("same_effort_squared")
    if sq is not None:  # supplementary: the quadratic effort E2_s = ∫‖δ‖² dt
        t = sq
        mis = t["mismatch"]
        rows.append(Row("same quadratic effort: matched E2_s mismatch SA vs MA", "0 (matched)",
                        None if mis is None else f"{100 * mis:+.1f} %", "", "3 %",
                        "holds" if mis is not None and abs(mis) <= 0.03 else "fails",
                        f"SA k_c tuned to {t['SA']['gain']:.4g}; E2_s grows linearly with "
                        "k_c, so this tuning is well-posed", "supplementary"))
        for q, thv, ours, note in (
                ("same quadratic effort: t_s(SA) / t_s(MA)", 22.1 / 32.6,
                 ratio(t["SA"]["t_s_mean"], t["MA"]["t_s_mean"]),
                 "thesis value from its same-effort row"),
                ("same settling: E2_s(SA) / E2_s(MA)", 829.0 / 1212.0,
                 ratio(ss["SA"].get("E2_s_mean"), ss["MA"].get("E2_s_mean")),
                 "thesis value from its E_s column")):
            ok = ours is not None and abs(ours - thv) <= 0.1
            rows.append(Row(q, round(thv, 3), None if ours is None else _fmt(ours), "",
                            "±0.1 absolute", "reproduced" if ok else "differs",
                            f"{note}; effort measured as E2_s = ∫_0^ts ‖δ‖² dt instead of the "
                            "printed ∫‖δ‖dt (see the section text)", "Table 2.1 (supplementary)"))
        a, b = t["SA"]["t_s_mean"], t["MA"]["t_s_mean"]
        rows.append(Row("claim (quadratic effort): at equal E2_s SA settles faster than MA",
                        "holds", None if a is None or b is None else f"{a:.3g} s vs {b:.3g} s",
                        verdict="holds" if a is not None and b is not None and a < b
                        else "fails", source="Fig. 2.7a (supplementary)"))
        a, b = ss["SA"].get("E2_s_mean"), ss["MA"].get("E2_s_mean")
        rows.append(Row("claim (quadratic effort): at equal settling SA needs less E2_s",
                        "holds", None if a is None or b is None else f"{a:.3g} vs {b:.3g}",
                        verdict="holds" if a is not None and b is not None and a < b
                        else "fails", source="Fig. 2.7b (supplementary)"))
    for test, t in (("same effort", se), ("same settling", ss)):
        for ctl in ("SA", "MA"):
            rows.append(Row(f"{test}: {ctl} unsettled runs", None,
                            f"{t[ctl]['unsettled']} / {results['runs']}", "", "", "info",
                            f"horizon {results['config']['horizon']} s", ""))
    figures = [out / f for f in results.get("figures", [])]
    text = ("SA (2.13) with weights 1/d (errata of (2.25)) vs the hierarchical MA baseline on a "
            "4-UGV / 3-UAV formation; bearings with exp-map noise σ = "
            f"{results['config']['sigma_deg']}°; α on the true bearings of G. "
            "E_s = ∫‖δ‖dt is almost independent of the gain for a gradient-like law (a gain "
            "re-times the same command path), so the same-effort match is reached only at "
            "gains where the sampled loop's noise and discretisation raise E_s (a smaller "
            "step makes E_s even flatter in k_c, so the 20 Hz loop is kept). "
            f"{_energy_note()} "
            f"UGV graph G_G: {results['config'].get('ugv_graph', 'complete')}. The thesis "
            "attributes the UAV/UGV gap of MA to the topology: G_A on three UAVs must be "
            "complete to be IBR, G_G need not be. With the complete G_G both sub-formations "
            "settle at similar speeds; with a minimal directed IBR G_G (ugv_graph = "
            "\"minimal\", a directed cycle plus the fewest edges IBR needs) the UGVs become "
            "several times slower, but in our 20-run study still short of ten times, and the "
            "longer MA paths then make the same-effort match unreachable with k_c <= k_c_max; "
            "sparser non-minimal graphs (ring + diagonal) trap many UGV runs. The ratio also "
            "depends on the unprinted size of the UAV triangle relative to the UGV square: the "
            "UGV laws are scale-free, but the scale PID (2.28) sets the UAV distances to ρ* "
            "times the UGV ones and the bearing rates scale like 1/d², so a smaller triangle "
            "makes the UAVs faster; we kept the sizes chosen before this study rather than "
            "picking the pair (graph, size) that gives 10x. Numbers in the docstring of "
            "hmas.scenarios.formation. Supplementary test: with the quadratic effort "
            "E2_s = ∫‖δ‖²dt (linear in the gain, as the printed energies behave) the "
            "same-effort tuning is well-posed; its rows are marked supplementary.")
    return Section("formation", "Heterogeneous formation control: SA vs MA (§2.5, Table 2.1)",
                   rows, figures, text,
                   {"runs": results["runs"], "seed": results["seed"]})


register(Experiment(
    name="formation",
    title="SA vs MA heterogeneous bearing formation control, Monte Carlo (§2.5)",
    run=run,
    report=report,
    defaults=DEFAULTS,
    quick=QUICK,
    chapter="2",
    check=check_config,
))
