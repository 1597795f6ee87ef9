"""Tilting-quadrotor control (thesis §4.3-4.4): low-level PIDs + accurate plant, the
integrated motor-level NMPC (an :class:`~hmas.control.nmpc.OcpDescription` built by any
backend), the feedback-linearisation baseline, benchmark trajectories and the actuator
limits. The closed loop is :mod:`hmas.sim.systems.tilting`, on the engine of :mod:`hmas.sim`."""

from hmas.control.tilting.fl import FeedbackLinearization, FlGains, fl_potential_gradient
from hmas.control.tilting.limits import actuator_limits, attitude_error_angle
from hmas.control.tilting.nmpc import TiltingNmpc, nmpc_references, tilting_ocp, weight_vectors
from hmas.control.tilting.plant import TiltingPlant, initial_pid_state, pid_configs, plant_function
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
    "actuator_limits", "attitude_error_angle",
    "TABLE_4_4_LIMITS", "TRAJECTORIES", "InfinityTrajectory", "trajectory",
]
