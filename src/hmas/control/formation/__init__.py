"""Bearing-based formation control of heterogeneous formations (thesis chapter 2).

* :mod:`~hmas.control.formation.sa`: the single-action law (2.13)/(2.25);
* :mod:`~hmas.control.formation.ma`: the hierarchical multi-action baseline of §2.5;
* :mod:`~hmas.control.formation.metrics`: α(t) (2.30), settling, ECDFs;
* :mod:`~hmas.control.formation.tuning`: gain matching for the SA/MA comparisons.

The closed loop (noisy bearings, plant, metrics) is :mod:`hmas.sim.systems.formation`.
"""

from hmas.control.formation.common import (
    EdgeTopology,
    check_distinct,
    edge_topology,
    measure_bearings,
    relative_geometry,
    true_bearings,
)
from hmas.control.formation.generalized import GeneralizedSAController
from hmas.control.formation.ma import (
    UGV_LAWS,
    MAController,
    MAParams,
    MAState,
    PIDGains,
    leader_follower_twist,
    pid_step,
    planar_similarity,
    trivial_twist_velocities,
    zelazo_se2_command,
)
from hmas.control.formation.metrics import (
    ALPHA_THRESHOLD_DEG,
    ecdf,
    mean_bearing_error,
    settling_index,
)
from hmas.control.formation.sa import (
    SCALINGS,
    FormationCommand,
    SAController,
    SAParams,
    check_feasible_shape,
    sa_command,
    sa_command_matrix,
    validate_bearings,
)
from hmas.control.formation.tuning import tune_gain

__all__ = [
    "ALPHA_THRESHOLD_DEG",
    "SCALINGS",
    "UGV_LAWS",
    "EdgeTopology",
    "FormationCommand",
    "GeneralizedSAController",
    "MAController",
    "MAParams",
    "MAState",
    "PIDGains",
    "SAController",
    "SAParams",
    "check_distinct",
    "check_feasible_shape",
    "ecdf",
    "edge_topology",
    "leader_follower_twist",
    "mean_bearing_error",
    "measure_bearings",
    "pid_step",
    "planar_similarity",
    "relative_geometry",
    "sa_command",
    "sa_command_matrix",
    "settling_index",
    "trivial_twist_velocities",
    "true_bearings",
    "tune_gain",
    "validate_bearings",
    "zelazo_se2_command",
]
