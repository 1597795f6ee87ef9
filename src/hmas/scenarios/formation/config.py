"""Configuration of the ``formation`` experiment (§2.5): one frozen dataclass.

Choices where the thesis is silent (sizes, graph, gains, start spread) are settings here and
are stored in ``results.json``. Bounds that are not plain "positive" are explained in
:meth:`FormationConfig.check`.
"""

from __future__ import annotations

from dataclasses import dataclass

from hmas.control.formation.ma import UGV_LAWS
from hmas.control.formation.sa import SCALINGS
from hmas.errors import InvalidConfigError
from hmas.geometry.noise import NOISE_MODELS
from hmas.scenarios.config import setting

__all__ = ["FormationConfig", "UGV_GRAPHS", "QUICK", "SCENARIO_KEYS"]

UGV_GRAPHS = ("complete", "ring_diagonal", "minimal")
"""Choices of the UGV sensing graph ``G_G`` (all IBR in SE(2) at the desired square)."""

QUICK: dict = {"runs": 8, "n_cal": 0, "max_iter": 6, "horizon": 150.0, "figure_runs": 2}
"""``--quick`` overrides."""


@dataclass(frozen=True)
class FormationConfig:
    """Settings of the ``formation`` experiment (units in each doc)."""

    runs: int = setting(100, minimum=1, doc="Monte Carlo runs per batch")
    n_cal: int = setting(40, minimum=0, doc="calibration runs (first n_cal seeds); 0 = all")
    max_refine: int = setting(5, minimum=0, doc="extra tuning batches on all runs")
    horizon: float = setting(300.0, minimum=0.0, exclusive_minimum=True,
                             doc="longest simulated time [s]")
    dt: float = setting(0.05, minimum=0.0, exclusive_minimum=True,
                        doc="control period [s] (ZOH, exact kinematics in between)")
    sigma_deg: float = setting(0.5, minimum=0.0, doc="bearing noise per tangent axis [deg]")
    noise_model: str = setting("exp", choices=NOISE_MODELS, doc="bearing noise model")
    threshold_deg: float = setting(0.75, minimum=0.0, exclusive_minimum=True, maximum=180.0,
                                   doc="settling threshold on alpha [deg], < 180")
    ugv_side: float = setting(4.0, minimum=0.0, exclusive_minimum=True,
                              doc="side of the UGV square [m]")
    uav_radius: float = setting(2.0, minimum=0.0, exclusive_minimum=True,
                                doc="circumradius of the UAV triangle [m]")
    uav_height: float = setting(3.0, minimum=0.0, exclusive_minimum=True,
                                doc="height of the UAV triangle [m]")
    init_half_width: float = setting(6.0, minimum=0.0, exclusive_minimum=True,
                                     doc="half width of the start square [m]")
    yaw0_deg: float = setting(30.0, minimum=0.0, maximum=180.0, doc="start yaw spread [deg]")
    min_separation: float = setting(0.3, minimum=0.0,
                                    doc="least start distance [m], <= init_half_width / 2")
    sa_scaling: str = setting("inverse", choices=SCALINGS,
                              doc="SA edge weight: 1/d (2.13) or d (2.25 as printed)")
    k_c_init: float = setting(2.0, minimum=0.0, exclusive_minimum=True,
                              doc="first SA gain of the tuning")
    k_c_min: float = setting(0.2, minimum=0.0, exclusive_minimum=True, doc="least SA gain")
    k_c_max: float = setting(10.0, minimum=0.0, exclusive_minimum=True,
                             doc="largest SA gain")
    ma_k_ugv: float = setting(2.0, minimum=0.0, exclusive_minimum=True,
                              doc="MA gain of the UGV sub-formation law [1/s]")
    ma_k_uav: float = setting(2.0, minimum=0.0, exclusive_minimum=True,
                              doc="MA gain of the UAV sub-formation law")
    ma_kp: float = setting(0.6, minimum=0.0, doc="leader-follower PID k_p [1/s]")
    ma_ki: float = setting(0.04, minimum=0.0, doc="leader-follower PID k_i [1/s^2]")
    ma_kd: float = setting(0.0, minimum=0.0, doc="leader-follower PID k_d")
    ma_i_limit: float = setting(2.0, minimum=0.0, doc="PID integral clamp")
    ma_ugv_law: str = setting("chordal", choices=UGV_LAWS, doc="MA UGV sub-formation law")
    ugv_graph: str = setting("complete", choices=UGV_GRAPHS, doc="UGV sensing graph G_G")
    match_tol: float = setting(0.03, minimum=0.0, exclusive_minimum=True,
                               doc="relative tolerance of the gain matching, < 1")
    max_iter: int = setting(8, minimum=1, doc="tuning batches on the calibration runs")
    figure_runs: int = setting(3, minimum=0, doc="runs drawn in the alpha(t) figure")
    squared_effort_test: bool = setting(True, doc="also match E2_s = ∫‖δ‖² dt")

    def check(self) -> None:
        """Cross-key constraints.

        * ``dt < horizon``: at least one control period.
        * ``threshold_deg < 180``: an angle on the sphere.
        * ``min_separation <= init_half_width / 2``: the start is redrawn until all 21 pairs
          of the 7 agents are ``min_separation`` apart; with ``s = w / 2`` the expected number
          of close pairs is ``21·π·s²/(2w)² ≈ 4``, so a draw succeeds with probability
          ≈ e⁻⁴ ≈ 2 % and the 1000 allowed redraws suffice; at ``s = w`` it is ≈ 1e-7.
        * ``k_c_min <= k_c_init <= k_c_max``; ``match_tol < 1`` (a relative tolerance).
        """
        w = "formation"
        if self.dt >= self.horizon:
            raise InvalidConfigError(f"{w}.dt: got {self.dt!r} with horizon = {self.horizon!r};"
                                     " accepted: 0 < dt < horizon (at least one period)")
        if self.threshold_deg >= 180.0:
            raise InvalidConfigError(f"{w}.threshold_deg: got {self.threshold_deg!r}; "
                                     "accepted: 0 < threshold_deg < 180")
        if self.min_separation > 0.5 * self.init_half_width:
            raise InvalidConfigError(
                f"{w}.min_separation: got {self.min_separation!r} with init_half_width = "
                f"{self.init_half_width!r}; accepted: 0 <= min_separation <= "
                "init_half_width / 2 (else the random start cannot be drawn)")
        if self.k_c_min > self.k_c_max:
            raise InvalidConfigError(f"{w}.k_c_min: got {self.k_c_min!r} > k_c_max = "
                                     f"{self.k_c_max!r}; accepted: 0 < k_c_min <= k_c_init "
                                     "<= k_c_max")
        if not self.k_c_min <= self.k_c_init <= self.k_c_max:
            raise InvalidConfigError(
                f"{w}.k_c_init: got {self.k_c_init!r} outside [k_c_min, k_c_max] = "
                f"[{self.k_c_min!r}, {self.k_c_max!r}]; accepted: 0 < k_c_min <= k_c_init "
                "<= k_c_max")
        if self.match_tol >= 1.0:
            raise InvalidConfigError(f"{w}.match_tol: got {self.match_tol!r}; accepted: "
                                     "0 < match_tol < 1")


SCENARIO_KEYS = ("horizon", "dt", "sigma_deg", "noise_model", "threshold_deg", "ugv_side",
                 "uav_radius", "uav_height", "init_half_width", "yaw0_deg", "min_separation",
                 "sa_scaling", "ma_k_ugv", "ma_k_uav", "ma_kp", "ma_ki", "ma_kd", "ma_i_limit",
                 "ma_ugv_law", "ugv_graph")
"""The settings one run depends on (the campaign config; the rest steer the tuning)."""
