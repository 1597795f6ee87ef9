"""Experiment ``formation``: SA vs MA heterogeneous formation control, Monte Carlo (§2.5).

The team is :func:`hmas.sim.systems.formation.thesis_team` (4 UGVs on a square, 3 UAVs on a
triangle above; sizes and graph are settings, not printed in the thesis). Each run starts from
an independent uniform position of every agent on ``z = 0`` in ``[-w, w]²`` with yaw uniform in
``±yaw0_deg`` (:func:`~hmas.sim.systems.formation.sample_start`); every measured bearing,
every control period, carries exp-map noise (3.7) of ``σ = 0.5°``. α(t) (2.30) is evaluated on
the true bearings of ``G`` for both controllers; ``t_s`` is the first sample with α < 0.75°
(unsettled runs: ``t_s = E_s = None``, counted and left out of means), ``E_s = ∫_0^{t_s} ‖δ‖dt``
and ``E2_s = ∫_0^{t_s} ‖δ‖²dt``; the UAV (``G_A``) and UGV (``G_G``) parts have their own
settling times.

The MA gains are fixed; the SA gain ``k_c`` is tuned so that the SA mean ``E_s`` (test
``same_effort``), ``t_s`` (``same_settling``) or ``E2_s`` (``same_effort_squared``) matches the
MA mean. SA and MA runs with the same index share their start and noise, so the claims are
decided by paired tests (:mod:`.rows`). Study notes (graph topology and the UAV/UGV ratio,
energy vs gain) are in ``docs/formation.md``.

Split by job: :mod:`.config`, :mod:`.run`, :mod:`.figures`, :mod:`.rows`; registration here.
"""

from __future__ import annotations

import json

from hmas.scenarios.config import from_mapping, to_dict
from hmas.scenarios.formation.config import QUICK, UGV_GRAPHS, FormationConfig
from hmas.scenarios.formation.rows import THESIS, report
from hmas.scenarios.formation.run import batch_stats, run_config, run_one, tune_gain
from hmas.scenarios.registry import Experiment, ExperimentContext, register

__all__ = ["FormationConfig", "QUICK", "THESIS", "UGV_GRAPHS", "batch_stats", "check",
           "report", "run", "run_config", "run_one", "tune_gain"]


def check(config: dict) -> FormationConfig:
    """The checked configuration (:func:`hmas.scenarios.config.from_mapping`)."""
    return from_mapping(FormationConfig, config, "formation")


def run(ctx: ExperimentContext) -> dict:
    """Run the tests (module docstring), write ``results.json`` and the figures."""
    from hmas.scenarios.formation.figures import figures, jsonable
    from hmas.scenarios.formation.run import run_experiment, team_of

    c = check(ctx.config)
    seed = int(ctx.seed)
    team = team_of(run_config(c, "SA", 1.0)["scenario"])
    rig = team.check_rigid()  # raises NotRigidError: nothing is run on a flexible graph
    tests, tuning, wall = run_experiment(c, seed, ctx.out / "campaign.db", ctx.campaign)
    results = {
        "runs": c.runs, "seed": seed, "rigidity": rig, "tests": tests, "tuning": tuning,
        "wall_time_s": wall, "config": to_dict(c), "thesis": THESIS,
        "choices": {
            "ugv": team.agent_groups()["ground"].tolist(),
            "uav": team.agent_groups()["aerial"].tolist(), "leader": list(team.leader()),
            "edges": team.graph.edges.tolist(), "alpha_on": "true bearings of G (all edges)",
            "unsettled": "t_s = E_s = None; excluded from means/medians, counted in 'unsettled'",
            "tuning": ("MA gains fixed; SA k_c tuned on the first n_cal test seeds, then refined "
                       "on all runs"),
        },
    }
    results["figures"] = figures(ctx.out, c, seed, tests)
    (ctx.out / "results.json").write_text(json.dumps(jsonable(results), indent=2))
    return results


register(Experiment(
    name="formation",
    title="SA vs MA heterogeneous bearing formation control, Monte Carlo (§2.5)",
    run=run,
    report=report,
    defaults=to_dict(FormationConfig()),
    quick=QUICK,
    chapter="2",
    check=check,
))
