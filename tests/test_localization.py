"""Bearing-only localization maths and solvers (thesis §3.3; issue 4)."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.errors import (
    DegenerateGeometryError,
    HmasError,
    InvalidInputError,
    MeasurementError,
)
from hmas.estimation.localization import (
    STATUS,
    bearing_function,
    bearing_jacobian,
    condition_number,
    information_matrix,
    line_initialization,
    localize,
    localize_batch,
    noise_covariances,
    reward_J,
    reward_J_closed_form,
    sandwich_covariance,
    theoretical_covariance,
    theta_M,
)
from hmas.geometry import isotropic_cov, perturb_bearings
from hmas.scenarios.localization import SCENARIOS

SIGMA = np.pi / 180.0  # σ = 1° read as Σ_v̄ = (π/180)² I (REFERENCE errata of §3.5.1)
ORIGIN = np.zeros(3)


def _noisy(P, N, seed, sigma=SIGMA, target=ORIGIN):
    b = bearing_function(target, P)
    rng = np.random.default_rng(seed)
    return perturb_bearings(np.broadcast_to(b, (N,) + b.shape), isotropic_cov(sigma), rng)


# --- Fig. 3.2: J and c_Σ from (3.24) ---------------------------------------------------------

# Fig. 3.2 (a, b, c) with the seeker positions reconstructed in REFERENCE.md. REFERENCE states
# that these positions reproduce J and c_Σ to three digits of the computed values
# (0.755e3 / 105, 18.6e3 / 3.00, 23.7e3 / 1.22): the tolerance is half a unit of the third
# significant digit (c_Σ = 3 and 1.2 are printed with one and two digits; we check the three
# computed digits, which are tighter).
FIG_3_2 = {
    "S_a": (0.755e3, 0.5, 105.0, 0.5),
    "S_b": (18.6e3, 50.0, 3.00, 0.005),
    "S_c": (23.7e3, 50.0, 1.22, 0.005),
}


@pytest.mark.parametrize("name", list(FIG_3_2))
def test_fig_3_2_J_and_condition_number(name):
    J_ref, J_tol, c_ref, c_tol = FIG_3_2[name]
    P = np.asarray(SCENARIOS[name])
    J = reward_J_closed_form(ORIGIN, P, SIGMA)  # (3.24)
    assert abs(J - J_ref) <= J_tol
    # (3.20b) through the general information matrix gives the same number
    assert reward_J(ORIGIN, P, sigma=SIGMA) == pytest.approx(J, rel=1e-12)
    c = condition_number(theoretical_covariance(ORIGIN, P, sigma=SIGMA))
    assert abs(c - c_ref) <= c_tol


def test_theta_M_fig_3_2():
    # Fig. 3.2: 0.16 / 1.05 rad (printed to two digits: ±0.005); S_c is printed 1.47, but the
    # reconstructed positions give 1.50 (REFERENCE), which is what we check.
    got = {k: float(theta_M(bearing_function(ORIGIN, np.asarray(v))))
           for k, v in SCENARIOS.items()}
    assert got["S_a"] == pytest.approx(0.16, abs=0.005)
    assert got["S_b"] == pytest.approx(1.05, abs=0.005)
    assert got["S_c"] == pytest.approx(1.50, abs=0.005)
    # errata of (3.26): θ_M ∈ [0, π/2], also for anti-parallel bearings
    b = np.array([[1.0, 0, 0], [-1.0, 0, 0], [0, 1.0, 0]])
    t = float(theta_M(b))
    assert 0.0 <= t <= np.pi / 2
    assert t == pytest.approx((0 + np.pi / 2 + np.pi / 2) / 3)


# --- Jacobian, covariance ---------------------------------------------------------------------


def test_jacobian_3_12_matches_finite_differences():
    rng = np.random.default_rng(3)
    P = rng.uniform(-10, 10, (4, 3))
    p = np.array([0.7, -1.2, 2.1])
    F = bearing_jacobian(p, P)
    assert F.shape == (12, 3)
    h = 1e-6
    fd = np.zeros((12, 3))
    for j in range(3):
        e = np.zeros(3)
        e[j] = h
        fd[:, j] = (bearing_function(p + e, P) - bearing_function(p - e, P)).ravel() / (2 * h)
    # central differences: truncation O(h²) ~ 1e-12, rounding ~ 1e-16 / h = 1e-10
    np.testing.assert_allclose(F, fd, atol=1e-8)


def test_sandwich_3_18_equals_3_19_for_optimal_weight():
    P = np.asarray(SCENARIOS["S_b"])
    p = np.array([0.1, 0.2, -0.1])
    C = np.diag([1.0, 2.0, 0.5]) * SIGMA**2
    Sn = np.kron(np.eye(3), C)
    S18 = sandwich_covariance(p, P, np.linalg.inv(Sn), Sn)
    S19 = theoretical_covariance(p, P, cov=C)
    np.testing.assert_allclose(S18, S19, rtol=1e-9)
    # a sub-optimal weight (identity) gives a larger covariance (Gauss-Markov)
    S_id = sandwich_covariance(p, P, np.eye(9), Sn)
    assert np.all(np.linalg.eigvalsh(S_id - S19) > -1e-12)


def test_information_isotropic_equals_closed_form_3_24():
    P = np.asarray(SCENARIOS["S_c"])
    p = np.array([0.3, -0.2, 0.4])
    sig = np.array([1.0, 2.0, 0.5]) * SIGMA
    b = bearing_function(p, P)
    d = np.linalg.norm(p - P, axis=1)
    H324 = sum((np.eye(3) - np.outer(bi, bi)) / (si**2 * di**2) for bi, si, di in zip(b, sig, d))
    np.testing.assert_allclose(information_matrix(p, P, sigma=sig), H324, rtol=1e-12)


# --- solver -----------------------------------------------------------------------------------


def test_noiseless_bearings_give_the_exact_target():
    rng = np.random.default_rng(7)
    P = rng.uniform(-20, 20, (5, 3))
    pt = np.array([1.5, -2.0, 3.0])
    b = bearing_function(pt, P)
    r = localize(P, b, sigma=SIGMA)
    assert r.converged
    np.testing.assert_allclose(r.estimate, pt, atol=1e-10)
    # the line initialisation (3.16) is already exact, so the first update is ~0: 1 iteration
    assert r.iterations == 1
    # from a poor warm start the iteration still reaches the exact target
    r2 = localize(P, b, sigma=SIGMA, initial=pt + np.array([2.0, 1.0, -1.0]))
    assert r2.converged and r2.iterations > 1
    np.testing.assert_allclose(r2.estimate, pt, atol=1e-8)


def test_iteration_convention_and_cap():
    P = np.asarray(SCENARIOS["S_a"])
    B = _noisy(P, 1, seed=11)[0]
    r = localize(P, B, sigma=SIGMA)
    assert r.converged and r.last_step <= 1e-4
    # every update counted, the last (below eps) included: with max_iter = iterations - 1 the
    # same run stops one update short and reports non-convergence
    r_cap = localize(P, B, sigma=SIGMA, max_iter=r.iterations - 1)
    assert not r_cap.converged and r_cap.iterations == r.iterations - 1
    assert r_cap.last_step > 1e-4


def test_warm_start_from_previous_estimate():
    P = np.asarray(SCENARIOS["S_c"])
    B = _noisy(P, 2, seed=5)
    r0 = localize(P, B[0], sigma=SIGMA)
    r1 = localize(P, B[1], sigma=SIGMA, initial=r0.estimate)
    np.testing.assert_allclose(r1.initial, r0.estimate)
    r1_cold = localize(P, B[1], sigma=SIGMA)
    np.testing.assert_allclose(r1.estimate, r1_cold.estimate, atol=1e-4)


def test_batched_and_single_paths_agree():
    P = np.asarray(SCENARIOS["S_a"])
    B = _noisy(P, 300, seed=1)
    R = localize_batch(P, B, sigma=SIGMA)
    assert np.all(R.status == 0) and np.all(R.converged)
    for k in range(B.shape[0]):
        s = localize(P, B[k], sigma=SIGMA)
        assert s.iterations == R.iterations[k]
        # same iteration; only the summation order differs (stacked 3n x 3n vs per seeker)
        np.testing.assert_allclose(R.estimate[k], s.estimate, rtol=0, atol=1e-11)
        np.testing.assert_allclose(R.covariance[k], s.covariance, rtol=1e-10)


def test_batch_with_per_trial_seekers_and_anisotropic_noise():
    rng = np.random.default_rng(2)
    N = 20
    P = rng.uniform(-10, 10, (N, 4, 3))
    C = np.diag([1.0, 3.0, 0.5]) * SIGMA**2
    b = bearing_function(np.zeros((N, 3)), P)
    B = perturb_bearings(b, C, rng)
    R = localize_batch(P, B, cov=C)
    for k in range(N):
        s = localize(P[k], B[k], cov=C)
        assert s.iterations == R.iterations[k]
        np.testing.assert_allclose(R.estimate[k], s.estimate, atol=1e-10)


def test_batch_flags_degenerate_trials_without_crashing():
    P = np.array([[-10.0, 0, 0], [0, -10.0, 0], [0, 0, -10.0]])
    good = bearing_function(ORIGIN, P)
    B = np.stack([good] * 4)
    B[1, 0] = np.nan  # invalid measurement
    B[2, 1] = 0.0  # zero-length bearing
    B[3] = np.array([1.0, 0, 0])  # all bearings parallel -> A singular
    R = localize_batch(P, B, sigma=SIGMA)
    assert R.status[0] == 0 and R.converged[0]
    assert R.status[1] == 2 and R.status[2] == 2 and R.status[3] == 3
    assert np.all(np.isnan(R.estimate[1:4]))
    assert not np.any(R.converged[1:4])
    assert set(R.errors()) >= {1, 2, 3}
    assert R.errors()[3] == STATUS[3]
    with pytest.raises(MeasurementError):
        R.raise_for_status()


def test_batch_flags_estimate_on_a_seeker():
    # seeker 0 sits on the target; its (arbitrary) bearing is the z axis through it, the other
    # two lines also pass through it: the line minimiser is seeker 0's position.
    P = np.array([[0.0, 0, 0], [10.0, 0, 0], [0, 10.0, 0]])
    b = np.array([[0, 0, 1.0], [-1.0, 0, 0], [0, -1.0, 0]])
    R = localize_batch(P, b[None], sigma=SIGMA)
    assert R.status[0] == 4 and np.all(np.isnan(R.estimate[0]))
    with pytest.raises(DegenerateGeometryError, match="seeker 0"):
        localize(P, b, sigma=SIGMA)


# --- bad input -> typed errors ----------------------------------------------------------------


def test_bad_inputs_raise_typed_errors():
    P = np.asarray(SCENARIOS["S_c"])
    b = bearing_function(ORIGIN, P)
    with pytest.raises(InvalidInputError, match="at least 2 seekers"):
        localize(P[:1], b[:1], sigma=SIGMA)
    with pytest.raises(InvalidInputError, match="shaped"):
        localize(P, b[:2], sigma=SIGMA)
    with pytest.raises(InvalidInputError, match=r"\(n, 3\)"):
        localize(P[:, :2], b, sigma=SIGMA)
    bn = b.copy()
    bn[1, 2] = np.nan
    with pytest.raises(MeasurementError, match="seekers \\[1\\]"):
        localize(P, bn, sigma=SIGMA)
    bz = b.copy()
    bz[2] = 0.0
    with pytest.raises(MeasurementError, match="zero length"):
        localize(P, bz, sigma=SIGMA)
    Pn = P.copy()
    Pn[0, 0] = np.inf
    with pytest.raises(InvalidInputError, match="NaN or inf"):
        localize(Pn, b, sigma=SIGMA)
    with pytest.raises(InvalidInputError, match="exactly one noise"):
        localize(P, b)
    with pytest.raises(InvalidInputError, match="positive definite"):
        localize(P, b, cov=np.diag([1.0, 0.0, 1.0]))
    with pytest.raises(InvalidInputError, match="sigma"):
        localize(P, b, sigma=-1.0)
    with pytest.raises(InvalidInputError, match="eps"):
        localize(P, b, sigma=SIGMA, eps=0.0)
    with pytest.raises(InvalidInputError, match="max_iter"):
        localize(P, b, sigma=SIGMA, max_iter=0)
    with pytest.raises(InvalidInputError, match="initial"):
        localize(P, b, sigma=SIGMA, initial=[0.0, np.nan, 0.0])
    with pytest.raises(InvalidInputError):
        localize_batch(P, b, sigma=SIGMA)  # needs (N, n, 3)
    with pytest.raises(InvalidInputError):
        localize_batch(P[:2], b[None], sigma=SIGMA)


def test_collinear_bearings_say_so_and_which():
    P = np.array([[-10.0, 0, 0], [-20.0, 0, 0], [-30.0, 0, 0]])
    b = bearing_function(ORIGIN, P)  # all along +x
    with pytest.raises(DegenerateGeometryError, match=r"all 3 bearings .*parallel") as e:
        localize(P, b, sigma=SIGMA)
    assert "[0, 1, 2]" in str(e.value) and "1.0, 0.0, 0.0" in str(e.value)
    with pytest.raises(DegenerateGeometryError, match="parallel"):
        line_initialization(P, b)
    # anti-parallel bearings also define one line direction
    P2 = np.array([[-10.0, 0, 0], [10.0, 0, 0]])
    with pytest.raises(DegenerateGeometryError, match="parallel"):
        localize(P2, bearing_function(ORIGIN, P2), sigma=SIGMA)


def test_errors_are_hmas_errors_and_no_silent_nan():
    P = np.asarray(SCENARIOS["S_a"])
    b = bearing_function(ORIGIN, P)
    b[0] = [np.nan, 0, 0]
    with pytest.raises(HmasError):
        localize(P, b, sigma=SIGMA)


def test_noise_covariances_shapes():
    assert noise_covariances(3, sigma=0.1).shape == (3, 3, 3)
    assert noise_covariances(2, cov=np.eye(3)).shape == (2, 3, 3)
    with pytest.raises(InvalidInputError):
        noise_covariances(3, sigma=[0.1, 0.2])
    with pytest.raises(InvalidInputError, match="symmetric"):
        noise_covariances(3, cov=np.array([[1.0, 0.5, 0], [0, 1, 0], [0, 0, 1]]))


def test_theta_M_normalises_and_rejects_non_finite_bearings():
    # (3.26) assumes unit bearings: a scaled bearing used to give arcsin(clip(2)) = π/2 for a
    # pair at 30°, and NaN bearings a NaN θ_M
    from hmas.errors import InvalidInputError
    from hmas.estimation.localization import theta_M

    b = np.array([[1.0, 0.0, 0.0], [np.cos(np.pi / 6), np.sin(np.pi / 6), 0.0]])
    assert np.isclose(theta_M(b * [[1.0], [2.0]]), np.pi / 6)
    with pytest.raises(InvalidInputError):
        theta_M(np.array([[np.nan, 0.0, 0.0], [0.0, 1.0, 0.0]]))
