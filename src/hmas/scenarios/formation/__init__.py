"""Experiment ``formation``: SA vs MA heterogeneous formation control, Monte Carlo (§2.5).

The §2.5 team from seeded random starts, MA gains fixed, the SA gain tuned to MA's mean ``E_s``
(test ``same_effort``), ``t_s`` (``same_settling``) or ``E2_s`` (``same_effort_squared``);
split into :mod:`.config`, :mod:`.run` and :mod:`.traces` (the recorded runs the figures
read); its figures and comparison rows are :mod:`hmas.report.experiments.formation`'s. See
docs/formation.md.
"""

from __future__ import annotations

from hmas.scenarios.config import to_dict
from hmas.scenarios.formation.config import QUICK, FormationConfig
from hmas.scenarios.formation.run import batch_stats, run_config, run_one
from hmas.scenarios.reference import thesis_values
from hmas.scenarios.registry import ExperimentContext, register_config

__all__ = ["FormationConfig", "QUICK", "THESIS", "batch_stats", "check", "compute", "run",
           "run_config", "run_one"]

THESIS = thesis_values("formation")
"""Table 2.1 as printed (averages over N = 100 runs); stored in the results as ``"thesis"``."""


def compute(c: FormationConfig, ctx: ExperimentContext) -> dict:
    """Run the tests (module docstring) of the checked configuration ``c`` and the recorded
    figure runs (``traces.json``, ``figure_runs.npz``: :func:`.traces.write_traces`); the
    results."""
    from hmas.scenarios.formation.run import run_experiment, team_of
    from hmas.scenarios.formation.traces import write_traces

    seed = int(ctx.seed)
    team = team_of(run_config(c, "SA", 1.0)["scenario"])
    rig = team.check_rigid()  # raises NotRigidError: nothing is run on a flexible graph
    tests, tuning, wall = run_experiment(c, seed, ctx.out / "campaign.db", ctx.campaign)
    g = team.agent_groups()
    results = {
        "runs": c.runs, "seed": seed, "rigidity": rig, "tests": tests, "tuning": tuning,
        "wall_time_s": wall, "config": to_dict(c), "thesis": THESIS,
        "choices": {"ugv": g["ground"].tolist(), "uav": g["aerial"].tolist(),
                    "leader": list(team.leader()), "edges": team.graph.edges.tolist(),
                    "alpha_on": "true bearings of G", "unsettled": "t_s = E_s = None, "
                    "excluded from means, counted in 'unsettled'", "tuning": "MA gains fixed, "
                    "SA k_c tuned on the first n_cal seeds, then refined on all runs"},
    }
    write_traces(c, results, ctx.out)
    return results


EXPERIMENT = register_config(
    "formation", "SA vs MA heterogeneous bearing formation control, Monte Carlo (§2.5)",
    FormationConfig, compute=compute, report=None, quick=QUICK, chapter="2")
check = EXPERIMENT.check
"""``check(config) -> FormationConfig``: the registry entry's check of a ``[formation]`` table
(:func:`hmas.scenarios.config.from_mapping` of :class:`FormationConfig`); raises
:class:`~hmas.errors.InvalidConfigError`."""
run = EXPERIMENT.run
"""Registry ``run``: :func:`compute`, ``results.json`` (:func:`hmas.scenarios.registry.
config_run`; ``hmas reproduce`` then draws the figures from the stored files)."""
