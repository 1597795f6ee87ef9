"""Runs of the tilting experiment: the cells, the pure per-run function, the aggregation.

Each cell of Tables 4.4-4.5 (per accurate-model variant) is one campaign run of
:func:`run_cell`, a closed loop of :func:`hmas.sim.systems.tilting.simulate`. The simulation
has no noise: the seed is recorded, not used.

Scheduling (issue 18): the cells are independent and of very different lengths (an FL run
steps the plant and the controller every millisecond, an NMPC run every 10 ms with a solve
whose cost grows with N). The FL cells run as batched worlds: ``fl_batch`` of them at a time
in one engine run (:func:`hmas.sim.systems.tilting.simulate_many`, each world bit for bit
its one-world run), one campaign run per batch; each NMPC cell is one campaign run. The
campaign takes its runs longest first (:func:`tasks`, an estimate from the step counts) and
the workers, which take the next task when free, end together. The §4.2.1 allocation
comparison is run 0 of the same campaign, so it runs on a worker beside the cells instead of
after them in the driver. The per-cell results depend neither on the order nor on the
batching (tested), except the wall times: a batched cell's ``wall_time_s`` is its share of
the batch's wall time.
"""

from __future__ import annotations

import json

from hmas.campaign import run_campaign
from hmas.campaign.store import write_atomic
from hmas.scenarios.config import from_mapping, to_dict
from hmas.scenarios.tilting.config import TiltingConfig

__all__ = ["cells", "campaign_order", "tasks", "sim_args", "run_one", "run_many", "run_cell",
           "aggregate", "compute"]

CAMPAIGN = "tilting/batched"
"""Campaign name in ``campaign.db`` (run ``j`` is ``tasks(cfg)[j]``: the allocation study,
then batches of FL cells and single NMPC cells by cost; stores of the earlier layouts,
one cell per run, are not reused)."""

KEEP = ("e_p_cm", "e_theta_mrad", "e_p_max_cm", "diverged", "diverged_reason", "diverged_at_s",
        "solve_ms_median", "solve_ms_p99", "solve_ms_max", "fallbacks", "nmpc_steps", "N",
        "backend", "wall_time_s", "real_time_factor", "plant_params", "variant", "weights",
        "terminal_weights")
"""Metrics of a cell stored in ``results.json``."""


def cells(cfg: TiltingConfig) -> list[dict]:
    """The closed-loop runs of ``cfg``: every cell for the primary variant, then the cells of
    ``variant_tables`` x ``variant_controllers`` for each other variant."""
    grid = []
    for ctrl in cfg.controllers:
        grid += [("table_4_4", ctrl, str(t), t, ctrl, cfg.N, None) for t in cfg.trajectories]
    for n in cfg.extended_N:
        grid += [("table_4_4", f"NMPC_N{n}", str(t), t, "NMPC", n, None)
                 for t in cfg.extended_ids]
        grid += [("table_4_4", f"NMPC_N{n}_{w}", str(t), t, "NMPC", n, None)
                 for w in cfg.extended_weights if w != cfg.nmpc_weights
                 for t in cfg.extended_ids]
    for ctrl in cfg.controllers:
        grid += [("table_4_5", ctrl, f"{par}+{pct:g}", cfg.mismatch_traj, ctrl, cfg.N,
                  [par, pct]) for par in cfg.mismatch_params for pct in cfg.mismatch_pct]
    names = ("table", "column", "key", "traj", "controller", "N", "mismatch")
    out = []
    for i, variant in enumerate(cfg.variant_order()):
        out += [dict(zip(names, g), variant=variant) for g in grid
                if i == 0 or (g[0] in cfg.variant_tables and g[4] in cfg.variant_controllers)]
    return out


def sim_args(cfg: TiltingConfig, cell: dict) -> tuple:
    """The :func:`hmas.sim.systems.tilting.simulate` arguments of a cell: ``(trajectory,
    controller params, plant params, SimConfig)``."""
    from hmas.control.tilting.trajectory import trajectory
    from hmas.models.tilting.params import get_params, with_mismatch
    from hmas.sim.systems.tilting import SimConfig

    nominal = get_params(cfg.params)
    par, pct = cell["mismatch"] or (None, 0)
    plant = with_mismatch(nominal, **{par: pct / 100.0}) if par else nominal
    sc = SimConfig(controller=cell["controller"], duration=cfg.duration_s,
                   t_start=cfg.t_start_s, N=int(cell["N"]), backend=cfg.backend,
                   variant=cell["variant"], fl_period=cfg.fl_period_s,
                   rotor_feedback=cfg.rotor_feedback, codegen=cfg.codegen,
                   **_weights(cfg, cell["column"]))
    return trajectory(int(cell["traj"])), nominal, plant, sc


def _cell_metrics(cfg: TiltingConfig, cell: dict, seed: int, res, log_period: float) -> dict:
    """A cell's stored metrics: the run's, the cell, the seed and its trace."""
    from hmas.sim.systems.tilting import trace

    return {**res.metrics, "cell": cell, "seed": int(seed),
            "trace": trace(res, cfg.trace_period_s, log_period)}


def run_one(cfg: TiltingConfig, cell: dict, seed: int) -> dict:
    """The pure per-run function: simulate one cell; returns its metrics and a trace
    decimated to ``trace_period_s`` (deterministic; ``seed`` is only recorded)."""
    from hmas.sim.systems.tilting import simulate

    args = sim_args(cfg, cell)
    return _cell_metrics(cfg, cell, seed, simulate(*args), args[3].Ts)


def run_many(cfg: TiltingConfig, cl: list[dict], seed: int) -> list[dict]:
    """:func:`run_one` of each cell of ``cl``, the FL cells as batched worlds
    (:func:`hmas.sim.systems.tilting.simulate_many`; the same metrics and traces, the wall
    time shared)."""
    from hmas.sim.systems.tilting import simulate_many

    args = [sim_args(cfg, c) for c in cl]
    results = simulate_many(args)
    return [_cell_metrics(cfg, c, seed, r, a[3].Ts) for c, a, r in zip(cl, args, results)]


def _weights(cfg: TiltingConfig, column: str) -> dict:
    """NMPC weights of a cell: ``NMPC_N50_authors_repo`` (stage and terminal) or
    ``NMPC_N50_terminal_authors_repo`` (terminal only); others the configured set."""
    w = column.partition("_N")[2].partition("_")[2]
    if w.startswith("terminal_"):
        return {"weights": cfg.nmpc_weights, "terminal_weights": w[len("terminal_"):]}
    return {"weights": w or cfg.nmpc_weights}


def _cost(cfg: TiltingConfig, cell: dict) -> float:
    """Estimated run time of a cell in units of one FL step (a rough model of the measured
    per-step costs: an NMPC sample costs about 4 + N / 3 FL steps)."""
    if cell["controller"] == "FL":
        return cfg.duration_s / cfg.fl_period_s
    return cfg.duration_s / 0.01 * (4.0 + int(cell["N"]) / 3.0)


def _batch_cost(cfg: TiltingConfig, k: int) -> float:
    """Estimated run time of a batch of ``k`` FL cells, in FL steps (per tick about one
    one-world step of fixed cost plus a quarter of one per world, measured at k = 14)."""
    return cfg.duration_s / cfg.fl_period_s * (1.0 + 0.25 * k) if k > 1 else _cost(
        cfg, {"controller": "FL"})


def campaign_order(cfg: TiltingConfig) -> list[int]:
    """Indices into :func:`cells` by estimated one-world cost, descending (ties in
    :func:`cells` order)."""
    cl = cells(cfg)
    return sorted(range(len(cl)), key=lambda i: -_cost(cfg, cl[i]))


def tasks(cfg: TiltingConfig) -> list[tuple[str, tuple[int, ...]]]:
    """The campaign's runs in order: ``("allocation", ())`` first when ``allocation`` is on,
    then ``("cells", indices into cells(cfg))``, estimated cost descending. The FL cells
    are split into the fewest batches of at most ``fl_batch`` cells, of sizes differing by
    at most one (in :func:`cells` order); every NMPC cell is a task of its own."""
    cl = cells(cfg)
    fl = [i for i, c in enumerate(cl) if c["controller"] == "FL"]
    groups = [(i,) for i, c in enumerate(cl) if c["controller"] != "FL"]
    if fl:
        n = -(-len(fl) // cfg.fl_batch)
        size, extra = divmod(len(fl), n)
        start = 0
        for j in range(n):
            end = start + size + (1 if j < extra else 0)
            groups.append(tuple(fl[start:end]))
            start = end

    def cost(g: tuple) -> float:
        return _batch_cost(cfg, len(g)) if len(g) > 1 else _cost(cfg, cl[g[0]])

    groups.sort(key=lambda g: (-cost(g), g[0]))
    return ([("allocation", ())] if cfg.allocation else []) + [("cells", g) for g in groups]


def run_cell(config: dict, run_index: int, seed: int) -> dict:
    """Campaign run function: run ``run_index`` of :func:`tasks`; the allocation
    comparison returns ``{"allocation": ...}``, a group of cells ``{"cells": [metrics of
    each cell, as run_one's]}`` (:func:`run_many`)."""
    cfg = from_mapping(TiltingConfig, config, "tilting")
    kind, idx = tasks(cfg)[run_index]
    if kind == "allocation":
        return {"allocation": _allocation(cfg)}
    cl = cells(cfg)
    return {"cells": run_many(cfg, [cl[i] for i in idx], seed)}


def _allocation(cfg: TiltingConfig) -> dict:
    from hmas.models.tilting.allocation import compare_platforms
    from hmas.models.tilting.params import get_params

    return compare_platforms(get_params(cfg.params))


def aggregate(cfg: TiltingConfig, cl: list[dict], metrics: list, seed: int) -> tuple[dict, dict]:
    """``(results, traces)`` from the per-cell metrics (None for a failed run). The primary
    variant's cells are ``results["table_4_4" | "table_4_5"]``, the others'
    ``results["variants"][name][...]``."""
    from hmas.control.tilting.trajectory import TABLE_4_4_LIMITS, trajectory

    order = cfg.variant_order()
    results: dict = {"params": cfg.params, "backend": cfg.backend, "variant": cfg.variant,
                     "variants_run": order, "seed": int(seed), "config": to_dict(cfg),
                     "duration_s": cfg.duration_s, "window_s": [cfg.t_start_s, cfg.duration_s],
                     "divergence": "position error > 2 m or attitude error > 1 rad",
                     "table_4_4": {}, "table_4_5": {},
                     "variants": {v: {"table_4_4": {}, "table_4_5": {}} for v in order[1:]}}
    traces = {}
    for cell, m in zip(cl, metrics):
        primary = cell["variant"] == order[0]
        dest = results if primary else results["variants"][cell["variant"]]
        out = ({"e_p_cm": None, "e_theta_mrad": None, "diverged": None, "error": "run failed"}
               if m is None else {k: m[k] for k in KEEP if k in m})
        dest[cell["table"]].setdefault(cell["column"], {})[cell["key"]] = out
        if m is not None:
            name = f'{cell["table"]}/{cell["column"]}/{cell["key"]}'
            traces[name if primary else f'variants/{cell["variant"]}/{name}'] = (
                m["trace"] if primary else {k: m["trace"][k] for k in ("t", "e_p_cm")})
    used = sorted({m["backend"] for m in metrics if m is not None and "backend" in m})
    if used:  # the concrete backend ("auto" resolves to acados when it works here)
        results["backend"] = ",".join(used)
    results["failed_runs"] = int(sum(m is None for m in metrics))
    peaks = {tid: trajectory(tid).peak_speed_accel() for tid in cfg.trajectories}
    results["trajectory_limits"] = {str(t): {"v_max": v, "a_max": a, "thesis": list(
        TABLE_4_4_LIMITS[t])} for t, (v, a) in peaks.items()}
    return results, traces


def compute(cfg: TiltingConfig, ctx) -> dict:
    """Every cell and the allocation study through one campaign (:func:`tasks`); writes
    ``traces.json``; returns the results (:func:`aggregate`)."""
    cl = cells(cfg)
    tl = tasks(cfg)
    res = run_campaign(CAMPAIGN, run_cell, to_dict(cfg), runs=len(tl), seed=ctx.seed,
                       store=ctx.out / "campaign.db", options=ctx.campaign)
    metrics: list = [None] * len(cl)
    alloc = None
    for (kind, idx), m in zip(tl, res.metrics):
        if kind == "allocation":
            alloc = m
        elif m is not None:
            for i, mi in zip(idx, m["cells"]):
                metrics[i] = mi
    results, traces = aggregate(cfg, cl, metrics, ctx.seed)
    results["quick"] = bool(ctx.quick)
    # errors by task: "allocation", or the cell indices (as in cells()) of the failed run
    names = ["allocation" if kind == "allocation" else ",".join(map(str, idx))
             for kind, idx in tl]
    results["errors"] = {names[int(k)]: str(v)[-500:] for k, v in (res.errors or {}).items()}
    if cfg.allocation:
        results["allocation"] = alloc["allocation"] if alloc else _allocation(cfg)
    write_atomic(ctx.out / "traces.json", json.dumps(traces))  # never a half-written file
    return results
