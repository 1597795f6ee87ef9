"""Tilting quadrotor (thesis chapter 4): parameters, accurate multibody model (4.1)-(4.21),
simplified model (4.23), NMPC model (4.29)-(4.30) and the allocation analysis of §4.2.1.

CasADi (``hmas[nmpc]``) is needed for the dynamics functions.
"""

from hmas.models.tilting.accurate import (
    NU_ACCURATE,
    NX_ACCURATE,
    STATE_LABELS,
    VARIANTS,
    accurate_dynamics,
    accurate_dynamics_reference,
    accurate_function,
    accurate_internals,
    accurate_rhs_sx,
    angular_momentum,
    kinetic_energy,
)
from hmas.models.tilting.params import (
    AUTHORS_REPO_WEIGHTS,
    PARAM_SETS,
    RPM,
    WEIGHT_SETS,
    NmpcWeights,
    PidGains,
    TiltingParams,
    get_params,
    with_mismatch,
)
from hmas.models.tilting.simplified import (
    MPC_INPUT_LABELS,
    MPC_STATE_LABELS,
    NU_MPC,
    NX_MPC,
    NX_SIMPLIFIED,
    nmpc_dynamics,
    nmpc_rhs_sx,
    simplified_dynamics,
    simplified_rhs_sx,
    wrench_sx,
)

__all__ = [
    "NU_ACCURATE", "NX_ACCURATE", "STATE_LABELS", "VARIANTS", "accurate_dynamics",
    "accurate_dynamics_reference", "accurate_function", "accurate_internals",
    "accurate_rhs_sx", "angular_momentum", "kinetic_energy",
    "AUTHORS_REPO_WEIGHTS", "PARAM_SETS", "RPM", "WEIGHT_SETS", "NmpcWeights", "PidGains",
    "TiltingParams", "get_params",
    "with_mismatch",
    "MPC_INPUT_LABELS", "MPC_STATE_LABELS", "NU_MPC", "NX_MPC", "NX_SIMPLIFIED",
    "nmpc_dynamics", "nmpc_rhs_sx", "simplified_dynamics", "simplified_rhs_sx", "wrench_sx",
]
