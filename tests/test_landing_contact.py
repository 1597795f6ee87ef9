"""The one ground-contact rule (hmas.sim.contact.GroundContact) and its users: the landing
mission loop and the MAVLink vehicle simulator both run it on the engine."""

import numpy as np
import pytest

from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.sim.contact import GroundContact, level_keep_yaw


def _state(z, vz, xy=(0.0, 0.0), yaw=0.7, tilt=0.2):
    x = np.zeros(13)
    x[0:2], x[2], x[5] = xy, z, vz
    x[3:5] = (0.4, -0.3)
    q = np.array([np.cos(yaw / 2), 0.0, 0.0, np.sin(yaw / 2)])
    x[6:10] = q + np.array([0.0, tilt, 0.0, 0.0])
    x[6:10] /= np.linalg.norm(x[6:10])
    x[10:13] = (0.1, 0.2, 0.3)
    return x


def test_no_touchdown_before_take_off_and_resting_on_the_ground():
    c = GroundContact()
    x = c.apply(0.0, _state(-0.01, -0.2), {})
    assert c.touchdown is None and c.in_contact and not c.airborne
    assert x[2] == 0.0 and np.all(x[3:6] == 0.0) and np.all(x[10:13] == 0.0)
    # level, the yaw kept: the unit quaternion of the (w, z) part
    q = _state(-0.01, -0.2)[6:10]
    assert np.array_equal(x[6:10], level_keep_yaw(q))
    assert x[7] == 0.0 and x[8] == 0.0 and np.hypot(x[6], x[9]) == pytest.approx(1.0)
    assert np.arctan2(x[9], x[6]) == pytest.approx(np.arctan2(q[3], q[0]))


def test_climbing_on_the_ground_keeps_its_speed():
    c = GroundContact()
    x = c.apply(0.0, _state(-1e-4, 0.5), {})
    assert x[2] == 0.0 and x[5] == 0.5 and x[3] == 0.4


def test_touchdown_is_recorded_once_and_the_platform_carries_the_vehicle():
    def platform(t):
        return np.array([1.0 * t, 0.0, 0.0])

    c = GroundContact(platform)
    sig = {}
    c.apply(1.0, _state(0.5, -0.5, xy=(1.0, 0.0)), sig)
    assert c.airborne and not sig["contact"]
    c.apply(2.0, _state(-0.01, -0.6, xy=(2.1, 0.05)), sig)
    td = sig["touchdown"]
    assert td["t"] == 2.0 and td["vz"] == -0.6 and td["on_platform"]
    assert td["xy_error"] == pytest.approx(np.hypot(0.1, 0.05))
    x = c.apply(3.0, _state(-0.001, 0.0, xy=(2.1, 0.05)), sig)
    assert sig["touchdown"] is td  # the first contact only
    assert x[0] == pytest.approx(3.1) and x[1] == pytest.approx(0.05)


def test_off_the_deck_the_vehicle_stays_where_it_landed():
    c = GroundContact(lambda t: np.array([t, 0.0, 0.0]), deck_half_size=0.5)
    c.apply(0.0, _state(1.0, -0.5), {})
    c.apply(1.0, _state(-0.01, -0.5, xy=(2.0, 0.0)), {})
    assert not c.touchdown["on_platform"]
    x = c.apply(2.0, _state(-0.01, 0.0, xy=(2.0, 0.0)), {})
    assert x[0] == 2.0


def test_bad_arguments_are_typed_errors():
    with pytest.raises(InvalidInputError, match="callable"):
        GroundContact(platform=3.0)
    with pytest.raises(InvalidConfigError, match="airborne_altitude"):
        GroundContact(airborne_altitude=0.0)
    with pytest.raises(InvalidConfigError, match="deck_half_size"):
        GroundContact(deck_half_size=-1.0)


def test_mavlink_vehicle_sim_steps_the_engine_with_the_contact_rule():
    """Unarmed on the ground: the vehicle rests (the contact rule, no penetration); the engine
    ticks once per step at dt."""
    from hmas.interop.mavlink_sim import VehicleSim, VehicleSimConfig

    vs = VehicleSim(VehicleSimConfig(dt=0.002))
    for _ in range(50):
        vs.step()
    assert vs.engine.k == 50 and vs.t == pytest.approx(0.1)
    assert vs.x[2] == 0.0 and vs.in_contact and vs.t_touchdown is None
    assert vs.contact is vs.engine.contact
