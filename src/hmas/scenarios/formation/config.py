"""Configuration of the ``formation`` experiment (§2.5): one frozen dataclass.

Choices where the thesis is silent (sizes, graph, gains, start spread) are settings here and
are stored in ``results.json``; cross-key bounds are explained in :meth:`FormationConfig.check`.
"""

from __future__ import annotations

from dataclasses import dataclass, fields

from hmas.control.formation.ma import UGV_LAWS
from hmas.control.formation.sa import SCALINGS
from hmas.errors import InvalidConfigError
from hmas.geometry.noise import NOISE_MODELS
from hmas.scenarios.config import MAX_RUNS, setting
from hmas.sim.systems.formation import THESIS_GRAPHS
from hmas.sim.systems.formation_runs import PairedRuns

__all__ = ["FormationConfig", "QUICK", "SCENARIO_KEYS"]

QUICK: dict = {"runs": 8, "n_cal": 0, "max_iter": 6, "horizon": 150.0, "figure_runs": 2}
"""``--quick`` overrides."""

_POS = dict(minimum=0.0, exclusive_minimum=True)
_NONNEG = dict(minimum=0.0)


@dataclass(frozen=True)
class FormationConfig:
    """Settings of the ``formation`` experiment (units in each doc)."""

    runs: int = setting(100, minimum=1, maximum=MAX_RUNS,
                        doc="Monte Carlo runs per batch")
    n_cal: int = setting(40, minimum=0, doc="calibration runs (first seeds); 0 = all runs")
    max_refine: int = setting(5, minimum=0, doc="extra tuning batches on all runs")
    horizon: float = setting(300.0, **_POS, doc="longest simulated time [s]")
    dt: float = setting(0.05, **_POS, doc="control period [s], < horizon")
    sigma_deg: float = setting(0.5, **_NONNEG, doc="bearing noise per tangent axis [deg]")
    noise_model: str = setting("exp", choices=NOISE_MODELS, doc="bearing noise model")
    threshold_deg: float = setting(0.75, **_POS, maximum=180.0, exclusive_maximum=True,
                                   doc="settling threshold on α [deg]")
    ugv_side: float = setting(4.0, **_POS, doc="side of the UGV square [m]")
    uav_radius: float = setting(2.0, **_POS, doc="circumradius of the UAV triangle [m]")
    uav_height: float = setting(3.0, **_POS, doc="height of the UAV triangle [m]")
    init_half_width: float = setting(6.0, **_POS, doc="half width of the start square [m]")
    yaw0_deg: float = setting(30.0, **_NONNEG, maximum=180.0, doc="start yaw spread [deg]")
    min_separation: float = setting(0.3, **_NONNEG, doc="least start distance [m]")
    sa_scaling: str = setting("inverse", choices=SCALINGS, doc="SA edge weight 1/d or d")
    k_c_init: float = setting(2.0, **_POS, doc="first SA gain of the tuning")
    k_c_min: float = setting(0.2, **_POS, doc="least SA gain")
    k_c_max: float = setting(10.0, **_POS, doc="largest SA gain")
    ma_k_ugv: float = setting(2.0, **_POS, doc="MA gain of the UGV law [1/s]")
    ma_k_uav: float = setting(2.0, **_POS, doc="MA gain of the UAV law")
    ma_kp: float = setting(0.6, **_NONNEG, doc="leader-follower PID k_p [1/s]")
    ma_ki: float = setting(0.04, **_NONNEG, doc="leader-follower PID k_i [1/s²]")
    ma_kd: float = setting(0.0, **_NONNEG, doc="leader-follower PID k_d")
    ma_i_limit: float = setting(2.0, **_NONNEG, doc="PID integral clamp")
    ma_ugv_law: str = setting("chordal", choices=UGV_LAWS, doc="MA UGV sub-formation law")
    ugv_graph: str = setting("complete", choices=THESIS_GRAPHS, doc="UGV sensing graph G_G")
    match_tol: float = setting(0.03, **_POS, maximum=1.0, exclusive_maximum=True,
                               doc="relative tolerance of the matching")
    max_iter: int = setting(8, minimum=1, doc="tuning batches on the calibration runs")
    figure_runs: int = setting(3, minimum=0, doc="runs drawn in the α(t) figure")
    squared_effort_test: bool = setting(True, doc="also match E2_s = ∫‖δ‖² dt")

    def check(self) -> None:
        """Cross-key constraints: ``dt < horizon``, ``k_c_min <= k_c_init <= k_c_max``, and
        ``min_separation <= init_half_width / 2`` (the start is redrawn until all 21 pairs are
        that far apart: at ``w / 2`` about 4 pairs are expected too close, a draw succeeds with
        probability ≈ e⁻⁴, so the 1000 allowed redraws suffice; at ``w`` it is ≈ 1e-7)."""
        k = f"[{self.k_c_min!r}, {self.k_c_max!r}]; accepted: 0 < k_c_min <= k_c_init <= k_c_max"
        for bad, key, msg in (
                (self.dt >= self.horizon, "dt", f"{self.dt!r} with horizon = {self.horizon!r}; "
                 "accepted: 0 < dt < horizon"),
                (self.min_separation > 0.5 * self.init_half_width, "min_separation",
                 f"{self.min_separation!r} with init_half_width = {self.init_half_width!r}; "
                 "accepted: 0 <= min_separation <= init_half_width / 2"),
                (self.k_c_min > self.k_c_max, "k_c_min", f"{self.k_c_min!r} > k_c_max in {k}"),
                (not self.k_c_min <= self.k_c_init <= self.k_c_max, "k_c_init",
                 f"{self.k_c_init!r} outside {k}")):
            if bad:
                raise InvalidConfigError(f"formation.{key}: got {msg}")


SCENARIO_KEYS = tuple(f.name for f in fields(PairedRuns))
"""The settings one run depends on (the rest steer the tuning)."""
