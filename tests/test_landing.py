"""Unit tests of the landing stack (thesis chapter 5): mixer, model, target paths, sensors,
decoder (5.8), KF (5.9), NMPC (5.10)-(5.12), supervisor and controller contract."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.control.landing import (
    LandingController,
    LandingControllerConfig,
    LandingWeights,
    MissionSupervisor,
    SupervisorConfig,
    landing_ocp,
    stage_weight,
    terminal_weight,
    trapezoid_profile,
)
from hmas.control.landing.controller import build_landing_solver
from hmas.errors import HmasError, InvalidConfigError, InvalidInputError, MeasurementError
from hmas.estimation.landing import (
    RelativeKF,
    RelativeKFParams,
    decode_relative_position,
    try_decode,
)
from hmas.geometry import quat_from_axis_angle, quat_to_rotation
from hmas.models.quadrotor import (
    G,
    QuadrotorParams,
    iris,
    mixer_matrix,
    qav250,
    quadrotor_dynamics,
    rotor_speeds_from_wrench,
    wrench_from_rotor_speeds,
)
from hmas.models.target import (
    CirclePath,
    FigureEightPath,
    RandomAccelerationPath,
    RoundedRectanglePath,
    make_path,
)
from hmas.sensing.landing_sensors import (
    AltitudeSensorParams,
    BearingSensor,
    BearingSensorParams,
    true_bearing_body,
)

VEHICLES = [iris(), qav250()]


# ------------------------------------------------------------------ model and mixer
@pytest.mark.parametrize("veh", VEHICLES, ids=lambda v: v.name)
def test_mixer_inverts(veh):
    """(5.4): F is invertible and F^-1 F w² = w² (round trip through the wrench)."""
    F = mixer_matrix(veh)
    assert np.allclose(np.linalg.inv(F) @ F, np.eye(4), atol=1e-9)
    rng = np.random.default_rng(0)
    for _ in range(20):
        w2 = rng.uniform(0.3, 0.9, 4) * veh.w_max**2
        f, tau = wrench_from_rotor_speeds(w2, veh)
        assert np.allclose(rotor_speeds_from_wrench(f, tau, veh), w2, rtol=1e-9)


def test_mixer_rows_follow_errata():
    """REFERENCE errata of (5.4): f_z row is k_t; yaw row is -spin_i k_m (signed drag)."""
    veh = iris()
    F = mixer_matrix(veh)
    assert np.allclose(F[0], veh.k_t)
    assert np.allclose(F[3], -veh.spin * veh.k_m)
    # roll torque of rotor i is k_t (p_i x e3)_x = k_t p_i,y
    assert np.allclose(F[1], veh.k_t * veh.rotor_positions[:, 1])


def test_hover_is_an_equilibrium_and_saturation_keeps_thrust():
    veh = iris()
    w2 = np.full(4, veh.hover_speed**2)
    x = np.zeros(13)
    x[2] = 1.0
    x[6] = 1.0
    assert np.allclose(quadrotor_dynamics(x, w2, veh), 0.0, atol=1e-9)
    # an impossible torque is scaled down, the thrust kept, the rotor limits respected
    w2s = rotor_speeds_from_wrench(veh.hover_thrust, [5.0, 0.0, 0.0], veh)
    assert np.all(w2s <= veh.w_max**2 + 1e-6) and np.all(w2s >= veh.w_min**2 - 1e-6)
    assert wrench_from_rotor_speeds(w2s, veh)[0] == pytest.approx(veh.hover_thrust, rel=1e-6)


def test_vehicle_parameters():
    assert iris().mass == 1.5 and qav250().mass == 0.86  # §5.4.4
    assert iris().f_z_max > 20.0 and qav250().f_z_max > 15.0  # Table 5.2 bounds are reachable
    with pytest.raises(InvalidConfigError):
        QuadrotorParams("bad", -1.0, np.eye(3), 1e-6, 1e-8, np.zeros((4, 3)))
    with pytest.raises(InvalidConfigError, match="singular"):
        QuadrotorParams("deg", 1.0, np.eye(3), 1e-6, 1e-8, np.zeros((4, 3)))


# ------------------------------------------------------------------ cached model (speed)
def _mixer_by_hand(veh):
    """(5.4) per the REFERENCE errata, written out independently of the library."""
    F = np.zeros((4, 4))
    for i, (px, py, _) in enumerate(veh.rotor_positions):
        # k_t p_i x e3 = k_t (p_y, -p_x, 0); yaw: -spin_i k_m
        F[:, i] = [veh.k_t, veh.k_t * py, -veh.k_t * px, -veh.spin[i] * veh.k_m]
    return F


@pytest.mark.parametrize("veh", VEHICLES + [VEHICLES[1].scaled(k_t=1 / 1.1, k_m=1 / 1.1)],
                         ids=["iris", "qav250", "qav250_mismatch"])
def test_cached_mixer_gives_identical_numbers(veh):
    """The mixer is computed once per parameter set: the cached matrix, its inverse and the
    inertia inverse equal a fresh computation bit for bit; ``scaled``/``replace`` rebuild them;
    callers get a writeable copy and cannot corrupt the cache."""
    from dataclasses import replace

    F = mixer_matrix(veh)
    assert np.array_equal(F, veh.mixer)
    assert np.allclose(F, _mixer_by_hand(veh), rtol=1e-15, atol=0)
    assert np.array_equal(veh.mixer_inv, np.linalg.inv(F))
    assert np.array_equal(veh.inertia_inv, np.linalg.inv(veh.inertia))
    F[:] = 0.0  # a copy: the cache is untouched
    assert np.array_equal(veh.mixer, mixer_matrix(veh)) and veh.mixer.any()
    for arr in (veh.mixer, veh.mixer_inv, veh.inertia_inv, veh.inertia, veh.rotor_positions,
                veh.spin):
        assert not arr.flags.writeable
    import copy
    import pickle

    for twin in (pickle.loads(pickle.dumps(veh)), copy.deepcopy(veh)):  # process pools
        assert np.array_equal(twin.mixer, veh.mixer) and not twin.mixer.flags.writeable
        assert not twin.inertia.flags.writeable
    heavier = replace(veh, k_t=2 * veh.k_t)
    assert np.array_equal(heavier.mixer, _mixer_by_hand(heavier))
    assert np.array_equal(veh.scaled(k_t=0.5).mixer[0], np.full(4, 0.5 * veh.k_t))


def test_params_own_their_arrays():
    """A frozen parameter set keeps private copies: editing the caller's array afterwards
    does not change it (nor its cached mixer)."""
    J = np.diag([0.01, 0.01, 0.02])
    pos = np.array([[0.1, -0.1, 0], [-0.1, 0.1, 0], [0.1, 0.1, 0], [-0.1, -0.1, 0.0]])
    veh = QuadrotorParams("v", 1.0, J, 1e-6, 1e-8, pos)
    F0 = veh.mixer.copy()
    J[0, 0] = 5.0
    pos[:] = 0.0
    assert veh.inertia[0, 0] == 0.01 and np.array_equal(veh.mixer, F0)


def _dynamics_by_hand(x, w2, veh):
    """(5.3) with numpy's generic tools (rotation matrix, cross product, linear solve)."""
    f_z, tau = wrench_from_rotor_speeds(w2, veh)
    q, w = x[6:10], x[10:13]
    R = quat_to_rotation(q)
    M = np.array([[-q[1], -q[2], -q[3]], [q[0], -q[3], q[2]], [q[3], q[0], -q[1]],
                  [-q[2], q[1], q[0]]])  # (2.4) errata, 4x3
    J = veh.inertia
    return np.concatenate([x[3:6], f_z / veh.mass * R[:, 2] - [0, 0, G], 0.5 * M @ w,
                           np.linalg.solve(J, tau - np.cross(w, J @ w))])


@pytest.mark.parametrize("veh", VEHICLES, ids=lambda v: v.name)
def test_fast_dynamics_and_step_match_generic_implementations(veh):
    """The scalar right-hand side equals the matrix form of (5.3) to rounding (1e-12 relative:
    only the order of floating-point operations differs), and quadrotor_step is the one RK4
    (hmas.models.integrators.rk4_step) on it, bit for bit (plus the quaternion
    renormalisation)."""
    from hmas.models.integrators import rk4_step
    from hmas.models.quadrotor import quadrotor_step

    rng = np.random.default_rng(4)
    for _ in range(50):
        x = rng.normal(size=13)
        x[6:10] *= rng.uniform(0.5, 2.0)  # not unit: the rotation uses q / |q|
        w2 = rng.uniform(0.05, 1.0, 4) * veh.w_max**2
        ref = _dynamics_by_hand(x, w2, veh)
        assert np.allclose(quadrotor_dynamics(x, w2, veh), ref, rtol=1e-12, atol=1e-12)
        step = rk4_step(quadrotor_dynamics, x, w2, veh, 0.002)
        # the same integrator on the same arithmetic (mixer once per step): bit-identical
        assert np.array_equal(quadrotor_step(x, w2, veh, 0.002, normalize=False), step)
        step[6:10] /= np.linalg.norm(step[6:10])
        assert np.allclose(quadrotor_step(x, w2, veh, 0.002), step, rtol=1e-12, atol=1e-12)
    with pytest.raises(InvalidInputError):
        quadrotor_dynamics(np.zeros(13), np.ones(4), veh)  # zero quaternion
    with pytest.raises(InvalidInputError):
        quadrotor_dynamics(np.zeros(12), np.ones(4), veh)
    with pytest.raises(InvalidInputError):
        quadrotor_step(x, np.ones(3), veh, 0.002)


def test_rate_controller_follows_its_formula():
    """τ = J (K_p e + K_i ∫e - K_d dω/dt) + ω × J ω with a clamped integral, a first-order
    filtered derivative and the torque clip, against a plain numpy transcription."""
    from hmas.models.quadrotor import RateController, RateControllerParams

    veh = qav250()
    rp = RateControllerParams(tau_max=np.array([0.05, 0.05, 0.02]))
    rc = RateController(rp, veh)
    rng = np.random.default_rng(5)
    dt, J = 0.002, veh.inertia
    integ, dw, prev = np.zeros(3), np.zeros(3), None
    for _ in range(400):
        ref, w = rng.normal(size=3), rng.normal(size=3)
        e = ref - w
        integ = np.clip(integ + e * dt, -rp.integ_limit, rp.integ_limit)
        if prev is not None:
            a = dt / (dt + 1.0 / (2 * np.pi * rp.d_filter_hz))
            dw = (1 - a) * dw + a * (w - prev) / dt
        prev = w
        tau = J @ (rp.k_p * e + rp.k_i * integ - rp.k_d * dw) + np.cross(w, J @ w)
        tau = np.clip(tau, -rp.tau_max, rp.tau_max)
        assert np.allclose(rc.torque(ref, w, dt), tau, rtol=1e-12, atol=1e-15)
    assert np.allclose(rc.integ, integ) and np.allclose(rc.dw, dw)
    rc.reset()
    assert rc.prev_w is None and not rc.integ.any()


# ------------------------------------------------------------------ target
def test_rounded_rectangle_speed_and_bounded_acceleration():
    path = RoundedRectanglePath(speed=1.2, length_x=6.0, length_y=3.0, corner_radius=1.0,
                                t_start=1.0, ramp_s=2.0)
    ts = np.arange(0.0, 40.0, 0.01)
    P = np.array([path.state(t)[0] for t in ts])
    V = np.array([path.state(t)[1] for t in ts])
    A = np.array([path.state(t)[2] for t in ts])
    assert np.allclose(P[:, 2], 0) and np.allclose(V[:, 2], 0)  # ground plane (5.5)
    assert np.allclose(P[ts < 1.0], 0.0)  # still before the start
    moving = ts > 3.0
    assert np.allclose(np.linalg.norm(V[moving], axis=1), 1.2)  # > 1 m/s on the segments
    a_bound = 1.2**2 / 1.0 + 1.2 / 2.0
    assert np.linalg.norm(A, axis=1).max() <= a_bound + 1e-9
    # velocity is the derivative of position (finite differences, 1 cm steps)
    fd = np.diff(P, axis=0) / 0.01
    assert np.abs(fd - 0.5 * (V[1:] + V[:-1])).max() < 0.02


@pytest.mark.parametrize("path", [CirclePath(speed=1.0, radius=2.0),
                                  FigureEightPath(speed=1.0, amplitude=3.0),
                                  RandomAccelerationPath(speed=1.5, a_max=1.0, seed=3)],
                         ids=["circle", "eight", "random"])
def test_other_paths_bounded(path):
    ts = np.arange(0.0, 60.0, 0.05)
    V = np.array([path.state(t)[1] for t in ts])
    A = np.array([path.state(t)[2] for t in ts])
    assert np.linalg.norm(V, axis=1).max() <= 1.5 + 1e-6
    assert np.linalg.norm(A, axis=1).max() < 2.5
    assert np.all(np.isfinite(A))


def test_make_path_rejects_unknown():
    with pytest.raises(InvalidConfigError, match="accepted"):
        make_path("zigzag")


def test_random_path_is_seeded():
    a = RandomAccelerationPath(seed=5).state(17.3)[0]
    b = RandomAccelerationPath(seed=5).state(17.3)[0]
    c = RandomAccelerationPath(seed=6).state(17.3)[0]
    assert np.array_equal(a, b) and not np.allclose(a, c)


# ------------------------------------------------------------------ sensors
def test_bearing_sensor_noise_fov_dropouts_rate():
    rng = np.random.default_rng(1)
    sigma = 2.0 * np.pi / 180
    s = BearingSensor(BearingSensorParams(rate_hz=100.0, sigma=sigma), rng)
    p, pt, q = np.array([1.0, 0.5, 3.0]), np.zeros(3), np.array([1.0, 0, 0, 0])
    b0 = true_bearing_body(p, q, pt)
    ang = []
    for k in range(4000):
        b = s.measure(k * 0.01, p, q, pt)
        ang.append(np.arccos(np.clip(b @ b0, -1, 1)))
    # exp-map model: the angle is Rayleigh(σ), mean σ sqrt(π/2); 4000 samples -> ~1 % error
    assert np.mean(ang) == pytest.approx(sigma * np.sqrt(np.pi / 2), rel=0.05)
    # field of view: a target 60° off the downward axis is lost with a 45° half-angle
    s2 = BearingSensor(BearingSensorParams(rate_hz=10.0, fov_half_angle=np.pi / 4,
                                           dropouts=((1.0, 1.5),)), rng)
    far = np.array([-3.0 * np.sqrt(3), 0.0, 3.0])
    assert s2.measure(0.0, far, q, pt) is None
    assert s2.measure(0.1, np.array([0, 0, 3.0]), q, pt) is not None
    assert s2.measure(0.15, np.array([0, 0, 3.0]), q, pt) is None  # not due yet (10 Hz)
    assert s2.measure(1.2, np.array([0, 0, 3.0]), q, pt) is None  # dropout interval
    assert s2.n_lost == 2


# ------------------------------------------------------------------ decoder (5.8)
def test_decoder_exact_on_noiseless_data():
    rng = np.random.default_rng(2)
    for _ in range(200):
        p = np.array([*rng.uniform(-5, 5, 2), rng.uniform(0.3, 8)])
        pt = np.array([*rng.uniform(-5, 5, 2), 0.0])
        if (p[2] / np.linalg.norm(p - pt)) < 0.1:
            continue
        q = quat_from_axis_angle(rng.normal(size=3), rng.uniform(0, 0.6))
        b = true_bearing_body(p, q, pt)
        assert np.allclose(decode_relative_position(b, p[2], q), p - pt, atol=1e-9)


@pytest.mark.parametrize("bad", [dict(p_z=0.0), dict(p_z=-1.0), dict(p_z=np.nan),
                                 dict(b=[np.nan, 0, -1]), dict(b=[0, 0]),
                                 dict(b=[1.0, 0.0, 0.0]), dict(b=[0.0, 0.0, 1.0]),
                                 dict(q=[0, 0, 0, 0])])
def test_decoder_rejects_bad_input(bad):
    """p_z <= 0, NaN, wrong shapes, a horizontal or upward bearing -> MeasurementError."""
    args = {"b": [0.1, 0.0, -1.0], "p_z": 2.0, "q": [1.0, 0, 0, 0], **bad}
    with pytest.raises(MeasurementError):
        decode_relative_position(args["b"], args["p_z"], args["q"])
    r = try_decode(args["b"], args["p_z"], args["q"])
    assert not r.valid and r.p_r is None and r.reason
    assert issubclass(MeasurementError, HmasError)


# ------------------------------------------------------------------ KF (5.9)
def test_kf_converges_on_constant_velocity_target():
    """Table 5.1 noise values; relative motion p_r = p0 + v t measured with 1 mm noise."""
    kf = RelativeKF(RelativeKFParams())
    rng = np.random.default_rng(3)
    p0, v = np.array([2.0, -1.0, 2.0]), np.array([-1.0, 0.5, 0.0])
    for k in range(200):  # 6 s at Ts = 30 ms
        t = 0.03 * k
        if k:
            kf.predict(0.03)
        kf.update(p0 + v * t + 1e-3 * rng.standard_normal(3))
    assert np.allclose(kf.p_r, p0 + v * t, atol=5e-3)
    assert np.allclose(kf.v_r, v, atol=0.15)  # R = 1e-6 trusts the 1 mm noise: v̂ stays noisy
    # predictions through a 0.5 s gap keep the constant-velocity extrapolation
    for _ in range(17):
        kf.predict(0.03)
    assert np.allclose(kf.p_r, p0 + v * (t + 0.51), atol=0.1)
    with pytest.raises(InvalidInputError):
        kf.predict(-1.0)
    with pytest.raises(InvalidConfigError):
        RelativeKFParams(q_pos=-1.0)


# ------------------------------------------------------------------ NMPC (5.10)-(5.12)
def _hover_refs(N, mass, z=2.0):
    yref = np.zeros((N, 11))
    yref[:, 2] = z
    yref[:, 7] = mass * G
    return yref, np.array([0, 0, z, 0, 0, 0, 0.0])


def test_ocp_dimensions_and_table_5_2_weights():
    d = landing_ocp(1.5, LandingWeights.experiment())
    assert (d.nx, d.nu, d.ny, d.ny_terminal, d.N, d.Ts) == (10, 4, 11, 7, 50, 0.03)  # Table 5.1
    assert np.allclose(np.diag(d.W), [4, 4, 8, 0.2, 0.2, 0.5, 1, 0.1, 1, 1, 1])  # Table 5.2
    assert np.allclose(d.ubu, [15.0, 1.5, 1.5, 1.5]) and np.allclose(d.lbu, [0, -1.5, -1.5, -1.5])
    assert np.allclose(np.diag(stage_weight(LandingWeights.simulation()))[:7],
                       [1, 1, 2, 0.1, 0.1, 0.1, 1])
    assert terminal_weight(LandingWeights()).shape == (7, 7)


def test_nmpc_holds_hover():
    """At hover (p_r = (0, 0, 2), v_r = 0, level) the NMPC returns f_z = m g, zero rates."""
    veh = iris()
    d = landing_ocp(veh.mass)
    solver = build_landing_solver(d, "casadi")
    yref, yN = _hover_refs(d.N, veh.mass)
    x0 = np.array([0, 0, 2.0, 0, 0, 0, 1, 0, 0, 0])
    for _ in range(5):
        st = solver.step(x0, yref, yN, np.zeros((d.N + 1, 1)))
    assert not st.fallback
    assert st.u0[0] == pytest.approx(veh.mass * G, rel=1e-6)
    assert np.allclose(st.u0[1:], 0.0, atol=1e-8)


def test_nmpc_weights_bounds_runtime_and_bad_shapes():
    veh = qav250()
    ctrl = LandingController(LandingControllerConfig(), veh, backend="casadi")
    ctrl.set_weights(LandingWeights.experiment())  # run time, no rebuild
    assert np.allclose(np.diag(ctrl.solver.W)[:3], [4, 4, 8])
    assert ctrl.solver.ubu[0] == 15.0
    with pytest.raises(InvalidConfigError):
        ctrl.set_weight_matrices(np.eye(5))
    with pytest.raises(InvalidConfigError):
        ctrl.set_weight_matrices(np.eye(11), np.eye(3))
    with pytest.raises(InvalidConfigError):
        LandingWeights(p_r=(1.0, 1.0))
    with pytest.raises(InvalidConfigError):
        LandingWeights(v_r=(1.0, -1.0, 1.0))


def test_nmpc_pulls_towards_target():
    """A UAV 1 m behind the target in x tilts towards it (positive pitch rate about +y)."""
    veh = iris()
    d = landing_ocp(veh.mass)
    solver = build_landing_solver(d, "casadi")
    yref, yN = _hover_refs(d.N, veh.mass)
    x0 = np.array([-1.0, 0, 2.0, 0, 0, 0, 1, 0, 0, 0])
    for _ in range(3):
        st = solver.step(x0, yref, yN, np.zeros((d.N + 1, 1)))
    # p_r,x < 0: the UAV must accelerate towards +x, i.e. rotate about +y
    assert st.u0[2] > 0.1 and abs(st.u0[1]) < 1e-6


# ------------------------------------------------------------------ supervisor
def test_trapezoid_profile():
    z, v = trapezoid_profile(0.0, 2.0, 0.0, 5.0)
    assert (z, v) == (2.0, 0.0)
    z, v = trapezoid_profile(5.0, 2.0, 0.0, 5.0)
    assert z == pytest.approx(0.0) and v == pytest.approx(0.0)
    ts = np.linspace(0, 5, 501)
    zs = np.array([trapezoid_profile(t, 2.0, 0.0, 5.0)[0] for t in ts])
    vs = np.array([trapezoid_profile(t, 2.0, 0.0, 5.0)[1] for t in ts])
    assert np.all(np.diff(zs) <= 1e-12)
    assert np.allclose(np.gradient(zs, ts)[5:-5], vs[5:-5], atol=0.02)
    with pytest.raises(InvalidConfigError):
        trapezoid_profile(0.0, 2.0, 0.0, -1.0)


def test_supervisor_never_lands_before_tracking_converged():
    """Random estimate sequences: whenever 'landing' starts, the error stayed inside the
    convergence thresholds for the whole dwell time before it."""
    cfg = SupervisorConfig(tracking_duration=1.0, converge_dwell=1.0)
    rng = np.random.default_rng(4)
    landed_once = False
    for trial in range(30):
        sup = MissionSupervisor(cfg)
        sup.reset()
        hist = []
        t = 0.0
        sup.update(t, np.array([0, 0, 2.0]), np.zeros(3), True)  # takeoff -> approach
        for k in range(1, 600):
            t = 0.03 * k
            bad = rng.uniform() < (0.02 if trial % 2 else 0.3)
            e = rng.uniform(0.35, 1.0) if bad else rng.uniform(0, 0.25)
            ang = rng.uniform(0, 2 * np.pi)
            p = np.array([e * np.cos(ang), e * np.sin(ang), 2.0])
            if trial % 3 == 0:
                sup.request_landing()
            before = sup.phase
            ph = sup.update(t, p, np.zeros(3), True)
            hist.append((t, np.hypot(*p[:2])))
            if ph == "landing" and before != "landing":
                landed_once = True
                assert before == "tracking"
                recent = [err for tt, err in hist if tt >= t - cfg.converge_dwell]
                assert max(recent) < cfg.converge_xy
                assert t - sup.transition_time("tracking") >= cfg.tracking_duration or \
                    trial % 3 == 0
                break
    assert landed_once


def test_supervisor_logs_transitions_and_lands():
    sup = MissionSupervisor(SupervisorConfig(tracking_duration=0.5, converge_dwell=0.3))
    sup.reset(0.0)
    t, z, ph = 0.0, 0.0, "takeoff"
    for k in range(2000):
        t = 0.03 * k
        pd, vd = sup.reference(t, np.array([0.0, 0.0, z]))
        z = pd[2]  # a perfect follower
        ph = sup.update(t, np.array([0.0, 0.0, z]), np.array([0, 0, vd[2]]), True)
        if ph == "landed":
            break
    phases = [b for _, _, b in sup.transitions]
    assert phases == ["approach", "tracking", "landing", "landed"]
    t_land = sup.transition_time("landing")
    # 5 s trapezoid from 2 m to z_land_end = -0.05 m; touchdown declared at 3 cm, ~0.6 s early
    assert 4.0 < sup.transition_time("landed") - t_land <= 5.0


# ------------------------------------------------------------------ controller contract
def test_controller_contract_safe_hover_and_bad_measurements():
    veh = iris()
    cfg = LandingControllerConfig(supervisor=SupervisorConfig(estimate_timeout=0.5))
    ctrl = LandingController(cfg, veh, backend="casadi")
    ctrl.reset(0.0)
    q = np.array([1.0, 0, 0, 0])
    b = np.array([0.0, 0.0, -1.0])
    cmd = ctrl.step(0.0, b, 2.0, q)
    assert isinstance(cmd.thrust_n, float) and cmd.body_rates.shape == (3,)
    assert cmd.valid and {"solve_ms", "fallback", "p_r", "v_r"} <= set(cmd.info)
    t = 0.0
    for _ in range(40):
        t += 0.03
        cmd = ctrl.step(t, b, 2.0, q)
    assert cmd.phase == "tracking"
    # NaN / wrongly shaped bearings are missing samples, never a crash
    cmd = ctrl.step(t + 0.03, np.array([np.nan, 0, -1]), 2.0, q)
    cmd = ctrl.step(t + 0.06, np.array([1.0, 2.0]), np.nan, q)
    assert ctrl.counters["missing_altitude"] >= 1
    # no bearing for longer than the timeout -> safe level hover near m g
    tilted = quat_from_axis_angle([1.0, 0, 0], 0.1)
    t += 0.06
    for _ in range(25):
        t += 0.03
        cmd = ctrl.step(t, None, 2.0, tilted)
    assert cmd.phase == "hover_safe" and not cmd.valid
    assert cmd.thrust_n == pytest.approx(veh.mass * G / np.cos(0.1), rel=0.05)
    # rates level the vehicle: rotate back about -x
    assert cmd.body_rates[0] < 0
    assert np.allclose(quat_to_rotation(tilted)[2, 2], np.cos(0.1))
    # back to measurements -> approach again (never straight to landing)
    cmd = ctrl.step(t + 0.03, b, 2.0, q)
    assert cmd.phase == "approach"
    with pytest.raises(MeasurementError):
        ctrl.step(t + 0.06, b, 2.0, [np.nan, 0, 0, 0])


def test_controller_falls_back_on_solver_failure():
    veh = iris()
    ctrl = LandingController(LandingControllerConfig(), veh, backend="casadi")
    ctrl.reset()
    q = np.array([1.0, 0, 0, 0])
    for k in range(5):
        ctrl.step(0.03 * k, [0.0, 0.0, -1.0], 2.0, q)
    ctrl.solver.inject_fault(3)
    outs = [ctrl.step(0.03 * (5 + k), [0.0, 0.0, -1.0], 2.0, q) for k in range(4)]
    assert [o.info["fallback"] for o in outs] == [True, True, True, False]
    assert ctrl.counters["fallbacks"] == 3
    assert all(np.isfinite(o.thrust_n) and o.thrust_n > 0 for o in outs)


def test_controller_rejects_bad_config():
    with pytest.raises(InvalidConfigError):
        LandingControllerConfig(N=0)
    with pytest.raises(InvalidConfigError):
        LandingController(LandingControllerConfig(), "iris")


def test_plant_realtime_benchmark_is_registered_and_measures():
    """``landing_plant_realtime`` (higher is better, target 1 = real time) runs its quick
    variant and reports a real-time factor and the cost of one plant step (values not
    asserted: speed is measured by the benchmark, not tested)."""
    from hmas.bench.bench_landing import plant_realtime_fn
    from hmas.bench.harness import _BENCH

    b = _BENCH["landing_plant_realtime"]
    assert b.higher_is_better and b.target == 1.0 and b.unit == "x real time"
    r = plant_realtime_fn(quick=True)()
    assert r["value"] > 0 and r["us_per_step"] > 0


def test_allocation_rejects_non_finite_commands():
    # a NaN thrust or torque used to come out as NaN rotor speeds and reach the plant
    from hmas.errors import InvalidInputError

    veh = iris()
    for f_z, tau in ((np.nan, np.zeros(3)), (10.0, [0.0, np.inf, 0.0])):
        with pytest.raises(InvalidInputError, match="finite"):
            rotor_speeds_from_wrench(f_z, tau, veh)
    w2 = rotor_speeds_from_wrench(veh.mass * G, np.zeros(3), veh)
    assert np.isclose(wrench_from_rotor_speeds(w2, veh)[0], veh.mass * G)


@pytest.mark.parametrize("make", [
    lambda: BearingSensorParams(sigma=float("inf")),
    lambda: BearingSensorParams(sigma=float("nan")),
    lambda: BearingSensorParams(camera_axis=(0.0, 0.0, 0.0)),
    lambda: BearingSensorParams(dropouts=((1.0, float("nan")),)),
    lambda: BearingSensorParams(dropout_prob=1.0),
    lambda: AltitudeSensorParams(sigma=float("inf")),
    lambda: AltitudeSensorParams(bias=float("nan")),
    lambda: AltitudeSensorParams(dropouts=((2.0, 1.0),)),
])
def test_sensor_parameters_reject_bad_values(make):
    # infinite sigma, a zero camera axis, NaN bias and altitude dropouts were not checked
    from hmas.errors import InvalidConfigError

    with pytest.raises(InvalidConfigError):
        make()


@pytest.mark.parametrize("kind, kw", [
    ("straight", {"speed": -1.0}),
    ("circle", {"speed": float("nan")}),
    ("circle", {"radius": 0.0}),
    ("figure_eight", {"amplitude": -1.0}),
    ("rounded_rectangle", {"length_x": float("inf")}),
    ("still", {"origin": (0.0, float("nan"))}),
    ("random", {"duration_s": 0.0}),
])
def test_target_paths_reject_bad_parameters(kind, kw):
    # a negative or NaN speed, a zero radius etc. used to build a path whose states were
    # NaN or ran backwards
    from hmas.errors import InvalidConfigError
    from hmas.models.target import make_path

    with pytest.raises(InvalidConfigError):
        make_path(kind, **kw)


def test_target_path_state_needs_a_finite_time():
    from hmas.errors import InvalidInputError
    from hmas.models.target import make_path

    with pytest.raises(InvalidInputError, match="finite"):
        make_path("circle").state(float("nan"))
