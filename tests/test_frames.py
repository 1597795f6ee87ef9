"""Frame conversions ENU/FLU <-> NED/FRD, quaternion order, thrust normalisation."""

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.geometry import (
    quat_from_axis_angle,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_rotation,
)
from hmas.interop.frames import (
    ThrustModel,
    enu_to_ned,
    flu_to_frd,
    frd_to_flu,
    ned_to_enu,
    quat_enu_flu_to_ned_frd,
    quat_from_xyzw,
    quat_ned_frd_to_enu_flu,
    quat_to_xyzw,
    rot_enu_flu_to_ned_frd,
)

finite = st.floats(-10, 10, allow_nan=False)
vec3 = st.tuples(finite, finite, finite).map(np.array)
quat = st.tuples(finite, finite, finite, finite).filter(
    lambda t: np.linalg.norm(t) > 1e-3).map(lambda t: quat_normalize(np.array(t)))


def same_rotation(p, q, tol=1e-9):
    return min(np.abs(p - q).max(), np.abs(p + q).max()) < tol


@settings(max_examples=60, deadline=None)
@given(vec3)
def test_vector_maps_are_involutions(v):
    assert np.allclose(ned_to_enu(enu_to_ned(v)), v)
    assert np.allclose(frd_to_flu(flu_to_frd(v)), v)


@settings(max_examples=60, deadline=None)
@given(quat)
def test_quaternion_round_trip(q):
    back = quat_ned_frd_to_enu_flu(quat_enu_flu_to_ned_frd(q))
    assert same_rotation(back, q)
    assert np.isclose(np.linalg.norm(quat_enu_flu_to_ned_frd(q)), 1.0)


@settings(max_examples=60, deadline=None)
@given(quat, vec3)
def test_quaternion_conversion_commutes_with_rotating_vectors(q, v_body_flu):
    """R_ned_frd (T_b v) = T_w (R_enu_flu v): the same physical vector in both conventions."""
    q_px4 = quat_enu_flu_to_ned_frd(q)
    lhs = quat_rotate(q_px4, flu_to_frd(v_body_flu))
    rhs = enu_to_ned(quat_rotate(q, v_body_flu))
    assert np.allclose(lhs, rhs, atol=1e-9)
    assert np.allclose(quat_to_rotation(q_px4), rot_enu_flu_to_ned_frd(quat_to_rotation(q)))


def test_known_attitudes_in_both_conventions():
    # level, nose east in ENU (identity) == level, yaw +90 deg (nose east) in NED
    q_ned = quat_enu_flu_to_ned_frd([1.0, 0, 0, 0])
    assert same_rotation(q_ned, quat_from_axis_angle([0, 0, 1], np.pi / 2))
    # level, nose north: ENU yaw +90 deg about z-up == NED identity (yaw 0)
    q_ned = quat_enu_flu_to_ned_frd(quat_from_axis_angle([0, 0, 1], np.pi / 2))
    assert same_rotation(q_ned, np.array([1.0, 0, 0, 0]))
    # nose north, right wing down by 30 deg: both body frames share the forward axis, so the
    # same physical roll is +30 deg about x in FLU (left wing up) and in FRD (right wing down).
    q_enu = quat_rotate_compose(quat_from_axis_angle([0, 0, 1], np.pi / 2),
                                quat_from_axis_angle([1, 0, 0], np.pi / 6))
    assert same_rotation(quat_enu_flu_to_ned_frd(q_enu),
                         quat_from_axis_angle([1, 0, 0], np.pi / 6))


def quat_rotate_compose(p, q):
    return quat_multiply(p, q)


def test_known_vectors():
    assert np.allclose(enu_to_ned([1.0, 2.0, 3.0]), [2.0, 1.0, -3.0])
    assert np.allclose(flu_to_frd([1.0, 2.0, 3.0]), [1.0, -2.0, -3.0])
    # a yaw rate to the left (+z FLU) is a negative yaw rate in FRD
    assert np.allclose(flu_to_frd([0, 0, 0.5]), [0, 0, -0.5])


def test_scalar_last_round_trip():
    q = np.array([0.1, 0.2, 0.3, 0.9])
    assert np.allclose(quat_to_xyzw(q), [0.2, 0.3, 0.9, 0.1])
    assert np.allclose(quat_from_xyzw(quat_to_xyzw(q)), q)


def test_bad_shapes_raise_typed_errors():
    with pytest.raises(InvalidInputError, match=r"\(\.\.\., 3\)"):
        enu_to_ned([1.0, 2.0])
    with pytest.raises(InvalidInputError, match="w, x, y, z"):
        quat_enu_flu_to_ned_frd([1.0, 0.0, 0.0])


@pytest.mark.parametrize("model", ["linear", "quadratic"])
def test_thrust_model_hover_and_inverse(model):
    tm = ThrustModel(mass_kg=1.5, hover_thrust=0.4, model=model)
    assert np.isclose(tm.to_normalized(1.5 * 9.81), 0.4)
    f = np.linspace(0.0, tm.max_newtons, 7)
    assert np.allclose(tm.to_newtons(tm.to_normalized(f)), f)
    assert tm.to_normalized(1e6) == 1.0 and tm.to_normalized(-3.0) == 0.0


def test_thrust_model_values():
    # linear: twice the hover force -> twice the hover command; quadratic: sqrt(2) times
    assert np.isclose(ThrustModel(1.0, 0.3).to_normalized(2 * 9.81), 0.6)
    assert np.isclose(ThrustModel(1.0, 0.3, "quadratic").to_normalized(2 * 9.81),
                      0.3 * np.sqrt(2))


@pytest.mark.parametrize("kw", [dict(mass_kg=0.0), dict(mass_kg=1.0, hover_thrust=1.2),
                                dict(mass_kg=1.0, model="cubic"),
                                dict(mass_kg=1.0, u_min=0.5, u_max=0.4)])
def test_thrust_model_rejects_bad_config(kw):
    with pytest.raises(InvalidConfigError):
        ThrustModel(**kw)
