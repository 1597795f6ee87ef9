"""Closed-loop faults of issue 14 on the hmas plant: each mission ends with a typed outcome,
never ``timeout``, and never touches down faster than 1 m/s. Short missions (the set-up of
``tests/test_landing_closed_loop.py``: IRIS-like vehicle, platform on a line at 1 m/s,
tracking 4 s, plant at 5 ms). The altitude-dropout mission flies the descent twice (about
40 s of wall time): ``slow``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hmas.control.landing import OUTCOMES
from hmas.models.quadrotor import AttitudeEstimateParams, iris
from hmas.models.target import StraightPath
from hmas.sensing.landing_sensors import AltitudeSensorParams, BearingSensorParams
from hmas.sim.systems.landing import LandingMission

pytest.importorskip("casadi")

DEG = np.pi / 180


def _mission(bearing=None, altitude=None, **kw) -> LandingMission:
    from hmas.control.landing import LandingControllerConfig, SupervisorConfig

    cfg = LandingControllerConfig(supervisor=SupervisorConfig(tracking_duration=4.0))
    return LandingMission(
        vehicle=iris(), controller=cfg, path=StraightPath(speed=1.0, ramp_s=2.0, heading=0.3),
        target_delay=0.5, start=(-1.5, -1.0),
        bearing=bearing or BearingSensorParams(rate_hz=1 / 0.03, sigma=0.3 * DEG),
        altitude=altitude or AltitudeSensorParams(rate_hz=1 / 0.03, sigma=0.005),
        attitude=AttitudeEstimateParams(sigma=0.1 * DEG),
        plant_dt=0.005, t_max=40.0, backend="casadi", **kw)


def _typed(m: dict) -> None:
    assert m["outcome_kind"] in OUTCOMES and m["outcome_kind"] != "timeout", m["outcome"]
    if m["contact_vz_mps"] is not None:
        assert abs(m["contact_vz_mps"]) <= 1.0


@pytest.mark.slow
def test_altitude_dropout_in_the_descent_is_braked():
    """Issue 14: a 2 s altitude dropout in the descent (the fault-free run of this seed
    starts it at 10.2 s) flew open loop into the platform at 0.8 m/s; now the safe hover holds
    the estimated altitude with the dead-reckoned vertical model, then resumes."""
    alt = AltitudeSensorParams(rate_hz=1 / 0.03, sigma=0.005, dropouts=((11.5, 13.5),))
    m = _mission(altitude=alt).run(seed=11).metrics
    _typed(m)
    phases = [b for _, _, b in m["transitions"]]
    assert "hover_safe" in phases
    assert m["outcome_kind"] in ("landed", "aborted")


def test_heavier_vehicle_without_integral_ends():
    """+20 % mass, integral action off: the take-off never reaches the ±0.1 m band at 2 m, the
    mission no longer hovers in ``takeoff`` until the time limit: it ends typed."""
    heavy = iris().scaled(mass=1.2)
    m = _mission(plant_vehicle=heavy).run(seed=3).metrics
    _typed(m)


def test_outliers_and_nan_bursts_are_refused():
    """One 1e6 m altitude sample and a 0.3 s NaN burst of both sensors in tracking: the gate
    refuses the outlier (it was accepted before: the estimate jumped), NaN samples count as
    missing, and the mission lands."""
    alt = AltitudeSensorParams(rate_hz=1 / 0.03, sigma=0.005,
                               corrupt=((7.0, 7.03, 1e6), (8.0, 8.3, math.nan)))
    brg = BearingSensorParams(rate_hz=1 / 0.03, sigma=0.3 * DEG,
                              corrupt=((8.0, 8.3, math.nan), (9.0, 9.03, 0.3)))
    mission = _mission(bearing=brg, altitude=alt)
    m = mission.run(seed=11).metrics
    _typed(m)
    assert m["rejected_altitude"] + m["rejected_position"] >= 1
    assert m["outcome_kind"] == "landed"
    assert m["fallbacks"] == 0
