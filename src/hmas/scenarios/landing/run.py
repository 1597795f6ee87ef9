"""The runs of the ``landing`` experiment: one pure per-run function and the aggregation.

One campaign of ``4 + 3 (repeats - 1)`` runs (seeds ``derive_seed(seed, i)``, see
:func:`run_kind`): runs 0-2 the :data:`MISSIONS` (a :class:`LandingMission` each; with ``plant
= "rotorpy"`` the simulation ones fly on :class:`~hmas.interop.rotorpy_adapter.RotorPyPlant`),
run 3 the decoder study of Fig. 5.3, runs ``4 + j`` the repeats of ``MISSIONS[j % 3]``.
"""

from __future__ import annotations

from hmas.campaign import run_campaign
from hmas.estimation.landing import decoder_study
from hmas.models.quadrotor import G
from hmas.scenarios.config import from_mapping, to_dict
from hmas.scenarios.landing.config import MISSIONS, LandingConfig
from hmas.sim.systems.landing import LandingMission

__all__ = ["compute", "config_of", "mission_for", "mission_run", "require_rotorpy",
           "run_kind", "TRACE_STRIDE"]

TRACE_STRIDE = 2
"""Every second controller sample is kept in ``results.json`` (figures, media)."""


def config_of(config) -> LandingConfig:
    """The checked :class:`LandingConfig` of a mapping (or the config itself)."""
    return config if isinstance(config, LandingConfig) else \
        from_mapping(LandingConfig, config, "landing")


_COMMON = ("tracking_duration", "target_delay", "attitude_sigma_deg", "attitude_bias_deg",
           "bearing_dropout_prob", "camera_fov_half_angle_deg", "thrust_mismatch",
           "k_integral", "plant_dt", "stop_delay", "backend")


def mission_for(cfg: LandingConfig, kind: str, vehicle=None) -> LandingMission:
    """The :class:`LandingMission` of one of :data:`MISSIONS` (``sim_*`` / ``exp_*`` settings
    of its kind and the common ones); ``vehicle`` replaces the kind's (e.g. RotorPy's)."""
    pre = "sim_" if kind == "simulation" else "exp_"
    d = to_dict(cfg)
    return LandingMission.preset(
        "simulation" if pre == "sim_" else "experiment", vehicle=vehicle,
        integral=kind == "experiment_integral", touchdown=cfg.touchdown_rule,
        **{k: d[k] for k in _COMMON},
        **{k[len(pre):]: v for k, v in d.items() if k.startswith(pre)})


def _mission(cfg: LandingConfig, kind: str, seed: int) -> dict:
    if kind != "simulation" or cfg.plant != "rotorpy":
        res = mission_for(cfg, kind).run(seed)
        return {**res.metrics, "trace": res.trace(TRACE_STRIDE)}
    from hmas.interop.rotorpy_adapter import rotorpy_metrics, rotorpy_plant

    plant, veh = rotorpy_plant(cfg.rotorpy_vehicle, cfg.rotorpy_k_w, cfg.rotorpy_aero,
                               cfg.rotorpy_dt)
    res = mission_for(cfg, kind, vehicle=veh).run(seed, plant=plant)
    return {**res.metrics, **rotorpy_metrics(res, plant, cfg.rotorpy_vehicle, cfg.rotorpy_aero),
            "trace": res.trace(TRACE_STRIDE)}


def run_kind(run_index: int) -> str:
    """What campaign run ``run_index`` is: a mission kind or ``"decoder_study"``."""
    if run_index < len(MISSIONS):
        return MISSIONS[run_index]
    if run_index == len(MISSIONS):
        return "decoder_study"
    return MISSIONS[(run_index - len(MISSIONS) - 1) % len(MISSIONS)]


def mission_run(config: dict, run_index: int, seed: int) -> dict:
    """Campaign function ``(config, run_index, seed) -> metrics`` (see :func:`run_kind`);
    repeats keep no trace."""
    cfg = config_of(config)
    kind = run_kind(run_index)
    if kind != "decoder_study":
        out = _mission(cfg, kind, seed)
        if run_index > len(MISSIONS):
            del out["trace"]
        return out
    return {"decoder_study": decoder_study(cfg.decoder_cases, cfg.decoder_samples,
                                           cfg.decoder_sigma_deg, seed, cfg.decoder_altitude)}


def require_rotorpy(cfg: LandingConfig) -> None:
    """Raise :class:`~hmas.errors.BackendUnavailableError` (with the install command) when
    RotorPy is not importable."""
    from hmas.interop.rotorpy_adapter import rotorpy_params

    rotorpy_params(cfg.rotorpy_vehicle)


def compute(cfg: LandingConfig, ctx) -> dict:
    """Run the missions, their repeats and the decoder study of the checked ``cfg`` through
    one campaign (store ``ctx.out / "campaign.db"``); the results (without ``figures``)."""
    if cfg.plant == "rotorpy":
        require_rotorpy(cfg)  # a clear error before any run, not a failed campaign run
    config, runs = to_dict(cfg), len(MISSIONS) + 1 + len(MISSIONS) * (cfg.repeats - 1)
    res = run_campaign("landing", mission_run, config, runs=runs, seed=ctx.seed,
                       store=ctx.out / "campaign.db", options=ctx.campaign)
    results: dict = {"seed": int(ctx.seed), "config": config, "repeats": {k: [] for k in MISSIONS}}
    for i, m in enumerate(res.metrics):
        kind = run_kind(i)
        if i > len(MISSIONS):
            results["repeats"][kind].append(m)
        elif kind == "decoder_study":
            results[kind] = m["decoder_study"] if m else []
        else:
            mass = None if m is None else m.get("mass_kg", mission_for(cfg, kind).vehicle.mass)
            results[kind] = None if m is None else {**m, "hover_thrust_n": float(mass) * G}
    results["errors"] = {str(k): str(v) for k, v in (res.errors or {}).items()} \
        if isinstance(res.errors, dict) else [str(e) for e in (res.errors or [])]
    results["failed_runs"] = sum(m is None for m in res.metrics)
    return results
