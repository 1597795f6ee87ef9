"""The cells of the ``landing_outdoor`` study and the mission of one run.

A *cell* is one condition, a plain dict (stored in ``results.json``)::

    {"plant", "vehicle", "wind_mps", "gust_mps", "path", "platform_speed_mps", "fault",
     "reference", "controller"}

plus, on RotorPy cells only, ``"rotorpy_integrator"`` (the study's setting, see
:data:`hmas.interop.rotorpy_adapter.ROTORPY_INTEGRATORS`): it changes the RotorPy plant's
trajectories, so it is part of those cells' campaign configuration, and changing it re-runs
the RotorPy cells only (the hmas-plant cells' stored runs stay valid);

* the nominal grid: every plant x vehicle x wind x (line speeds, circle speeds), ``fault =
  "none"``;
* the fault cells: every plant x vehicle x fault, at the fault condition (``fault_wind_mps``,
  ``fault_path`` at ``fault_speed_mps``); the nominal cell of that condition is always in the
  grid (added if the grid lacks it), because a timed fault is placed from it (below);
* the reference: the thesis conditions (:meth:`LandingMission.thesis_simulation`: IRIS, hmas
  plant without drag or wind, platform on the rounded rectangle at 1.2 m/s, 0.5° and 1 cm
  sensors, the thesis controller).

Timed faults start in a given supervisor phase. Faults draw nothing from the noise generators,
so a faulted run is the fault-free run of the same seed up to the fault's start: the phase
start times of the fault-free run of the same seed (``phase_times``) place the fault exactly
in its phase (:func:`fault_settings`). The phase the fault actually started in is read back
from the faulted run and stored (``fault_phase``).
"""

from __future__ import annotations

import math
from dataclasses import replace
from typing import Any

import numpy as np

from hmas.scenarios.landing_outdoor.config import FAULT_KINDS, IRIS_AERO, PHASE_FAULTS

__all__ = ["nominal_cells", "fault_cells", "reference_cell", "fault_names", "cell_key",
           "condition_key", "fault_settings", "phase_times", "PHASE_OFFSET_S", "camera_start",
           "CAMERA_START_FRACTION",
           "MISSION_KEYS", "build_mission", "ThrustScaledPlant"]

PHASE_OFFSET_S = {"takeoff": 0.5, "approach": 0.2, "tracking": 2.0, "landing": 0.5}
"""A timed fault starts this long after its phase starts [s] (tracking: 1 s after the platform
started moving, ``target_delay`` being 1 s)."""

MISSION_KEYS = ("gust_fraction", "wind_direction_deg", "circle_radius_m", "bearing_sigma_deg",
                "altitude_sigma_m", "camera_fov_half_angle_deg", "fov_constraint",
                "tracking_duration_s", "t_max_s", "dropout_durations_s", "altitude_dropout_s",
                "nan_burst_s",
                "outlier_s", "bearing_outlier_deg", "altitude_outlier_m", "spike_accel_mps2",
                "spike_duration_s", "mass_change", "thrust_change", "reference_tracking_s",
                "plant_dt", "rotorpy_k_w", "backend")
"""Settings a run reads (the campaign's configuration: the cell lists are not part of it, so
adding a cell does not invalidate the stored runs of the others)."""


def _cell(plant: str, vehicle: str, wind: float, gust: float, path: str, speed: float,
          fault: str = "none", reference: bool = False) -> dict:
    return {"plant": plant, "vehicle": vehicle, "wind_mps": float(wind),
            "gust_mps": float(gust), "path": path, "platform_speed_mps": float(speed),
            "fault": fault, "reference": bool(reference),
            "controller": "thesis" if reference else "outdoor"}


def _with_integrator(cells: list[dict], c: dict) -> list[dict]:
    """``cells`` with ``rotorpy_integrator`` (from ``c``, default ``"rk45"``) on the RotorPy
    ones."""
    integ = c.get("rotorpy_integrator", "rk45")
    return [{**x, "rotorpy_integrator": integ} if x["plant"] == "rotorpy" else x
            for x in cells]


def _pairs(c: dict) -> list[tuple[str, str]]:
    return [(p, v) for p in c["plants"] for v in c["vehicles"]
            if not (p == "rotorpy" and v == "iris")]


def nominal_cells(c: dict) -> list[dict]:
    """The fault-free grid of the configuration ``c`` (plus the fault condition, if any fault
    cell needs it and the grid lacks it)."""
    g = c["gust_fraction"]
    paths = [("straight", s) for s in c["line_speeds_mps"]] + \
            [("circle", s) for s in c["circle_speeds_mps"]]
    out = [_cell(p, v, w, g * w, path, s) for p, v in _pairs(c) for w in c["winds_mps"]
           for path, s in paths]
    out = _with_integrator(out, c)
    if c["faults"]:
        keys = {condition_key(x) for x in out}
        for p, v in _pairs(c):
            x = _cell(p, v, c["fault_wind_mps"], g * c["fault_wind_mps"], c["fault_path"],
                      c["fault_speed_mps"])
            if condition_key(x) not in keys:
                out += _with_integrator([x], c)
    return out


def fault_names(c: dict) -> list[str]:
    """The fault cells' ``fault`` labels: ``<kind>`` or, for bearing dropouts,
    ``<kind>_<duration>s``."""
    out = []
    for kind in FAULT_KINDS:
        if kind not in c["faults"]:
            continue
        if kind in PHASE_FAULTS:
            out += [f"{kind}_{d:g}s" for d in c["dropout_durations_s"]]
        else:
            out.append(kind)
    return out


def fault_cells(c: dict) -> list[dict]:
    """Every plant x vehicle x fault at the fault condition."""
    w = c["fault_wind_mps"]
    return _with_integrator(
        [_cell(p, v, w, c["gust_fraction"] * w, c["fault_path"], c["fault_speed_mps"], f)
         for p, v in _pairs(c) for f in fault_names(c)], c)


def reference_cell() -> dict:
    """The thesis conditions (§5.4.4)."""
    return _cell("hmas", "iris", 0.0, 0.0, "rounded_rectangle", 1.2, reference=True)


def condition_key(cell: dict) -> str:
    """The cell's condition without its fault."""
    return (f"{cell['plant']}/{cell['vehicle']}/wind{cell['wind_mps']:g}/"
            f"{cell['path']}{cell['platform_speed_mps']:g}")


def cell_key(cell: dict) -> str:
    """Campaign name of the cell."""
    if cell["reference"]:
        return "landing_outdoor/reference"
    return f"landing_outdoor/{condition_key(cell)}/{cell['fault']}"


def phase_times(metrics: dict) -> dict:
    """Start time [s] of every phase of one run (None: not reached), from its transitions."""
    out: dict[str, float | None] = {"takeoff": 0.0, "approach": None, "tracking": None,
                                    "landing": None}
    for t, _, new in metrics.get("transitions", []):
        if new in out and out[new] is None:
            out[new] = float(t)
    return out


def _kind(fault: str) -> tuple[str, float | None]:
    for k in PHASE_FAULTS:
        if fault.startswith(k + "_") and fault.endswith("s"):
            return k, float(fault[len(k) + 1:-1])
    return fault, None


def _phase_of(kind: str) -> str | None:
    if kind in PHASE_FAULTS:
        return kind.rsplit("_", 1)[1]
    if kind.endswith("_tracking") or kind in ("nan_bearing", "outlier_bearing"):
        return "tracking"
    if kind.endswith("_landing") or kind in ("nan_altitude", "outlier_altitude"):
        return "landing"
    return None


def fault_settings(fault: str, s: dict, times: dict | None, target_delay: float,
                   heading: tuple = (0.0, 1.0)) -> tuple[dict, dict]:
    """Mission keywords of ``fault`` and what is stored about it.

    Parameters
    ----------
    fault : str
        A label of :func:`fault_names` or ``"none"``.
    s : dict
        The run's settings (:data:`MISSION_KEYS`).
    times : dict or None
        :func:`phase_times` of the fault-free run of the same seed (timed faults only).
    target_delay : float
        The platform starts this long after tracking starts [s].
    heading : (2,)
        Direction of the acceleration spike (world frame, unit).

    Returns
    -------
    (kwargs, info)
        ``kwargs``: ``bearing_dropouts``, ``altitude_dropouts``, ``bearing_corrupt``,
        ``altitude_corrupt``, ``spikes`` (path, [s] after the platform starts), ``mass``,
        ``thrust`` (factors of the true vehicle); ``info``: ``fault_applied``,
        ``fault_window_s`` ([t0, t1] or None), ``fault_planned_phase``.
    """
    kw: dict[str, Any] = {"bearing_dropouts": (), "altitude_dropouts": (),
                          "bearing_corrupt": (), "altitude_corrupt": (), "spikes": (),
                          "mass": 1.0, "thrust": 1.0}
    info: dict[str, Any] = {"fault_applied": fault != "none", "fault_window_s": None,
                            "fault_planned_phase": None}
    if fault == "none":
        return kw, info
    kind, dur = _kind(fault)
    if kind == "mass_plus":
        return {**kw, "mass": 1.0 + s["mass_change"]}, info
    if kind == "mass_minus":
        return {**kw, "mass": 1.0 - s["mass_change"]}, info
    if kind == "thrust_plus":
        return {**kw, "thrust": 1.0 + s["thrust_change"]}, info
    if kind == "thrust_minus":
        return {**kw, "thrust": 1.0 - s["thrust_change"]}, info
    phase = _phase_of(kind)
    info["fault_planned_phase"] = phase
    t_p = None if times is None else times.get(phase)
    if t_p is None:  # the fault-free run never reached the phase: nor does the faulted one
        info["fault_applied"] = False
        return kw, info
    t0 = float(t_p) + PHASE_OFFSET_S[phase]
    if kind in PHASE_FAULTS:
        d = float(dur)
        kw["bearing_dropouts"] = ((t0, t0 + d),)
    elif kind.startswith("altitude_dropout"):
        d = s["altitude_dropout_s"]
        kw["altitude_dropouts"] = ((t0, t0 + d),)
    elif kind == "nan_bearing":
        d = s["nan_burst_s"]
        kw["bearing_corrupt"] = ((t0, t0 + d, math.nan),)
    elif kind == "nan_altitude":
        d = s["nan_burst_s"]
        kw["altitude_corrupt"] = ((t0, t0 + d, math.nan),)
    elif kind == "outlier_bearing":
        d = s["outlier_s"]
        kw["bearing_corrupt"] = ((t0, t0 + d, math.radians(s["bearing_outlier_deg"])),)
    elif kind == "outlier_altitude":
        d = s["outlier_s"]
        kw["altitude_corrupt"] = ((t0, t0 + d, s["altitude_outlier_m"]),)
    else:  # spike_tracking / spike_landing: path time from the platform's start
        d = 2.0 * s["spike_duration_s"]
        tau = t0 - (float(times["tracking"]) + target_delay)
        a = s["spike_accel_mps2"]
        kw["spikes"] = ((max(tau, 0.0), s["spike_duration_s"], a * heading[0],
                         a * heading[1]),)
    info["fault_window_s"] = [t0, t0 + d]
    return kw, info


class ThrustScaledPlant:
    """A plant taking the landing command whose rotors deliver ``factor`` times the commanded
    collective thrust (a thrust-coefficient fault on RotorPy, whose ``cmd_ctbr`` allocation
    uses the true coefficient and would hide a changed one).

    Build the inner plant with its thrust (and yaw moment) coefficient multiplied by
    ``factor``: the commanded thrust is multiplied too, so the rotor speeds are those the
    nominal allocation gives and the thrust (and its limit) is ``factor`` times the nominal;
    the body torques of RotorPy's rate loop stay as it commands them.
    """

    def __init__(self, plant: Any, factor: float) -> None:
        self.plant = plant
        self.factor = float(factor)
        self.dt = plant.dt
        self.name = getattr(plant, "name", "plant")

    def step(self, x: np.ndarray, u: Any, t: float) -> np.ndarray:
        """One step of the inner plant with ``u.thrust_n`` scaled by ``factor``."""
        return self.plant.step(x, replace(u, thrust_n=float(u.thrust_n) * self.factor), t)


def _vehicle(name: str, plant: str, s: dict, mass: float, thrust: float, wind: Any,
             integrator: str = "rk45"):
    """``(controller vehicle, true vehicle or None, aero or None, plant or None, drag of the
    controller's model)``."""
    from hmas.models.quadrotor import AeroParams, iris

    if name == "iris":
        veh = iris()
        true = veh.scaled(k_t=thrust, k_m=thrust, mass=mass) if (mass, thrust) != (1, 1) \
            else None
        aero = AeroParams(**IRIS_AERO)
        return veh, true, aero, None, aero
    from hmas.interop.rotorpy_adapter import (
        RotorPyPlant,
        quadrotor_params_from_rotorpy,
        rotorpy_params,
    )

    qp = rotorpy_params(name)
    veh = quadrotor_params_from_rotorpy(qp, name)
    if plant == "hmas":
        true = veh.scaled(k_t=thrust, k_m=thrust, mass=mass) if (mass, thrust) != (1, 1) \
            else None
        aero = AeroParams.from_rotorpy(qp)
        return veh, true, aero, None, aero
    model = AeroParams.from_rotorpy(qp)  # the nominal vehicle's drag, for the controller
    qp["k_w"] = float(s["rotorpy_k_w"])
    qp["mass"] = float(qp["mass"]) * mass
    qp["k_eta"] = float(qp["k_eta"]) * thrust
    qp["k_m"] = float(qp["k_m"]) * thrust
    rp = RotorPyPlant(qp, aero=True, dt=s["plant_dt"], wind=wind,
                      integrator=integrator)
    return veh, None, None, (ThrustScaledPlant(rp, thrust) if thrust != 1.0 else rp), model


def build_mission(cell: dict, s: dict, seed: int, times: dict | None = None):
    """``(mission, plant or None, fault info)`` of one run of ``cell`` with settings ``s``
    (:data:`MISSION_KEYS`) and ``seed``; the gusts are drawn from a generator of ``seed``
    (stream 1 of its :class:`numpy.random.SeedSequence`)."""
    from hmas.models.quadrotor import GustWind
    from hmas.models.target import make_path
    from hmas.sim.systems.landing import LandingMission

    if cell["reference"]:
        m = LandingMission.thesis_simulation(tracking_duration=s["reference_tracking_s"],
                                             backend=s["backend"])
        return m, None, {"fault_applied": False, "fault_window_s": None,
                         "fault_planned_phase": None}
    target_delay = 1.0
    th = math.radians(s["wind_direction_deg"])
    wind = None
    if cell["wind_mps"] > 0:
        rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(1,)))
        wind = GustWind([cell["wind_mps"] * math.cos(th), cell["wind_mps"] * math.sin(th), 0.0],
                        cell["gust_mps"], rng)
    kw, info = fault_settings(cell["fault"], s, times, target_delay)
    veh, true, aero, plant, model = _vehicle(cell["vehicle"], cell["plant"], s, kw["mass"],
                                             kw["thrust"], wind,
                                             cell.get("rotorpy_integrator", "rk45"))
    extra = {"radius": s["circle_radius_m"]} if cell["path"] == "circle" else {}
    start = camera_start(s["camera_fov_half_angle_deg"])
    more = {} if start is None else {"start": start}
    path = make_path(cell["path"], speed=cell["platform_speed_mps"], ramp_s=2.0,
                     spikes=kw["spikes"], **extra)
    m = LandingMission.outdoor(
        veh, path, wind=wind if plant is None else None, aero=aero,
        bearing_sigma_deg=s["bearing_sigma_deg"], altitude_sigma=s["altitude_sigma_m"],
        tracking_duration=s["tracking_duration_s"], target_delay=target_delay,
        plant_vehicle=true, bearing_dropouts=kw["bearing_dropouts"],
        altitude_dropouts=kw["altitude_dropouts"], bearing_corrupt=kw["bearing_corrupt"],
        altitude_corrupt=kw["altitude_corrupt"],
        camera_fov_half_angle_deg=s["camera_fov_half_angle_deg"],
        fov_constraint=bool(s.get("fov_constraint", False)), plant_dt=s["plant_dt"],
        t_max=s["t_max_s"], backend=s["backend"], model_aero=model, **more)
    return m, plant, info


CAMERA_START_FRACTION = 0.5
"""With a camera, the start's distance from the platform is at most this fraction of the
camera footprint's radius at the tracking altitude (:func:`camera_start`)."""


def camera_start(fov_half_angle_deg: float) -> tuple[float, float] | None:
    """The start ``(x, y)`` [m] of a mission with a camera of half angle
    ``fov_half_angle_deg`` [deg]: :meth:`LandingMission.outdoor`'s default start
    (:data:`~hmas.sim.systems.landing.OUTDOOR_START`, ``(-1.5, -1.0)``), pulled in along the
    same direction to at most
    :data:`CAMERA_START_FRACTION` of the footprint radius ``z_track tan(α)`` (the default
    start, 1.8 m off, is 42° off the nadir at the 2 m tracking altitude: outside a 30° camera
    the platform is never seen, and every mission of such a cell ended ``aborted: estimate
    lost``, measured). None without a camera (0) or when the default start is inside."""
    from hmas.control.landing.supervisor import SupervisorConfig
    from hmas.sim.systems.landing import OUTDOOR_START

    if fov_half_angle_deg <= 0:
        return None
    x, y = OUTDOOR_START
    r = CAMERA_START_FRACTION * SupervisorConfig().z_track * math.tan(
        math.radians(fov_half_angle_deg))
    d = math.hypot(x, y)
    if d <= r:
        return None
    return (x * r / d, y * r / d)
