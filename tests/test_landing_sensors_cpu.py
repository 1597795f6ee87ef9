"""The landing mission's per-sample shortcuts (issue 18) give the same floats as the plain
calls they replace: the bearing sensor's cached noise factor, the autopilot's allocation with
the vehicle's own ``F^{-1}`` converted once, the plant step; and the landing figures are
drawn once per file."""

from __future__ import annotations

import numpy as np
import pytest

import hmas.geometry.noise as noise
from hmas.geometry import isotropic_cov, perturb_bearings
from hmas.models.integrators import rk4_step
from hmas.models.quadrotor import allocate, iris, qav250, quadrotor_step, rigid_body_dynamics
from hmas.sensing.landing_sensors import BearingSensor, BearingSensorParams


def _bearings(rng, n):
    b = rng.normal(size=(n, 3))
    return b / np.linalg.norm(b, axis=1, keepdims=True)


@pytest.mark.parametrize("sigma", [1e-3, np.deg2rad(5.0), 0.4])
def test_bearing_sensor_noise_is_perturb_bearings_bit_for_bit(sigma):
    sensor = BearingSensor(BearingSensorParams(sigma=sigma), np.random.default_rng(11))
    ref = np.random.default_rng(11)
    cov = isotropic_cov(sigma)
    for b in _bearings(np.random.default_rng(2), 300):
        assert np.array_equal(sensor._perturb(b), perturb_bearings(b, cov, ref, model="exp"))
    # the two generators were drawn alike
    assert sensor.rng.standard_normal() == ref.standard_normal()


def test_bearing_sensor_factors_its_covariance_once(monkeypatch):
    sensor = BearingSensor(BearingSensorParams(rate_hz=50.0, sigma=0.02),
                           np.random.default_rng(0))

    def refactor(*_a, **_k):
        raise AssertionError("noise covariance factored again for a sample")

    monkeypatch.setattr(noise, "noise_factor", refactor)
    p, q, p_t = np.array([0.3, -0.2, 2.0]), np.array([1.0, 0, 0, 0]), np.zeros(3)
    got = [sensor.measure(0.02 * k, p, q, p_t) for k in range(10)]
    assert all(g is not None and abs(np.linalg.norm(g) - 1.0) < 1e-12 for g in got)


def test_bearing_sensor_rejects_a_non_finite_bearing_before_drawing():
    sensor = BearingSensor(BearingSensorParams(sigma=0.02), np.random.default_rng(0))
    with pytest.raises(Exception, match="NaN or inf"):
        sensor._perturb(np.array([np.nan, 0.0, -1.0]))


def test_allocate_with_the_vehicles_inverse_equals_a_copy_of_it():
    veh = iris()
    rng = np.random.default_rng(5)
    for _ in range(200):
        f = float(rng.uniform(0.0, 1.2 * veh.f_z_max))
        tau = rng.normal(scale=0.3, size=3)
        a = allocate(f, tau, veh.mixer_inv, veh)
        b = allocate(f, tau, np.array(veh.mixer_inv), veh)  # not the cached object
        assert np.array_equal(a, b)


def test_allocate_uses_the_inverse_it_is_given():
    # another vehicle's F^{-1} with this vehicle's limits: the cached rows must not be used
    veh, other = iris(), qav250()
    f, tau = 0.5 * veh.f_z_max, np.array([0.01, -0.02, 0.005])
    got = allocate(f, tau, other.mixer_inv, veh)
    ref = allocate(f, tau, np.array(other.mixer_inv), veh)
    assert np.array_equal(got, ref)
    assert not np.array_equal(got, allocate(f, tau, veh.mixer_inv, veh))


def test_quadrotor_step_equals_rk4_on_the_array_dynamics():
    veh = iris()
    rng = np.random.default_rng(9)
    q = rng.normal(size=4)
    x = np.concatenate([rng.normal(size=3), rng.normal(size=3), q / np.linalg.norm(q),
                        rng.normal(scale=0.5, size=3)])
    w2 = np.full(4, veh.hover_speed ** 2) * rng.uniform(0.8, 1.2, 4)
    got = quadrotor_step(x, w2, veh, 0.002, normalize=False)
    ref = rk4_step(lambda s, u, p: rigid_body_dynamics(s, u, p), x, veh.mixer @ w2, veh, 0.002)
    assert np.array_equal(got, ref)
    by_wrench = quadrotor_step(x, None, veh, 0.002, wrench=veh.mixer @ w2, normalize=False)
    assert np.array_equal(by_wrench, got)


def _results(n=120):
    t = np.linspace(0.0, 12.0, n)
    p = np.c_[np.cos(t), np.sin(t), 1.0 + 0.1 * t]
    trace = {"t": t.tolist(), "p": p.tolist(), "p_t": (0.5 * p).tolist(),
             "w_d": (0.1 * p).tolist(), "f_z": (10.0 + 0.1 * t).tolist()}
    mission = {"trace": trace, "t_track": 3.0, "t_land_cmd": 8.0, "t_landed": 11.0,
               "hover_thrust_n": 10.0}
    pts = np.random.default_rng(0).normal(size=(50, 2))
    case = {"p_x": 0.0, "normality_k2": 1.0, "points": pts.tolist()}
    return {"simulation": mission, "decoder_study": [case] * 9}


def test_landing_figures_are_drawn_once_per_file(tmp_path, monkeypatch):
    import matplotlib

    matplotlib.use("Agg")
    from matplotlib.backends.backend_agg import FigureCanvasAgg

    from hmas.report.experiments.landing import figures

    draws = []
    orig = FigureCanvasAgg.draw
    monkeypatch.setattr(FigureCanvasAgg, "draw",
                        lambda self, *a, **k: (draws.append(1), orig(self, *a, **k))[1])
    files = figures(_results(), tmp_path)
    assert [f.name for f in files] == ["fig5_4_simulation.png", "fig5_5_simulation.png",
                                       "fig5_6_simulation.png", "fig5_3_decoder.png"]
    assert all(f.stat().st_size > 10_000 for f in files)
    assert len(draws) == len(files)


def test_aero_force_with_cached_coefficients_is_the_formula():
    from hmas.geometry import quat_to_rotation
    from hmas.models.quadrotor import AeroParams, aero_force

    c_d = np.array([0.5, 0.4, 1.0])
    aero = AeroParams(k_d=1.2e-5, k_z=2.1e-5, c_d=c_d)
    c_d[0] = 9.0  # the caller's array is neither frozen nor read back
    assert c_d.flags.writeable
    rng = np.random.default_rng(3)
    for _ in range(200):
        x, w2, wind = rng.normal(size=13), rng.uniform(0.0, 1e6, 4), rng.normal(size=3)
        R = quat_to_rotation(x[6:10])
        va = R.T @ (x[3:6] - wind)
        fb = -float(np.sum(np.sqrt(w2))) * np.array([1.2e-5, 1.2e-5, 2.1e-5]) * va
        fb -= np.array([0.5, 0.4, 1.0]) * np.linalg.norm(va) * va
        assert np.array_equal(aero_force(x, w2, wind, aero), R @ fb)
