"""Issue 14, a mission that recovers from a lost estimate: the decoder's noise model in the
outdoor KF, the restart of the disturbance states after the innovation gate gave up, the
bounded number of safe hovers. Quick checks; the closed-loop take-off is a few seconds of
simulated flight."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hmas.control.landing import TERMINAL_PHASES, MissionSupervisor, SupervisorConfig
from hmas.errors import InvalidConfigError, InvalidInputError, MeasurementError
from hmas.estimation.landing import (
    RelativeKF,
    RelativeKFParams,
    decode_relative_position,
    decoder_covariance,
)
from hmas.geometry import isotropic_cov, perturb_bearings

DEG = math.pi / 180
TS = 0.03


# ------------------------------------------------------------------ decoder covariance
def test_decoder_covariance_at_nadir_is_the_thesis_value():
    C = decoder_covariance([0.0, 0.0, -1.0], 2.0, 1 * DEG, 0.02)
    assert C[0, 0] == pytest.approx((2.0 * DEG) ** 2, rel=1e-12)
    assert C[1, 1] == pytest.approx((2.0 * DEG) ** 2, rel=1e-12)
    assert C[2, 2] == pytest.approx(0.02 ** 2, rel=1e-12)
    assert abs(C[0, 2]) < 1e-15 and abs(C[0, 1]) < 1e-15


@pytest.mark.parametrize("p", [(1.0, -0.6, 0.3), (-5.0, 3.0, 2.0), (0.3, 0.2, 1.0)])
def test_decoder_covariance_matches_sampled_decoder(p):
    """The propagated covariance against the covariance of 20 000 decoded samples (exp-map
    bearing noise, Gaussian altitude noise) within 10 % in every principal direction (the
    linearisation error is far below that at these noise levels; the sampling error of a
    variance from 20 000 samples is 1 %)."""
    sb, sz = 0.2 * DEG, 0.002
    rng = np.random.default_rng(3)
    p = np.asarray(p, float)
    w0 = -p / np.linalg.norm(p)
    n = 20000
    bs = perturb_bearings(np.tile(w0, (n, 1)), isotropic_cov(sb), rng, model="exp")
    zs = p[2] + sz * rng.standard_normal(n)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    pts = np.array([decode_relative_position(b, z, q) for b, z in zip(bs, zs)])
    S = np.cov(-pts.T)
    C = decoder_covariance(w0, p[2], sb, sz)
    # compare along the eigenvectors of C: the variance ratios
    vals, vecs = np.linalg.eigh(C)
    for lam, v in zip(vals, vecs.T):
        assert float(v @ S @ v) == pytest.approx(float(lam), rel=0.1)


def test_decoder_covariance_near_the_ground_is_metres():
    """The take-off of issue 14's failing seed: 8 cm up, 2.2 m off, 1° and 2 cm: the decoded
    position is metres noisy, where the nadir model assumed 3.5 cm."""
    p = np.array([1.8, -1.2, 0.08])
    C = decoder_covariance(-p / np.linalg.norm(p), p[2], 1 * DEG, 0.02)
    assert math.sqrt(np.linalg.eigvalsh(C)[-1]) > 1.0


@pytest.mark.parametrize("args, err", [
    (([0.0, 0.0, 1.0], 2.0, 0.01, 0.01), MeasurementError),
    (([0.0, 0.0, 0.0], 2.0, 0.01, 0.01), MeasurementError),
    (([0.0, 0.0, -1.0], 0.0, 0.01, 0.01), MeasurementError),
    (([0.0, 0.0, -1.0], 2.0, math.nan, 0.01), InvalidInputError),
    (([0.0, 0.0, -1.0], 2.0, 0.01, -1.0), InvalidInputError)])
def test_decoder_covariance_rejects(args, err):
    with pytest.raises(err):
        decoder_covariance(*args)


def test_kf_meas_model_validation():
    with pytest.raises(InvalidConfigError, match="meas_model"):
        RelativeKFParams(meas_model="adaptive")
    with pytest.raises(InvalidConfigError, match="bearing_sigma"):
        RelativeKFParams(bearing_sigma=math.nan)
    kf = RelativeKF(RelativeKFParams())
    with pytest.raises(InvalidInputError, match="covariance"):
        kf.update([0.0, 0.0, 1.0], cov=np.eye(2))


def test_kf_update_uses_the_measurement_covariance():
    """A sample given a large covariance moves the estimate much less than one given the
    nadir covariance."""
    moved = []
    for var in (1e-4, 4.0):
        kf = RelativeKF(RelativeKFParams(gate_prob=1.0, r_meas=1e-6))
        kf.update([0.0, 0.0, 2.0], cov=1e-4 * np.eye(3))
        for _ in range(30):
            kf.predict(TS)
            kf.update([0.0, 0.0, 2.0], cov=1e-4 * np.eye(3))
        kf.predict(TS)
        kf.update([1.0, 0.0, 2.0], cov=np.diag([var, 1e-4, 1e-4]))
        moved.append(kf.p_r[0])
    assert moved[0] > 0.5 and moved[1] < 0.05


def test_kf_restart_restarts_the_disturbance():
    p = RelativeKFParams(gate_prob=0.9999, gate_max_rejects=5)
    kf = RelativeKF(p, disturbance=True, disturbance_rate=True)
    kf.update([0.0, 0.0, 2.0])
    for _ in range(10):
        kf.predict(TS, accel=np.zeros(3))
        kf.update([0.0, 0.0, 2.0])
    kf.x[6:9] = [3.0, -2.0, 1.0]  # a disturbance estimated along a wrong track
    kf.x[9:12] = [0.5, 0.5, 0.5]
    for _ in range(p.gate_max_rejects + 1):
        kf.predict(TS, accel=np.zeros(3))
        kf.update([10.0, 0.0, 2.0])
    assert kf.restarts[3] == 1
    assert np.all(kf.d == 0.0) and np.all(kf.d_rate == 0.0)
    assert kf.p_r[0] == 10.0
    assert np.all(np.linalg.eigvalsh(kf.P) > 0)


# ------------------------------------------------------------------ bounded safe hovers
def test_repeated_estimate_loss_aborts_after_max_hover_safe():
    """approach <-> hover_safe cycles are bounded: the (max_hover_safe + 1)-th loss aborts."""
    cfg = SupervisorConfig(max_hover_safe=3)
    sup = MissionSupervisor(cfg)
    t = 0.0
    while sup.phase == "takeoff":
        sup.update(t, np.array([2.0, 0.0, 2.0]), np.zeros(3), True)
        t += TS
    assert sup.phase == "approach"
    for _ in range(10):
        t0 = t
        while t < t0 + 1.5 and sup.phase not in TERMINAL_PHASES:  # lost for 1.5 s
            sup.update(t, np.array([2.0, 0.0, 2.0]), np.zeros(3), False)
            t += TS
        if sup.phase in TERMINAL_PHASES:
            break
        sup.update(t, np.array([2.0, 0.0, 2.0]), np.zeros(3), True)  # back
        t += TS
    assert sup.phase == "aborted"
    assert "estimate lost 4 times" in sup.abort_reason
    assert sup.hover_safe_entries == 3
    assert [new for _, _, new in sup.transitions].count("hover_safe") == 3


@pytest.mark.parametrize("value", [0, 1.5, True])
def test_max_hover_safe_validation(value):
    with pytest.raises(InvalidConfigError, match="max_hover_safe"):
        SupervisorConfig(max_hover_safe=value)


# ------------------------------------------------------------------ the failing take-off
def test_outdoor_takeoff_estimate_stays_near_the_truth():
    """Issue 14's seed 6299652978260562529 (IRIS, still air): with the nadir noise value the
    KF trusted the decoded positions near the ground (1-2 m noise), the gate rejected and
    restarted, the disturbance estimate reached 5 m/s² and the vehicle flew 7 m off in
    take-off, then crashed. With the decoder's covariance the horizontal estimate stays
    within 0.3 m of the truth from 0.5 m up over the take-off and the first seconds of the
    approach (it was 1-7 m off), and nothing is rejected."""
    from hmas.models.quadrotor import AeroParams, iris
    from hmas.models.target import make_path
    from hmas.scenarios.landing_outdoor.config import IRIS_AERO
    from hmas.sim.systems.landing import LandingMission

    aero = AeroParams(**IRIS_AERO)
    m = LandingMission.outdoor(iris(), make_path("straight", speed=1.0, ramp_s=2.0),
                               aero=aero, t_max=5.0)
    r = m.run(6299652978260562529)
    rec = r.records
    err = np.asarray(rec["p_r_hat"])[:, :2] - (np.asarray(rec["p"]) - np.asarray(rec["p_t"]))[:, :2]
    z = np.asarray(rec["p"])[:, 2]
    fly = z > 0.5  # below, the decoded position is that noisy (above) and so is the estimate
    assert fly.sum() > 50
    assert float(np.max(np.linalg.norm(err[fly], axis=1))) < 0.3
    assert r.metrics["rejected_position"] == 0
