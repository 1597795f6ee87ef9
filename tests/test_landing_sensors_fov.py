"""Field-of-view counters of the bearing sensor: every due sample (``fov_*``) and the
losses in flight only (``*_airborne``: after the first in-view sample, with the camera above
``airborne_height`` over the target)."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.errors import InvalidConfigError
from hmas.sensing.landing_sensors import BearingSensor, BearingSensorParams

Q_LEVEL = np.array([1.0, 0.0, 0.0, 0.0])


def _sensor(**kw) -> BearingSensor:
    return BearingSensor(BearingSensorParams(rate_hz=10.0, fov_half_angle=np.deg2rad(30.0),
                                             **kw), np.random.default_rng(0))


def _fly(sensor, points):
    """Sample at 10 Hz from the UAV positions ``points`` (target at the origin)."""
    return [sensor.measure(0.1 * k, np.asarray(p, float), Q_LEVEL, np.zeros(3))
            for k, p in enumerate(points)]


# on the ground beside the target (out of view), climb into view, drift out in flight for
# three samples, back in, then sit on the deck beside it (out of view, not airborne)
PATH = ([(2.0, 0.0, 0.05)] * 4 + [(0.1, 0.0, 1.0)] * 2 + [(3.0, 0.0, 1.0)] * 3
        + [(0.1, 0.0, 1.0)] * 2 + [(0.4, 0.0, 0.1)] * 5)


def test_airborne_counters_skip_the_ground_and_the_deck():
    s = _sensor()
    got = _fly(s, PATH)
    assert sum(g is None for g in got) == 4 + 3 + 5
    # every due sample
    assert (s.fov_samples_lost, s.fov_exits, s.fov_recoveries) == (12, 3, 2)
    # in flight only: the three samples of the drift, one exit
    assert (s.fov_samples_lost_airborne, s.fov_exits_airborne) == (3, 1)


def test_airborne_height_sets_what_counts_as_flight():
    s = _sensor(airborne_height=0.0)  # the deck samples (0.1 m up) count now
    _fly(s, PATH)
    assert (s.fov_samples_lost_airborne, s.fov_exits_airborne) == (3 + 5, 2)


def test_reset_zeroes_the_airborne_counters():
    s = _sensor()
    _fly(s, PATH)
    s.reset()
    assert (s.fov_samples_lost_airborne, s.fov_exits_airborne) == (0, 0)
    _fly(s, [(3.0, 0.0, 1.0)] * 3)  # never in view since the reset: not counted
    assert s.fov_samples_lost_airborne == 0 and s.fov_samples_lost == 3


@pytest.mark.parametrize("h", [-0.1, np.nan, np.inf])
def test_airborne_height_is_checked(h):
    with pytest.raises(InvalidConfigError, match="airborne_height"):
        BearingSensorParams(airborne_height=h)
