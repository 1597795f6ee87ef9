"""Experiment ``formation_autonomous``: the SA formation law fed by bearing-only
self-localization vs the true-state SA (issue 16; an extension the thesis names in its
Conclusions). Split into :mod:`.config` and :mod:`.run`; its figures and comparison rows are
:mod:`hmas.report.experiments.formation_autonomous`'s. See docs/rigidity_mixed.md for the
localization law.
"""

from __future__ import annotations

from hmas.scenarios.config import to_dict
from hmas.scenarios.formation_autonomous.config import QUICK, AutonomousConfig
from hmas.scenarios.formation_autonomous.run import SCENARIO_KEYS, run_experiment, run_one
from hmas.scenarios.registry import ExperimentContext, register_config, write_results

__all__ = ["AutonomousConfig", "QUICK", "SCENARIO_KEYS", "check", "compute", "run", "run_one",
           "traces"]

def compute(c: AutonomousConfig, ctx: ExperimentContext) -> dict:
    """Check that the network can localize, run the three modes per noise level and the
    team-size study (7 and 20 agents); write ``traces.json`` (run 0 of ``true`` and
    ``estimated`` at the largest noise, for the figures) and return the results (without
    ``figures``)."""
    from hmas.scenarios.formation_autonomous.run import check_localizable, run_scale_study

    seed = int(ctx.seed)
    loc = check_localizable(c)  # NotRigidError: nothing runs on a graph that cannot localize
    metrics = run_experiment(c, seed, ctx.out / "campaign.db", ctx.campaign)
    cfg = to_dict(c)
    results = {"runs": c.runs, "seed": seed, "config": cfg, "localizability": loc,
               "metrics": metrics}
    results["scale_study"] = run_scale_study(c, seed, ctx.out / "campaign.db", ctx.campaign)
    write_results(ctx.out, traces(cfg, seed), indent=None, name="traces.json")
    return results


def traces(cfg: dict, seed: int) -> dict:
    """Run 0 (seed ``derive_seed(seed, 0, 0)``) of modes ``true`` and ``estimated`` at the
    largest ``sigma_deg`` of the configuration ``cfg``: per mode ``alpha`` [rad] per step and
    ``loc_error_m`` (max ‖p̂ - p‖ [m] per step; ``None`` without a localizer)."""
    from hmas.campaign import derive_seed
    from hmas.scenarios.formation_autonomous.run import simulate_one

    scen, sigma = {k: cfg[k] for k in SCENARIO_KEYS}, float(cfg["sigma_deg"][-1])
    out: dict = {"seed": derive_seed(seed, 0, 0), "sigma_deg": sigma}
    for mode in ("true", "estimated"):
        res, loc = simulate_one({"mode": mode, "sigma_deg": sigma, "scenario": scen},
                                out["seed"])
        out[mode] = {"alpha": res.alpha, "loc_error_m": None if loc is None else loc.errors}
    return out


EXPERIMENT = register_config(
    "formation_autonomous",
    "Self-localized bearing formation control vs true-state SA (extension of ch. 2)",
    AutonomousConfig, compute=compute, report=None, quick=QUICK, chapter="2")
check = EXPERIMENT.check
"""``check(config) -> AutonomousConfig``: the registry entry's check of a
``[formation_autonomous]`` table (:func:`hmas.scenarios.config.from_mapping` of
:class:`AutonomousConfig`); raises :class:`~hmas.errors.InvalidConfigError`."""
run = EXPERIMENT.run
"""``run(ctx) -> results``: the registry entry's ``run`` (check, :func:`compute`,
``results.json``; ``hmas reproduce`` then draws the figures)."""
