"""Bearing-and-altitude landing on a moving platform (thesis chapter 5): the NMPC problem
(5.10)-(5.12), the mission supervisor and the simulator-independent
:class:`LandingController`."""

from hmas.control.landing.controller import (
    LandingCommand,
    LandingController,
    LandingControllerConfig,
    build_landing_solver,
    outdoor_config,
)
from hmas.control.landing.metrics import OUTCOMES, mission_metrics, mission_outcome
from hmas.control.landing.ocp import (
    LandingWeights,
    fov_violation,
    landing_ocp,
    linear_drag,
    stage_weight,
    terminal_weight,
)
from hmas.control.landing.supervisor import (
    PHASES,
    TERMINAL_PHASES,
    MissionSupervisor,
    SupervisorConfig,
    sensor_derived,
    touchdown_rule,
    trapezoid_profile,
)

__all__ = [
    "OUTCOMES",
    "PHASES",
    "TERMINAL_PHASES",
    "LandingCommand",
    "LandingController",
    "LandingControllerConfig",
    "LandingWeights",
    "MissionSupervisor",
    "SupervisorConfig",
    "build_landing_solver",
    "fov_violation",
    "landing_ocp",
    "linear_drag",
    "mission_metrics",
    "mission_outcome",
    "outdoor_config",
    "sensor_derived",
    "touchdown_rule",
    "stage_weight",
    "terminal_weight",
    "trapezoid_profile",
]
