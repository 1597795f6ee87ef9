"""Configuration of the ``formation_autonomous`` experiment: one frozen dataclass."""

from __future__ import annotations

from dataclasses import dataclass

from hmas.errors import InvalidConfigError
from hmas.scenarios.config import MAX_RUNS, setting

__all__ = ["AutonomousConfig", "QUICK"]

QUICK: dict = {"runs": 2, "horizon": 40.0, "sigma_deg": [1.0], "scale_horizon": 20.0}
"""``--quick`` overrides."""

_POS = dict(minimum=0.0, exclusive_minimum=True)


@dataclass(frozen=True)
class AutonomousConfig:
    """Settings of ``formation_autonomous`` (units in each doc)."""

    runs: int = setting(20, minimum=1, maximum=MAX_RUNS,
                        doc="paired Monte Carlo runs per noise level")
    horizon: float = setting(150.0, **_POS, doc="longest simulated time [s]")
    dt: float = setting(0.05, **_POS, doc="control period [s], < horizon")
    sigma_deg: list = setting([0.5, 1.0, 2.0], doc="bearing noise levels [deg], each >= 0")
    threshold_deg: float = setting(3.0, **_POS, doc="settling threshold on α [deg], < 180")
    k_c: float = setting(2.0, **_POS, doc="SA gain (both controllers)")
    anchors: list = setting([0, 4], doc="agents that know their position (>= 2 distinct)")
    k_d: float = setting(1.0, minimum=0.0, doc="distance weight of the bearing_distance law")
    iterations: int = setting(20, minimum=1, doc="localization updates per control period")
    init_half_width: float = setting(6.0, **_POS, doc="half width of the start square [m]")
    yaw0_deg: float = setting(30.0, minimum=0.0, maximum=180.0, doc="start yaw spread [deg]")
    min_separation: float = setting(0.3, minimum=0.0, doc="least start distance [m]")
    scale_teams: list = setting([7, 20], doc="team sizes of the bearing-only vs bearing + "
                                "distances study (7: §2.5 team, 20: 12 UGVs + 8 UAVs)")
    scale_sigma_deg: float = setting(1.0, minimum=0.0, doc="bearing noise of that study [deg]")
    start_scale: list = setting([0.6, 1.5], doc="range of the start scale of that study "
                                "(desired formation scaled about its centroid), 0 < lo <= hi")
    init_perturbation: float = setting(2.5, minimum=0.0,
                                       doc="per-axis start perturbation of that study [m]")
    scale_horizon: float = setting(60.0, **_POS, doc="simulated time of every run of that "
                                   "study [s] (runs do not stop at settling, so the scale "
                                   "error is compared at the same time), > dt")
    scale_k_d: float = setting(5.0, minimum=0.0, doc="distance weight k_d of that study")

    def check(self) -> None:
        """Cross-key constraints: ``dt < horizon``, ``threshold_deg < 180``, noise levels
        finite and ``>= 0`` (at least one), two or more distinct anchors among the 7 agents,
        team sizes among 7 and 20, ``0 < start_scale[0] <= start_scale[1]``."""
        sig = list(self.sigma_deg)
        for bad, key, msg in (
                (self.dt >= self.horizon, "dt", f"{self.dt!r} with horizon {self.horizon!r}; "
                 "accepted: 0 < dt < horizon"),
                (self.dt >= self.scale_horizon, "scale_horizon",
                 f"{self.scale_horizon!r} with dt {self.dt!r}; accepted: scale_horizon > dt"),
                (self.threshold_deg >= 180.0, "threshold_deg",
                 f"{self.threshold_deg!r}; accepted: 0 < threshold_deg < 180"),
                (not sig or any(not isinstance(s, (int, float)) or isinstance(s, bool)
                                or s < 0 for s in sig), "sigma_deg",
                 f"{sig!r}; accepted: a non-empty list of numbers >= 0"),
                (len(set(self.anchors)) < 2 or any(
                    not isinstance(a, int) or isinstance(a, bool) or not 0 <= a < 7
                    for a in self.anchors), "anchors",
                 f"{list(self.anchors)!r}; accepted: two or more distinct agent indices 0..6"),
                (not self.scale_teams or any(t not in (7, 20) or isinstance(t, bool)
                                             for t in self.scale_teams)
                 or len(set(self.scale_teams)) != len(self.scale_teams), "scale_teams",
                 f"{list(self.scale_teams)!r}; accepted: distinct team sizes among 7, 20"),
                (len(self.start_scale) != 2 or any(
                    isinstance(v, bool) or not isinstance(v, (int, float))
                    for v in self.start_scale) or not 0 < self.start_scale[0]
                 <= self.start_scale[1], "start_scale",
                 f"{list(self.start_scale)!r}; accepted: [lo, hi] with 0 < lo <= hi")):
            if bad:
                raise InvalidConfigError(f"formation_autonomous.{key}: got {msg}")
