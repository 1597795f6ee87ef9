"""Property tests of ``hmas.geometry``: quaternions, SO(3), skew/vee, projector, S² maps.

Independent references: ``scipy.linalg.expm`` for the exact rotation of a constant body rate,
``numpy.cross`` for skew matrices, and finite differences for the quaternion kinematics.
Tolerances are a few hundred ulps (1e-12) for algebraic identities, and O(dt²) for the
first-order comparison of ``quat_integrate`` with ``quat_derivative``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.linalg as sla
from hypothesis import given, settings
from hypothesis import strategies as st
from hypothesis.extra.numpy import arrays

from hmas.errors import DegenerateGeometryError, InvalidInputError
from hmas.geometry import (
    bearing,
    geodesic_angle,
    is_unit_quaternion,
    normalize,
    projector,
    quat_conjugate,
    quat_derivative,
    quat_error,
    quat_error_vector,
    quat_from_axis_angle,
    quat_identity,
    quat_integrate,
    quat_inverse,
    quat_M,
    quat_multiply,
    quat_normalize,
    quat_rotate,
    quat_to_axis_angle,
    quat_to_rotation,
    rotation_angle,
    rotation_to_quat,
    skew,
    sphere_exp,
    sphere_log,
    vee,
)

PROPS = settings(max_examples=60, deadline=None)  # per test: no global profile side effects

finite = st.floats(-10.0, 10.0, allow_nan=False, allow_infinity=False)
vec3 = arrays(np.float64, 3, elements=finite)
vec4 = arrays(np.float64, 4, elements=finite)


def _nonzero(v, tol=1e-3):
    return np.linalg.norm(v) > tol


unit_quat = vec4.filter(_nonzero).map(lambda q: q / np.linalg.norm(q))
unit_vec = vec3.filter(_nonzero).map(lambda v: v / np.linalg.norm(v))
TOL = 1e-12


def _same_rotation(p, q, tol=1e-10):
    return min(np.abs(p - q).max(), np.abs(p + q).max()) <= tol


# ----------------------------------------------------------------------------- quaternions
@PROPS
@given(vec4.filter(_nonzero))
def test_rotation_matrix_is_proper_orthogonal(q):
    R = quat_to_rotation(q)  # normalises first
    assert np.allclose(R @ R.T, np.eye(3), atol=TOL)
    assert np.isclose(np.linalg.det(R), 1.0, atol=TOL)


@PROPS
@given(unit_quat)
def test_quaternion_rotation_round_trip(q):
    q2 = rotation_to_quat(quat_to_rotation(q))
    assert np.isclose(np.linalg.norm(q2), 1.0, atol=TOL)
    assert q2[0] >= 0.0
    assert _same_rotation(q, q2)
    assert np.allclose(quat_to_rotation(q2), quat_to_rotation(q), atol=1e-12)


@PROPS
@given(unit_vec, st.floats(np.pi - 1e-6, np.pi))
def test_round_trip_near_pi(axis, angle):
    """Angles at and just below π (w ≈ 0): Shepperd's branch selection must stay stable."""
    q = quat_from_axis_angle(axis, angle)
    q2 = rotation_to_quat(quat_to_rotation(q))
    assert _same_rotation(q, q2, tol=1e-9)
    ax2, ang2 = quat_to_axis_angle(q2)
    assert np.isclose(ang2, angle, atol=1e-9)
    assert np.isclose(rotation_angle(quat_to_rotation(q)), angle, atol=1e-9)


def test_rotation_to_quat_is_vectorised_over_leading_axes():
    rng = np.random.default_rng(3)
    q = rng.standard_normal((2, 5, 4))
    q /= np.linalg.norm(q, axis=-1, keepdims=True)
    R = quat_to_rotation(q)
    Q = rotation_to_quat(R)
    assert Q.shape == (2, 5, 4)
    loop = np.array([[rotation_to_quat(R[a, b]) for b in range(5)] for a in range(2)])
    assert np.array_equal(Q, loop)
    assert np.allclose(quat_to_rotation(Q), R, atol=1e-12)
    assert np.array_equal(rotation_to_quat(np.eye(3)), [1.0, 0.0, 0.0, 0.0])


@PROPS
@given(unit_quat, unit_quat)
def test_product_matches_matrix_product(p, q):
    pq = quat_multiply(p, q)
    assert np.isclose(np.linalg.norm(pq), 1.0, atol=TOL)
    assert np.allclose(quat_to_rotation(pq), quat_to_rotation(p) @ quat_to_rotation(q),
                       atol=1e-12)


@PROPS
@given(vec4.filter(_nonzero), unit_quat, unit_quat)
def test_product_algebra(a, p, q):
    # |a ∘ b| = |a| |b|, conjugate of a product, inverse
    assert np.isclose(np.linalg.norm(quat_multiply(a, p)), np.linalg.norm(a), rtol=1e-12)
    assert np.allclose(quat_conjugate(quat_multiply(p, q)),
                       quat_multiply(quat_conjugate(q), quat_conjugate(p)), atol=TOL)
    assert np.allclose(quat_multiply(a, quat_inverse(a)), quat_identity(), atol=1e-12)
    assert np.allclose(quat_normalize(a), a / np.linalg.norm(a), atol=TOL)
    assert is_unit_quaternion(quat_normalize(a))


@PROPS
@given(unit_quat, vec3)
def test_quat_rotate_is_conjugation(q, v):
    rotated = quat_multiply(quat_multiply(q, np.r_[0.0, v]), quat_conjugate(q))
    assert np.allclose(rotated[1:], quat_rotate(q, v), atol=1e-11)
    assert np.isclose(rotated[0], 0.0, atol=1e-11)


@PROPS
@given(unit_quat, vec3)
def test_M_is_the_product_with_a_pure_quaternion(q, w):
    """Errata (2.4): ``M(q) ω = q ∘ [0, ω]``; for unit q the columns are orthonormal and ⟂ q."""
    M = quat_M(q)
    assert M.shape == (4, 3)
    assert np.allclose(M @ w, quat_multiply(q, np.r_[0.0, w]), atol=1e-12)
    assert np.allclose(M.T @ M, np.eye(3), atol=1e-12)
    assert np.allclose(M.T @ q, 0.0, atol=1e-12)
    assert np.allclose(quat_derivative(q, w), 0.5 * M @ w, atol=TOL)


@PROPS
@given(unit_quat, vec3, st.floats(1e-3, 1.0))
def test_integrate_is_exact_for_constant_body_rate(q, w, dt):
    q1 = quat_integrate(q, w, dt)
    assert np.isclose(np.linalg.norm(q1), 1.0, atol=TOL)
    # independent reference: R(t+dt) = R(t) expm(dt [ω]_x) for a body-frame rate
    assert np.allclose(quat_to_rotation(q1), quat_to_rotation(q) @ sla.expm(dt * skew(w)),
                       atol=1e-9)
    # semigroup: two half steps = one step
    assert np.allclose(quat_integrate(quat_integrate(q, w, dt / 2), w, dt / 2), q1, atol=1e-12)
    # backwards in time undoes the step
    assert np.allclose(quat_integrate(q1, w, -dt), q, atol=1e-12)


@PROPS
@given(unit_quat, vec3)
def test_integrate_matches_derivative_for_small_dt(q, w):
    """(q(dt) - q(-dt)) / 2dt = ½ M(q) ω up to O(dt² |ω|³)."""
    dt = 1e-5
    fd = (quat_integrate(q, w, dt) - quat_integrate(q, w, -dt)) / (2 * dt)
    bound = 1e-9 + dt**2 * np.linalg.norm(w) ** 3
    assert np.abs(fd - quat_derivative(q, w)).max() <= bound


def test_integrate_zero_rate_and_many_steps_stays_on_sphere():
    q = quat_from_axis_angle([1.0, 2.0, 3.0], 0.7)
    assert np.array_equal(quat_integrate(q, np.zeros(3), 0.1), q)
    w = np.array([3.0, -2.0, 5.0])
    for _ in range(10000):
        q = quat_integrate(q, w, 1e-3)
    assert abs(np.linalg.norm(q) - 1.0) < 1e-13


@PROPS
@given(unit_quat, unit_quat)
def test_error_quaternion(q, r):
    e = quat_error(q, r)
    assert e[0] >= 0.0
    assert np.allclose(quat_error_vector(q, q), 0.0, atol=TOL)
    assert np.allclose(quat_error(q, q), quat_identity(), atol=TOL)
    # e ∘ r = ±q
    assert _same_rotation(quat_multiply(e, r), q)
    assert np.allclose(quat_error_vector(q, r), e[1:])


@PROPS
@given(unit_vec, st.floats(0.0, np.pi))
def test_axis_angle_round_trip(axis, angle):
    q = quat_from_axis_angle(axis, angle)
    assert np.isclose(np.linalg.norm(q), 1.0, atol=TOL)
    ax2, ang2 = quat_to_axis_angle(q)
    assert np.isclose(ang2, angle, atol=1e-9)
    if angle > 1e-6:
        assert np.allclose(ax2, axis, atol=1e-8)
    assert np.allclose(quat_to_rotation(q), sla.expm(angle * skew(axis)), atol=1e-10)
    assert np.isclose(rotation_angle(quat_to_rotation(q)), angle, atol=1e-12)


def test_axis_angle_broadcasts():
    q = quat_from_axis_angle([[1.0, 0, 0], [0, 1.0, 0]], np.pi)
    assert q.shape == (2, 4)
    q = quat_from_axis_angle([0.0, 0.0, 2.0], [0.0, 0.5, 1.0])
    assert q.shape == (3, 4) and np.allclose(np.linalg.norm(q, axis=1), 1.0)


def test_quaternion_bad_input_is_typed():
    with pytest.raises(InvalidInputError):
        quat_normalize([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError):
        quat_inverse([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError):
        quat_to_rotation([0.0, 0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError):
        quat_to_rotation([1.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError):
        quat_to_rotation([np.nan, 0.0, 0.0, 1.0])
    with pytest.raises(InvalidInputError):
        quat_from_axis_angle([0.0, 0.0, 0.0], 1.0)
    with pytest.raises(InvalidInputError):
        rotation_to_quat(np.eye(4))


# ----------------------------------------------------------------------------- SO(3) helpers
@PROPS
@given(vec3, vec3)
def test_skew_and_vee(x, y):
    S = skew(x)
    assert np.allclose(S @ y, np.cross(x, y), atol=1e-12)
    assert np.array_equal(S, -S.T)
    assert np.array_equal(vee(S), x)


@PROPS
@given(vec3.filter(_nonzero), vec3, st.floats(0.1, 10.0) | st.floats(-10.0, -0.1))
def test_projector_properties(x, y, alpha):
    """Errata (2.20): ``P(x) = I - x x^T / (x^T x)``: symmetric, idempotent, ``P x = 0``."""
    P = projector(x)
    assert np.allclose(P, P.T, atol=TOL)
    assert np.allclose(P @ P, P, atol=1e-12)
    assert np.allclose(P @ x, 0.0, atol=1e-11)
    assert np.isclose(np.trace(P), 2.0, atol=1e-12)
    assert np.isclose(np.dot(P @ y, x), 0.0, atol=1e-9)
    assert np.allclose(projector(alpha * x), P, atol=1e-12)
    u = x / np.linalg.norm(x)
    # P(b) = -[b]_x^2 for a unit b
    assert np.allclose(P, -skew(u) @ skew(u), atol=1e-12)


def test_projector_vectorised_and_zero_vector():
    X = np.random.default_rng(0).standard_normal((4, 2, 3))
    P = projector(X)
    assert P.shape == (4, 2, 3, 3)
    assert np.allclose(P[1, 1], projector(X[1, 1]))
    with pytest.raises(DegenerateGeometryError):
        projector([0.0, 0.0, 0.0])


# ----------------------------------------------------------------------------- sphere S²
def _tangent(b, v):
    return v - np.dot(v, b) * b


@PROPS
@given(unit_vec, vec3)
def test_exp_lands_on_sphere_at_arc_length(b, v):
    t = _tangent(b, v)
    c = sphere_exp(b, t)
    assert np.isclose(np.linalg.norm(c), 1.0, atol=TOL)
    theta = np.linalg.norm(t)
    wrapped = np.abs((theta + np.pi) % (2 * np.pi) - np.pi)  # the geodesic angle is ≤ π
    assert np.isclose(geodesic_angle(b, c), wrapped, atol=1e-9)


@PROPS
@given(unit_vec, vec3.filter(lambda v: np.linalg.norm(v) < 3.0))
def test_log_of_exp(b, v):
    t = _tangent(b, v)
    if np.linalg.norm(t) > np.pi - 1e-3:
        t = t * (np.pi - 1e-3) / np.linalg.norm(t)
    assert np.allclose(sphere_log(b, sphere_exp(b, t)), t, atol=1e-9)


@PROPS
@given(unit_vec, unit_vec)
def test_exp_of_log(b, c):
    if np.dot(b, c) < -1.0 + 1e-9:  # (near-)antipodal: direction not unique
        return
    v = sphere_log(b, c)
    assert np.isclose(np.dot(v, b), 0.0, atol=1e-12)
    assert np.isclose(np.linalg.norm(v), geodesic_angle(b, c), atol=1e-12)
    assert np.allclose(sphere_exp(b, v), c, atol=1e-7)


@PROPS
@given(unit_vec, unit_vec, st.sampled_from([1e-15, 1e-12, 1e-9, 1e-6]))
def test_near_zero_edge_cases(b, d, eps):
    t = _tangent(b, d)
    if np.linalg.norm(t) < 1e-3:
        return
    t = eps * t / np.linalg.norm(t)
    c = sphere_exp(b, t)
    assert np.allclose(c, b + t, atol=1e-12)  # exp ≈ b + v to first order
    assert np.allclose(sphere_log(b, c), t, atol=1e-12)
    assert np.allclose(sphere_log(b, b), 0.0)
    assert geodesic_angle(b, b) == 0.0


@PROPS
@given(unit_vec, unit_vec, st.sampled_from([1e-9, 1e-6, 1e-3]))
def test_near_pi_edge_cases(b, d, eps):
    t = _tangent(b, d)
    if np.linalg.norm(t) < 1e-3:
        return
    u = t / np.linalg.norm(t)
    c = sphere_exp(b, (np.pi - eps) * u)
    assert np.isclose(geodesic_angle(b, c), np.pi - eps, atol=1e-9)
    v = sphere_log(b, c)
    assert np.isclose(np.linalg.norm(v), np.pi - eps, atol=1e-9)
    if eps >= 1e-6:  # the direction of the geodesic is resolvable
        assert np.allclose(v / np.linalg.norm(v), u, atol=1e-6)
    # exactly π reaches the antipode, whose log is undefined
    assert np.allclose(sphere_exp(b, np.pi * u), -b, atol=1e-12)
    with pytest.raises(DegenerateGeometryError):
        sphere_log(b, -b)


@PROPS
@given(unit_vec, unit_vec)
def test_geodesic_angle_is_a_symmetric_angle(a, b):
    g = geodesic_angle(a, b)
    assert 0.0 <= g <= np.pi
    assert g == geodesic_angle(b, a)
    assert np.isclose(np.cos(g), np.dot(a, b), atol=1e-12)
    assert np.isclose(geodesic_angle(a, -a), np.pi, atol=1e-12)


def test_sphere_maps_are_vectorised():
    rng = np.random.default_rng(1)
    b = normalize(rng.standard_normal((5, 3)))
    c = normalize(rng.standard_normal((5, 3)))
    v = sphere_log(b, c)
    assert v.shape == (5, 3)
    assert np.allclose(sphere_exp(b, v), c, atol=1e-12)
    assert np.allclose(v[2], sphere_log(b[2], c[2]))
    assert geodesic_angle(b, c).shape == (5,)


def test_bearing_and_normalize():
    assert np.allclose(bearing([0, 0, 0], [0, 3, 4]), [0, 0.6, 0.8])
    with pytest.raises(DegenerateGeometryError):
        bearing([1, 2, 3], [1, 2, 3])
    with pytest.raises(DegenerateGeometryError):
        normalize([0.0, 0.0, 0.0])
    with pytest.raises(InvalidInputError):
        normalize([1.0, np.inf, 0.0])
    with pytest.raises(InvalidInputError):
        geodesic_angle([1.0, 0.0], [0.0, 1.0])


# ------------------------------------------------------------------ bad input (review fixes)

@pytest.mark.parametrize("call", [
    lambda: projector([np.nan, 0.0, 1.0]),
    lambda: bearing([0.0, 0.0, 0.0], [np.inf, 0.0, 0.0]),
    lambda: geodesic_angle([1.0, 0.0, 0.0], [np.nan, 0.0, 0.0]),
    lambda: quat_integrate([1.0, 0.0, 0.0, 0.0], [0.0, 0.0, 1.0], float("nan")),
    lambda: quat_integrate([1.0, 0.0, 0.0, 0.0], [0.0, np.nan, 1.0], 0.01),
])
def test_non_finite_input_raises_instead_of_returning_nan(call):
    # each of these used to return NaN silently
    with pytest.raises(InvalidInputError, match="finite|NaN"):
        call()


def test_exp_and_log_maps_need_points_on_the_sphere():
    # a non-unit base point used to give a wrong point silently (exp) or a wrong vector (log)
    with pytest.raises(InvalidInputError, match="unit vectors"):
        sphere_exp([2.0, 0.0, 0.0], [0.0, 0.1, 0.0])
    with pytest.raises(InvalidInputError, match="unit vectors"):
        sphere_log([1.0, 0.0, 0.0], [0.0, 3.0, 0.0])
    # within the tolerance (1e-6) still accepted
    c = sphere_exp([1.0 + 1e-9, 0.0, 0.0], [0.0, 0.1, 0.0])
    assert np.isclose(geodesic_angle([1.0, 0.0, 0.0], c), 0.1)
