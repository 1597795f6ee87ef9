"""Rows of ``formation_autonomous`` (the thesis has no numbers here): ``info`` rows of this
run and paired tests of the self-localized SA against the true-state SA of this project
(runs of one index share start and control-bearing noise), never counted against the thesis.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

from hmas.report import comparison as cmp
from hmas.report.comparison import Comparison, Section

__all__ = ["ALPHA", "rows", "scale_rows", "section"]

ALPHA = 0.05
"""Significance level of the paired tests."""

_SRC = "Conclusions (extension)"


def _col(metrics: list, key: str) -> np.ndarray:
    return np.array([np.nan if m is None or m.get(key) is None else m[key] for m in metrics],
                    dtype=float)


def _mean(v: np.ndarray) -> float | None:
    return float(np.nanmean(v)) if np.isfinite(v).any() else None


def rows(results: dict) -> list[Comparison]:
    """The rows, from stored results only."""
    out: list[Comparison] = []
    for sig, by_mode in results["metrics"].items():
        tru, est = by_mode["true"], by_mode["estimated"]
        for key, unit, what in (("t_s", "s", "settling time"), ("E_s", "", "effort ∫‖δ‖dt"),
                                ("alpha_end_deg", "deg", "final shape error α")):
            a, b = _col(est, key), _col(tru, key)
            out.append(cmp.info(f"σ = {sig}°: mean {what}, self-localized / true-state SA",
                                _SRC, None, f"{_mean(a)} / {_mean(b)}", unit=unit,
                                key=f"metrics.{sig}.{{estimated,true}}.{key}"))
        for key, what in (("t_s", "settling time"), ("E_s", "effort")):
            out.append(cmp.claim(
                f"σ = {sig}°: self-localized SA {what} greater than true-state SA", _SRC,
                "no thesis number (extension)", None,
                cmp.paired_test(_col(est, key), _col(tru, key), "greater", ALPHA,
                                labels=("estimated", "true")),
                counted=False, key=f"metrics.{sig}.{{estimated,true}}.{key}",
                note="paired by seed; unsettled runs dropped"))
        for mode, ms in (("self-localized", est), ("true-state", tru)):
            fail = int(np.sum(~np.isfinite(_col(ms, "t_s"))))
            out.append(cmp.info(f"σ = {sig}°: {mode} SA runs that did not settle", _SRC, None,
                                f"{fail} / {len(ms)}", note="unsettled within the horizon or "
                                "collided"))
        bd = by_mode.get("bearing_distance")
        if bd is not None:
            for key, unit, what in (("scale_error", "", "scale error median |d/d* - 1|"),
                                    ("t_s", "s", "settling time"), ("E_s", "", "effort")):
                out.append(cmp.info(
                    f"σ = {sig}°: mean {what}, bearing + distances / bearing-only SA", _SRC,
                    None, f"{_mean(_col(bd, key))} / {_mean(_col(tru, key))}", unit=unit,
                    key=f"metrics.{sig}.{{bearing_distance,true}}.{key}"))
            out.append(cmp.claim(
                f"σ = {sig}°: a few distances reduce the final scale error of SA", _SRC,
                "no thesis number (extension)", None,
                cmp.paired_test(_col(bd, "scale_error"), _col(tru, "scale_error"), "less",
                                ALPHA, labels=("bearing+distance", "bearing")),
                counted=False, key=f"metrics.{sig}.{{bearing_distance,true}}.scale_error",
                note="paired by seed, errors when the run stops (settled or horizon)"))
        err = _col(est, "loc_error_end")
        out.append(cmp.info(f"σ = {sig}°: largest localization error at the end (mean over "
                            "runs)", _SRC, None, _mean(err), unit="m"))
    out += scale_rows(results.get("scale_study") or {})
    return out


def scale_rows(study: dict) -> list[Comparison]:
    """Rows of the team-size study: bearing-only SA vs SA with a few distances."""
    out: list[Comparison] = []
    for n, by_mode in study.items():
        bo, bd = by_mode["true"], by_mode["bearing_distance"]
        key = f"scale_study.{n}.{{bearing_distance,true}}"
        for k, unit, what in (("scale_error", "", "scale error median |d/d* - 1|"),
                              ("t_s", "s", "settling time"), ("E_s", "", "effort ∫‖δ‖dt")):
            out.append(cmp.info(f"{n} agents: mean {what}, bearing + distances / bearing-only "
                                "SA", _SRC, None, f"{_mean(_col(bd, k))} / {_mean(_col(bo, k))}",
                                unit=unit, key=f"{key}.{k}"))
        out.append(cmp.claim(
            f"{n} agents: a few distances reduce the final scale error of SA", _SRC,
            "no thesis number (extension)", None,
            cmp.paired_test(_col(bd, "scale_error"), _col(bo, "scale_error"), "less", ALPHA,
                            labels=("bearing+distance", "bearing")),
            counted=False, key=f"{key}.scale_error",
            note="paired by seed, perturbed starts, errors when the run stops"))
        for k, what in (("t_s", "settling time"), ("E_s", "effort")):
            out.append(cmp.claim(
                f"{n} agents: SA with a few distances has a smaller {what} than bearing-only "
                "SA", _SRC, "no thesis number (extension)", None,
                cmp.paired_test(_col(bd, k), _col(bo, k), "less", ALPHA,
                                labels=("bearing+distance", "bearing")),
                counted=False, key=f"{key}.{k}", note="paired by seed; unsettled runs dropped"))
        for mode, ms in (("bearing + distances", bd), ("bearing-only", bo)):
            fail = int(np.sum(~np.isfinite(_col(ms, "t_s"))))
            out.append(cmp.info(f"{n} agents: {mode} SA runs that did not settle", _SRC, None,
                                f"{fail} / {len(ms)}"))
    return out


def section(results: dict, out: Path) -> Section:
    """The report section of ``formation_autonomous``, from ``results.json`` only."""
    cfg = results["config"]
    text = ("A fully autonomous bearing-based regulator: the SA law (2.13) of the §2.5 team "
            "with its distances from bearing-only network self-localization (distributed "
            f"bearing-Laplacian law, anchors {cfg['anchors']}, {cfg['iterations']} updates per "
            "control period, warm-started) instead of the true ones; compared with the "
            "true-state SA on paired runs. Second study: bearing-only SA vs the generalized "
            "gradient law with three distances on teams of "
            f"{' and '.join(str(n) for n in cfg.get('scale_teams', []))} agents from "
            "perturbed starts (scale fixed, settling time, effort). The thesis has no numbers "
            "for this extension.")
    return Section("formation_autonomous",
                   "Self-localized bearing formation control (extension of ch. 2)",
                   rows(results), [out / f for f in results.get("figures", [])], text,
                   {"runs": results["runs"], "seed": results["seed"]})
