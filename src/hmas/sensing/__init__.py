"""Sensors with an explicit RNG: bearing (S² exp-map noise), altitude, field of view, dropouts."""

from hmas.sensing.landing_sensors import (
    AltitudeSensor,
    AltitudeSensorParams,
    BearingSensor,
    BearingSensorParams,
    true_bearing_body,
)

__all__ = [
    "AltitudeSensor",
    "AltitudeSensorParams",
    "BearingSensor",
    "BearingSensorParams",
    "true_bearing_body",
]
