"""Issue 14, the landing controller outdoors: the camera's field of view as a soft NMPC
constraint, the disturbance rate fed forward along the horizon (platforms on circles), the
linear drag of the prediction models. Quick unit checks first; closed-loop missions are
``slow``."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hmas.control.landing import LandingController, LandingControllerConfig, outdoor_config
from hmas.control.landing.ocp import NY, fov_violation, landing_ocp, linear_drag, stage_weight
from hmas.errors import InvalidConfigError
from hmas.estimation.landing import RelativeKF, RelativeKFParams
from hmas.models.quadrotor import AeroParams, G, iris

DEG = math.pi / 180


# ------------------------------------------------------------------ field of view
def _angle_deg(p_r, q) -> float:
    """Off-axis angle [deg] of the platform seen from ``p_r`` at attitude ``q`` (camera down;
    ``fov_violation`` regularises the range by 1e-4 m²: 0.002° here)."""
    c = 1.0 - float(fov_violation(np.asarray(p_r, float), np.asarray(q, float), 1.0))
    return math.degrees(math.acos(min(max(c, -1.0), 1.0)))


def test_fov_violation_is_the_cone_test():
    level = np.array([1.0, 0.0, 0.0, 0.0])
    # platform 30° off the nadir: inside a 35° cone, outside a 25° one
    p_r = np.array([2.0 * math.tan(30 * DEG), 0.0, 2.0])
    assert _angle_deg(p_r, level) == pytest.approx(30.0, abs=0.01)
    assert fov_violation(p_r, level, math.cos(35 * DEG)) < 0 < fov_violation(
        p_r, level, math.cos(25 * DEG))
    # pitch 10° about +y: the body z axis leans to +x, the camera (-z) to -x, where the
    # platform is (p_r_x > 0): 10° closer; the opposite pitch: 10° farther
    q = np.array([math.cos(5 * DEG), 0.0, math.sin(5 * DEG), 0.0])
    assert _angle_deg(p_r, q) == pytest.approx(20.0, abs=0.01)
    q[2] = -q[2]
    assert _angle_deg(p_r, q) == pytest.approx(40.0, abs=0.01)


def test_fov_ocp_shapes_and_the_thesis_ocp_unchanged():
    thesis = landing_ocp(1.5)
    assert thesis.ny == NY == 11 and thesis.W.shape == (11, 11)
    d = landing_ocp(1.5, disturbance=True, fov_half_angle=30 * DEG)
    assert d.ny == 12 and d.W[-1, -1] == 1e4
    assert stage_weight(LandingControllerConfig().weights).shape == (11, 11)
    for bad in (0.0, math.pi / 2, math.nan):
        with pytest.raises(InvalidConfigError, match="fov_half_angle"):
            landing_ocp(1.5, fov_half_angle=bad)
    with pytest.raises(InvalidConfigError, match="fov_half_angle"):
        LandingControllerConfig(fov_half_angle=2.0)
    with pytest.raises(InvalidConfigError, match="fov_phases"):
        LandingControllerConfig(fov_phases=("hover_safe",))


@pytest.fixture(scope="module")
def controllers():
    """Outdoor controllers of the IRIS without and with a 25° view constraint (built once)."""
    veh = iris()
    return {fov: LandingController(outdoor_config(veh, fov_half_angle=fov), veh,
                                   backend="casadi") for fov in (None, 25 * DEG)}


def plan_problem(ctrl, d=(0.0, 0.0, 0.0)) -> tuple:
    """``(x0, yref, yref_N, P)`` of the plan tests: hovering 0.85 m beside the platform at
    2 m (22.9° off the nadir), reference above it, disturbance ``d`` (3,) [m/s²] held over
    the horizon (hover thrust ``m (g - d_z)``); ``ctrl`` an outdoor
    :class:`~hmas.control.landing.LandingController` (disturbance parameters)."""
    N = ctrl.config.N
    x0 = np.array([0.8, 0.3, 2.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0])
    yref = np.zeros((N, ctrl.desc.ny))
    yref[:, 2] = 2.0
    yref[:, 7] = ctrl.vehicle.mass * (G - d[2])
    yref_N = np.zeros(7)
    yref_N[2] = 2.0
    P = np.zeros((N + 1, 4))
    P[:, 1:4] = d
    return x0, yref, yref_N, P


def _plan_max_angle(ctrl) -> float:
    """Largest off-axis angle [deg] along the NMPC's plan from 0.85 m beside the platform at
    2 m (22.9° off the nadir) to above it: accelerating towards the platform tilts the camera
    away from it."""
    ctrl.reset()
    problem = plan_problem(ctrl)
    for _ in range(15):  # RTI iterations on the same problem: the converged plan
        res = ctrl.solver.step(*problem)
    assert res.status == 0
    return max(_angle_deg(x[0:3], x[6:10]) for x in res.X)


def test_fov_slack_keeps_the_planned_bearing_inside_the_cone(controllers):
    """Without the view constraint the plan leaves a 25° cone (measured: 33.3°); with it the
    plan stays within 1° of the edge (measured 25.7° with ``e_fov`` 1e4: the L2 slack lets a
    little through; 25.2° with 4e4)."""
    free = _plan_max_angle(controllers[None])
    kept = _plan_max_angle(controllers[25 * DEG])
    assert free > 28.0
    assert kept < 26.0


def test_fov_weight_off_outside_fov_phases(controllers):
    ctrl = controllers[25 * DEG]
    ctrl.reset()
    assert ctrl.solver.W[-1, -1] == 1e4
    cmd = ctrl.step(0.0, None, 0.5, [1.0, 0.0, 0.0, 0.0])  # climbing: not a view phase
    assert cmd.phase == "takeoff" and ctrl.solver.W[-1, -1] == 0.0
    ctrl.reset()
    assert ctrl.solver.W[-1, -1] == 1e4


# ------------------------------------------------------------------ disturbance rate
def _follow(rate: bool, jerk: np.ndarray, T: float = 12.0) -> tuple[np.ndarray, np.ndarray]:
    """KF on exact positions of a relative motion driven by ``d(t) = jerk t``; returns the
    final ``d`` error and the final ``ḋ`` estimate."""
    kf = RelativeKF(RelativeKFParams(q_pos=1e-5, q_vel=1e-3, r_meas=1e-4), disturbance=True,
                    disturbance_rate=rate)
    dt = 0.03
    p, v = np.zeros(3), np.zeros(3)
    for k in range(int(T / dt)):
        t = k * dt
        kf.predict(dt, np.zeros(3))
        a = jerk * t
        p = p + v * dt + 0.5 * a * dt * dt + jerk * dt**3 / 6
        v = v + a * dt + 0.5 * jerk * dt * dt
        kf.update(p)
    return kf.d - jerk * T, kf.d_rate


def test_disturbance_rate_state_removes_the_lag_of_a_ramp():
    """A disturbance ramping at 0.4 m/s³ (a 0.75 m/s² platform acceleration turning at
    0.5 rad/s: a 3 m circle at 1.5 m/s): the random-walk state lags it by a steady error, the
    rate state follows it (error below a tenth) and estimates the rate."""
    jerk = np.array([0.4, -0.2, 0.0])
    lag, _ = _follow(False, jerk)
    err, rate = _follow(True, jerk)
    assert np.linalg.norm(lag) > 0.05
    assert np.linalg.norm(err) < 0.1 * np.linalg.norm(lag)
    assert np.allclose(rate, jerk, atol=0.02)


def test_rate_state_needs_the_disturbance_state():
    with pytest.raises(InvalidConfigError, match="disturbance"):
        RelativeKF(disturbance_rate=True)
    with pytest.raises(InvalidConfigError, match="disturbance"):
        LandingControllerConfig(disturbance_rate=True)


# ------------------------------------------------------------------ linear drag
def test_linear_drag_of_the_iris():
    veh = iris()
    k = linear_drag(veh, AeroParams(k_d=3.57e-4, k_z=6.96e-4))
    om = 4 * math.sqrt(veh.mass * G / (4 * veh.k_t))
    assert k == pytest.approx((3.57e-4 * om / 1.5, 3.57e-4 * om / 1.5, 6.96e-4 * om / 1.5))
    c = outdoor_config(veh, aero=AeroParams(k_d=3.57e-4, k_z=6.96e-4))
    assert c.drag == pytest.approx(k)
    assert outdoor_config(veh).drag == (0.0, 0.0, 0.0)
    with pytest.raises(InvalidConfigError, match="drag"):
        LandingControllerConfig(drag=(0.1, 0.1, 0.1))  # without the disturbance state


def test_kf_drag_damps_the_predicted_velocity():
    kf = RelativeKF(RelativeKFParams(), disturbance=True)
    kf.update(np.zeros(3))
    kf.x[3:6] = [1.0, 0.0, 0.0]
    kf.predict(0.1, np.zeros(3), drag=np.diag([0.5, 0.5, 1.0]))
    assert kf.v_r[0] == pytest.approx(0.95)
    assert kf.p_r[0] == pytest.approx(0.1 - 0.5 * 0.01 * 0.5)


# ------------------------------------------------------------------ touchdown
def _touchdown_time(dwell: float) -> float | None:
    from hmas.control.landing.supervisor import MissionSupervisor, SupervisorConfig

    sup = MissionSupervisor(SupervisorConfig(touchdown_alt=0.06, touchdown_vz=0.15,
                                             touchdown_dwell=dwell))
    sup.update(0.0, np.array([0.0, 0.0, 1.0]), np.zeros(3), True)  # airborne
    for k in range(1, 40):
        t = 0.03 * k
        if sup.update(t, np.array([0.0, 0.0, 0.03]), np.zeros(3), True) == "landed":
            return t
    return None


def test_touchdown_dwell():
    """The thesis cuts at the first sample below the touchdown altitude; the outdoor
    configuration waits ``touchdown_dwell`` (0.5 s) of samples below it."""
    assert _touchdown_time(0.0) == pytest.approx(0.03)
    assert _touchdown_time(0.5) == pytest.approx(0.03 + 0.51, abs=0.031)
    assert outdoor_config(iris()).supervisor.touchdown_dwell == 0.5
    with pytest.raises(InvalidConfigError, match="touchdown_dwell"):
        from hmas.control.landing.supervisor import SupervisorConfig

        SupervisorConfig(touchdown_dwell=-1.0)


# ------------------------------------------------------------------ closed loop (slow)
IRIS_AERO = AeroParams(k_d=3.57e-4, k_z=6.96e-4, c_d=(0.005, 0.005, 0.01))


def _circle_offset(result, radius: float, skip: float = 7.0) -> float:
    """Mean offset [m] of the UAV to the outside of the platform's circle while tracking,
    from ``skip`` s after tracking starts (the platform starts 1 s in and ramps over 2 s)."""
    r = result.records
    t, p, pt = np.asarray(r["t"]), np.asarray(r["p"]), np.asarray(r["p_t"])
    tr = np.asarray(r["phase"]) == "tracking"
    sel = tr & (t > t[tr][0] + skip)
    n = pt[sel, :2] - np.array([0.0, radius])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return float(np.mean(np.sum((p[sel, :2] - pt[sel, :2]) * n, axis=1)))


@pytest.mark.slow
def test_disturbance_rate_feedforward_reduces_the_circle_offset():
    """IRIS with drag, no wind, platform on a 3 m circle at 1.5 m/s (0.75 m/s² turning at
    0.5 rad/s), seed 0. Measured mean offset to the outside: 0.132 m with the disturbance
    held over the horizon, 0.073 m with its rate fed forward (ratio 0.56). Thresholds: the
    feed-forward must remove a quarter of the offset and leave under 0.1 m (the convergence
    gate of 1° / 2 cm sensors is 0.18 m)."""
    from hmas.models.target import make_path
    from hmas.sim.systems.landing import LandingMission

    path = make_path("circle", speed=1.5, radius=3.0, ramp_s=2.0)
    off = {}
    for rate in (False, True):
        res = LandingMission.outdoor(iris(), path, aero=IRIS_AERO, disturbance_rate=rate,
                                     tracking_duration=15.0).run(0)
        off[rate] = _circle_offset(res, 3.0)
    assert off[True] < 0.75 * off[False]
    assert off[True] < 0.1


def _wind_mission(vehicle: str, wind: float, seed: int, speed: float = 1.0):
    """The measured outdoor case: line at ``speed``, mean wind ``wind`` across it with gusts
    of 0.25 x the mean (generator ``[seed, 7]``), the vehicle's drag on the hmas plant."""
    from hmas.interop.rotorpy_adapter import quadrotor_params_from_rotorpy, rotorpy_params
    from hmas.models.quadrotor import GustWind
    from hmas.models.target import make_path
    from hmas.sim.systems.landing import LandingMission

    if vehicle == "iris":
        veh, aero = iris(), IRIS_AERO
    else:
        pytest.importorskip("rotorpy")
        qp = rotorpy_params(vehicle)
        veh, aero = quadrotor_params_from_rotorpy(qp, vehicle), AeroParams.from_rotorpy(qp)
    gust = GustWind([0.0, wind, 0.0], gust=0.25 * wind, rng=np.random.default_rng([seed, 7]))
    return LandingMission.outdoor(veh, make_path("straight", speed=speed, ramp_s=2.0),
                                  wind=gust, aero=aero).run(seed).metrics


@pytest.mark.slow
@pytest.mark.parametrize("vehicle", ["iris", "hummingbird"])
def test_lands_in_4_mps_wind(vehicle):
    """4 m/s wind with 1 m/s gusts on the hmas plant. Measured before the outdoor controller
    changes: IRIS 0 of 2 seeds (tracking never converged; estimate lost), hummingbird 0 of 3
    (a crash at 1.1 m/s, two tracking timeouts). After: the hummingbird 3 of 3, the IRIS 1 of
    3 (seeds 1 and 2 still never converge in tracking: documented in
    docs/landing_outdoor.md). Seed 0 lands within the success radius on both (measured
    0.148 m at 0.37 m/s and 0.100 m at 0.09 m/s)."""
    m = _wind_mission(vehicle, 4.0, 0)
    assert m["outcome"] == "landed" and m["success"]
    assert m["touchdown_error_m"] < 0.25 and abs(m["contact_vz_mps"]) < 0.5


def _airborne_view_losses(monkeypatch, mission, seed: int) -> tuple[dict, int]:
    """Run ``mission`` and count the bearing samples outside the camera after the first one
    inside it with the UAV more than 0.1 m above the deck (``fov_samples_lost`` also counts
    the climb before the platform enters the camera and the samples on the deck)."""
    from hmas.sensing.landing_sensors import BearingSensor

    state = {"seen": False, "lost": 0, "h": 0.0}
    measure, in_fov = BearingSensor.measure, BearingSensor.in_fov

    def measure_(self, t, p, q, p_t):
        state["h"] = float(p[2] - p_t[2])
        return measure(self, t, p, q, p_t)

    def in_fov_(self, b):
        ok = in_fov(self, b)
        state["seen"] |= bool(ok)
        state["lost"] += int(state["seen"] and not ok and state["h"] > 0.1)
        return ok

    monkeypatch.setattr(BearingSensor, "measure", measure_)
    monkeypatch.setattr(BearingSensor, "in_fov", in_fov_)
    try:
        metrics = mission.run(seed).metrics
    finally:
        monkeypatch.undo()
    return metrics, state["lost"]


SPIKES = ((2.0, 0.25, 4.0, 0.0), (5.0, 0.25, 0.0, 4.0))
"""Platform acceleration spikes of the view test: 4 m/s² doublets of 0.25 s, 2 s (along x)
and 5 s (along y) after the platform starts."""


@pytest.mark.slow
def test_view_constraint_keeps_the_platform_in_view_through_spikes(monkeypatch):
    """The one closed-loop case found where the view constraint keeps the platform in view
    (docs/landing_outdoor.md, "Camera field of view"): IRIS with the study's drag, no wind,
    platform on a line at 1 m/s with :data:`SPIKES`, a 25° camera (22° constraint cone),
    start 0.36 m from the platform, seed 0, the KF's ``q_dist`` at its floor
    (``Q_DIST_MIN``: no wind to follow; the drag-scaled 3.0 of the IRIS makes the plans chatter
    and the constraint then loses every mission) and the constraint weighted in approach and
    tracking only (in the descent it drives touchdowns to 0.7-1.0 m/s). Measured (acados):
    without the constraint 118 airborne samples outside the camera (6 exits), with it 4 (1
    exit); both land (0.002 and 0.005 m off, 0.17 m/s). Asserted: both succeed and the
    constraint removes at least two thirds of the losses."""
    from dataclasses import replace

    from hmas.control.landing.controller import Q_DIST_MIN
    from hmas.models.target import make_path
    from hmas.sim.systems.landing import LandingMission

    veh = iris()
    kf = replace(outdoor_config(veh, aero=IRIS_AERO).kf, q_dist=Q_DIST_MIN)
    path = make_path("straight", speed=1.0, ramp_s=2.0, spikes=SPIKES)
    lost, ok = {}, {}
    for constraint in (False, True):
        mission = LandingMission.outdoor(
            veh, path, aero=IRIS_AERO, camera_fov_half_angle_deg=25.0, start=(-0.3, -0.2),
            fov_constraint=constraint,
            controller_changes={"kf": kf, "fov_phases": ("approach", "tracking")})
        m, lost[constraint] = _airborne_view_losses(monkeypatch, mission, 0)
        ok[constraint] = m["outcome"] == "landed" and bool(m["success"])
    assert ok[False] and ok[True], ok
    assert lost[False] >= 30, lost
    assert lost[True] <= lost[False] / 3, lost
