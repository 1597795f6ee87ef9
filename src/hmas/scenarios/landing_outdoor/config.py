"""Configuration of the ``landing_outdoor`` experiment (issue 14, beyond chapter 5).

:class:`OutdoorConfig` is the ``[landing_outdoor]`` table of ``hmas reproduce --config``. The
defaults are the issue's full study (at least 20 seeds a cell); :data:`QUICK` is the
``--quick`` size.
"""

from __future__ import annotations

from dataclasses import dataclass

from hmas.control.landing import LandingControllerConfig
from hmas.errors import InvalidConfigError
from hmas.interop.rotorpy_adapter import ROTORPY_INTEGRATORS
from hmas.scenarios.config import MAX_RUNS, setting

__all__ = ["OutdoorConfig", "QUICK", "STREAM", "PLANTS", "VEHICLES", "ROTORPY_ONLY_PARAMS",
           "PHASES", "FAULT_KINDS", "PHASE_FAULTS", "IRIS_AERO", "MIN_RUNS_FOR_TARGETS"]

STREAM = 14
"""``derive_seed`` stream of this experiment (every cell uses the same per-run seeds: run ``i``
of every cell shares its sensor noise and gusts, common random numbers)."""

PLANTS = ("hmas", "rotorpy")
"""``hmas``: this library's quadrotor with drag (:class:`~hmas.models.quadrotor.AeroParams`)
and wind; ``rotorpy``: RotorPy's ``Multirotor`` with its aerodynamics and wind."""

VEHICLES = ("crazyflie", "hummingbird", "iris")
"""``crazyflie`` (30 g) and ``hummingbird`` (0.5 kg): RotorPy's parameter sets with their rotor
drag, on either plant; ``iris`` (1.5 kg, the thesis' simulated vehicle): hmas plant only, with
:data:`IRIS_AERO`."""

ROTORPY_ONLY_PARAMS = ("crazyflie", "hummingbird")
"""Vehicles whose parameters come from RotorPy (the study needs RotorPy installed for them)."""

IRIS_AERO = {"k_d": 3.57e-4, "k_z": 6.96e-4, "c_d": (0.005, 0.005, 0.01)}
"""Drag of the 1.5 kg IRIS on the hmas plant: the hummingbird's rotor drag and induced inflow
per unit rotor speed scaled by the mass ratio (3x) and a small parasitic drag (the IRIS model
of the thesis has none; chosen here)."""

PHASES = ("takeoff", "approach", "tracking", "landing")
"""Supervisor phases a timed fault may start in."""

PHASE_FAULTS = tuple(f"bearing_dropout_{p}" for p in PHASES)
"""Bearing dropouts starting in each phase; one cell per duration of ``dropout_durations_s``."""

FAULT_KINDS = PHASE_FAULTS + (
    "altitude_dropout_tracking", "altitude_dropout_landing",
    "nan_bearing", "nan_altitude", "outlier_bearing", "outlier_altitude",
    "spike_tracking", "spike_landing",
    "mass_plus", "mass_minus", "thrust_plus", "thrust_minus",
)
"""Every fault kind (see :func:`hmas.scenarios.landing_outdoor.cells.fault_settings`)."""

MIN_RUNS_FOR_TARGETS = 20
"""Issue 14 states its targets for at least this many seeds a cell; with fewer the claim rows
are shown but not counted."""

_POS = {"minimum": 0.0, "exclusive_minimum": True}
_TS = LandingControllerConfig().Ts


@dataclass(frozen=True)
class OutdoorConfig:
    """``[landing_outdoor]``: the outdoor landing study (cells over plant x vehicle x wind x
    platform path and speed, and fault cells)."""

    runs: int = setting(20, minimum=2, maximum=MAX_RUNS,
                        doc="seeds per cell (issue 14: >= 20)")
    plants: list = setting(list(PLANTS), item_choices=PLANTS, doc="plants")
    vehicles: list = setting(list(VEHICLES), item_choices=VEHICLES,
                             doc="vehicles (iris: hmas plant only)")
    winds_mps: list = setting([0.0, 2.0, 4.0], minimum=0.0, maximum=15.0,
                              doc="mean wind speeds [m/s]")
    gust_fraction: float = setting(0.25, minimum=0.0, maximum=1.0,
                                   doc="gust standard deviation / mean wind [-]")
    wind_direction_deg: float = setting(90.0, minimum=-180.0, maximum=180.0,
                                        doc="direction the air moves to, from +x [deg] (90: "
                                            "across the line path)")
    line_speeds_mps: list = setting([1.0, 2.0, 3.0], **_POS, maximum=10.0,
                                    doc="platform speeds on the straight line [m/s]")
    circle_speeds_mps: list = setting([1.0, 1.5], **_POS, maximum=10.0,
                                      doc="platform speeds on the circle [m/s]")
    circle_radius_m: float = setting(3.0, **_POS, doc="circle radius [m]")
    bearing_sigma_deg: float = setting(1.0, **_POS, maximum=30.0, doc="bearing noise [deg]")
    altitude_sigma_m: float = setting(0.02, **_POS, maximum=1.0, doc="altitude noise [m]")
    camera_fov_half_angle_deg: float = setting(0.0, minimum=0.0, maximum=89.0,
                                               doc="camera half field of view [deg] (0: "
                                                   "unlimited)")
    fov_constraint: bool = setting(False, doc="with a camera: the NMPC's soft view constraint "
                                              "(off: measured to harm with this controller)")
    tracking_duration_s: float = setting(8.0, **_POS, doc="tracking before the landing "
                                                          "command [s]")
    t_max_s: float = setting(90.0, **_POS, doc="mission time limit [s]")
    faults: list = setting(list(FAULT_KINDS), item_choices=FAULT_KINDS,
                           doc="fault cells (each on every plant x vehicle)")
    fault_wind_mps: float = setting(2.0, minimum=0.0, maximum=15.0,
                                    doc="mean wind of the fault cells [m/s]")
    fault_path: str = setting("straight", choices=("straight", "circle"),
                              doc="platform path of the fault cells")
    fault_speed_mps: float = setting(1.0, **_POS, maximum=10.0,
                                     doc="platform speed of the fault cells [m/s]")
    dropout_durations_s: list = setting([0.5, 5.0], **_POS, maximum=30.0,
                                        doc="bearing dropout lengths [s] (one cell each)")
    altitude_dropout_s: float = setting(2.0, **_POS, doc="altitude dropout length [s]")
    nan_burst_s: float = setting(1.0, **_POS, doc="NaN burst length [s]")
    outlier_s: float = setting(0.2, **_POS, doc="outlier burst length [s]")
    bearing_outlier_deg: float = setting(20.0, **_POS, maximum=180.0,
                                         doc="bearing outlier: rotation about body x [deg]")
    altitude_outlier_m: float = setting(1.0e6, doc="altitude outlier value [m]")
    spike_accel_mps2: float = setting(4.0, **_POS, doc="platform acceleration spike, "
                                                       "across the path [m/s²]")
    spike_duration_s: float = setting(0.25, **_POS, doc="spike half-length [s] (a doublet)")
    mass_change: float = setting(0.2, **_POS, maximum=0.9, doc="mass fault: ±fraction [-]")
    thrust_change: float = setting(0.15, **_POS, maximum=0.9,
                                   doc="thrust coefficient fault: ±fraction [-]")
    reference: bool = setting(True, doc="run the thesis conditions as the reference row")
    reference_tracking_s: float = setting(20.0, **_POS, doc="reference row: tracking "
                                                            "duration [s]")
    plant_dt: float = setting(0.005, **_POS, maximum=_TS,
                              doc=f"plant step [s], divides Ts = {_TS:g} s")
    rotorpy_k_w: float = setting(25.0, **_POS, doc="RotorPy cmd_ctbr body-rate gain [1/s]")
    rotorpy_integrator: str = setting("rk4", choices=ROTORPY_INTEGRATORS,
                                      doc="RotorPy plant step: rk4 (fixed-step RK4 of "
                                          "RotorPy's dynamics, 0.54-0.66 of the CPU of "
                                          "a mission), rk45 (RotorPy's solve_ivp default) or "
                                          "rk23 (stored on the RotorPy cells)")
    backend: str = setting("auto", doc="NMPC backend (auto, casadi, acados, ...)")

    def check(self) -> None:
        """Cross-key checks (raise :class:`~hmas.errors.InvalidConfigError`)."""
        if not self.plants or not self.vehicles:
            raise InvalidConfigError("landing_outdoor.plants and .vehicles must not be empty; "
                                     f"accepted: {', '.join(PLANTS)} / {', '.join(VEHICLES)}")
        if self.plants == ["rotorpy"] and self.vehicles == ["iris"]:
            raise InvalidConfigError("landing_outdoor: iris flies on the hmas plant only; "
                                     "add 'hmas' to plants or another vehicle")
        if not self.winds_mps or not (self.line_speeds_mps or self.circle_speeds_mps):
            raise InvalidConfigError("landing_outdoor: winds_mps and at least one of "
                                     "line_speeds_mps / circle_speeds_mps must be non-empty")
        m = round(_TS / self.plant_dt)
        if abs(m * self.plant_dt - _TS) > 1e-9:
            raise InvalidConfigError(f"landing_outdoor.plant_dt = {self.plant_dt} s; accepted: "
                                     f"a step that divides Ts = {_TS:g} s (e.g. 0.005, 0.01)")
        for k in ("tracking_duration_s", "reference_tracking_s"):
            if getattr(self, k) + 15.0 > self.t_max_s:
                raise InvalidConfigError(f"landing_outdoor.{k} = {getattr(self, k)} s leaves "
                                         f"under 15 s for take-off and descent in t_max_s = "
                                         f"{self.t_max_s} s; accepted: {k} <= t_max_s - 15")


QUICK = {"runs": 2, "plants": ["hmas"], "vehicles": ["iris"], "winds_mps": [0.0, 4.0],
         "line_speeds_mps": [1.0, 3.0], "circle_speeds_mps": [], "faults":
         ["bearing_dropout_landing"], "dropout_durations_s": [2.0], "fault_wind_mps": 0.0,
         "tracking_duration_s": 4.0, "reference_tracking_s": 4.0, "t_max_s": 60.0}
"""``--quick`` overrides: hmas plant, IRIS, 2 winds x 2 line speeds, one fault cell (on the
0 m/s wind, 1 m/s line cell's condition), the reference row; 2 seeds a cell."""
