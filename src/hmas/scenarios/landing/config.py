"""Configuration of the ``landing`` experiment (thesis §5.4): one frozen dataclass.

The thesis prints Tables 5.1/5.2 (in :class:`~hmas.control.landing.LandingControllerConfig`),
the 2 m tracking altitude, the 5 s descent, a target above 1 m/s, the 10 % thrust mismatch and
the Fig. 5.3 study; every other setting is ours, stated here and stored in ``results.json``
(``docs/errata.md#landing-mission-not-printed``).
"""

from __future__ import annotations

from dataclasses import dataclass

from hmas.control.landing import LandingControllerConfig
from hmas.errors import InvalidConfigError
from hmas.scenarios.config import setting
from hmas.sim.systems.landing import TOUCHDOWN_RULES

__all__ = ["LandingConfig", "MISSIONS", "PLANTS", "QUICK", "ROTORPY_VEHICLE_NAMES"]

MISSIONS = ("simulation", "experiment", "experiment_integral")  # missions of results.json
PLANTS = ("hmas", "rotorpy")  # plants of the simulation mission
ROTORPY_VEHICLE_NAMES = ("hummingbird", "px4_sihsim_quadx")  # rotorpy_adapter.ROTORPY_VEHICLES
QUICK: dict = {"tracking_duration": 12.0, "repeats": 1}  # --quick overrides

_TS = LandingControllerConfig().Ts
_POS = dict(minimum=0.0, exclusive_minimum=True)
_NONNEG = dict(minimum=0.0)


@dataclass(frozen=True)
class LandingConfig:
    """Settings of the ``landing`` experiment (units in each doc)."""

    repeats: int = setting(5, minimum=1, doc="missions of each kind; claims are tested over them")
    plant_dt: float = setting(0.002, maximum=_TS, **_POS, doc=f"plant step [s], divides {_TS:g} s")
    backend: str = setting("auto", doc="NMPC backend (auto, casadi, acados, ...)")
    tracking_duration: float = setting(20.0, **_POS, doc="time in tracking before landing [s]")
    stop_delay: float = setting(0.5, **_NONNEG, doc="run end after the touchdown [s]")
    target_delay: float = setting(2.0, **_NONNEG, doc="platform start after tracking [s]")
    attitude_sigma_deg: float = setting(0.2, **_NONNEG, doc="attitude-estimate noise [deg]")
    attitude_bias_deg: list = setting([0.0, 0.0, 0.0], length=3, doc="attitude bias [deg]")
    sim_start: list = setting([-3.0, -2.0], length=2, doc="simulation UAV start (x, y) [m]")
    sim_speed: float = setting(1.2, **_POS, doc="simulation platform speed [m/s]")
    sim_rect_x: float = setting(10.0, **_POS, doc="simulation path length along x [m]")
    sim_rect_y: float = setting(5.0, **_POS, doc="simulation path length along y [m]")
    sim_corner_radius: float = setting(2.0, **_POS, doc="simulation path corner radius [m]")
    sim_bearing_sigma_deg: float = setting(0.5, **_NONNEG, doc="simulation bearing noise [deg]")
    sim_altitude_sigma: float = setting(0.01, **_NONNEG, doc="simulation altitude noise [m]")
    exp_start: list = setting([-1.5, -1.0], length=2, doc="lab UAV start (x, y) [m]")
    exp_speed: float = setting(0.3, **_POS, doc="lab platform speed [m/s]")
    exp_rect_x: float = setting(2.0, **_POS, doc="lab path length along x [m]")
    exp_rect_y: float = setting(1.0, **_POS, doc="lab path length along y [m]")
    exp_corner_radius: float = setting(0.5, **_POS, doc="lab path corner radius [m]")
    exp_bearing_sigma_deg: float = setting(0.2, **_NONNEG, doc="lab bearing noise [deg]")
    exp_altitude_sigma: float = setting(0.005, **_NONNEG, doc="lab altitude noise [m]")
    thrust_mismatch: float = setting(1.10, **_POS, doc="assumed / true propeller constant")
    bearing_dropout_prob: float = setting(0.0, minimum=0.0, maximum=1.0,
                                          doc="probability of losing a bearing sample, < 1")
    camera_fov_half_angle_deg: float = setting(0.0, minimum=0.0, maximum=180.0,
                                               doc="camera half view [deg], 0 = unlimited")
    k_integral: float = setting(0.15, **_NONNEG, doc="integral-action gain [1/(m s)]")
    touchdown_rule: str = setting("thrust", choices=TOUCHDOWN_RULES,
                                  doc="thrust: land under thrust (descent to -3 sigma_z, cut "
                                      "after 0.5 s below 3 sigma_z); cut: the former cut at "
                                      "1.5 cm")
    plant: str = setting("hmas", choices=PLANTS, doc="plant of the simulation mission")
    rotorpy_vehicle: str = setting("px4_sihsim_quadx", choices=ROTORPY_VEHICLE_NAMES,
                                   doc="RotorPy vehicle (PX4 SIH quad: 1 kg, 20 N, as IRIS)")
    rotorpy_k_w: float = setting(25.0, **_POS, doc="RotorPy cmd_ctbr body-rate gain [1/s]")
    rotorpy_aero: bool = setting(True, doc="RotorPy aerodynamic drag on")
    rotorpy_dt: float = setting(0.005, maximum=_TS, **_POS, doc="RotorPy step [s], <= Ts")
    decoder_cases: int = setting(9, minimum=1, doc="Fig. 5.3 cases k = 0..cases-1")
    decoder_samples: int = setting(1000, minimum=20, doc="samples per case (normality test)")
    decoder_sigma_deg: float = setting(5.0, **_POS, doc="Fig. 5.3 bearing noise [deg]")
    decoder_altitude: float = setting(5.0, **_POS, doc="Fig. 5.3 UAV altitude [m]")

    def check(self) -> None:
        """Cross-key and open-interval constraints."""
        for key in ("plant_dt", "rotorpy_dt"):
            dt = getattr(self, key)
            m = round(_TS / dt)
            if abs(m * dt - _TS) > 1e-9:
                raise InvalidConfigError(f"landing.{key} = {dt!r}; accepted: a step that divides "
                                         f"the controller period Ts = {_TS:g} s (e.g. 0.002, "
                                         "0.005, 0.01)")
        for key, hi, what in (("bearing_dropout_prob", 1.0, "a probability in [0, 1)"),
                              ("camera_fov_half_angle_deg", 180.0, "[0, 180) deg, 0 = unlimited")):
            if not getattr(self, key) < hi:
                raise InvalidConfigError(f"landing.{key} = {getattr(self, key)!r}; accepted: "
                                         f"{what}")
