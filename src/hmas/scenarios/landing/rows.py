"""The comparison rows of the ``landing`` experiment, declared from stored results only.

Every ``ours`` is read from ``results.json``; the only numbers typed here are the thesis's
(:data:`THESIS`, §5.4.4-5.4.5). Rows declare a tolerance with its reason or a test; the
verdict is decided by :func:`hmas.report.verdicts.evaluate`.

With ``repeats`` missions per kind (same kinds, seeds ``derive_seed(seed, i)``), numbers are
the mean over the repeats with its standard error, and the claims are tested over them
(binomial test for "lands", one-sample t-test for the bounds, paired Wilcoxon for the integral
action); with one mission per kind the claims are ``inconclusive``.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
from scipy import stats

from hmas.control.landing.supervisor import SupervisorConfig
from hmas.scenarios.comparison import (
    ClaimTest,
    Section,
    Tolerance,
    by_construction,
    claim,
    info,
    not_run,
    number,
    one_sample_test,
    paired_test,
    printed_step,
)
from hmas.scenarios.config import to_dict
from hmas.scenarios.landing.config import MISSIONS, LandingConfig

__all__ = ["THESIS", "report"]

# Published values of §5.4.4-5.4.5, as printed (text: the printed precision matters).
THESIS = {
    "t_track": "17.46",  # s, §5.4.4
    "t_landing": "44.19",  # s, §5.4.4
    "t_landed": "49.68",  # s, §5.4.4
    "t_tracked": "20",  # s, "approximately", §5.4.4
    "sim_xy_max": "0.4",  # m, §5.4.4
    "lab_xy_max": "0.15",  # m, §5.4.5
    "lab_touchdown": "0.05",  # m ("5 cm"), §5.4.5
    "lab_thrust": "1.10",  # -, §5.4.5 / Fig. 5.9a
    "lab_hover": "1.9",  # m, Fig. 5.8b
    "z_track": "2",  # m, §5.4.3
    "descent_s": "5",  # s, §5.4.3
}
ERRATA = "landing-mission-not-printed"
ALPHA = 0.05


def _th(key: str) -> float:
    return float(THESIS[key])


def _missions(results: dict, kind: str) -> list[dict]:
    """The stored missions of ``kind``: the first, then the repeats."""
    first = results.get(kind)
    out = [first] if first else []
    out += [m for m in (results.get("repeats") or {}).get(kind, []) if m]
    return out


def _values(ms: list[dict], key: str) -> np.ndarray:
    v = [m.get(key) for m in ms]
    return np.array([float(x) for x in v if x is not None and math.isfinite(float(x))])


def _mean_se(ms: list[dict], key: str) -> tuple[float | None, float | None]:
    v = _values(ms, key)
    if v.size == 0:
        return None, None
    se = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else None
    return float(v.mean()), se


def _printed(key: str, why: str) -> Tolerance:
    return Tolerance("printed", printed_step(THESIS[key]), why)


def _lands_test(ms: list[dict]) -> ClaimTest | None:
    if not ms:
        return None
    k = sum(bool(m.get("landed")) for m in ms)
    n = len(ms)
    return ClaimTest("binomial test, landing rate > 1/2", n, float(k),
                     float(stats.binomtest(k, n, 0.5, alternative="greater").pvalue),
                     float(stats.binomtest(k, n, 0.5, alternative="less").pvalue), ALPHA,
                     detail=f"{k} of {n} missions landed")


def _bound_test(ms: list[dict], key: str, bound: float) -> ClaimTest | None:
    v = _values(ms, key)
    if v.size == 0:
        return None
    t = one_sample_test(v, bound, claim="less", alpha=ALPHA, method="t")
    if v.size < 2:
        return ClaimTest(t.name, t.n, float(v[0]), None, None, ALPHA,
                         detail=f"one mission ({v[0]:.3g} vs {bound:g}): no test with N = 1; "
                                "set repeats >= 2")
    return t


def _label(m: dict, kind: str) -> str:
    if kind == "simulation" and m.get("plant") == "rotorpy":
        return (f"simulation [RotorPy {m.get('rotorpy_vehicle')}, drag "
                f"{'on' if m.get('aero') else 'off'}]")
    what = {"simulation": "simulation", "experiment": "experiment",
            "experiment_integral": "experiment + integral action"}[kind]
    return f"{what} [hmas plant, {m.get('vehicle', '?')}-like]"


def _timing_rows(ms: list[dict], S: str, cfg: LandingConfig) -> list:
    sup = SupervisorConfig()
    unprinted = (f"the thesis does not print the start point, the take-off and approach speeds "
                 f"(ours: start {tuple(cfg.sim_start)} m, {sup.takeoff_speed} m/s, "
                 f"{sup.approach_speed} m/s)")
    td = cfg.tracking_duration
    th_gap = _th("t_landing") - _th("t_track")
    rows = []
    for key, tkey, q, reason in (
            ("t_track", "t_track", "tracking start t_track", unprinted),
            ("t_land_cmd", "t_landing", "landing command t_landing",
             f"= t_track + tracking_duration ({td:g} s, a round setting of ours; later if not "
             f"yet converged): the thesis's end-of-tracking criterion is not printed; and "
             f"{unprinted}"),
            ("t_landed", "t_landed", "landed t_landed",
             "t_landing + the descent; inherits t_landing's reason")):
        ours, se = _mean_se(ms, key)
        if ours is None:
            rows.append(not_run(f"{S}: {q}", "§5.4.4", _th(tkey), "not reached in this run",
                                unit="s", errata=ERRATA))
        elif key != "t_track" and abs(td - th_gap) < 0.01:
            rows.append(by_construction(
                f"{S}: {q}", "§5.4.4", _th(tkey), round(ours, 2),
                f"tracking_duration = {td:g} s was set to the thesis's 44.19 - 17.46",
                unit="s", errata=ERRATA, key=f"simulation.{key}"))
        else:
            rows.append(number(f"{S}: {q}", "§5.4.4", _th(tkey), ours,
                               _printed(tkey, "printed to 0.01 s"), unit="s", se=se,
                               reason=reason, errata=ERRATA, precision=2,
                               key=f"simulation.{key}"))
    dur = _mean_se(ms, "landing_duration_s")[0]
    if dur is not None:
        rows.append(by_construction(
            f"{S}: landing duration t_landed - t_landing", "§5.4.3-5.4.4",
            round(_th("t_landed") - _th("t_landing"), 2), round(dur, 2),
            f"the descent is the configured {THESIS['descent_s']} s trapezoidal profile (the "
            f"thesis's); the rest is touchdown detection (relative altitude < "
            f"{sup.touchdown_alt * 100:g} cm, ours)", unit="s",
            key="simulation.landing_duration_s"))
    gap = _mean_se([{"g": _diff(m, "t_land_cmd", "t_track")} for m in ms], "g")[0]
    if gap is not None:
        rows.append(info(f"{S}: time in tracking t_landing - t_track", "§5.4.4",
                         round(th_gap, 2), round(gap, 2), unit="s",
                         note=f"ours: tracking_duration = {td:g} s, or longer until converged"))
    conv = _mean_se([{"g": _diff(m, "t_converged", "t_track")} for m in ms], "g")[0]
    if conv is not None:
        rows.append(info(f"{S}: tracking start to 'tracked'", "§5.4.4",
                         f"≈ {float(THESIS['t_tracked']) - _th('t_track'):.1f}", round(conv, 2),
                         unit="s",
                         note=f"thesis: tracked 'approximately at 20 s'; ours: xy < "
                              f"{sup.converge_xy} m and z within {sup.converge_z} m held "
                              f"{sup.converge_dwell:g} s"))
    return rows


def _diff(m: dict, a: str, b: str) -> float | None:
    return None if m.get(a) is None or m.get(b) is None else float(m[a]) - float(m[b])


def _sim_rows(ms: list[dict], S: str, cfg: LandingConfig) -> list:
    rows = _timing_rows(ms, S, cfg)
    path = (f"rounded rectangle {cfg.sim_rect_x:g} x {cfg.sim_rect_y:g} m, corner radius "
            f"{cfg.sim_corner_radius:g} m, {cfg.sim_speed:g} m/s (not printed, ours)")
    rows.append(claim(f"{S}: max xy error once tracked < {THESIS['sim_xy_max']} m", "§5.4.4",
                      f"< {THESIS['sim_xy_max']}",
                      _fmt(_mean_se(ms, "max_xy_error_tracking_m")[0]),
                      _bound_test(ms, "max_xy_error_tracking_m", _th("sim_xy_max")), unit="m",
                      note="true horizontal error from our 'tracked' time to touchdown; " + path,
                      key="simulation.max_xy_error_tracking_m"))
    h, se = _mean_se(ms, "hover_altitude_m")
    rows.append(number(f"{S}: hover altitude", "§5.4.4, Fig. 5.6a", _th("z_track"), h,
                       Tolerance("absolute", 0.03, "3 x the altitude-sensor σ "
                                 f"({cfg.sim_altitude_sigma * 100:g} cm): 'almost zero error'"),
                       unit="m", se=se, precision=3, key="simulation.hover_altitude_m",
                       note="median true relative altitude once tracked"))
    rows.append(claim(f"{S}: lands on the moving target", "§5.4.4", "yes",
                      _landed_text(ms), _lands_test(ms), note="touchdown during the landing "
                      "phase", key="simulation.landed"))
    for key, q, note in (
            ("max_xy_error_tracking_after_start_m", "max xy error from tracking start",
             "includes the convergence transient, which the thesis's bound excludes"),
            ("thrust_over_nominal", "thrust over nominal once tracked",
             "median commanded f_z / (m g); thesis ≈ 1 (Fig. 5.6a)"),
            ("descent_vz_at_cut_mps", "vertical speed at touchdown detection",
             f"then the motors are cut at {SupervisorConfig().touchdown_alt * 100:g} cm"),
            ("touchdown_error_m", "touchdown error",
             "horizontal UAV-platform distance at contact (not printed for the simulation)")):
        v = _mean_se(ms, key)[0]
        if v is not None:
            rows.append(info(f"{S}: {q}", "§5.4.4", "–", round(v, 3), note=note,
                             key=f"simulation.{key}"))
    return rows


def _fmt(v: float | None) -> str | None:
    return None if v is None else f"{v:.3g}"


def _landed_text(ms: list[dict]) -> str | None:
    return None if not ms else f"{sum(bool(m.get('landed')) for m in ms)} of {len(ms)} landed"


def _lab_rows(ms: list[dict], mi: list[dict], E: str, EI: str, cfg: LandingConfig) -> list:
    lab = (f"lab path and speed not printed (ours: {cfg.exp_speed:g} m/s, {cfg.exp_rect_x:g} x "
           f"{cfg.exp_rect_y:g} m rounded rectangle, turtlebot-like)")
    rows = [claim(f"{E}: max xy error once tracked < {THESIS['lab_xy_max']} m",
                  "§5.4.5, Fig. 5.8", f"< {THESIS['lab_xy_max']}",
                  _fmt(_mean_se(ms, "max_xy_error_tracking_m")[0]),
                  _bound_test(ms, "max_xy_error_tracking_m", _th("lab_xy_max")), unit="m",
                  note=lab, key="experiment.max_xy_error_tracking_m")]
    v, se = _mean_se(ms, "touchdown_error_m")
    rows.append(number(f"{E}: touchdown misalignment", "§5.4.5", _th("lab_touchdown"), v,
                       _printed("lab_touchdown", "printed as 5 cm (one landing in the "
                                "thesis, its spread unknown)"), unit="m", se=se, precision=3,
                       reason="depends on the lab path, speed and sensors, none printed; "
                              + lab, key="experiment.touchdown_error_m"))
    v = _mean_se(ms, "thrust_over_nominal")[0]
    if v is not None:
        rows.append(by_construction(
            f"{E}: thrust over nominal (k mismatch)", "§5.4.5, Fig. 5.9a", _th("lab_thrust"),
            round(v, 3), f"the mismatch is an input (thrust_mismatch = "
            f"{cfg.thrust_mismatch:g}): this checks the loop settles at the thrust it needs",
            key="experiment.thrust_over_nominal"))
    v, se = _mean_se(ms, "hover_altitude_m")
    rows.append(number(f"{E}: hover altitude without integral action", "§5.4.5, Fig. 5.8b",
                       _th("lab_hover"), v, _printed("lab_hover", "read off Fig. 5.8b to one "
                                                     "decimal"), unit="m", se=se, precision=3,
                       note="a consequence of the mismatch and of the e_fz vs p_z weights of "
                            "Table 5.2", key="experiment.hover_altitude_m"))
    rows.append(claim(f"{E}: lands", "§5.4.5", "yes", _landed_text(ms), _lands_test(ms),
                      key="experiment.landed"))
    rows.append(_integral_row(ms, mi, EI))
    return rows


def _integral_row(ms: list[dict], mi: list[dict], EI: str):
    z = _th("z_track")
    pairs = [(m.get("hover_altitude_m"), n.get("hover_altitude_m")) for m, n in zip(ms, mi)]
    pairs = [(a, b) for a, b in pairs if a is not None and b is not None]
    q = f"{EI}: integral action reduces the hover offset |z - {THESIS['z_track']} m|"
    if not pairs:
        return not_run(q, "§5.4.5", "proposed (future work)", "the hover altitudes were not "
                       "reached in this run")
    off_i = [abs(b - z) for _, b in pairs]
    off_n = [abs(a - z) for a, _ in pairs]
    test = paired_test(off_i, off_n, claim="less", alpha=ALPHA) if len(pairs) > 1 else \
        ClaimTest("paired Wilcoxon signed-rank", 1, off_i[0] - off_n[0], None, None, ALPHA,
                  detail="one pair of missions: no test with N = 1; set repeats >= 2")
    return claim(q, "§5.4.5", "proposed (future work)",
                 f"offset {np.mean(off_i):.3f} m with, {np.mean(off_n):.3f} m without", test,
                 unit="m", note="paired by repeat index (each mission has its own seed); "
                                "the integral action is ours",
                 key="experiment_integral.hover_altitude_m")


def _decoder_rows(ds: list[dict]) -> list:
    if len(ds) < 3:
        return [not_run("decoder (Fig. 5.3)", "Fig. 5.3", "spread grows, loses Gaussian shape",
                        "fewer than 3 decoder cases in this run")]
    px = [c["p_x"] for c in ds]
    spreads = [c["spread_m"] for c in ds]
    kt = stats.kendalltau(px, spreads, alternative="greater")
    kt_opp = stats.kendalltau(px, spreads, alternative="less")
    grows = ClaimTest("Kendall rank correlation of the spread with p_x (exact)", len(ds),
                      float(kt.statistic), float(kt.pvalue), float(kt_opp.pvalue), ALPHA)
    far, near = ds[-1], ds[0]
    gauss = ClaimTest("D'Agostino-Pearson K² (x component) at the farthest case", far["n"],
                      far["normality_k2"], far["normality_p"], 1.0, ALPHA,
                      detail=f"Gaussian is the null hypothesis, so the opposite is not "
                             f"tested (p_opposite 1); vertical case: K² = "
                             f"{near['normality_k2']:.3g}, p = {near['normality_p']:.2g}")
    rows = [claim("decoder: spread grows with distance", "Fig. 5.3", "yes",
                  ", ".join(f"{s:.2f}" for s in spreads) + " m", grows,
                  note="sqrt(trace cov) of p'_t at p_x = " + ", ".join(f"{v:g}" for v in px)
                       + f" m ({near['n']} samples each)", key="decoder_study.spread_m"),
            claim("decoder: not Gaussian away from the vertical", "Fig. 5.3", "yes",
                  ", ".join(f"{c['normality_k2']:.0f}" for c in ds), gauss,
                  note="K² per case (≈ 2 for a Gaussian)", key="decoder_study.normality_k2")]
    inv = [c["n_invalid"] for c in ds]
    if any(inv):
        rows.append(info("decoder: samples flagged invalid (near/above horizon)", "Fig. 5.3",
                         "–", ", ".join(map(str, inv))))
    return rows


def report(results: dict, out: Path) -> Section:
    """Thesis (§5.4.4-5.4.5, Fig. 5.3) vs. this run, from ``results.json`` only."""
    from hmas.scenarios.landing.run import config_of

    stored = results.get("config") or {}
    cfg = config_of({k: v for k, v in stored.items() if k in to_dict(LandingConfig())})
    ms = {k: _missions(results, k) for k in MISSIONS}
    label = {k: _label(ms[k][0] if ms[k] else {}, k) for k in MISSIONS}
    rows: list = []
    if ms["simulation"]:
        rows += _sim_rows(ms["simulation"], label["simulation"], cfg)
    else:
        rows.append(not_run(f"{label['simulation']}", "§5.4.4", "mission", "the run failed"))
    if ms["experiment"]:
        rows += _lab_rows(ms["experiment"], ms["experiment_integral"], label["experiment"],
                          label["experiment_integral"], cfg)
    for k in MISSIONS:
        for m in ms[k][:1]:
            for key, unit in (("solve_ms_median", "ms"), ("solve_ms_p99", "ms"),
                              ("fallbacks", ""), ("hover_safe_steps", "")):
                if m.get(key) is not None:
                    rows.append(info(f"{label[k]}: {key}", "", "–", _fmt(float(m[key])),
                                     unit=unit, note=f"backend {m.get('backend')}"))
    rows += _decoder_rows(results.get("decoder_study") or [])
    rotorpy = (ms["simulation"] or [{}])[0].get("plant") == "rotorpy"
    text = ("Closed loop (hmas.sim.systems.landing.LandingMission on the engine): plant "
            "(5.3)+(5.4) RK4, PX4-like rate PID, sensors at 1/Ts, KF (5.9), NMPC (5.10)-(5.12) "
            "RTI, supervisor. The thesis used Gazebo/PX4 and a lab vehicle; the mission "
            "settings that set the phase times (start point, take-off and approach speeds, "
            "end of tracking) are not printed, so those rows differ for a stated reason. "
            + ("The simulation mission flew on RotorPy (its vehicle, drag and rate loop). "
               if rotorpy else "") + "The experiment missions always use this library's plant.")
    return Section("landing", "Landing on a moving platform (ch. 5)", rows,
                   [out / f for f in results.get("figures", [])], text=text)
