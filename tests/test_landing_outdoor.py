"""Issue 14, outdoors: vehicle-aware defaults, gates derived from the sensor noise, drag and
wind on the hmas plant and on the RotorPy adapter (fast unit checks; no mission flown)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hmas.control.landing import (
    LandingControllerConfig,
    LandingWeights,
    SupervisorConfig,
    outdoor_config,
    sensor_derived,
    touchdown_rule,
)
from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.models.quadrotor import (
    AeroParams,
    ConstantWind,
    GustWind,
    QuadrotorParams,
    aero_force,
    iris,
    qav250,
)
from hmas.models.target import make_path
from hmas.sim.systems.landing import LandingMission, QuadrotorPlant

DEG = math.pi / 180


def _tiny() -> QuadrotorParams:
    """A 30 g vehicle with crazyflie-class rotors (RotorPy's crazyflie values)."""
    return QuadrotorParams(name="cf", mass=0.03, inertia=np.diag([1.43e-5, 1.43e-5, 2.89e-5]),
                           k_t=2.3e-8, k_m=7.8e-10,
                           rotor_positions=np.array([[0.0325, -0.0325, 0], [-0.0325, 0.0325, 0],
                                                     [0.0325, 0.0325, 0], [-0.0325, -0.0325, 0]]),
                           w_max=2500.0)


@pytest.mark.parametrize("veh", [_tiny(), iris(), qav250()], ids=["30g", "iris", "qav250"])
def test_weights_for_vehicle(veh):
    w = LandingWeights.for_vehicle(veh)
    assert veh.mass * 9.81 < w.f_z_max == pytest.approx(0.9 * veh.f_z_max)
    # the thrust weight is the same in units of the vehicle's weight
    assert w.e_fz * (veh.mass * 9.81) ** 2 == pytest.approx(0.1 * (1.5 * 9.81) ** 2)


def test_thesis_weights_stay_absolute():
    """The thesis configuration is unchanged (Table 5.2: 20 N whatever the vehicle)."""
    assert LandingWeights.simulation().f_z_max == 20.0
    assert LandingControllerConfig().integral_action is False
    assert LandingControllerConfig().kf.gate_prob == 0.9999


def test_for_vehicle_refuses_a_vehicle_that_cannot_hover():
    with pytest.raises(InvalidConfigError, match="cannot hover"):
        LandingWeights.for_vehicle(iris().scaled(mass=2.5))


def test_gates_from_sensor_noise():
    g = sensor_derived(0.02, 1.0 * DEG)
    s_xy = 2.0 * DEG
    assert g["touchdown_alt"] == pytest.approx(0.06)  # 3 sigma of the altitude noise
    assert g["converge_xy"] == pytest.approx(0.25 - 2 * s_xy)
    assert g["abort_xy"] == pytest.approx(0.25 + 3 * s_xy)
    assert g["abort_xy"] < 1.0 and g["touchdown_alt"] > 0.02
    assert g["z_land_end"] == pytest.approx(-0.06)
    with pytest.raises(InvalidConfigError, match="too large"):
        sensor_derived(0.02, 5.0 * DEG)


def test_touchdown_rule_from_altitude_noise():
    r = touchdown_rule(0.01)
    assert r == {"touchdown_alt": pytest.approx(0.03), "z_land_end": pytest.approx(-0.03),
                 "touchdown_vz": 0.15, "touchdown_dwell": 0.5}
    assert touchdown_rule(0.0)["touchdown_alt"] == pytest.approx(0.005)  # floor
    for bad in (math.nan, -0.01, math.inf):
        with pytest.raises(InvalidConfigError, match="altitude_sigma"):
            touchdown_rule(bad)


def test_thesis_presets_land_under_thrust_unless_told_to_cut():
    sim = LandingMission.thesis_simulation().controller.supervisor
    lab = LandingMission.thesis_experiment().controller.supervisor
    assert (sim.touchdown_alt, sim.z_land_end, sim.touchdown_dwell) == \
        pytest.approx((0.03, -0.03, 0.5))  # 3 sigma of the 1 cm simulation altimeter
    assert (lab.touchdown_alt, lab.z_land_end) == pytest.approx((0.015, -0.015))  # 5 mm
    cut = LandingMission.thesis_simulation(touchdown="cut").controller.supervisor
    d = SupervisorConfig()
    assert (cut.touchdown_alt, cut.z_land_end, cut.touchdown_dwell, cut.touchdown_vz) == \
        (d.touchdown_alt, d.z_land_end, d.touchdown_dwell, d.touchdown_vz)
    with pytest.raises(InvalidConfigError, match="accepted: thrust, cut"):
        LandingMission.thesis_simulation(touchdown="soft")


def test_outdoor_model_aero_must_be_plant_none_or_aero_params():
    path = make_path("straight", speed=1.0, ramp_s=2.0)
    for bad in ("rotorpy", "Plant", 3.0):
        with pytest.raises(InvalidConfigError, match="model_aero.*accepted"):
            LandingMission.outdoor(iris(), path, model_aero=bad)
    aero = AeroParams(k_d=3.6e-4, k_z=7e-4)
    assert LandingMission.outdoor(iris(), path, aero=aero).controller.drag == \
        LandingMission.outdoor(iris(), path, aero=None, model_aero=aero).controller.drag
    assert not any(LandingMission.outdoor(iris(), path, aero=aero,
                                          model_aero=None).controller.drag)


def test_outdoor_camera_flies_without_the_view_constraint_unless_asked():
    """A camera limits the bearing sensor; the NMPC's view constraint (measured to harm with
    the outdoor controller's default disturbance noise) only comes with fov_constraint=True,
    in a cone the bearing margin narrower than the camera's."""
    path = make_path("straight", speed=1.0, ramp_s=2.0)
    m = LandingMission.outdoor(iris(), path, camera_fov_half_angle_deg=30.0)
    assert m.bearing.fov_half_angle == pytest.approx(math.radians(30.0))
    assert m.controller.fov_half_angle is None
    c = LandingMission.outdoor(iris(), path, camera_fov_half_angle_deg=30.0,
                               fov_constraint=True, fov_margin_deg=3.0).controller
    assert c.fov_half_angle == pytest.approx(math.radians(27.0))
    with pytest.raises(InvalidConfigError, match="fov_margin_deg"):
        LandingMission.outdoor(iris(), path, camera_fov_half_angle_deg=3.0,
                               fov_constraint=True, fov_margin_deg=3.0)


def test_outdoor_q_dist_scales_with_the_squared_drag():
    from hmas.control.landing.controller import Q_DIST_MIN, Q_DIST_PER_DRAG2, outdoor_q_dist

    assert outdoor_q_dist(None) == Q_DIST_MIN == outdoor_q_dist((0.0, 0.0, 0.0))
    assert outdoor_q_dist((0.5, 0.4, 9.0)) == pytest.approx(Q_DIST_PER_DRAG2 * 0.25)
    aero = AeroParams(k_d=3.57e-4, k_z=6.96e-4, c_d=(0.005, 0.005, 0.01))
    q = outdoor_config(iris(), aero=aero).kf.q_dist
    assert 2.9 < q < 3.1 and outdoor_config(iris()).kf.q_dist == Q_DIST_MIN
    with pytest.raises(InvalidConfigError, match="drag"):
        outdoor_q_dist((0.1, math.nan, 0.1))


def test_outdoor_config():
    c = outdoor_config(_tiny())
    assert c.disturbance_estimate and not c.integral_action and c.kf.gate_prob < 1.0
    assert c.supervisor.converge_rms and not LandingMission.thesis_simulation() \
        .controller.supervisor.converge_rms
    assert c.weights.f_z_max < 1.0  # 0.9 x 0.575 N, not Table 5.2's 20 N
    assert c.supervisor.touchdown_alt == pytest.approx(0.06)


# ------------------------------------------------------------------ drag and wind
def test_aero_force_opposes_airspeed_and_vanishes_in_still_air():
    aero = AeroParams(k_d=1e-4, k_z=2e-4, c_d=(0.01, 0.01, 0.02))
    x = np.zeros(13)
    x[6] = 1.0
    w2 = np.full(4, 500.0**2)
    assert np.allclose(aero_force(x, w2, np.zeros(3), aero), 0.0)
    f = aero_force(x, w2, np.array([3.0, 0.0, 0.0]), aero)  # 3 m/s wind along +x
    assert f[0] == pytest.approx(4 * 500 * 1e-4 * 3 + 0.01 * 9)
    assert f[1] == pytest.approx(0.0) and f[2] == pytest.approx(0.0)


def test_aero_force_matches_rotorpy_rotor_drag():
    """Same rotor drag and induced inflow as RotorPy's Multirotor (zero body rates; the
    crazyflie has no parasitic drag nor translational lift)."""
    pytest.importorskip("rotorpy")
    from rotorpy.vehicles.multirotor import Multirotor

    from hmas.interop.frames import quat_to_xyzw
    from hmas.interop.rotorpy_adapter import rotorpy_params

    qp = rotorpy_params("crazyflie")
    quad = Multirotor(qp, control_abstraction="cmd_ctbr", aero=True)
    q = np.array([math.cos(0.1), math.sin(0.1), 0.0, 0.0])  # 11.5° roll
    x = np.zeros(13)
    x[3:6] = [1.0, -0.5, 0.3]
    x[6:10] = q
    wind = np.array([-2.0, 1.0, 0.0])
    rs = np.array([1800.0, 1900.0, 2000.0, 2100.0])
    from scipy.spatial.transform import Rotation

    R = Rotation.from_quat(quat_to_xyzw(q)).as_matrix()
    F_b, _ = quad.compute_body_wrench(np.zeros(3), rs, R.T @ (x[3:6] - wind))
    thrust = np.array([0.0, 0.0, qp["k_eta"] * np.sum(rs**2)])
    ours = aero_force(x, rs**2, wind, AeroParams.from_rotorpy(qp))
    assert np.allclose(ours, R @ (F_b - thrust), rtol=1e-9, atol=1e-12)


def test_hmas_plant_drifts_downwind_and_still_air_is_unchanged():
    veh = iris()
    x = np.zeros(13)
    x[2], x[6] = 2.0, 1.0
    u = np.full(4, veh.hover_speed**2)
    still = QuadrotorPlant(veh, 0.002)
    dragfree = QuadrotorPlant(veh, 0.002, aero=AeroParams(), wind=ConstantWind([3.0, 0, 0]))
    windy = QuadrotorPlant(veh, 0.002, aero=AeroParams(k_d=3.6e-4, k_z=7e-4),
                           wind=ConstantWind([3.0, 0, 0]))
    assert np.array_equal(still.step(x.copy(), u, 0.0), dragfree.step(x.copy(), u, 0.0))
    a, b = x.copy(), x.copy()
    for k in range(500):
        a = still.step(a, u, k * 0.002)
        b = windy.step(b, u, k * 0.002)
    assert a[3] == pytest.approx(0.0, abs=1e-12)
    # airspeed decays: b's x velocity tends towards the wind, starting at a = F/m
    a0 = 4 * veh.hover_speed * 3.6e-4 * 3.0 / veh.mass
    assert 0.0 < b[3] < a0 * 1.0
    assert b[3] > 0.5 * a0 * 1.0 * (1 - math.exp(-1.0))


def test_gust_wind_is_reproducible_and_has_the_stated_spread():
    w1 = GustWind([4.0, 0.0, 0.0], 1.0, np.random.default_rng(5))
    w2 = GustWind([4.0, 0.0, 0.0], 1.0, np.random.default_rng(5))
    ts = np.arange(0.0, 2000.0, 0.5)
    W = np.array([w1.update(t) for t in ts])
    assert np.array_equal(W[:10], np.array([w2.update(t) for t in ts[:10]]))
    assert W[:, 0].mean() == pytest.approx(4.0, abs=0.1)
    assert W[:, 0].std() == pytest.approx(1.0, rel=0.15)
    assert W[:, 1].std() == pytest.approx(0.5, rel=0.15)
    with pytest.raises(InvalidInputError):
        GustWind([1.0, 0, 0], 1.0, rng=5)
    with pytest.raises(InvalidConfigError):
        ConstantWind([1.0, math.nan, 0.0])


def test_rotorpy_plant_takes_the_wind():
    pytest.importorskip("rotorpy")
    from hmas.control.landing import LandingCommand
    from hmas.interop.rotorpy_adapter import rotorpy_plant

    calm, veh = rotorpy_plant("crazyflie", dt=0.005)
    windy, _ = rotorpy_plant("crazyflie", dt=0.005, wind=ConstantWind([3.0, 0.0, 0.0]))
    x = np.zeros(13)
    x[2], x[6] = 1.0, 1.0
    cmd = LandingCommand(veh.mass * 9.81, np.zeros(3), "tracking", True)
    a, b = x.copy(), x.copy()
    for k in range(100):
        a, b = calm.step(a, cmd, k * 0.005), windy.step(b, cmd, k * 0.005)
    assert abs(a[3]) < 0.02 and b[3] > 0.1
    with pytest.raises(InvalidConfigError, match="update"):
        rotorpy_plant("crazyflie", wind=3.0)


# ------------------------------------------------------------------ offset-free tracking
def test_disturbance_kf_recovers_a_constant_acceleration():
    """A steady unmodelled acceleration (0.8 m/s² downwind, -0.3 m/s² vertical) is estimated
    from noisy positions when the commanded acceleration is given; the thesis KF has none."""
    from hmas.estimation.landing import RelativeKF, RelativeKFParams

    rng = np.random.default_rng(4)
    d_true = np.array([0.8, 0.0, -0.3])
    a_cmd = np.array([0.2, -0.1, 0.0])
    kf = RelativeKF(RelativeKFParams(q_pos=1e-5, q_vel=1e-3, r_meas=1.2e-3), disturbance=True)
    p, v, dt = np.array([0.0, 0.0, 2.0]), np.zeros(3), 0.03
    ds = []
    for k in range(600):
        if k:
            kf.predict(dt, a_cmd)
        kf.update(p + 0.035 * rng.standard_normal(3))
        v = v + (a_cmd + d_true) * dt
        p = p + v * dt
        ds.append(kf.d)
    # mean of the last 10 s (the estimate is a random walk filtered from 3.5 cm noise)
    assert np.allclose(np.mean(ds[-300:], axis=0), d_true, atol=0.05)
    assert np.allclose(RelativeKF().d, 0.0)


def test_ocp_with_disturbance_has_four_parameters():
    pytest.importorskip("casadi")
    from hmas.control.landing import landing_ocp

    assert landing_ocp(1.5).n_params == 1  # the thesis NMPC
    assert landing_ocp(1.5, disturbance=True).n_params == 4
    assert outdoor_config(iris()).disturbance_estimate
    assert not LandingControllerConfig().disturbance_estimate


# ------------------------------------------------------------------ short outdoor landings
def _outdoor_run(plant_name: str, wind_mps: float, speed: float, seed: int) -> dict:
    from hmas.models.target import make_path
    from hmas.sim.systems.landing import LandingMission

    wind = GustWind([wind_mps, 0.0, 0.0], 0.25 * wind_mps, np.random.default_rng(seed))
    path = make_path("straight", speed=speed, ramp_s=2.0)
    if plant_name == "hmas":
        # the hummingbird's rotor drag per unit rotor speed, scaled to the 1.5 kg IRIS
        aero = AeroParams(k_d=3.57e-4, k_z=6.96e-4, c_d=(0.005, 0.005, 0.01))
        return LandingMission.outdoor(iris(), path, wind=wind, aero=aero,
                                      backend="casadi").run(seed).metrics
    from hmas.interop.rotorpy_adapter import rotorpy_plant

    plant, veh = rotorpy_plant(plant_name, wind=wind)
    return LandingMission.outdoor(veh, path, backend="casadi").run(seed, plant=plant).metrics


@pytest.mark.slow
@pytest.mark.parametrize("plant_name", ["hmas", "hummingbird"])
@pytest.mark.parametrize("seed", [1, 2, 3])
def test_short_windy_landing(plant_name, seed):
    """2 m/s wind with 0.5 m/s gusts, platform on a line at 1 m/s (issue 14's first target
    cell): a typed outcome, never a touchdown faster than 1 m/s. (About 1-4 min of wall time
    each on a shared 2-core machine: slow.)"""
    if plant_name != "hmas":
        pytest.importorskip("rotorpy")
    m = _outdoor_run(plant_name, 2.0, 1.0, seed)
    assert m["outcome_kind"] in ("landed", "aborted"), m["outcome"]
    assert m["contact_vz_mps"] is None or abs(m["contact_vz_mps"]) <= 1.0
