"""The runs of the ``landing_outdoor`` study and its ``results.json``.

One campaign per cell (name :func:`~.cells.cell_key`, stream :data:`~.config.STREAM`, so run
``i`` of every cell has the same seed), run function :func:`one_run`. First the fault-free
cells and the reference, then the fault cells, whose timed faults are placed from the phase
times of the fault-free run of the same seed (:mod:`.cells`).

``results.json``: ``cells`` (issue 14's schema, plus ``reference``, ``controller``,
``tracking_error_m_mean``, ``touchdown_error_m_max``, ``untyped``, ``failed_runs``,
``abort_reasons``, ``fov_exits``, ``fov_recoveries``, ``fov_exits_airborne``,
``fov_samples_lost_airborne``, ``fault_phases``, ``seeds``), ``runs``
(per cell, the per-run metrics without time series), ``skipped`` (cells not run and why),
``config``, ``seed``, ``wall_time_s``, ``failed_runs``.
"""

from __future__ import annotations

import importlib.util
import math
import time
from collections import Counter

import numpy as np

from hmas.campaign import CampaignOptions, run_campaign, shared_executor, to_jsonable
from hmas.control.landing.metrics import OUTCOMES
from hmas.scenarios.config import to_dict
from hmas.scenarios.landing_outdoor.cells import (
    MISSION_KEYS,
    build_mission,
    cell_key,
    condition_key,
    fault_cells,
    nominal_cells,
    phase_times,
    reference_cell,
)
from hmas.scenarios.landing_outdoor.config import (
    ROTORPY_ONLY_PARAMS,
    STREAM,
    OutdoorConfig,
)
from hmas.scenarios.registry import ExperimentContext

__all__ = ["one_run", "tracking_error", "summarize", "compute", "KEPT_METRICS"]

KEPT_METRICS = ("seed", "outcome", "outcome_kind", "success", "abort_reason",
                "touchdown_error_m", "contact_vz_mps", "t_landed", "t_track", "t_land_cmd",
                "max_xy_error_tracking_m", "fov_exits", "fov_recoveries", "fov_samples_lost",
                "fov_exits_airborne", "fov_samples_lost_airborne",
                "hover_safe_steps", "rejected_position", "rejected_altitude", "gap_holds",
                "solver_lost", "fallbacks",
                "solve_ms_median", "transitions", "plant", "vehicle")
"""Mission metrics kept per run (:meth:`LandingMission.run`), beside ``tracking_error_m``,
``phase_times`` and the fault's ``fault_*`` entries."""


def tracking_error(records: dict, t_from: float | None) -> float | None:
    """RMS horizontal distance [m] between the vehicle and the platform over the samples in
    phase ``tracking`` at ``t >= t_from`` [s] (None if there are none)."""
    if t_from is None or not len(records.get("t", [])):
        return None
    t = np.asarray(records["t"], float)
    ph = np.asarray(records["phase"]).astype(str)
    sel = (ph == "tracking") & (t >= t_from - 1e-9)
    if not sel.any():
        return None
    d = np.asarray(records["p"], float)[sel, :2] - np.asarray(records["p_t"], float)[sel, :2]
    return float(np.sqrt(np.mean(np.sum(d * d, axis=1))))


def one_run(config: dict, index: int, seed: int) -> dict:
    """Campaign run: one mission of ``config["cell"]`` from ``seed``.

    ``config``: ``cell`` (a cell of :mod:`.cells`), ``settings`` (:data:`~.cells.MISSION_KEYS`)
    and, for a fault cell, ``phase_times`` (per run index, :func:`~.cells.phase_times` of the
    fault-free run of the same seed, or None).
    """
    cell, s = config["cell"], config["settings"]
    times = (config.get("phase_times") or [None] * (index + 1))[index]
    mission, plant, info = build_mission(cell, s, seed, times)
    res = mission.run(seed, plant=plant)
    m = res.metrics
    out = {k: m.get(k) for k in KEPT_METRICS}
    out["seed"] = int(seed)
    out["phase_times"] = phase_times(m)
    t_track = out["phase_times"]["tracking"]
    out["tracking_error_m"] = tracking_error(res.records, None if t_track is None
                                             else t_track + mission.target_delay)
    out.update(info)
    w = info.get("fault_window_s")
    if w is not None and len(res.records.get("t", [])):
        t = np.asarray(res.records["t"], float)
        k = int(np.searchsorted(t, w[0] - 1e-9))
        out["fault_phase"] = str(res.records["phase"][min(k, len(t) - 1)]) if k < len(t) \
            else None
    else:
        out["fault_phase"] = None
    return out


def _mean(v: list) -> float | None:
    v = [float(x) for x in v if x is not None and math.isfinite(float(x))]
    return float(np.mean(v)) if v else None


def summarize(cell: dict, metrics: list, seeds: list, errors: dict) -> dict:
    """The ``cells`` entry of one cell from its runs (``None`` for a run that raised)."""
    ms = [m for m in metrics if m is not None]
    kinds = Counter(m.get("outcome_kind") for m in ms)
    outcomes = {k: int(kinds.get(k, 0)) for k in OUTCOMES}
    untyped = int(sum(v for k, v in kinds.items() if k not in OUTCOMES)) + len(errors)
    td = [m for m in ms if m.get("contact_vz_mps") is not None]
    vz = [abs(float(m["contact_vz_mps"])) for m in td]
    err = [m.get("touchdown_error_m") for m in td]
    n = len(ms) + len(errors)
    return {
        **cell, "runs": n,
        "success_rate": (sum(bool(m.get("success")) for m in ms) / n) if n else None,
        "successes": int(sum(bool(m.get("success")) for m in ms)),
        "touchdown_error_m_mean": _mean(err),
        "touchdown_error_m_max": max((e for e in err if e is not None), default=None),
        "touchdown_speed_mps_max": max(vz) if vz else None,
        "time_to_land_s_mean": _mean([m.get("t_landed") for m in ms
                                      if m.get("outcome_kind") == "landed"]),
        "tracking_error_m_mean": _mean([m.get("tracking_error_m") for m in ms]),
        "outcomes": outcomes, "untyped": untyped, "failed_runs": len(errors),
        "hard_touchdowns": int(sum(v > 1.0 for v in vz)),
        "abort_reasons": dict(Counter(str(m.get("abort_reason")) for m in ms
                                      if m.get("outcome_kind") == "aborted")),
        "fov_exits": int(sum(m.get("fov_exits") or 0 for m in ms)),
        "fov_recoveries": int(sum(m.get("fov_recoveries") or 0 for m in ms)),
        "fov_exits_airborne": int(sum(m.get("fov_exits_airborne") or 0 for m in ms)),
        "fov_samples_lost_airborne": int(sum(m.get("fov_samples_lost_airborne") or 0
                                             for m in ms)),
        "fault_phases": dict(Counter(str(m.get("fault_phase")) for m in ms
                                     if m.get("fault_applied"))),
        "faults_not_applied": int(sum(cell["fault"] != "none" and not m.get("fault_applied")
                                      for m in ms)),
        "seeds": [int(x) for x in seeds],
    }


def _available(cell: dict) -> str | None:
    """Why the cell cannot run here (None: it can)."""
    needs = cell["plant"] == "rotorpy" or cell["vehicle"] in ROTORPY_ONLY_PARAMS
    if needs and importlib.util.find_spec("rotorpy") is None:
        return ("RotorPy is not installed (pip install \"hmas[interop]\"): the rotorpy plant "
                "and the crazyflie/hummingbird parameters need it")
    return None


def _campaign(cell: dict, settings: dict, cfg: OutdoorConfig, seed: int, store, options,
              times: list | None = None):
    conf = {"cell": cell, "settings": settings}
    if times is not None:
        conf["phase_times"] = times
    return run_campaign(cell_key(cell), one_run, conf, runs=cfg.runs, seed=seed, store=store,
                        options=options, stream=STREAM)


def compute(cfg: OutdoorConfig, ctx: ExperimentContext) -> dict:
    """The whole study for seed ``ctx.seed`` (campaigns into ``ctx.out / "campaign.db"``,
    options ``ctx.campaign``): the ``results.json`` content without ``figures``."""
    seed, store, options = ctx.seed, ctx.out / "campaign.db", ctx.campaign
    c = to_dict(cfg)
    settings = {k: c[k] for k in MISSION_KEYS}
    t0 = time.perf_counter()
    cells, runs, skipped, errors = [], {}, [], {}
    nominal = ([reference_cell()] if cfg.reference else []) + nominal_cells(c)
    faults = fault_cells(c)
    times: dict[str, list] = {}

    def record(cell, res):
        key = cell_key(cell)
        cells.append(summarize(cell, res.metrics, res.seeds, res.errors))
        runs[key] = res.metrics
        if res.errors:
            errors[key] = {str(k): v for k, v in list(res.errors.items())[:3]}

    options = options or CampaignOptions()
    with shared_executor(options):
        for cell in nominal + faults:
            why = _available(cell)
            if why:
                skipped.append({**cell, "reason": why})
                continue
            if cell["fault"] == "none":
                res = _campaign(cell, settings, cfg, seed, store, options)
                if not cell["reference"]:
                    times[condition_key(cell)] = [None if m is None else m["phase_times"]
                                                  for m in res.metrics]
            else:
                res = _campaign(cell, settings, cfg, seed, store, options,
                                times.get(condition_key(cell), [None] * cfg.runs))
            record(cell, res)
    failed = sum(x["failed_runs"] for x in cells)
    return to_jsonable({"seed": int(seed), "config": c, "stream": STREAM, "cells": cells,
                        "runs": runs, "skipped": skipped, "failed_runs": failed,
                        "errors": errors, "wall_time_s": time.perf_counter() - t0})

