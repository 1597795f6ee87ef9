"""Bearing-only tracking of a moving target (issue 17): the EKF update against an independent
textbook EKF, NEES consistency in Monte Carlo (chi-square test at alpha = 0.05), bad input."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.errors import InvalidConfigError, InvalidInputError, MeasurementError
from hmas.estimation.tracking import BearingEKF, matched_maneuver_q, nees_band, observable_now
from hmas.models.target import MovingTarget3D, cv_process_noise, cv_transition
from hmas.scenarios.localization.config import SCENARIOS
from hmas.sim.systems.tracking import TrackingParams, run_tracking

SIGMA = float(np.deg2rad(1.0))
S_A = np.asarray(SCENARIOS["S_a"])


def _textbook_update(x, P, seekers, bearings, sigma):
    """Standard EKF update with the 2-D tangent measurement z_i = E_i^T b_i (Joseph form)."""
    rows, z = [], []
    for p_i, b in zip(seekers, bearings):
        r = x[:3] - p_i
        d = np.linalg.norm(r)
        f = r / d
        a = np.eye(3)[np.argmin(np.abs(f))]
        e1 = np.cross(f, a)
        e1 /= np.linalg.norm(e1)
        E = np.stack([e1, np.cross(f, e1)], axis=1)
        H = np.zeros((2, 6))
        H[:, :3] = E.T / d
        rows.append(H)
        z.append(E.T @ (b / np.linalg.norm(b)))
    H = np.vstack(rows)
    z = np.concatenate(z)
    R = sigma**2 * np.eye(H.shape[0])
    S = H @ P @ H.T + R
    K = P @ H.T @ np.linalg.inv(S)
    IKH = np.eye(6) - K @ H
    return x + K @ z, IKH @ P @ IKH.T + K @ R @ K.T


def test_information_form_update_equals_textbook_ekf():
    rng = np.random.default_rng(0)
    seekers = rng.normal(size=(10, 3)) * 15
    x = np.array([0.3, -0.2, 0.1, 1.0, 0.5, 0.0])
    P = np.diag([0.5, 0.4, 0.3, 2.0, 2.0, 2.0])
    truth = np.zeros(3)
    b = truth - seekers + rng.normal(scale=0.2, size=(10, 3))
    ekf = BearingEKF(0.01, SIGMA, x=x.copy(), P=P.copy())
    up = ekf.update(seekers, b)
    x_ref, P_ref = _textbook_update(x, P, seekers, b, SIGMA)
    assert np.max(np.abs(ekf.x - x_ref)) <= 1e-9
    assert np.max(np.abs(ekf.P - P_ref)) <= 1e-9 * np.abs(P_ref).max()
    assert up.dof == 20 and np.all(up.used)


def test_nan_bearing_of_one_seeker_is_skipped_and_others_used():
    rng = np.random.default_rng(1)
    seekers = rng.normal(size=(4, 3)) * 15
    b = -seekers + rng.normal(scale=0.1, size=(4, 3))
    x = np.array([0.2, 0.1, 0.0, 0.0, 0.0, 0.0])
    P = np.eye(6)
    b_nan = b.copy()
    b_nan[2] = np.nan
    a = BearingEKF(0.0, SIGMA, x=x.copy(), P=P.copy())
    up = a.update(seekers, b_nan)
    ref = BearingEKF(0.0, SIGMA, x=x.copy(), P=P.copy())
    ref.update(seekers[[0, 1, 3]], b[[0, 1, 3]])
    assert up.used.tolist() == [True, True, False, True]
    assert np.array_equal(a.x, ref.x) and np.array_equal(a.P, ref.P)
    with pytest.raises(MeasurementError, match="2 usable bearings"):
        BearingEKF(0.0, SIGMA).initialize(seekers, np.full((4, 3), np.nan), v_sigma=1.0)


def test_observability_condition():
    b = np.array([[1.0, 0, 0], [1.0, 0, 0]])
    assert not observable_now(np.zeros((2, 3)), b)  # parallel bearings: depth unobservable
    assert not observable_now(np.zeros((1, 3)), b[:1])  # one bearing: needs manoeuvres
    assert observable_now(np.zeros((2, 3)), np.array([[1.0, 0, 0], [0, 1.0, 0]]))


def test_nees_band_contains_dof_and_shrinks_with_runs():
    lo1, hi1 = nees_band(6, 1)
    lo50, hi50 = nees_band(6, 50)
    assert lo1 < lo50 < 6 < hi50 < hi1


def test_nees_inside_its_chi_square_band_in_monte_carlo():
    """20 independent runs of a nearly-constant-velocity target (the filter's own model, q
    matched); the run-averaged NEES at t = 3 s is chi2(6 M)/M for a consistent filter: test at
    alpha = 0.05 that it lies inside the two-sided band."""
    M, alpha = 20, 0.05
    q = 0.05
    params = TrackingParams(duration=3.0, active=False, q_filter=q)
    model = MovingTarget3D("constant_velocity", q=q)
    final = [run_tracking(S_A, np.zeros(3), [1.0, 0.5, 0.0], model, SIGMA, seed,
                          params).nees[-1] for seed in range(M)]
    lo, hi = nees_band(6, M, alpha)
    assert lo <= float(np.mean(final)) <= hi


def test_mismatched_filter_is_detected_by_the_same_test():
    """The test above can fail: a filter that believes the bearings 10x more accurate than
    they are (sigma/10) gives an average NEES far above the band."""
    M = 6
    from hmas.sim.systems import tracking as tr

    params = TrackingParams(duration=1.5, active=False, q_filter=0.05)
    model = MovingTarget3D("constant_velocity", q=0.05)
    vals = []
    for seed in range(M):
        sim = tr.build_tracking(S_A, np.zeros(3), [1.0, 0.5, 0.0], model, SIGMA,
                                np.random.default_rng(seed), np.random.default_rng(seed + 100),
                                params)
        sim.stages[2][0].ekf.sigma = SIGMA / 10  # overconfident filter
        vals.append(sim.run(1.5, final_sample=True).records["nees"][-1])
    assert np.mean(vals) > nees_band(6, M)[1]


def test_target_models():
    rng = np.random.default_rng(0)
    m = MovingTarget3D("maneuvering", a_max=0.7, hold_s=0.5)
    x = m.initial_state(np.zeros(3), [1.0, 0, 0])
    acc = []
    for k in range(20):
        x = m.step(x, k * 0.1, 0.1, rng)
        acc.append(x[6:].copy())
    acc = np.asarray(acc)
    assert np.all(np.linalg.norm(acc, axis=1) <= 0.7)
    assert np.array_equal(acc[0], acc[4]) and not np.array_equal(acc[4], acc[5])
    line = MovingTarget3D("constant_velocity")
    y = line.step(line.initial_state(np.zeros(3), [1.0, 2.0, 3.0]), 0.0, 0.5, rng)
    assert np.allclose(y[:3], [0.5, 1.0, 1.5], rtol=0, atol=1e-15)
    assert np.allclose(cv_transition(0.5) @ np.r_[0, 0, 0, 1.0, 2, 3], y[:6], atol=1e-15)
    Q = cv_process_noise(1.0, 3.0)
    assert Q[0, 0] == pytest.approx(1.0) and Q[0, 3] == pytest.approx(1.5) and Q[3, 3] == 3.0
    with pytest.raises(InvalidConfigError, match="accepted: constant_velocity, maneuvering"):
        MovingTarget3D("teleport")


def test_same_seed_same_run_and_seed_recorded():
    params = TrackingParams(duration=1.0, active=True)
    model = MovingTarget3D("maneuvering")
    a = run_tracking(S_A, np.zeros(3), [1.0, 0, 0], model, SIGMA, 5, params)
    b = run_tracking(S_A, np.zeros(3), [1.0, 0, 0], model, SIGMA, 5, params)
    assert a.seed == 5 and np.array_equal(a.error_m, b.error_m)
    assert np.array_equal(a.seekers, b.seekers)


def _final_nees_maneuvering(q: float, seeds) -> float:
    model = MovingTarget3D("maneuvering", a_max=0.5, hold_s=2.0)
    params = TrackingParams(duration=5.0, active=False, q_filter=q)
    return float(np.mean([run_tracking(S_A, np.zeros(3), [1.0, 0.5, 0.0], model, SIGMA, s,
                                       params).nees[-1] for s in seeds]))


def test_nees_of_the_maneuvering_target_inside_its_band_with_the_matched_q():
    """Bounded manoeuvres (|a| <= 0.5 m/s², redrawn every 2 s): the constant-velocity EKF with
    q = matched_maneuver_q (calibrated on seeds 0-19) is consistent on 16 other runs: their
    average NEES at t = 5 s lies inside the two-sided chi-square band (alpha = 0.05)."""
    M = 16
    q = matched_maneuver_q(0.5, 2.0)
    assert q == pytest.approx(0.05)
    lo, hi = nees_band(6, M)
    assert lo <= _final_nees_maneuvering(q, range(100, 100 + M)) <= hi


def test_an_over_cautious_q_on_the_maneuvering_target_falls_below_the_band():
    """The same test on the same 16 runs fails for q = 0.25 (the value used before the
    calibration): the NEES is below the band (the filter claims less than it knows)."""
    M = 16
    assert _final_nees_maneuvering(0.25, range(100, 100 + M)) < nees_band(6, M)[0]
    with pytest.raises(InvalidInputError, match="a_max"):
        matched_maneuver_q(0.0, 2.0)
