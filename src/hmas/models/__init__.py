"""Dynamics as pure functions ``f(x, u, params)`` with frozen parameter dataclasses.

Re-exported here: the coplanar quadrotor of chapter 5 and the moving target. The tilting
quadrotor (chapter 4) lives in :mod:`hmas.models.tilting` and the networked formation
kinematics (chapter 2) in :mod:`hmas.models.kinematics`.
"""

from hmas.models.quadrotor import (
    QuadrotorParams,
    RateController,
    iris,
    mixer_matrix,
    qav250,
    quadrotor_dynamics,
    quadrotor_step,
    rigid_body_dynamics,
)
from hmas.models.target import PATH_KINDS, TargetPath, make_path

__all__ = [
    "PATH_KINDS",
    "QuadrotorParams",
    "RateController",
    "TargetPath",
    "iris",
    "make_path",
    "mixer_matrix",
    "qav250",
    "quadrotor_dynamics",
    "quadrotor_step",
    "rigid_body_dynamics",
]
