"""Bearing rigidity of (generalized) frameworks: graphs, rigidity matrices, IBR tests."""

from hmas.rigidity.actuation import ActuationClass, classify_actuation
from hmas.rigidity.analysis import (
    AMBIENT_LABELS,
    RigidityReport,
    ambient_trivial_basis,
    analyze,
    bearing_congruent,
    bearing_equivalent,
    is_infinitesimally_rigid,
    require_rigid,
    trivial_motions,
)
from hmas.rigidity.framework import (
    AGENT_KINDS,
    DOMAIN_KINDS,
    Actuation,
    GeneralizedFramework,
    actuation_of,
    check_nondegenerate,
    coincident_pair,
    is_collinear,
)
from hmas.rigidity.graph import SensingGraph, complete_graph
from hmas.rigidity.io import framework_from_dict, load_framework
from hmas.rigidity.matrix import (
    bearings,
    command_labels,
    command_offsets,
    edge_geometry,
    formation_shape,
    rigidity_matrix,
    selection_matrix,
    velocity_rigidity_matrix,
)

__all__ = [
    "AGENT_KINDS",
    "AMBIENT_LABELS",
    "DOMAIN_KINDS",
    "Actuation",
    "ActuationClass",
    "GeneralizedFramework",
    "RigidityReport",
    "SensingGraph",
    "actuation_of",
    "ambient_trivial_basis",
    "analyze",
    "bearing_congruent",
    "bearing_equivalent",
    "bearings",
    "check_nondegenerate",
    "classify_actuation",
    "coincident_pair",
    "command_labels",
    "command_offsets",
    "complete_graph",
    "edge_geometry",
    "formation_shape",
    "framework_from_dict",
    "is_collinear",
    "is_infinitesimally_rigid",
    "load_framework",
    "require_rigid",
    "rigidity_matrix",
    "selection_matrix",
    "trivial_motions",
    "velocity_rigidity_matrix",
]
