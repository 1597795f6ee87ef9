"""Tilting-quadrotor control (thesis §4.3-4.4): low-level PIDs + accurate plant, the
integrated motor-level NMPC (an :class:`~hmas.control.nmpc.OcpDescription` built by any
backend), the feedback-linearisation baseline, benchmark trajectories and the closed loop."""

from hmas.control.tilting.fl import FeedbackLinearization, FlGains, fl_potential_gradient
from hmas.control.tilting.nmpc import TiltingNmpc, nmpc_references, tilting_ocp, weight_vectors
from hmas.control.tilting.plant import TiltingPlant, initial_pid_state, pid_configs, plant_function
from hmas.control.tilting.sim import SimConfig, SimResult, actuator_limits, simulate
from hmas.control.tilting.trajectory import (
    TABLE_4_4_LIMITS,
    TRAJECTORIES,
    InfinityTrajectory,
    trajectory,
)

__all__ = [
    "FeedbackLinearization", "FlGains", "fl_potential_gradient",
    "TiltingNmpc", "nmpc_references", "tilting_ocp", "weight_vectors",
    "TiltingPlant", "initial_pid_state", "pid_configs", "plant_function",
    "SimConfig", "SimResult", "actuator_limits", "simulate",
    "TABLE_4_4_LIMITS", "TRAJECTORIES", "InfinityTrajectory", "trajectory",
]
