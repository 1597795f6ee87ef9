"""The runs of the ``landing`` experiment: one pure per-run function and the aggregation.

Campaign runs (one campaign of ``4 + 3 (repeats - 1)`` runs, per-run seeds ``derive_seed(seed,
i)``): 0, 1, 2 the missions of :data:`~hmas.scenarios.landing.config.MISSIONS` (a
:class:`~hmas.sim.systems.landing.LandingMission` each; with ``plant = "rotorpy"`` the
simulation missions fly on :class:`~hmas.interop.rotorpy_adapter.RotorPyPlant`), 3 the decoder
study of Fig. 5.3, then the repeats: run ``4 + j`` is mission ``MISSIONS[j % 3]`` again (the
claims of the report are tested over the repeats; every run has its own seed, so the
experiment missions with and without integral action are paired by repeat index only).
"""

from __future__ import annotations

import json
import math

import numpy as np

from hmas.campaign import run_campaign
from hmas.errors import BackendUnavailableError
from hmas.estimation.landing import decoder_case
from hmas.models.quadrotor import G
from hmas.scenarios.config import from_mapping, to_dict
from hmas.scenarios.landing.config import MISSIONS, LandingConfig
from hmas.sim.systems.landing import LandingMission

__all__ = ["config_of", "decoder_study", "mission_for", "mission_run", "require_rotorpy", "run",
           "run_kind", "TRACE_STRIDE"]

TRACE_STRIDE = 2
"""Every second controller sample is kept in ``results.json`` (figures, media)."""


def config_of(config) -> LandingConfig:
    """The checked :class:`LandingConfig` of a mapping (or the config itself)."""
    return config if isinstance(config, LandingConfig) else \
        from_mapping(LandingConfig, config, "landing")


def mission_for(cfg: LandingConfig, kind: str, vehicle=None) -> LandingMission:
    """The :class:`LandingMission` of one of :data:`MISSIONS` (``vehicle`` replaces the
    kind's vehicle, e.g. the RotorPy one)."""
    sim = kind == "simulation"
    pre = "sim_" if sim else "exp_"
    get = lambda k: getattr(cfg, pre + k)  # noqa: E731
    return LandingMission.preset(
        "simulation" if sim else "experiment", tracking_duration=cfg.tracking_duration,
        target_delay=cfg.target_delay, start=tuple(get("start")), speed=get("speed"),
        rect=(get("rect_x"), get("rect_y")), corner_radius=get("corner_radius"),
        bearing_sigma_deg=get("bearing_sigma_deg"), altitude_sigma=get("altitude_sigma"),
        attitude_sigma_deg=cfg.attitude_sigma_deg, attitude_bias_deg=cfg.attitude_bias_deg,
        dropout_prob=cfg.bearing_dropout_prob, fov_half_angle_deg=cfg.camera_fov_half_angle_deg,
        thrust_mismatch=cfg.thrust_mismatch, integral=kind == "experiment_integral",
        k_integral=cfg.k_integral, plant_dt=cfg.plant_dt, stop_delay=cfg.stop_delay,
        backend=cfg.backend, vehicle=vehicle)


def _mission(cfg: LandingConfig, kind: str, seed: int) -> dict:
    plant = None
    if kind == "simulation" and cfg.plant == "rotorpy":
        from hmas.interop.rotorpy_adapter import rotorpy_metrics, rotorpy_plant

        plant, veh = rotorpy_plant(cfg.rotorpy_vehicle, cfg.rotorpy_k_w, cfg.rotorpy_aero,
                                   cfg.rotorpy_dt)
        res = mission_for(cfg, kind, vehicle=veh).run(seed, plant=plant)
        out = dict(res.metrics)
        out.update(rotorpy_metrics(res, plant, cfg.rotorpy_vehicle, cfg.rotorpy_aero))
    else:
        res = mission_for(cfg, kind).run(seed)
        out = dict(res.metrics)
    out["trace"] = res.trace(TRACE_STRIDE)
    return out


def decoder_study(cases: int, n: int, sigma_deg: float, seed: int,
                  altitude: float = 5.0) -> list[dict]:
    """All Fig. 5.3 cases ``k = 0..cases-1``: UAV at ``(2.5 k, 0, altitude)`` m, ``n``
    bearings each with σ = ``sigma_deg`` [deg] (generator ``default_rng([seed, k])``)."""
    return [decoder_case(2.5 * k, float(altitude), math.radians(sigma_deg), n,
                         np.random.default_rng([seed, k])) for k in range(cases)]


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
    try:
        import rotorpy.vehicles.multirotor  # noqa: F401
    except ModuleNotFoundError as err:
        raise BackendUnavailableError(
            "[landing] plant = 'rotorpy' needs RotorPy: pip install \"hmas[interop]\" (or "
            f"pip install rotorpy); import failed: {err}") from err


def run(ctx) -> dict:
    """Run the three missions and the decoder study through one campaign (4 runs) and write
    ``results.json``."""
    from hmas.scenarios.landing.figures import figures

    cfg = config_of(ctx.config)
    if cfg.plant == "rotorpy":
        require_rotorpy(cfg)  # a clear error before any run, not a failed campaign run
    config = to_dict(cfg)
    runs = len(MISSIONS) + 1 + len(MISSIONS) * (cfg.repeats - 1)
    res = run_campaign("landing", mission_run, config, runs=runs, seed=ctx.seed,
                       store=ctx.out / "campaign.db", options=ctx.campaign)
    results: dict = {"seed": int(ctx.seed), "config": config}
    for i, kind in enumerate(MISSIONS):
        m = res.metrics[i]
        if m is not None:
            m = dict(m)
            mass = m["mass_kg"] if m.get("plant") == "rotorpy" else \
                mission_for(cfg, kind).vehicle.mass
            m["hover_thrust_n"] = float(mass) * G
        results[kind] = m
    rep: dict = {k: [] for k in MISSIONS}
    for i in range(len(MISSIONS) + 1, runs):
        rep[run_kind(i)].append(res.metrics[i])
    results["repeats"] = rep
    dm = res.metrics[3]
    results["decoder_study"] = dm["decoder_study"] if dm else []
    results["errors"] = {str(k): str(v) for k, v in (res.errors or {}).items()} \
        if isinstance(res.errors, dict) else [str(e) for e in (res.errors or [])]
    results["failed_runs"] = sum(m is None for m in res.metrics)
    results["figures"] = [p.name for p in figures(results, ctx.out)]
    (ctx.out / "results.json").write_text(json.dumps(results, indent=1))
    return results
