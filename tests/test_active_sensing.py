"""Active sensing (thesis §3.4, §3.5.3, Fig. 3.4, Fig. 3.5)."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.control.active_sensing import (
    REWARDS,
    active_sensing_control,
    reward_gradient,
    reward_value,
)
from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.estimation.localization import information_matrix
from hmas.scenarios.localization import SCENARIOS
from hmas.sim.systems.active_sensing import ActiveSensingParams, run_active_sensing

SIGMA = np.pi / 180.0
S_A = np.asarray(SCENARIOS["S_a"])
EST = np.array([0.3, -0.2, 0.1])


def _fd_gradient(est, P, reward, **noise):
    h = 1e-6
    g = np.zeros_like(P)
    for i in range(P.shape[0]):
        for j in range(3):
            Pp, Pm = P.copy(), P.copy()
            Pp[i, j] += h
            Pm[i, j] -= h
            g[i, j] = (reward_value(information_matrix(est, Pp, **noise), reward)
                       - reward_value(information_matrix(est, Pm, **noise), reward)) / (2 * h)
    return g


@pytest.mark.parametrize("reward", REWARDS)
@pytest.mark.parametrize("form", ["closed", "general"])
def test_gradient_matches_finite_differences_isotropic(reward, form):
    g = reward_gradient(EST, S_A, sigma=SIGMA, reward=reward, form=form)
    fd = _fd_gradient(EST, S_A, reward, sigma=SIGMA)
    # central differences with h = 1e-6 m: relative error ~1e-9 observed; 1e-6 leaves margin
    np.testing.assert_allclose(g, fd, atol=1e-6 * np.abs(fd).max())


@pytest.mark.parametrize("reward", REWARDS)
def test_gradient_matches_finite_differences_anisotropic(reward):
    C = np.array([[1.0, 0.2, 0.0], [0.2, 2.0, 0.1], [0.0, 0.1, 0.5]]) * SIGMA**2
    P = np.asarray(SCENARIOS["S_b"])
    g = reward_gradient(EST, P, cov=C, reward=reward)
    fd = _fd_gradient(EST, P, reward, cov=C)
    np.testing.assert_allclose(g, fd, atol=1e-6 * np.abs(fd).max())


def test_closed_form_needs_isotropic_noise_and_unknown_names_rejected():
    with pytest.raises(InvalidInputError, match="isotropic"):
        reward_gradient(EST, S_A, cov=np.diag([1.0, 2.0, 3.0]), form="closed")
    with pytest.raises(InvalidConfigError, match="accepted: det, trace, max_eig"):
        reward_gradient(EST, S_A, sigma=SIGMA, reward="volume")
    with pytest.raises(InvalidConfigError):
        ActiveSensingParams(reward="logdet")
    with pytest.raises(InvalidConfigError):
        ActiveSensingParams(period=0.0)
    with pytest.raises(InvalidInputError):
        active_sensing_control(EST, S_A, gain=-1.0, sigma=SIGMA)


@pytest.mark.parametrize("reward", REWARDS)
def test_control_is_tangential_and_ascends(reward):
    u = active_sensing_control(EST, S_A, gain=1e-3, sigma=SIGMA, reward=reward)
    b = (EST - S_A) / np.linalg.norm(EST - S_A, axis=1)[:, None]
    np.testing.assert_allclose(np.sum(u * b, axis=1), 0.0, atol=1e-12 * np.abs(u).max())
    # a small step along u increases the reward (first-order ascent)
    R0 = reward_value(information_matrix(EST, S_A, sigma=SIGMA), reward)
    scale = 1e-3 / np.abs(u).max()
    R1 = reward_value(information_matrix(EST, S_A + scale * u, sigma=SIGMA), reward)
    assert R1 > R0


@pytest.fixture(scope="module")
def loop():
    # §3.5.3: from S_a, T = 0.1 s, k = 0.002, plain gradient of (3.24), 30 s
    return run_active_sensing(S_A, np.zeros(3), np.random.default_rng(12345), sigma=SIGMA,
                              params=ActiveSensingParams(), seed=12345)


def test_closed_loop_J_increases_and_condition_number_approaches_one(loop):
    # Fig. 3.4: J from 0.755e3 to a steady ≈ 23e3 in about 15 s; c_Σ -> 1.02.
    assert loop.J_true[0] == pytest.approx(755.19, abs=0.5)
    assert loop.J_true[-1] > 20 * loop.J_true[0]
    # steady ≈ 23e3: within 5 % (the figure is read by eye)
    assert loop.J_true[-1] == pytest.approx(23e3, rel=0.05)
    # J at the true target grows monotonically up to noise: each 1 s block mean increases until
    # it is within 2 % of the final value
    blocks = loop.J_true[:300].reshape(30, 10).mean(axis=1)
    for a, b in zip(blocks[:-1], blocks[1:]):
        assert b > a or b > 0.98 * loop.J_true[-1]
    assert loop.time_to_fraction(0.95) < 20.0
    assert loop.cond_true[0] > 100
    assert loop.cond_true[-1] < 1.1
    assert loop.converged.all()


def test_closed_loop_distances_do_not_decrease(loop):
    # §3.5.3: the seekers' velocity is tangential to the estimated bearing, so their distance to
    # the estimate cannot decrease; the discrete step increases it by d (sqrt(1+(T|u|/d)²) - 1)
    assert loop.motion_distance_change.min() >= -1e-9
    # final bearings nearly orthogonal (Fig. 3.5)
    b = -loop.seekers[-1] / np.linalg.norm(loop.seekers[-1], axis=1)[:, None]
    cos = [abs(b[i] @ b[j]) for i in range(3) for j in range(i + 1, 3)]
    assert max(cos) < np.sin(np.radians(10.0))


def test_closed_loop_is_reproducible():
    p = ActiveSensingParams(duration=1.0)
    a = run_active_sensing(S_A, np.zeros(3), np.random.default_rng(4), sigma=SIGMA, params=p)
    b = run_active_sensing(S_A, np.zeros(3), np.random.default_rng(4), sigma=SIGMA, params=p)
    np.testing.assert_array_equal(a.seekers, b.seekers)
    assert a.t.shape == (11,) and a.motion_distance_change.shape == (10, 3)


@pytest.mark.parametrize("reward,gain", [("trace", 50.0), ("max_eig", 50.0)])
def test_alternative_rewards_also_spread_the_seekers(reward, gain):
    # the alternative rewards of §3.4, with gains of the right magnitude for their scale
    p = ActiveSensingParams(duration=10.0, reward=reward, gain=gain)
    r = run_active_sensing(S_A, np.zeros(3), np.random.default_rng(9), sigma=SIGMA, params=p)
    assert r.J_true[-1] > 5 * r.J_true[0]
    assert r.motion_distance_change.min() >= -1e-9


def test_non_finite_estimate_raises_instead_of_nan_controls():
    # a NaN estimate used to give NaN velocity commands for every seeker
    import numpy as np
    import pytest

    from hmas.control.active_sensing import active_sensing_control
    from hmas.errors import InvalidInputError

    seekers = np.array([(-15.0, 0, 0), (-15.0, 3, 0), (-15.0, 0, -1)])
    with pytest.raises(InvalidInputError, match="finite"):
        active_sensing_control(np.array([np.nan, 0.0, 0.0]), seekers, 0.002, sigma=np.pi / 180)
