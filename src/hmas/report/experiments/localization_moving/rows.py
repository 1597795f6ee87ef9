"""Comparison rows of ``localization_moving``: the thesis has no moving target, so every row is
``info`` or a claim decided by a paired test (declared from stored results only)."""

from __future__ import annotations

from pathlib import Path

from hmas.report.comparison import ClaimTest, Section, claim, info, not_run

__all__ = ["rows", "section"]

_SRC = "beyond §3.4 (static target assumed there)"


def rows(results: dict) -> list:
    """Every row of the stored ``results``."""
    if not results["cases"]:
        return [not_run("moving-target tracking", _SRC, "",
                        f"fewer than 2 runs succeeded: {results.get('errors')}")]
    out: list = []
    for k, c in enumerate(results["cases"]):
        name = f"{c['target_motion'].replace('_', ' ')}, " + \
            ("active sensing" if c["active_sensing"] else "follow only")
        lo, hi = c["nees_band"]
        out += [
            info(f"{name}: position RMSE after the burn-in", _SRC, "", c["rmse_m"], unit="m",
                 key=f"cases[{k}].rmse_m"),
            info(f"{name}: mean NEES (6 dof)", _SRC, "6 for a consistent filter",
                 c["nees_mean"], key=f"cases[{k}].nees_mean",
                 note=f"run-average at the end {c['nees_final_mean']:.3g}, "
                      f"{'inside' if c['nees_final_inside_band'] else 'outside'} the band "
                      f"[{lo:.3g}, {hi:.3g}]; inside at "
                      f"{100 * c['nees_fraction_of_times_inside_band']:.0f} % of the times"),
            info(f"{name}: track loss rate", _SRC, "", c["track_loss_rate"],
                 key=f"cases[{k}].track_loss_rate",
                 note=f"error above {results['config']['loss_threshold_m']} m after the "
                      "burn-in"),
        ]
    for motion, t in results["tests"].items():
        out.append(claim(f"{motion.replace('_', ' ')}: active sensing lowers the tracking "
                         "RMSE", _SRC, "the FIM kept well conditioned while following",
                         "per-run RMSE, active vs follow only", ClaimTest.from_dict(t),
                         key=f"tests.{motion}"))
    out.append(info("Monte Carlo wall time", "", "", results["wall_time_s"], unit="s",
                    note="machine dependent"))
    return out


def section(results: dict, out: Path) -> Section:
    """The report section, from ``results.json`` only (figures: the files of
    ``results["figures"]`` found in ``out``)."""
    figs = [out / f for f in results.get("figures", [])]  # a missing one is reported as missing
    cfg = results["config"]
    n = results["cases"][0]["runs"] if results["cases"] else 0
    return Section(
        "localization_moving", "Beyond Ch. 3: bearing-only tracking of a moving target",
        rows=rows(results), figures=figs,
        text=f"{n} paired runs, σ = {cfg['sigma_deg']}°, seekers start at S_a, EKF with a "
             "constant-velocity model; NEES band two-sided at "
             f"α = {results.get('alpha', 0.05):g} for the run average. The thesis' active "
             "sensing assumes a static target and gives no number here. See "
             "[localization_beyond](localization_beyond.md).",
        params={"runs": n, "duration_s": cfg["duration"]})
