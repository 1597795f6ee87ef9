"""Configuration of the ``localization_moving`` experiment (issue 17, beyond chapter 3).

:class:`MovingConfig` is the ``[localization_moving]`` table of ``hmas reproduce --config``.
"""

from __future__ import annotations

from dataclasses import dataclass

from hmas.scenarios.config import MAX_RUNS, setting
from hmas.scenarios.localization.config import SCENARIOS, TARGET

__all__ = ["MovingConfig", "QUICK", "STREAM", "START", "TARGET", "CASES"]

STREAM = 18
"""``derive_seed`` stream of this experiment."""

START = SCENARIOS["S_a"]
"""Seekers' start [m]: S_a (poor geometry, θ_M = 0.16 rad), target starting at the origin."""

CASES = (("constant_velocity", False), ("constant_velocity", True), ("maneuvering", False),
         ("maneuvering", True))
"""``(target_motion, active_sensing)`` of every case, in order."""


@dataclass(frozen=True)
class MovingConfig:
    """``[localization_moving]``: EKF tracking of a moving target, with/without active sensing."""

    runs: int = setting(20, minimum=2, maximum=MAX_RUNS,
                        doc="Monte Carlo runs (each runs the 4 cases on one "
                            "seed: paired)")
    sigma_deg: float = setting(1.0, minimum=0.0, exclusive_minimum=True, maximum=180.0,
                               doc="bearing noise standard deviation [deg]")
    duration: float = setting(20.0, minimum=0.0, exclusive_minimum=True,
                              doc="simulated time [s]")
    period: float = setting(0.1, minimum=0.0, exclusive_minimum=True, doc="T [s]")
    velocity: list = setting([1.0, 0.5, 0.0], length=3, doc="target initial velocity [m/s]")
    q_target: float = setting(0.05, minimum=0.0, doc="acceleration noise intensity of the "
                                                     "constant-velocity target [m²/s³]")
    a_max: float = setting(0.5, minimum=0.0, exclusive_minimum=True,
                           doc="manoeuvring target: acceleration bound [m/s²]")
    hold_s: float = setting(2.0, minimum=0.0, exclusive_minimum=True,
                            doc="manoeuvring target: time between acceleration draws [s]")
    q_filter_maneuvering: float = setting(0.05, minimum=0.0, exclusive_minimum=True,
                                          doc="filter's q for the manoeuvring target "
                                              "[m²/s³]; 0.05 = matched_maneuver_q(a_max, "
                                              "hold_s) at the defaults (the constant-"
                                              "velocity case uses q_target: matched)")
    v_sigma: float = setting(2.0, minimum=0.0, exclusive_minimum=True,
                             doc="filter's prior velocity standard deviation [m/s]")
    gain: float = setting(0.002, minimum=0.0, exclusive_minimum=True, doc="k of (3.21) [-]")
    burn_in_s: float = setting(2.0, minimum=0.0, doc="statistics start at this time [s]")
    loss_threshold_m: float = setting(2.0, minimum=0.0, exclusive_minimum=True,
                                      doc="a run has lost the track if |p̂ - p| exceeds "
                                          "this after the burn-in [m]")


QUICK = {"runs": 6, "duration": 5.0}
"""``--quick`` overrides."""
