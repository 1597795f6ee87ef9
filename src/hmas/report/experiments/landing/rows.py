"""The comparison rows of the ``landing`` experiment, declared from ``results.json`` only.

The only numbers typed here are the thesis's (:data:`THESIS`, as printed: the printed
precision sets the tolerance). Numbers are the mean over the missions of a kind (the first one
and its ``repeats``) with their standard error; claims are tested over them at
:data:`ALPHA` (binomial test for "lands", one-sample t-test for the bounds, paired Wilcoxon
for the integral action), so with one mission per kind they are ``inconclusive``. Verdicts come
from :func:`hmas.report.verdicts.evaluate`.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from hmas.control.landing.supervisor import SupervisorConfig, touchdown_rule
from hmas.report import comparison as cmp
from hmas.report.comparison import ClaimTest, Section, Tolerance, by_construction, claim, info
from hmas.scenarios.config import to_dict
from hmas.scenarios.landing.config import MISSIONS, LandingConfig
from hmas.scenarios.reference import thesis_values

__all__ = ["THESIS", "ALPHA", "section"]

THESIS = thesis_values("landing")
"""§5.4.3-5.4.5 and Figs. 5.8-5.9 as printed (text keeps the printed digits) [s, m, -]."""
ALPHA = 0.05
"""Significance level of every claim."""
ERRATA = "landing-mission-not-printed"


def _th(key: str) -> float:
    return float(THESIS[key])


def _vals(ms: list[dict], key: str) -> np.ndarray:
    return np.array([float(m[key]) for m in ms if m.get(key) is not None])


def _mean_se(ms: list[dict], key: str) -> tuple[float | None, float | None]:
    v = _vals(ms, key)
    se = float(v.std(ddof=1) / math.sqrt(v.size)) if v.size > 1 else None
    return (float(v.mean()) if v.size else None), se


def _few(name: str, stat: float, what: str) -> ClaimTest:
    return ClaimTest(name, 1, stat, None, None, ALPHA,
                     detail=f"{what}: no test with N = 1; set repeats >= 2")


def _lands(ms: list[dict], q: str, source: str):
    from scipy import stats  # lazily: importing scipy.stats costs every process ~0.6 s

    k, n = sum(bool(m.get("landed")) for m in ms), len(ms)
    p = [float(stats.binomtest(k, n, 0.5, alternative=a).pvalue) for a in ("greater", "less")]
    return claim(q, source, "yes", f"{k} of {n} landed",
                 ClaimTest("binomial test, landing rate > 1/2", n, float(k), *p, ALPHA))


def _bound(ms: list[dict], q: str, source: str, key: str, bound: str, note: str):
    v = _vals(ms, "max_xy_error_tracking_m")
    if v.size == 0:
        return cmp.not_run(f"{q}: max xy error once tracked", source, f"< {bound}", "not reached")
    test = cmp.one_sample_test(v, float(bound), claim="less", alpha=ALPHA) if v.size > 1 else \
        _few("one-sample t-test", float(v[0]), f"one mission ({v[0]:.3g} vs {bound})")
    return claim(f"{q}: max xy error once tracked < {bound} m", source, f"< {bound}",
                 f"{v.mean():.3g}", test, unit="m", note=note, key=key)


def _label(ms: list[dict], kind: str) -> str:
    m = ms[0] if ms else {}
    if m.get("plant") == "rotorpy":
        return (f"simulation [RotorPy {m.get('rotorpy_vehicle')}, drag "
                f"{'on' if m.get('aero') else 'off'}]")
    what = kind.replace("_integral", " + integral action")
    return f"{what} [hmas plant, {m.get('vehicle', '?')}-like]"


def _sim_rows(ms: list[dict], S: str, cfg: dict) -> list:
    sup, td = SupervisorConfig(), cfg.get("tracking_duration")
    unprinted = (f"the thesis does not print the start point, the take-off and approach speeds "
                 f"(ours: start {tuple(cfg.get('sim_start', ()))} m, {sup.takeoff_speed} m/s, "
                 f"{sup.approach_speed} m/s)")
    reasons = {"t_track": unprinted, "t_landed": "t_landing + the descent; as t_landing",
               "t_land_cmd": f"= t_track + tracking_duration ({td:g} s, a round setting of "
                             "ours; later if not yet converged): the thesis's end-of-tracking "
                             f"criterion is not printed; and {unprinted}"}
    gap = _th("t_landing") - _th("t_track")
    rows = []
    for key, tk, q in (("t_track", "t_track", "tracking start t_track"),
                       ("t_land_cmd", "t_landing", "landing command t_landing"),
                       ("t_landed", "t_landed", "landed t_landed")):
        ours, se = _mean_se(ms, key)
        if key != "t_track" and abs(td - gap) < 0.01:
            rows.append(by_construction(f"{S}: {q}", "§5.4.4", _th(tk), ours, f"tracking_"
                                        f"duration = {td:g} s is the thesis's "
                                        f"{THESIS['t_landing']} - {THESIS['t_track']}",
                                        unit="s", errata=ERRATA))
        else:
            rows.append(cmp.printed(f"{S}: {q}", "§5.4.4", THESIS[tk], ours, "printed to 0.01 s",
                                    unit="s", se=se, reason=reasons[key], errata=ERRATA,
                                    precision=2, key=f"simulation.{key}"))
    rows.append(by_construction(
        f"{S}: landing duration t_landed - t_landing", "§5.4.3-5.4.4",
        round(_th("t_landed") - _th("t_landing"), 2), _mean_se(ms, "landing_duration_s")[0],
        f"the descent is the configured {THESIS['descent_s']} s profile (the thesis's) plus "
        f"{_touchdown_text(cfg, sup)}", unit="s", precision=2))
    for q, a, b, th, note in (
            ("time in tracking t_landing - t_track", "t_land_cmd", "t_track", round(gap, 2),
             f"ours: tracking_duration = {td:g} s, or longer until converged"),
            ("tracking start to 'tracked'", "t_converged", "t_track",
             round(_th("t_tracked") - _th("t_track"), 2),
             f"thesis 'approximately at {THESIS['t_tracked']} s'; ours: xy < "
             f"{sup.converge_xy} m, z within {sup.converge_z} m, held {sup.converge_dwell:g} s")):
        d = [m[a] - m[b] for m in ms if m.get(a) is not None and m.get(b) is not None]
        if d:
            rows.append(info(f"{S}: {q}", "§5.4.4", th, round(float(np.mean(d)), 2), unit="s",
                             note=note))
    rows.append(_bound(ms, S, "§5.4.4", "simulation.max_xy_error_tracking_m",
                       THESIS["sim_xy_max"], f"from our 'tracked' time to touchdown; rounded "
                       f"rectangle {cfg.get('sim_rect_x')} x {cfg.get('sim_rect_y')} m at "
                       f"{cfg.get('sim_speed')} m/s (not printed, ours)"))
    h, se = _mean_se(ms, "hover_altitude_m")
    sz = float(cfg.get("sim_altitude_sigma") or 0.0)
    tol = Tolerance("absolute", 3 * sz, f"3 x the altitude-sensor σ ({sz * 100:g} cm): "
                    "'almost zero error'") if sz > 0 else \
        Tolerance("printed", cmp.printed_step(THESIS["z_track"]), "noise-free altitude: as "
                  "printed")
    rows.append(cmp.number(f"{S}: hover altitude", "§5.4.4, Fig. 5.6a", _th("z_track"), h, tol,
                           unit="m", se=se, precision=3,
                           note="median true relative altitude once tracked"))
    rows.append(_lands(ms, f"{S}: lands on the moving target", "§5.4.4"))
    for key, q in (("max_xy_error_tracking_after_start_m", "max xy error from tracking start"),
                   ("thrust_over_nominal", "thrust over nominal once tracked (thesis ≈ 1)"),
                   ("descent_vz_at_cut_mps", "vertical speed when the motors are cut"),
                   ("touchdown_error_m", "touchdown error")):
        v = _mean_se(ms, key)[0]
        if v is not None:
            rows.append(info(f"{S}: {q}", "§5.4.4", "–", round(v, 3)))
    vz = np.abs(_vals(ms, "contact_vz_mps"))
    if vz.size:
        rows.append(info(f"{S}: |v_z| at the first ground contact", "§5.4.4", "almost zero",
                         round(float(vz.mean()), 3), unit="m/s", key="simulation.contact_vz_mps",
                         note=f"mean over {vz.size} mission(s); the thesis prints no number: "
                              "shown, not compared"))
    return rows


def _touchdown_text(cfg: dict, sup: SupervisorConfig) -> str:
    """How the run detects touchdown, from its ``touchdown_rule``."""
    if cfg.get("touchdown_rule") != "thrust":
        return f"touchdown detection (relative altitude < {sup.touchdown_alt * 100:g} cm, ours)"
    rule = touchdown_rule(float(cfg.get("sim_altitude_sigma") or 0.0))
    return (f"touchdown under thrust (descent to {-rule['z_land_end'] * 100:g} cm below the "
            f"deck, cut after {rule['touchdown_dwell']:g} s below "
            f"{rule['touchdown_alt'] * 100:g} cm, ours)")


def _lab_rows(ms: list[dict], mi: list[dict], E: str, EI: str, cfg: dict) -> list:
    lab = (f"lab path and speed not printed (ours: {cfg.get('exp_speed')} m/s, "
           f"{cfg.get('exp_rect_x')} x {cfg.get('exp_rect_y')} m rounded rectangle)")
    rows = [_bound(ms, E, "§5.4.5, Fig. 5.8", "experiment.max_xy_error_tracking_m",
                   THESIS["lab_xy_max"], lab)]
    v, se = _mean_se(ms, "touchdown_error_m")
    rows.append(cmp.printed(f"{E}: touchdown misalignment", "§5.4.5", THESIS["lab_touchdown"],
                            v, "printed as 5 cm (one landing in the thesis)", unit="m", se=se,
                            precision=3, reason="depends on the lab path, speed and sensors; "
                            + lab))
    rows.append(by_construction(
        f"{E}: thrust over nominal (k mismatch)", "§5.4.5, Fig. 5.9a", _th("lab_thrust"),
        _mean_se(ms, "thrust_over_nominal")[0], f"the mismatch is an input (thrust_mismatch = "
        f"{cfg.get('thrust_mismatch')}): the loop settles at the thrust it needs", precision=3))
    v, se = _mean_se(ms, "hover_altitude_m")
    rows.append(cmp.printed(f"{E}: hover altitude without integral action", "§5.4.5, Fig. 5.8b",
                            THESIS["lab_hover"], v, "read off Fig. 5.8b to one decimal",
                            unit="m", se=se, precision=3, note="a consequence of the mismatch "
                            "and of the e_fz vs p_z weights of Table 5.2"))
    rows.append(_lands(ms, f"{E}: lands", "§5.4.5"))
    q = f"{EI}: integral action reduces the hover offset |z - {THESIS['z_track']} m|"
    z = _th("z_track")
    pairs = [(abs(b["hover_altitude_m"] - z), abs(a["hover_altitude_m"] - z))
             for a, b in zip(ms, mi) if a.get("hover_altitude_m") is not None
             and b.get("hover_altitude_m") is not None]
    if not pairs:
        rows.append(cmp.not_run(q, "§5.4.5", "proposed (future work)", "no hover altitudes"))
        return rows
    on, off = np.array(pairs).T
    test = cmp.paired_test(on, off, claim="less", alpha=ALPHA) if len(pairs) > 1 else \
        _few("paired Wilcoxon signed-rank", float(on[0] - off[0]), "one pair of missions")
    rows.append(claim(q, "§5.4.5", "proposed (future work)",
                      f"{on.mean():.3f} m with, {off.mean():.3f} m without", test, unit="m",
                      note="paired by repeat index (own seeds); the integral action is ours"))
    return rows


def _decoder_rows(ds: list[dict]) -> list:
    if len(ds) < 3:
        return [cmp.not_run("decoder (Fig. 5.3)", "Fig. 5.3", "spread grows, not Gaussian",
                        "fewer than 3 decoder cases")]
    from scipy import stats

    px, spread = [c["p_x"] for c in ds], [c["spread_m"] for c in ds]
    kt = [stats.kendalltau(px, spread, alternative=a) for a in ("greater", "less")]
    far, near = ds[-1], ds[0]
    rows = [claim("decoder: spread grows with distance", "Fig. 5.3", "yes",
                  ", ".join(f"{s:.2f}" for s in spread) + " m",
                  ClaimTest("Kendall rank correlation with p_x (exact)", len(ds),
                            float(kt[0].statistic), float(kt[0].pvalue), float(kt[1].pvalue),
                            ALPHA), note=f"sqrt(trace cov) of p'_t, {near['n']} samples each"),
            claim("decoder: not Gaussian away from the vertical", "Fig. 5.3", "yes",
                  ", ".join(f"{c['normality_k2']:.0f}" for c in ds),
                  ClaimTest("D'Agostino-Pearson K² at the farthest case", far["n"],
                            far["normality_k2"], far["normality_p"], 1.0, ALPHA,
                            detail="Gaussian is the null, the opposite is not tested; "
                                   f"vertical case p = {near['normality_p']:.2g}"),
                  note="K² of the x component per case (≈ 2 for a Gaussian)")]
    if any(c["n_invalid"] for c in ds):
        rows.append(info("decoder: samples flagged invalid (near the horizon)", "Fig. 5.3", "–",
                         ", ".join(str(c["n_invalid"]) for c in ds)))
    return rows


def section(results: dict, out: Path) -> Section:
    """Thesis (§5.4.4-5.4.5, Fig. 5.3) vs. this run, from stored results only."""
    stored = results.get("config") or {}
    # results stored before the touchdown_rule setting existed were landed with the cut
    cfg = {**to_dict(LandingConfig()), **stored,
           "touchdown_rule": stored.get("touchdown_rule", "cut")}
    ms = {k: [m for m in [results.get(k), *(results.get("repeats") or {}).get(k, [])] if m]
          for k in MISSIONS}
    lab = {k: _label(ms[k], k) for k in MISSIONS}
    rows: list = []
    if ms["simulation"]:
        rows += _sim_rows(ms["simulation"], lab["simulation"], cfg)
    if ms["experiment"]:
        rows += _lab_rows(ms["experiment"], ms["experiment_integral"], lab["experiment"],
                          lab["experiment_integral"], cfg)
    for k in MISSIONS:
        for m in ms[k][:1]:
            rows.append(info(f"{lab[k]}: NMPC solve median / p99", "", "–",
                             f"{m.get('solve_ms_median', 0):.3g} / "
                             f"{m.get('solve_ms_p99', 0):.3g}", unit="ms",
                             note=f"backend {m.get('backend')}, fallbacks {m.get('fallbacks')}, "
                                  f"safe-hover steps {m.get('hover_safe_steps')}"))
    rows += _decoder_rows(results.get("decoder_study") or [])
    rotorpy = (ms["simulation"] or [{}])[0].get("plant") == "rotorpy"
    return Section("landing", "Landing on a moving platform (ch. 5)", rows,
                   [out / f for f in results.get("figures", [])], text=(
                       "Each mission is hmas.sim.systems.landing.LandingMission on the engine: "
                       "plant (5.3)+(5.4), PX4-like rate PID, sensors at 1/Ts, KF (5.9), NMPC "
                       "(5.10)-(5.12), supervisor. The settings that set the phase times (start "
                       "point, take-off and approach speeds, end of tracking) are not printed, "
                       "so those rows differ for a stated reason. "
                       + ("The simulation mission flew on RotorPy. " if rotorpy else "")
                       + "The experiment missions always use this library's plant."))
