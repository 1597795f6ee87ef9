"""Experiment ``formation_autonomous``: the SA formation law fed by bearing-only
self-localization vs the true-state SA (issue 16; an extension the thesis names in its
Conclusions). Split into :mod:`.config`, :mod:`.run`, :mod:`.figures`, :mod:`.rows`; see
docs/rigidity_mixed.md for the localization law.
"""

from __future__ import annotations

import json

from hmas.scenarios.config import to_dict
from hmas.scenarios.formation_autonomous.config import QUICK, AutonomousConfig
from hmas.scenarios.formation_autonomous.rows import report
from hmas.scenarios.formation_autonomous.run import run_experiment, run_one
from hmas.scenarios.registry import ExperimentContext, register_config

__all__ = ["AutonomousConfig", "QUICK", "check", "report", "run", "run_one"]


def run(ctx: ExperimentContext) -> dict:
    """Check that the network can localize, run the three modes per noise level and the
    team-size study (7 and 20 agents), write ``results.json`` and the figures."""
    from hmas.campaign.store import to_jsonable
    from hmas.scenarios.formation_autonomous.figures import figures, scale_figure
    from hmas.scenarios.formation_autonomous.run import check_localizable, run_scale_study

    c = check(ctx.config)
    seed = int(ctx.seed)
    loc = check_localizable(c)  # NotRigidError: nothing runs on a graph that cannot localize
    metrics = run_experiment(c, seed, ctx.out / "campaign.db", ctx.campaign)
    cfg = to_dict(c)
    results = {"runs": c.runs, "seed": seed, "config": cfg, "localizability": loc,
               "metrics": metrics}
    scen = {k: cfg[k] for k in ("horizon", "dt", "threshold_deg", "k_c", "init_half_width",
                                "yaw0_deg", "min_separation", "iterations", "anchors", "k_d")}
    results["scale_study"] = run_scale_study(c, seed, ctx.out / "campaign.db", ctx.campaign)
    results["figures"] = figures(ctx.out, scen, float(c.sigma_deg[-1]), seed)
    results["figures"] += scale_figure(ctx.out, results["scale_study"],
                                       float(c.scale_sigma_deg))
    (ctx.out / "results.json").write_text(json.dumps(to_jsonable(results), indent=2))
    return results


EXPERIMENT = register_config(
    "formation_autonomous",
    "Self-localized bearing formation control vs true-state SA (extension of ch. 2)",
    AutonomousConfig, run=run, report=report, quick=QUICK, chapter="2")
check = EXPERIMENT.check
"""``check(config) -> AutonomousConfig``: the registry entry's check of a
``[formation_autonomous]`` table (:func:`hmas.scenarios.config.from_mapping` of
:class:`AutonomousConfig`); raises :class:`~hmas.errors.InvalidConfigError`."""
