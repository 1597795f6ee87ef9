"""The relative KF's matrices built once (issue 18) give the same floats as building them on
every call: a filter whose cache is cleared before each call is the reference."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.estimation.landing import RelativeKF, RelativeKFParams


def _run(kf: RelativeKF, clear: bool, seed: int = 4) -> list[np.ndarray]:
    rng = np.random.default_rng(seed)
    out = []
    for k in range(120):
        if clear:
            kf._fq = None
        dt = 0.03 if k % 7 else 0.02  # the step changes now and then: the cache must follow
        drag = 0.1 * np.eye(3) if k % 11 == 5 else None
        kf.predict(dt, accel=rng.normal(size=3) if k % 3 == 0 else None, drag=drag)
        if k % 5:
            kf.update(rng.normal(size=3) + np.array([0.0, 0.0, 2.0]))
        else:
            kf.update_altitude(2.0 + 0.01 * rng.normal())
        out += [kf.x.copy(), kf.P.copy()]
    return out


@pytest.mark.parametrize("disturbance, rate", [(False, False), (True, False), (True, True)])
def test_cached_matrices_give_the_same_filter(disturbance, rate):
    p = RelativeKFParams(gate_prob=0.999)
    a = _run(RelativeKF(p, disturbance=disturbance, disturbance_rate=rate), clear=False)
    b = _run(RelativeKF(p, disturbance=disturbance, disturbance_rate=rate), clear=True)
    assert len(a) == len(b) == 240
    assert all(np.array_equal(u, v) for u, v in zip(a, b))


def test_new_params_rebuild_the_transition():
    kf = RelativeKF(RelativeKFParams())
    kf.predict(0.03)
    kf.p = RelativeKFParams(q_vel=4.0)
    P0 = kf.P.copy()
    kf.predict(0.03)
    F, Q = kf._transition(0.03, None)
    assert np.array_equal(kf.P, F @ P0 @ F.T + Q)
    assert Q[3, 3] == 4.0


def test_cached_matrices_are_read_only():
    kf = RelativeKF(RelativeKFParams())
    kf.predict(0.03)
    for a in (kf._fq[2], kf._fq[3], kf._I, kf._H3, kf._H1):
        with pytest.raises(ValueError):
            a[0, 0] = 1.0


@pytest.mark.parametrize("disturbance, rate", [(False, False), (True, False), (True, True)])
def test_drag_on_the_cached_transition_is_the_full_build(disturbance, rate):
    kf = RelativeKF(RelativeKFParams(), disturbance=disturbance, disturbance_rate=rate)
    kf.update([0.3, -0.2, 2.0])
    rng = np.random.default_rng(8)
    for _ in range(20):
        D = rng.normal(scale=0.2, size=(3, 3))
        x0, P0 = kf.x.copy(), kf.P.copy()
        kf.predict(0.03, drag=D)
        F, Q = kf._transition(0.03, D)
        assert np.array_equal(kf.x, F @ x0)
        assert np.array_equal(kf.P, F @ P0 @ F.T + Q)
    F0, _ = kf._transition(0.03, None)
    assert np.array_equal(kf._fq[2], F0)  # the cache kept the drag-free F


def test_drag_is_checked():
    from hmas.errors import InvalidInputError

    kf = RelativeKF(RelativeKFParams())
    with pytest.raises(InvalidInputError, match="drag"):
        kf.predict(0.03, drag=np.full((3, 3), np.nan))


def test_decoder_covariance_is_the_first_order_formula():
    from hmas.estimation.landing import decoder_covariance

    rng = np.random.default_rng(6)
    e3 = np.array([0.0, 0.0, 1.0])
    for _ in range(200):
        w = rng.normal(size=3)
        w[2] = -abs(w[2]) - 0.05
        z = float(rng.uniform(0.2, 8.0))
        got = decoder_covariance(w, z, 0.03, 0.05)
        w = w / float(np.linalg.norm(w))  # as the function normalises it
        Jw = z * (np.eye(3) - np.outer(w, e3) / w[2]) / w[2]
        Jz = w / w[2]
        ref = 0.03 ** 2 * (Jw @ Jw.T) + 0.05 ** 2 * np.outer(Jz, Jz)
        assert np.array_equal(got, ref)
