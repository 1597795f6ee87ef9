"""Experiment "tilting": thesis §4.4, Tables 4.4-4.5 and Figs. 4.3-4.6 (chapter 4).

Every cell of Tables 4.4-4.5 is one closed-loop run (one campaign run, so cells use the
process pool): trajectory (4.34)-(4.35), plant = accurate multibody model (RK4, 1 ms) with the
low-level PIDs (4.33), NMPC at 10 ms (RTI, N = 30, or the extended N = 50 / 60 on id 6), FL
at ``fl_period_s``. The simulated duration and the error window are configuration values
(``duration_s``, ``t_start_s``) recorded in ``results.json``. A run is "not tracked" ('-')
when it diverges (position error > 2 m or attitude error > 1 rad; see
:mod:`hmas.control.tilting.sim`). Table 4.5: trajectory 2 with the *plant's* mass or drag
coefficient ``k_m`` raised by +5..+20 % (the controllers keep the nominal values).

NMPC weights: Table 4.3 (``nmpc_weights = "table_4_3"``, position weight 5) by default; the
authors' public repository uses a position weight of 50 (``"authors_repo"``), which gives
position errors about 5x smaller than Table 4.4, so the printed value is the default.

Accurate-model variants (REFERENCE, erratum of (4.13)-(4.16)): the library default is
``"physical"`` (corrected rotor terms: a torque-free vehicle conserves energy and angular
momentum); ``"thesis"`` uses the rotor terms as printed, with which the published Tables
4.4-4.5 were computed. The experiment runs the tables with ``variant`` (the *primary* variant,
``"physical"`` by default; its cells are ``results["table_4_4"]`` / ``["table_4_5"]``) and with
every other name in ``variants`` (default ``["physical", "thesis"]``, ``--quick``:
``["physical"]``), whose cells go to ``results["variants"][name]["table_4_4" | "table_4_5"]``.
All cells of all variants are runs of one campaign (process pool, resumable store). The report
puts each variant's number beside the thesis number, one row per variant, labelled
``[physical]`` / ``[thesis]``, each with its own verdict.

Measured on this 2-core machine (acados backend, 2 workers, shared with other jobs): a full
run (60 cells, both variants) took 3 min 54 s; ``--quick`` (one variant, 10 cells, 8 s runs)
45 s.

The allocation comparison of §4.2.1 (tilting quadrotor vs fixed-tilt hexarotors) is computed
in the driver process.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np

from hmas.campaign import run_campaign
from hmas.report import Row, Section
from hmas.scenarios.registry import Experiment, register

__all__ = ["DEFAULTS", "QUICK", "VARIANT_NAMES", "cells", "variant_order", "check_config",
           "run_cell", "run", "report", "THESIS_4_4", "THESIS_4_5"]

DEFAULTS = {
    "params": "authors_code",
    "variant": "physical",
    "variants": ["physical", "thesis"],
    "backend": "auto",
    "duration_s": 20.0,
    "t_start_s": 5.0,
    "trajectories": [1, 2, 3, 4, 5, 6],
    "controllers": ["NMPC", "FL"],
    "extended_N": [50, 60],
    "extended_ids": [6],
    "mismatch_traj": 2,
    "mismatch_pct": [5, 10, 15, 20],
    "mismatch_params": ["m_b", "k_m"],
    "N": 30,
    "fl_period_s": 0.001,
    "rotor_feedback": "command",
    "nmpc_weights": "table_4_3",
    "trace_period_s": 0.02,
    "allocation": True,
}

QUICK = {
    "duration_s": 8.0,
    "t_start_s": 4.0,
    "trajectories": [1, 2, 3],
    "extended_N": [],
    "mismatch_pct": [20],
    "mismatch_params": ["m_b", "k_m"],
    "variants": ["physical"],
}

VARIANT_NAMES = ("physical", "thesis")
"""Accurate-model variants (mirrors :data:`hmas.models.tilting.accurate.VARIANTS`)."""
_CONTROLLERS = ("NMPC", "FL")
_MISMATCH_PARAMS = ("m_b", "k_m")

# Table 4.4 (ê_p [cm], ê_θ [mrad]); None = '-' (not tracked). NMPCe: 10 / 216 on id 6.
THESIS_4_4 = {
    "NMPC": {1: (1.5, 7.9), 2: (3.0, 11.4), 3: (7.9, 25.5), 4: (17.0, 42.5), 5: (58.0, 33.7),
             6: None},
    "FL": {1: (0.9, 7.0), 2: (2.5, 90.0), 3: None, 4: None, 5: None, 6: None},
    "NMPCe": {6: (10.0, 216.0)},
}
# Table 4.5, trajectory 2: (ê_p [cm], ê_θ [mrad]) per mismatch; None = '-'.
THESIS_4_5 = {
    "NMPC": {"m_b+5": (9.7, 12), "m_b+10": (18, 11), "m_b+15": (26, 11), "m_b+20": (33, 10),
             "k_m+5": (3.4, 17.4), "k_m+10": (3.7, 29.2), "k_m+15": (4.2, 42),
             "k_m+20": (8.9, 59)},
    "FL": {"m_b+5": (2.9, 81), "m_b+10": (4.0, 71), "m_b+15": (5.5, 63), "m_b+20": (7.2, 56),
           "k_m+5": (2.7, 104), "k_m+10": None, "k_m+15": None, "k_m+20": None},
}


def variant_order(config: dict) -> list[str]:
    """Variants run by ``config``: the primary ``variant`` first, then the other names of
    ``variants`` in their order (duplicates dropped)."""
    out = [config["variant"]]
    for v in config.get("variants", []):
        if v not in out:
            out.append(v)
    return out


def check_config(config: dict) -> None:
    """Value checks of a merged configuration (names, ranges); raises
    :class:`~hmas.errors.InvalidConfigError` naming the key and the accepted values."""
    from hmas.errors import InvalidConfigError

    def names(key: str, accepted: tuple[str, ...], value) -> None:
        bad = [v for v in value if not isinstance(v, str) or v not in accepted]
        if bad:
            raise InvalidConfigError(
                f"[tilting] {key}: unknown name(s) {bad!r}; accepted: {', '.join(accepted)}")

    if config["variant"] not in VARIANT_NAMES:
        raise InvalidConfigError(f"[tilting] variant: unknown accurate-model variant "
                                 f"{config['variant']!r}; accepted: {', '.join(VARIANT_NAMES)}")
    names("variants", VARIANT_NAMES, config["variants"])
    names("controllers", _CONTROLLERS, config["controllers"])
    names("mismatch_params", _MISMATCH_PARAMS, config["mismatch_params"])
    for key in ("trajectories", "extended_ids"):
        bad = [t for t in config[key] if isinstance(t, bool) or t not in (1, 2, 3, 4, 5, 6)]
        if bad:
            raise InvalidConfigError(f"[tilting] {key}: {bad!r} are not trajectory ids; "
                                     "accepted: 1, 2, 3, 4, 5, 6")
    if config["mismatch_traj"] not in (1, 2, 3, 4, 5, 6):
        raise InvalidConfigError(f"[tilting] mismatch_traj: {config['mismatch_traj']!r} is "
                                 "not a trajectory id; accepted: 1, 2, 3, 4, 5, 6")
    bad = [n for n in config["extended_N"] + [config["N"]]
           if isinstance(n, bool) or not isinstance(n, int) or n < 1]
    if bad:
        raise InvalidConfigError(f"[tilting] N / extended_N: horizons must be integers >= 1, "
                                 f"got {bad!r}")


def cells(config: dict) -> list[dict]:
    """The list of closed-loop runs for ``config`` (one campaign run each): the cells of
    Tables 4.4-4.5 for every variant of :func:`variant_order`, primary variant first."""
    out = []
    for variant in variant_order(config):
        for c in _variant_cells(config):
            c["variant"] = variant
            out.append(c)
    return out


def _variant_cells(config: dict) -> list[dict]:
    out = []
    for ctrl in config["controllers"]:
        for tid in config["trajectories"]:
            out.append({"table": "table_4_4", "column": ctrl, "key": str(tid), "traj": tid,
                        "controller": ctrl, "N": config["N"], "mismatch": None})
    if "NMPC" in config["controllers"]:
        for n in config["extended_N"]:
            for tid in config["extended_ids"]:
                out.append({"table": "table_4_4", "column": f"NMPC_N{n}", "key": str(tid),
                            "traj": tid, "controller": "NMPC", "N": n, "mismatch": None})
    for ctrl in config["controllers"]:
        for par in config["mismatch_params"]:
            for pct in config["mismatch_pct"]:
                out.append({"table": "table_4_5", "column": ctrl, "key": f"{par}+{pct:g}",
                            "traj": config["mismatch_traj"], "controller": ctrl,
                            "N": config["N"], "mismatch": [par, pct]})
    return out


def run_cell(config: dict, run_index: int, seed: int) -> dict:
    """Campaign run function: simulate cell ``run_index`` of :func:`cells` (deterministic;
    the seed is recorded but unused: the simulation has no noise)."""
    from hmas.control.tilting.trajectory import trajectory
    from hmas.models.tilting.params import get_params, with_mismatch
    from hmas.sim.systems.tilting import SimConfig, simulate

    cell = cells(config)[run_index]
    nominal = get_params(config["params"])
    plant = nominal
    if cell["mismatch"]:
        par, pct = cell["mismatch"]
        plant = with_mismatch(nominal, **{par: pct / 100.0})
    cfg = SimConfig(controller=cell["controller"], duration=config["duration_s"],
                    t_start=config["t_start_s"], N=int(cell["N"]), backend=config["backend"],
                    variant=cell["variant"], fl_period=config["fl_period_s"],
                    rotor_feedback=config["rotor_feedback"], weights=config["nmpc_weights"])
    res = simulate(trajectory(int(cell["traj"])), nominal, plant, cfg)
    m = dict(res.metrics)
    m.update({"cell": cell, "seed": int(seed)})
    # traces for the figures, decimated to trace_period_s
    step = max(1, int(round(config["trace_period_s"] / cfg.Ts)))
    idx = np.arange(0, res.t.size, step)
    x = res.x[idx]
    m["trace"] = {
        "t": np.round(res.t[idx], 4).tolist(),
        "e_p_cm": np.round(100 * np.linalg.norm(x[:, 0:3] - res.p_ref[idx], axis=1), 4).tolist(),
        "xy": np.round(x[:, 0:2], 4).tolist(),
        "alpha": np.round(x[:, 13:17], 4).tolist(),
        "w_rpm": np.round(x[:, 21:25] * 60 / (2 * math.pi), 1).tolist(),
    }
    return m


def _cell_out(m: dict | None) -> dict:
    if m is None:
        return {"e_p_cm": None, "e_theta_mrad": None, "diverged": None, "error": "run failed"}
    keep = ("e_p_cm", "e_theta_mrad", "e_p_max_cm", "diverged", "diverged_reason",
            "diverged_at_s", "solve_ms_median", "solve_ms_p99", "solve_ms_max", "fallbacks",
            "nmpc_steps", "N", "backend", "wall_time_s", "real_time_factor", "plant_params",
            "variant")
    return {k: m[k] for k in keep if k in m}


def _plant_rtf(config: dict) -> float:
    import time

    from hmas.control.tilting.plant import TiltingPlant
    from hmas.models.tilting.params import get_params

    p = get_params(config["params"])
    plant = TiltingPlant(p, config["variant"])
    wr = np.asarray(p.sigma) * p.w_hover
    plant.advance(np.zeros(4), wr)
    t0 = time.perf_counter()
    n = 300
    for _ in range(n):
        plant.advance(np.zeros(4), wr)
    return n * plant.interval / (time.perf_counter() - t0)


def run(ctx) -> dict:
    """Run every cell through one campaign, the allocation study, write results + figures."""
    from hmas.control.tilting.trajectory import TABLE_4_4_LIMITS, trajectory

    cfg = dict(ctx.config)
    check_config(cfg)
    cl = cells(cfg)
    order = variant_order(cfg)
    res = run_campaign("tilting", run_cell, cfg, runs=len(cl), seed=ctx.seed,
                       store=ctx.out / "campaign.db", options=ctx.campaign)
    results: dict = {"params": cfg["params"], "backend": cfg["backend"],
                     "variant": cfg["variant"], "variants_run": order,
                     "seed": int(ctx.seed), "config": cfg,
                     "quick": bool(ctx.quick), "duration_s": cfg["duration_s"],
                     "window_s": [cfg["t_start_s"], cfg["duration_s"]],
                     "divergence": "position error > 2 m or attitude error > 1 rad",
                     "table_4_4": {}, "table_4_5": {},
                     "variants": {v: {"table_4_4": {}, "table_4_5": {}} for v in order[1:]}}
    traces = {}
    for cell, m in zip(cl, res.metrics):
        primary = cell["variant"] == order[0]
        dest = results if primary else results["variants"][cell["variant"]]
        dest[cell["table"]].setdefault(cell["column"], {})[cell["key"]] = _cell_out(m)
        if m is not None:
            name = f'{cell["table"]}/{cell["column"]}/{cell["key"]}'
            if primary:
                traces[name] = m["trace"]
            else:  # other variants: the position error only (Fig. 4.4 / 4.6 overlays)
                traces[f'variants/{cell["variant"]}/{name}'] = {
                    k: m["trace"][k] for k in ("t", "e_p_cm")}
    used = sorted({m["backend"] for m in res.metrics if m is not None and "backend" in m})
    if used:  # the concrete backend ("auto" resolves to acados when it works here)
        results["backend"] = used[0] if len(used) == 1 else ",".join(used)
    results["failed_runs"] = int(sum(m is None for m in res.metrics))
    results["errors"] = {str(k): str(v)[-500:] for k, v in (res.errors or {}).items()}
    results["trajectory_limits"] = {}
    for tid in cfg["trajectories"]:
        v, a = trajectory(tid).peak_speed_accel()
        results["trajectory_limits"][str(tid)] = {"v_max": v, "a_max": a,
                                                  "thesis": list(TABLE_4_4_LIMITS[tid])}
    results["plant_real_time_factor"] = _plant_rtf(cfg)
    if cfg["allocation"]:
        from hmas.models.tilting.allocation import compare_platforms
        from hmas.models.tilting.params import get_params

        results["allocation"] = compare_platforms(get_params(cfg["params"]))
    (ctx.out / "traces.json").write_text(json.dumps(traces))
    results["figures"] = [p.name for p in _figures(results, traces, ctx.out)]
    (ctx.out / "results.json").write_text(json.dumps(results, indent=1))
    return results


# ------------------------------------------------------------------------------ figures
def _figures(results: dict, traces: dict, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from hmas.control.tilting.trajectory import TRAJECTORIES, trajectory
    from hmas.models.tilting.params import get_params

    figs = []
    p = get_params(results["params"])
    # Fig 4.3: reference path of trajectory 2
    tr = trajectory(2)
    t = np.linspace(0, 4 * math.pi, 2000)
    xy = tr.position(t)
    fig, ax = plt.subplots(figsize=(5, 3.2))
    ax.plot(xy[:, 0], xy[:, 1], lw=1.2)
    ax.plot([0], [0], "ko", ms=4, label="start (rest)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_title("Fig. 4.3: reference path, a_x = 3 m, a_y = 1.5 m")
    ax.axis("equal")
    ax.legend(loc="upper right", fontsize=8)
    f = out / "fig4_3_reference.png"
    fig.savefig(f, dpi=110, bbox_inches="tight")
    plt.close(fig)
    figs.append(f)
    # Fig 4.4: position error over time per trajectory, NMPC solid, FL dashed
    order = results.get("variants_run") or [results.get("variant", "physical")]
    others = order[1:]
    panels = [tid for tid in range(1, 7)
              if any(f"table_4_4/{c}/{tid}" in traces for c in ("NMPC", "FL"))]
    if panels:
        ncol = min(3, len(panels))
        nrow = math.ceil(len(panels) / ncol)
        fig, axs = plt.subplots(nrow, ncol, figsize=(3.6 * ncol, 2.6 * nrow), sharex=True,
                                squeeze=False)
        for ax, tid in zip(axs.flat, panels):
            series = []
            for ctrl, ls, col in (("NMPC", "-", "C0"), ("FL", "--", "C3")):
                tr_ = traces.get(f"table_4_4/{ctrl}/{tid}")
                if tr_:
                    cell = results.get("table_4_4", {}).get(ctrl, {}).get(str(tid), {})
                    series.append((f"{ctrl} [{order[0]}]", tr_, ls, col, 1.1,
                                   bool(cell.get("diverged"))))
                for v in others:
                    tr_ = traces.get(f"variants/{v}/table_4_4/{ctrl}/{tid}")
                    if tr_ and ctrl == "NMPC":
                        cell = results["variants"][v]["table_4_4"].get(ctrl, {}).get(
                            str(tid), {})
                        series.append((f"{ctrl} [{v}]", tr_, ":", "C2", 1.1,
                                       bool(cell.get("diverged"))))
            for n_, col in zip(sorted({int(k.split("/")[1][6:]) for k in traces
                                       if k.startswith("table_4_4/NMPC_N")
                                       and k.endswith(f"/{tid}")}), ("C1", "C4", "C5")):
                tr_ = traces[f"table_4_4/NMPC_N{n_}/{tid}"]
                cell = results["table_4_4"].get(f"NMPC_N{n_}", {}).get(str(tid), {})
                series.append((f"NMPCe N={n_} [{order[0]}]", tr_, "-.", col, 1.0,
                               bool(cell.get("diverged"))))
            _error_panel(ax, series)
            a_x, a_y = TRAJECTORIES[tid]
            ax.set_title(f"trajectory {tid} (a_x = {a_x:g} m, a_y = {a_y:g} m)", fontsize=9)
        for ax in axs.flat[len(panels):]:
            ax.set_visible(False)
        for ax in axs[-1]:
            ax.set_xlabel("t [s]")
        for ax in axs[:, 0]:
            ax.set_ylabel("‖e_p‖ [cm]")
        leg: dict = {}
        for ax in axs.flat[:len(panels)]:
            for h, lab in zip(*ax.get_legend_handles_labels()):
                leg.setdefault(lab.split(" (diverged")[0], h)
        fig.legend(list(leg.values()), list(leg.keys()), loc="lower center", ncol=5, fontsize=8,
                   bbox_to_anchor=(0.5, -0.02))
        fig.suptitle("Fig. 4.4: position error (NMPC solid, FL dashed; × = diverged, run "
                     "stopped; axis clipped at the tracked runs' peak)", fontsize=10)
        fig.tight_layout(rect=(0, 0.05, 1, 0.97 if nrow > 1 else 0.93))
        f = out / "fig4_4_position_error.png"
        fig.savefig(f, dpi=110, bbox_inches="tight")
        plt.close(fig)
        figs.append(f)
    # Fig 4.5: tilt angles and spin rates of the NMPC on the highest tracked id <= 4
    key = None
    for tid in (4, 3, 2, 1):
        if f"table_4_4/NMPC/{tid}" in traces:
            key = tid
            break
    if key is not None:
        tr_ = traces[f"table_4_4/NMPC/{key}"]
        fig, axs = plt.subplots(2, 1, figsize=(6.5, 5), sharex=True)
        a = np.asarray(tr_["alpha"])
        w = np.abs(np.asarray(tr_["w_rpm"]))
        for i in range(4):
            axs[0].plot(tr_["t"], a[:, i], lw=0.8, label=f"α{i + 1}")
            axs[1].plot(tr_["t"], w[:, i], lw=0.8, label=f"|w{i + 1}|")
        for s in (-1, 1):
            axs[0].axhline(s * p.alpha_max, color="k", ls=":", lw=0.8)
        axs[1].axhline(p.w_max * 60 / (2 * math.pi), color="k", ls=":", lw=0.8)
        axs[1].axhline(p.w_min * 60 / (2 * math.pi), color="k", ls=":", lw=0.8)
        axs[0].set_ylabel("tilt α [rad]")
        axs[1].set_ylabel("|w| [rpm]")
        axs[1].set_xlabel("t [s]")
        axs[0].legend(fontsize=7, ncol=4)
        axs[0].set_title(f"Fig. 4.5: NMPC on trajectory {key}, limits dotted")
        f = out / "fig4_5_tilt_spin.png"
        fig.savefig(f, dpi=110, bbox_inches="tight")
        plt.close(fig)
        figs.append(f)
    # Fig 4.6: position error under the plant mismatch, both controllers (k_m as in the
    # thesis figure; the m_b sweep of Table 4.5 in a second row when it was run)
    t45 = results.get("table_4_5", {})
    rows46 = [par for par in ("k_m", "m_b")
              if any(k.startswith(par) for col in t45.values() for k in col)]
    if rows46:
        fig, axs = plt.subplots(len(rows46), 2, figsize=(11, 2.9 * len(rows46)), sharex=True,
                                squeeze=False)
        pcts = sorted({float(k.split("+")[1]) for col in t45.values() for k in col})
        cmap = plt.get_cmap("viridis")
        for r, par in enumerate(rows46):
            for c, ctrl in enumerate(("NMPC", "FL")):
                ax = axs[r, c]
                series = []
                for i, pct in enumerate(pcts):
                    key = f"{par}+{pct:g}"
                    tr_ = traces.get(f"table_4_5/{ctrl}/{key}")
                    if tr_:
                        cell = t45.get(ctrl, {}).get(key, {})
                        col = cmap(0.85 * i / max(1, len(pcts) - 1))
                        series.append((f"{par} +{pct:g} %", tr_, "-", col, 1.0,
                                       bool(cell.get("diverged"))))
                _error_panel(ax, series)
                div = [s_[0].split(" ")[1] for s_ in series if s_[5]]
                ax.set_title(f"{ctrl}, plant {par} mismatch; diverged: "
                             f"{', '.join(div) + ' %' if div else 'none'}", fontsize=9)
                if c == 1:  # same colours in both columns: one legend per row, outside
                    ax.legend(fontsize=8, loc="center left", bbox_to_anchor=(1.01, 0.5))
                if c == 0:
                    ax.set_ylabel("‖e_p‖ [cm]")
                if r == len(rows46) - 1:
                    ax.set_xlabel("t [s]")
        fig.suptitle(f"Fig. 4.6: trajectory 2 with plant parameter mismatch [{order[0]}] "
                     "(× = diverged)", fontsize=10)
        fig.tight_layout(rect=(0, 0, 1, 0.95))
        f = out / "fig4_6_mismatch.png"
        fig.savefig(f, dpi=110, bbox_inches="tight")
        plt.close(fig)
        figs.append(f)
    # thesis Table 4.4 vs each variant (NMPC and FL cells the thesis reports numbers for)
    f = _variant_figure(results, out, plt)
    if f is not None:
        figs.append(f)
    # allocation comparison
    al = results.get("allocation")
    if al:
        hexs = al["hexarotor"]
        names = ["tilting quad"] + [f"hex γ={g}°" for g in hexs]
        rows = [al["tilting_quad"]] + [hexs[g] for g in hexs]
        fig, axs = plt.subplots(1, 3, figsize=(11, 3.2))
        xs = np.arange(len(names))

        def vals(key):
            return [np.nan if r.get(key) is None else r[key] for r in rows]

        axs[0].bar(xs, vals("max_lateral_accel"), color="C0")
        axs[0].set_title("max lateral accel, level [m/s²]\n(agility)", fontsize=9)
        axs[1].bar(xs - 0.2, vals("hover_thrust_ratio"), 0.4, label="level hover")
        axs[1].bar(xs + 0.2, vals("tilted_hover_thrust_ratio"), 0.4,
                   label=f"hover rolled {al['phi_deg']:.0f}°")
        axs[1].axhline(1.0, color="k", lw=0.6)
        axs[1].set_title("total thrust / weight (1 = no waste)\nmissing bar = infeasible",
                         fontsize=9)
        axs[1].legend(fontsize=7)
        axs[2].bar(xs, vals("sigma_min"), color="C2")
        axs[2].set_title("σ_min(F w_max²) at fixed tilt\n(0 = under-actuated)", fontsize=9)
        for a_ in axs:
            a_.set_xticks(xs)
            a_.set_xticklabels(names, rotation=45, ha="right", fontsize=7)
        fig.suptitle("§4.2.1: tilting quadrotor (optimal tilts, (4.26)) vs fixed-tilt hexarotors",
                     fontsize=10, y=1.1)
        f = out / "allocation_comparison.png"
        fig.savefig(f, dpi=110, bbox_inches="tight")
        plt.close(fig)
        figs.append(f)
    return figs


def _error_panel(ax, series) -> None:
    """Plot position-error traces on ``ax`` (linear axis): ``series`` holds (label, trace,
    line style, colour, line width, diverged). The y range covers the tracked runs; a run
    that diverged is drawn until it stopped and marked with × at the top edge."""
    top = 0.0
    for _, tr_, _, _, _, div in series:
        if not div and tr_["e_p_cm"]:
            top = max(top, float(np.max(tr_["e_p_cm"])))
    if top == 0.0:  # nothing tracked: show up to the divergence threshold (2 m)
        top = 200.0
    top *= 1.15
    for label, tr_, ls, col, lw, div in series:
        t, e = np.asarray(tr_["t"]), np.asarray(tr_["e_p_cm"])
        ax.plot(t, np.minimum(e, top * 1.5), ls, color=col, lw=lw, label=label)
        if div:
            ax.plot([t[-1]], [0.97 * top], "x", color=col, ms=7, mew=2, clip_on=False)
    ax.set_ylim(0.0, top)
    ax.grid(alpha=0.3)


def _variant_figure(results: dict, out: Path, plt):
    """Table 4.4 (thesis, black bars) vs each variant (markers), ê_p and ê_θ on log axes;
    a cell that was run and not tracked is marked '-' at the bottom."""
    tabs = _variant_tables(results)
    cats = [("NMPC", t) for t in range(1, 6)] + [("FL", 1), ("FL", 2)]
    cats = [c for c in cats if any(str(c[1]) in tab["table_4_4"].get(c[0], {})
                                   for _, tab in tabs)]
    if not cats:
        return None
    fig, axs = plt.subplots(1, 2, figsize=(11, 3.4))
    xs = np.arange(len(cats))
    marks = ("o", "s", "^", "D")
    for j, (q, unit) in enumerate((("ê_p", "cm"), ("ê_θ", "mrad"))):
        ax = axs[j]
        k = "e_p_cm" if j == 0 else "e_theta_mrad"
        th = [THESIS_4_4[c][t][j] if THESIS_4_4[c][t] else np.nan for c, t in cats]
        ax.hlines(th, xs - 0.35, xs + 0.35, color="k", lw=2.5, label="thesis (Table 4.4)")
        for i, (v, tab) in enumerate(tabs):
            dx = (i - (len(tabs) - 1) / 2) * 0.2
            for x_, (c, t) in zip(xs, cats):
                cell = tab["table_4_4"].get(c, {}).get(str(t))
                if cell is None:
                    continue
                if cell.get(k) is None:
                    ax.annotate("-", (x_ + dx, 0.02), xycoords=("data", "axes fraction"),
                                ha="center", color=f"C{i}", fontsize=12, weight="bold")
                else:
                    ax.plot(x_ + dx, cell[k], marks[i % 4], color=f"C{i}", ms=7,
                            label=f"ours [{v}]")
        ax.set_yscale("log")
        ax.set_xticks(xs)
        ax.set_xticklabels([f"{c}\ntraj {t}" for c, t in cats], fontsize=8)
        ax.set_ylabel(f"{q} [{unit}]")
        ax.set_xlim(-0.6, len(cats) - 0.4)
        ax.grid(axis="y", alpha=0.3, which="both")
    h, lab = axs[0].get_legend_handles_labels()
    keep = dict(zip(lab, h))
    axs[0].legend(keep.values(), keep.keys(), fontsize=7, loc="upper left")
    fig.suptitle("Table 4.4 (black) vs this run per accurate-model variant; '-' = not tracked",
                 fontsize=10)
    fig.tight_layout(rect=(0, 0, 1, 0.94))
    f = out / "table_4_4_variants.png"
    fig.savefig(f, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return f


def _variant_tables(results: dict) -> list[tuple[str, dict]]:
    """(variant, {"table_4_4": ..., "table_4_5": ...}) for the primary variant, then the
    others stored under ``results["variants"]`` (older results have the primary only)."""
    out = [(results.get("variant") or "physical",
            {"table_4_4": results.get("table_4_4", {}),
             "table_4_5": results.get("table_4_5", {})})]
    for v, tab in (results.get("variants") or {}).items():
        out.append((v, {"table_4_4": tab.get("table_4_4", {}),
                        "table_4_5": tab.get("table_4_5", {})}))
    return out


# ------------------------------------------------------------------------------ report
def _tol_ok(thesis: float, ours: float) -> bool:
    """Within a factor 2 of the thesis value (either way) or 1 unit absolute (cm, mrad)."""
    if abs(ours - thesis) <= 1.0:
        return True
    return thesis > 0 and 0.5 * thesis <= ours <= 2.0 * thesis


def _fmt(v, nd=3):
    return None if v is None else float(f"{v:.{nd}g}")


_VARIANT_ABOUT = {
    "physical": "corrected rotor terms (REFERENCE erratum of (4.13)-(4.16)); library default",
    "thesis": "rotor terms as printed in §4.3.2; the published tables were computed with them",
}


def report(results: dict, out: Path) -> Section:
    """Every Table 4.4 / 4.5 number beside ours (one row per accurate-model variant, each
    with its verdict), the qualitative claims per variant, timing, allocation."""
    rows: list[Row] = []
    src = results.get("params", "?")
    wset = results.get("config", {}).get("nmpc_weights", "table_4_3")
    base_note = f"params={src}, backend={results.get('backend')}, NMPC weights={wset}"
    tol = "×2 or ±1"
    tabs = _variant_tables(results)
    primary = tabs[0][0]
    tally = {v: {"reproduced": 0, "compared": 0} for v, _ in tabs}

    def add(v: str, row: Row) -> None:
        rows.append(row)
        if row.verdict in ("reproduced", "differs"):
            tally[v]["compared"] += 1
            tally[v]["reproduced"] += row.verdict == "reproduced"

    def cell_rows(v: str, tab: dict, table: str, column: str, key: str, thesis, source: str,
                  label: str):
        note_src = f"variant={v}, {base_note}"
        lab = f"{label} [{v}]"
        cell = tab.get(table, {}).get(column, {}).get(key)
        if cell is None:
            for q in ("ê_p", "ê_θ"):
                rows.append(Row(f"{lab} {q}", "-" if thesis is None else
                                thesis[0 if q == "ê_p" else 1], None,
                                "cm" if q == "ê_p" else "mrad", tol, "not run",
                                "not in this configuration (e.g. --quick)", source))
            return
        div = bool(cell.get("diverged"))
        why = (f"diverged: {cell.get('diverged_reason')}" if div else
               f"run failed: {cell['error']}" if cell.get("error") else "")
        extra = ""
        if column.startswith("NMPC") and cell.get("solve_ms_median") is not None:
            extra = (f"; solve median {cell['solve_ms_median']:.2f} ms, p99 "
                     f"{cell['solve_ms_p99']:.2f} ms, fallbacks {cell.get('fallbacks')}")
        if thesis is None:
            verdict = "reproduced" if div else "differs"
            ours = "-" if div else (
                "failed" if cell.get("e_p_cm") is None else
                f"{cell['e_p_cm']:.3g} / {cell['e_theta_mrad']:.3g}")
            add(v, Row(f"{lab} tracked?", "- (not tracked)", ours, "cm / mrad",
                       "diverged = '-'", verdict,
                       (why or "tracked, thesis says not") + f"; {note_src}{extra}", source))
            return
        for j, (q, unit) in enumerate((("ê_p", "cm"), ("ê_θ", "mrad"))):
            k = "e_p_cm" if j == 0 else "e_theta_mrad"
            if div or cell.get(k) is None:
                add(v, Row(f"{lab} {q}", thesis[j], "-", unit, tol, "differs",
                           f"{why}; {note_src}{extra}", source))
            else:
                ok = _tol_ok(thesis[j], cell[k])
                abs_only = ""
                if ok and thesis[j] > 0 and not 0.5 <= cell[k] / thesis[j] <= 2.0:
                    abs_only = (f"; within ±1 {unit} only, ours/thesis = "
                                f"{cell[k] / thesis[j]:.2g}")
                add(v, Row(f"{lab} {q}", thesis[j], _fmt(cell[k]), unit, tol,
                           "reproduced" if ok else "differs", note_src + abs_only + extra,
                           source))

    # the cells, each followed by the same cell of the other variants
    for ctrl in ("NMPC", "FL"):
        for tid in range(1, 7):
            for v, tab in tabs:
                cell_rows(v, tab, "table_4_4", ctrl, str(tid), THESIS_4_4[ctrl][tid],
                          "Table 4.4", f"{ctrl} traj {tid}")
    for n in (50, 60):
        for v, tab in tabs:
            cell_rows(v, tab, "table_4_4", f"NMPC_N{n}", "6", THESIS_4_4["NMPCe"][6],
                      "Table 4.4", f"NMPCe (N={n}) traj 6")
    for ctrl in ("NMPC", "FL"):
        for key, th in THESIS_4_5[ctrl].items():
            for v, tab in tabs:
                cell_rows(v, tab, "table_4_5", ctrl, key, th, "Table 4.5",
                          f"{ctrl} traj 2, {key}%")
    for v, tab in tabs:
        for ctrl, col in tab["table_4_5"].items():
            for key, cell in col.items():
                if key not in THESIS_4_5.get(ctrl, {}):
                    ours = "-" if cell.get("diverged") else (
                        f"{_fmt(cell.get('e_p_cm'))} / {_fmt(cell.get('e_theta_mrad'))}")
                    rows.append(Row(f"{ctrl} traj 2, {key}% (not in the thesis) [{v}]", "–",
                                    ours, "cm / mrad", "", "info", f"variant={v}, {base_note}",
                                    "Table 4.5 (extension)"))
    # variants asked for in the accepted list but not run (e.g. --quick runs one)
    run_names = [v for v, _ in tabs]
    for v in VARIANT_NAMES:
        if v not in run_names:
            rows.append(Row(f"Tables 4.4-4.5 [{v}]", "–", None, "", "",
                            "not run", f"variant {v!r} ({_VARIANT_ABOUT[v]}) not in this run's "
                            f"`variants` {run_names}; the full run (no --quick) runs both",
                            "Tables 4.4-4.5"))
    for v, _ in tabs:
        t = tally[v]
        if t["compared"]:
            rows.append(Row(f"Table 4.4-4.5 numbers within tolerance [{v}]", "–",
                            f"{t['reproduced']}/{t['compared']}", "rows", tol, "info",
                            f"{_VARIANT_ABOUT.get(v, v)}; rows of run cells only",
                            "Tables 4.4-4.5"))

    # qualitative claims, per variant
    for v, tab in tabs:
        note_v = f"variant={v}, {base_note}"
        t44 = tab["table_4_4"]

        def tracked(col, t44=t44):
            return {int(k) for k, c in t44.get(col, {}).items() if c.get("diverged") is False}

        nm, fl = tracked("NMPC"), tracked("FL")
        ran = {int(k) for k in t44.get("NMPC", {})} & {int(k) for k in t44.get("FL", {})}
        if ran:
            rows.append(Row(f"NMPC tracks more trajectories than FL [{v}]", "holds",
                            f"NMPC {sorted(nm)}, FL {sorted(fl)} of {sorted(ran)}", "", "",
                            "holds" if len(nm & ran) > len(fl & ran) else "fails", note_v,
                            "§4.4.5"))
            beyond = {t for t in ran if t > 2}
            if beyond:
                rows.append(Row(f"FL loses every trajectory beyond id 2 [{v}]", "holds",
                                f"FL tracked {sorted(fl & beyond)} of {sorted(beyond)}", "", "",
                                "holds" if not (fl & beyond) else "fails", note_v,
                                "Table 4.4"))
        t45 = tab["table_4_5"]
        km = [k for k in t45.get("NMPC", {}) if k.startswith("k_m")]
        if km and t45.get("FL"):
            nm_ok = all(t45["NMPC"][k].get("diverged") is False for k in km)
            fl_fail = [k for k in km if t45["FL"].get(k, {}).get("diverged")]
            rows.append(Row(f"NMPC stable under k_m mismatch where FL fails [{v}]", "holds",
                            f"NMPC stable on {'all' if nm_ok else 'not all'} of {km}; FL "
                            f"failed on {fl_fail}", "", "",
                            "holds" if nm_ok and fl_fail else "fails", note_v, "Table 4.5"))
    # trajectory characterisation
    for tid, d in results.get("trajectory_limits", {}).items():
        ok = abs(d["v_max"] - d["thesis"][0]) <= 0.06 and abs(d["a_max"] - d["thesis"][1]) <= 0.06
        rows.append(Row(f"traj {tid} v_max / a_max", f"{d['thesis'][0]} / {d['thesis'][1]}",
                        f"{d['v_max']:.2f} / {d['a_max']:.2f}", "m/s / m/s²", "±0.06 (1 decimal)",
                        "reproduced" if ok else "differs", "smoothed reference, t in [0, 4π]",
                        "Table 4.4"))
    # timing (primary variant; the solver sees the same model whatever the plant variant)
    t44 = tabs[0][1]["table_4_4"]
    sm = [c.get("solve_ms_median") for c in t44.get("NMPC", {}).values()
          if c.get("solve_ms_median") is not None]
    if sm:
        rows.append(Row("NMPC N=30 solve time, median over runs", "real time at 10 ms",
                        _fmt(float(np.median(sm))), "ms", "< 10 ms", "info",
                        f"wall time per RTI step incl. Python, backend {results.get('backend')}"
                        f", variant {primary} runs; shared 2-core machine", "§4.4.2"))
    for n in (50, 60):
        c = t44.get(f"NMPC_N{n}", {}).get("6")
        if c and c.get("solve_ms_median") is not None:
            rows.append(Row(f"NMPCe N={n} solve time median / p99", "not real time (§4.4.5)",
                            f"{c['solve_ms_median']:.3g} / {c['solve_ms_p99']:.3g}", "ms",
                            "< 10 ms", "info", f"backend {results.get('backend')}; in the "
                            "closed loop on a shared machine (benchmarks: hmas bench)",
                            "§4.4.5"))
    if results.get("plant_real_time_factor"):
        rows.append(Row("plant + PIDs real-time factor", "–",
                        _fmt(results["plant_real_time_factor"]), "×", "> 1", "info",
                        "accurate model RK4 1 ms, CasADi function per 10 ms", ""))
    al = results.get("allocation")
    if al:
        tq = al["tilting_quad"]
        rows.append(Row("tilting quad rank F(α) (any fixed α)", 4, tq["rank"], "", "exact",
                        "reproduced" if tq["rank"] == 4 and tq["rank_tilted"] == 4 else
                        "differs", f"extended [F, ∂Fū/∂α] rank {tq['extended_rank']}",
                        "§4.2.1, Table 1.1"))
        hex_ranks = {g: h["rank"] for g, h in al["hexarotor"].items()}
        rows.append(Row("tilted hexarotor rank F (γ > 0)", 6,
                        str(hex_ranks), "", "exact",
                        "reproduced" if all(r == 6 for g, r in hex_ranks.items()
                                            if float(g) > 0) else "differs", "", "Table 1.1"))
        best_hex_lat = max(h["max_lateral_accel"] for h in al["hexarotor"].values())
        eff_hex = [h for h in al["hexarotor"].values()
                   if h["hover_thrust_ratio"] is not None and h["hover_thrust_ratio"] < 1.02]
        holds = (tq["max_lateral_accel"] > best_hex_lat
                 and tq["hover_thrust_ratio"] is not None and tq["hover_thrust_ratio"] < 1.01)
        rows.append(Row("tilting quad both agile and efficient", "holds",
                        f"lateral {tq['max_lateral_accel']:.2f} m/s² (best hex "
                        f"{best_hex_lat:.2f}); hover thrust/weight "
                        f"{tq['hover_thrust_ratio']:.3f}; efficient hexes (ratio < 1.02) reach "
                        f"{max([h['max_lateral_accel'] for h in eff_hex] or [0]):.2f} m/s²",
                        "", "", "holds" if holds else "fails",
                        "indices of models.tilting.allocation", "§4.2.1"))
    counts = "; ".join(f"**{v}**: {tally[v]['reproduced']}/{tally[v]['compared']}"
                       for v, _ in tabs if tally[v]["compared"])
    best = ""
    if sum(1 for v, _ in tabs if tally[v]["compared"]) > 1:
        frac = {v: tally[v]["reproduced"] / tally[v]["compared"] for v, _ in tabs
                if tally[v]["compared"]}
        top = max(frac.values())
        winners = [v for v, f in frac.items() if f == top]
        best = (f" Closest to the published tables in this run: **{', '.join(winners)}**"
                + (" (as expected: they were computed with it)." if winners == ["thesis"]
                   else "."))
    text = (f"Parameter set **{src}**, NMPC backend **{results.get('backend')}**, "
            f"accurate-model variants run: **{', '.join(v for v, _ in tabs)}** (primary: "
            f"**{primary}**; its cells are `table_4_4` / `table_4_5` in results.json, the "
            "others are under `variants`). Every table number has one row per variant, "
            "labelled [variant], each with its own verdict. The library default is "
            "**physical**: the rotor terms corrected per REFERENCE's erratum of (4.13)-(4.16), "
            "with which a torque-free, drag-free vehicle conserves energy and angular momentum. "
            "The published Tables 4.4-4.5 were computed by the authors' Simulink model with the "
            "rotor terms as printed (**thesis** variant) and MATMPC; the two variants have the "
            "same linear accelerations and differ in the body angular (about 1 %) and tilt "
            "accelerations, so they mostly differ in the attitude errors. "
            f"Numbers within tolerance (a factor 2 or ±1 unit): {counts or 'none compared'}."
            f"{best} Simulated duration {results.get('duration_s')} s per run, errors "
            f"averaged over {results.get('window_s')} s; divergence: "
            f"{results.get('divergence')}.")
    figs = [out / f for f in results.get("figures", [])]
    return Section(experiment="tilting", title="Tilting quadrotor: NMPC vs FL (thesis ch. 4)",
                   rows=rows, figures=figs, text=text,
                   params={"params": src, "variant": results.get("variant"),
                           "variants": [v for v, _ in tabs],
                           "backend": results.get("backend")})


register(Experiment(
    name="tilting",
    title="Tilting quadrotor: motor-level NMPC vs feedback linearisation (thesis ch. 4)",
    run=run, report=report, defaults=DEFAULTS, quick=QUICK, chapter="4", check=check_config,
))
