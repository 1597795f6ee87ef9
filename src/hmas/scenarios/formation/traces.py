"""The recorded runs of ``formation`` that its figures and ``hmas media`` read: run 0 of each
controller at the same-effort gains (recorded) and the first ``figure_runs`` runs' α(t).

Written by the experiment's ``run`` beside ``results.json``, so the figures
(:mod:`hmas.report.experiments.formation`) are drawn from stored files only:

``traces.json``
    Run 0 of SA and MA thinned to at most 200 samples
    (:func:`hmas.sim.systems.formation_runs.trace`), the graph, the reference and the kinds.
``figure_runs.npz``
    At full rate: ``planar`` (n,) bool; per controller ``C`` in SA, MA: ``C_positions``
    (T, n, 3) [m] and ``C_t_s`` [s] (NaN: unsettled) of run 0, and ``C_time_i`` (T_i,) [s],
    ``C_alpha_i`` (T_i,) [rad] of runs ``i < figure_runs``.
"""

from __future__ import annotations

import io
import json
import math
from pathlib import Path

import numpy as np

from hmas.campaign import derive_seed
from hmas.campaign.store import to_jsonable, write_atomic
from hmas.scenarios.formation.config import FormationConfig
from hmas.scenarios.formation.run import run_config, simulate_run, team_of
from hmas.sim.systems.formation_runs import trace

__all__ = ["FIGURE_RUNS", "write_traces"]

FIGURE_RUNS = "figure_runs.npz"
"""File name of the full-rate figure runs."""


def write_traces(c: FormationConfig, results: dict, out: Path) -> None:
    """Simulate the recorded runs (module docstring) with the same-effort SA gain of
    ``results`` and write ``traces.json`` and :data:`FIGURE_RUNS` into ``out`` (each atomically,
    :func:`hmas.campaign.store.write_atomic`)."""
    seed, k_sa = results["seed"], results["tests"]["same_effort"]["SA"]["gain"]
    team = team_of(run_config(c, "SA", k_sa)["scenario"])
    gains = {"SA": k_sa, "MA": 1.0}
    arrays: dict = {"planar": np.asarray(team.planar, dtype=bool)}
    traces: dict = {"edges": team.graph.edges.tolist(), "ugv_graph": c.ugv_graph,
                    "reference": team.desired.positions.tolist(), "kinds": list(team.kinds)}
    for which, gain in gains.items():
        res = simulate_run(run_config(c, which, gain), derive_seed(seed, 0, 0), record=True)[0]
        traces[which] = trace(res, 200)
        arrays |= {f"{which}_positions": res.positions,
                   f"{which}_t_s": math.nan if res.t_s is None else float(res.t_s)}
        for i in range(int(c.figure_runs)):
            r = res if i == 0 else simulate_run(run_config(c, which, gain),
                                                derive_seed(seed, i, 0))[0]
            arrays |= {f"{which}_time_{i}": r.time, f"{which}_alpha_{i}": r.alpha}
    buf = io.BytesIO()
    np.savez(buf, **arrays)
    write_atomic(out / "traces.json", json.dumps(to_jsonable(traces)))
    write_atomic(out / FIGURE_RUNS, buf.getvalue())
