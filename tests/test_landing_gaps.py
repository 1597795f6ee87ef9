"""Issue 14, measurement gaps: the relative KF holds a slow disturbance estimate through a gap
(``RelativeKFParams.gap_tau``) and the safe hover holds the horizontal relative position
against it (``LandingControllerConfig.hover_hold_xy``).

Before, the frozen fast disturbance drove the dead reckoning: 22 of 1096 fault runs of the
outdoor study crashed after 2 s altitude dropouts and 5 s bearing dropouts in 2 m/s wind.
The closed-loop check re-flies one of them (IRIS, hmas plant, 5 s bearing dropout in
tracking): the level hover drifted tens of metres off the platform while the estimate said it
was over it; with the hold it stays within a few metres and lands."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hmas.errors import InvalidConfigError
from hmas.estimation.landing import RelativeKF, RelativeKFParams

TS = 0.03


def _kf(gap_tau: float, rate: bool = True) -> RelativeKF:
    p = RelativeKFParams(q_pos=1e-5, q_vel=1e-3, q_dist=3.0, q_dist_rate=1e-2, gate_prob=0.9999,
                         r_alt=1e-4, gap_tau=gap_tau)
    return RelativeKF(p, disturbance=True, disturbance_rate=rate)


def _noisy_track(kf: RelativeKF, rng: np.random.Generator, n: int, t0: int = 0,
                 altitude_only: bool = False) -> None:
    """``n`` steps of a vehicle held 2 m over a platform, measured with 1 cm position noise,
    predicted with a varying command and drag, updated every step."""
    D = np.diag([0.7, 0.7, 0.1])
    for k in range(t0, t0 + n):
        a = np.array([0.3 * math.sin(0.2 * k), -0.2, 0.1 * math.cos(0.1 * k)])
        kf.predict(TS, a, D)
        p = np.array([0.0, 0.1, 2.0]) + 0.01 * rng.standard_normal(3)
        if altitude_only:
            kf.update_altitude(float(p[2]))
        else:
            kf.update(p, 1e-4 * np.eye(3))


@pytest.mark.parametrize("rate", [False, True])
def test_without_a_gap_the_filter_gives_the_same_floats(rate):
    """The slow estimate is only read in a gap: 400 steps measured every step give the same
    state and covariance, bit for bit, with ``gap_tau`` 1 s and 0 (off)."""
    on, off = _kf(1.0, rate), _kf(0.0, rate)
    r1, r2 = np.random.default_rng(5), np.random.default_rng(5)
    for k in range(400):
        _noisy_track(on, r1, 1, k, altitude_only=(k % 7 == 3))
        _noisy_track(off, r2, 1, k, altitude_only=(k % 7 == 3))
        assert on.x.tobytes() == off.x.tobytes()
        assert on.P.tobytes() == off.P.tobytes()
    assert on.gap_holds.tolist() == [0, 0, 0]


def test_a_gap_holds_the_low_passed_disturbance():
    """Through a gap ``d`` is the first-order low pass (time constant ``gap_tau``) of the
    posterior ``d`` of the measured steps, computed here independently; the rate is zeroed;
    the first measurement after the gap sets ``d`` back to that value."""
    kf = _kf(1.0)
    rng = np.random.default_rng(1)
    _noisy_track(kf, rng, 1)  # initialises the filter (d = 0)
    slow = kf.d.copy()
    for k in range(1, 200):
        _noisy_track(kf, rng, 1, k)
        # the low pass is advanced in the next predict, from this posterior
        post = kf.d.copy()
        slow = slow + TS / (1.0 + TS) * (post - slow)
    fast = kf.d.copy()
    assert np.max(np.abs(fast - slow)) > 1e-3  # the two differ: the test can tell them apart
    for _ in range(3):  # 0.03, 0.06, 0.09 s since the last sample: not yet a gap
        kf.predict(TS)
        assert kf.gap_holds.tolist() == [0, 0, 0]
    kf.predict(TS)  # 0.12 s > gap_after
    assert kf.gap_holds.tolist() == [1, 1, 1]
    np.testing.assert_allclose(kf.d, slow, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(kf.d_rate, np.zeros(3))
    for _ in range(100):
        kf.predict(TS)
    np.testing.assert_allclose(kf.d, slow, rtol=0, atol=1e-12)
    assert kf.gap_holds.tolist() == [1, 1, 1]
    kf.update(kf.p_r + np.array([0.5, -0.3, 0.0]), 1e-4 * np.eye(3))
    np.testing.assert_allclose(kf.d, slow, rtol=0, atol=1e-12)
    for _ in range(4):
        kf.predict(TS)
    assert kf.gap_holds.tolist() == [2, 2, 2]


def test_altitude_samples_keep_the_vertical_axis_out_of_the_gap():
    """A bearing dropout with the altimeter still on: x and y are held, z is not."""
    kf = _kf(1.0)
    rng = np.random.default_rng(2)
    _noisy_track(kf, rng, 100)
    _noisy_track(kf, rng, 50, 100, altitude_only=True)
    assert kf.gap_holds.tolist() == [1, 1, 0]


@pytest.mark.parametrize("kw", [{"gap_tau": -1.0}, {"gap_tau": math.nan},
                                {"gap_after": math.inf}])
def test_gap_parameters_are_validated(kw):
    with pytest.raises(InvalidConfigError):
        RelativeKFParams(**kw)


@pytest.mark.parametrize("kw", [{"hover_hold_xy": True}, {"hover_hold_xy": 1},
                                {"hover_tilt_max": 0.0}, {"hover_tilt_max": 2.0},
                                {"hover_kd_xy": -1.0}])
def test_hover_hold_parameters_are_validated(kw):
    from hmas.control.landing import LandingControllerConfig

    with pytest.raises(InvalidConfigError):
        LandingControllerConfig(**kw)  # hover_hold_xy needs disturbance_estimate


def _dropout_mission(hold: bool):
    """IRIS on the hmas plant, 2 m/s wind with 0.5 m/s gusts, platform on a line at 1 m/s,
    a 5 s bearing dropout 2 s into tracking (run 16 of the study's cell, seed below)."""
    from dataclasses import replace

    from hmas.models.quadrotor import AeroParams, GustWind, iris
    from hmas.models.target import make_path
    from hmas.scenarios.landing_outdoor.config import IRIS_AERO
    from hmas.sim.systems.landing import LandingMission

    seed = 2116318962424742072
    wind = GustWind([0.0, 2.0, 0.0], 0.5,
                    np.random.default_rng(np.random.SeedSequence(seed, spawn_key=(1,))))
    aero = AeroParams(**IRIS_AERO)
    changes = {}
    if not hold:
        from hmas.control.landing.controller import outdoor_config

        kf = outdoor_config(iris(), aero=aero).kf
        changes = {"kf": replace(kf, gap_tau=0.0), "hover_hold_xy": False}
    m = LandingMission.outdoor(
        iris(), make_path("straight", speed=1.0, ramp_s=2.0), wind=wind, aero=aero,
        bearing_sigma_deg=1.0, altitude_sigma=0.02, tracking_duration=8.0, target_delay=1.0,
        bearing_dropouts=((7.1, 12.1),), plant_dt=0.005, t_max=60.0, backend="casadi",
        controller_changes=changes)
    return m.run(seed)


def _drift(res) -> float:
    """Largest true horizontal distance [m] to the platform in ``hover_safe``."""
    r = res.records
    ph = np.asarray(r["phase"]).astype(str)
    d = np.asarray(r["p"], float)[:, :2] - np.asarray(r["p_t"], float)[:, :2]
    sel = ph == "hover_safe"
    assert sel.any()
    return float(np.max(np.linalg.norm(d[sel], axis=1)))


def test_the_safe_hover_holds_over_the_platform_through_a_bearing_dropout():
    """With the hold the vehicle stays near the platform through the 5 s dropout (3.0 m
    measured; the gusts nobody measures in the gap bound what dead reckoning can do: a 0.5 m/s
    gust on this vehicle's 0.76 1/s drag is 0.38 m/s², 4.7 m over 5 s) and lands on it."""
    pytest.importorskip("casadi")
    res = _dropout_mission(hold=True)
    assert _drift(res) < 4.0
    m = res.metrics
    assert m["outcome_kind"] == "landed" and m["success"], m["outcome"]


@pytest.mark.slow
def test_the_level_safe_hover_drifts_off():
    """The former level hover with the frozen fast disturbance: tens of metres off (27.8 m
    measured; the study's run crashed 28 m away)."""
    pytest.importorskip("casadi")
    assert _drift(_dropout_mission(hold=False)) > 10.0


# ------------------------------------------------------------------ a failing NMPC
def test_supervisor_solver_lost_holds_then_resumes_and_is_bounded():
    from hmas.control.landing import MissionSupervisor, SupervisorConfig

    sup = MissionSupervisor(SupervisorConfig(max_hover_safe=2))
    p, v = np.array([0.0, 0.0, 2.0]), np.zeros(3)
    sup.phase = "tracking"
    assert sup.solver_lost(10.0, p, hold=1.0) == "hover_safe"
    assert sup.update(10.5, p, v, measured=True) == "hover_safe"  # held, measured or not
    assert sup.update(11.01, p, v, measured=True) == "approach"
    sup.solver_lost(12.0, p, hold=0.0)
    assert sup.update(12.03, p, v, measured=True) == "approach"
    assert sup.solver_lost(13.0, p, hold=1.0) == "aborted"  # the third entry, max 2
    assert "NMPC failing" in sup.abort_reason
    sup2 = MissionSupervisor()
    assert sup2.solver_lost(1.0, p, hold=1.0) == "takeoff"  # only in the NMPC phases


@pytest.mark.parametrize("v", [-1, 1.5, True])
def test_max_fallback_steps_is_validated(v):
    from hmas.control.landing import LandingControllerConfig

    with pytest.raises(InvalidConfigError):
        LandingControllerConfig(max_fallback_steps=v)


def test_a_failing_nmpc_is_given_up_for_the_safe_hover():
    """30 failed NMPC steps in a row injected 1 s into tracking: before, the shifted previous
    solution ran out and its last control was repeated; now after 10 the controller flies the
    safe hover for 1 s, clears the warm start and approaches again (three times: the
    injected failures outlast the first two restarts), and the mission lands."""
    pytest.importorskip("casadi")
    from hmas.models.quadrotor import AeroParams, iris
    from hmas.models.target import make_path
    from hmas.scenarios.landing_outdoor.config import IRIS_AERO
    from hmas.sim.systems.landing import LandingMission

    m = LandingMission.outdoor(iris(), make_path("straight", speed=1.0, ramp_s=2.0),
                               aero=AeroParams(**IRIS_AERO), tracking_duration=4.0,
                               target_delay=1.0, t_max=60.0, backend="casadi")
    sim, parts = m.simulation(3)
    ctrl = parts["controller"]
    step, injected = ctrl.step, []

    def faulty(t, *a):
        if not injected and ctrl.supervisor.phase == "tracking":
            injected.append(t)
            ctrl.solver.inject_fault(30)
        return step(t, *a)

    ctrl.step = faulty
    sim.run(int(m.t_max / sim.dt) * sim.dt)
    assert injected
    assert ctrl.counters["solver_lost"] == 3
    trans = ctrl.supervisor.transitions
    lost = [t for t, a, b in trans if b == "hover_safe"]
    assert len(lost) == 3 and lost[0] > injected[0]
    back = [t for t, a, b in trans if a == "hover_safe"]
    assert all(b - a >= 1.0 - 1e-9 for a, b in zip(lost, back))
    assert ctrl.supervisor.phase == "landed"


def test_axes_never_measured_are_not_held():
    """A take-off measures the altitude before the first decoded position: x and y are then
    not in a gap (before, two holds were counted at the start of every outdoor mission, gap
    or not), and the state is the same, bit for bit, as with ``gap_tau`` 0."""
    on, off = _kf(1.0), _kf(0.0)
    r1, r2 = np.random.default_rng(7), np.random.default_rng(7)
    _noisy_track(on, r1, 30, altitude_only=True)
    _noisy_track(off, r2, 30, altitude_only=True)
    assert not on.initialized and on.gap_holds.tolist() == [0, 0, 0]
    _noisy_track(on, r1, 30, 30)
    _noisy_track(off, r2, 30, 30)
    assert on.gap_holds.tolist() == [0, 0, 0]
    assert on.x.tobytes() == off.x.tobytes() and on.P.tobytes() == off.P.tobytes()
    for _ in range(4):
        on.predict(TS)
    assert on.gap_holds.tolist() == [1, 1, 1]  # a real gap still is one


def test_fallbacks_in_a_row_do_not_run_across_a_safe_hover():
    """``max_fallback_steps`` counts NMPC steps in a row: 5 failures just before a bearing
    dropout turns into ``hover_safe`` (no NMPC step there), 5 more after it: 10 fallbacks,
    never 10 in a row, so the solver is not given up (before, the run went on across the
    hover and the 10th fallback gave it up: one more ``hover_safe`` entry and 1 s hold)."""
    pytest.importorskip("casadi")
    from hmas.control.landing import LandingController
    from hmas.control.landing.controller import outdoor_config
    from hmas.models.quadrotor import iris

    cfg = outdoor_config(iris())
    assert cfg.max_fallback_steps == 10
    ctrl = LandingController(cfg, iris(), backend="casadi")
    level, down = np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, -1.0])
    t = 0.0

    def fly(n, bearing=True):
        nonlocal t
        phases = []
        for _ in range(n):
            phases.append(ctrl.step(t, down if bearing else None, 2.0, level).phase)
            t += TS
        return phases

    fly(5)
    ctrl.supervisor.phase = "tracking"
    fly(5)
    # NMPC steps of the dropout before the estimate counts as lost (estimate_timeout)
    t_last, tt, k = t - TS, t, 0
    while tt - t_last <= cfg.supervisor.estimate_timeout:
        tt, k = tt + TS, k + 1
    assert set(fly(k - 5, bearing=False)) == {"tracking"}
    ctrl.solver.inject_fault(5)
    assert set(fly(5, bearing=False)) == {"tracking"}
    assert ctrl.counters["fallbacks"] == 5
    assert set(fly(10, bearing=False)) == {"hover_safe"}
    ctrl.solver.inject_fault(5)
    back = fly(5)  # the NMPC fails from the first step back on
    assert back[0] == "approach" and set(back) <= {"approach", "tracking"}
    assert ctrl.counters["fallbacks"] == 10
    assert ctrl.counters["solver_lost"] == 0
    ctrl.solver.inject_fault(10)
    assert fly(10)[-1] == "hover_safe"  # 10 in a row are given up
    assert ctrl.counters["solver_lost"] == 1


def test_the_safe_hover_tilts_against_d_and_back_to_the_entry():
    """The hold's signs, on attitude kinematics alone (the command's body rates integrated,
    the KF state fixed): with ``d`` pushing the vehicle along +x, -y the body z axis settles
    on the thrust direction ``(-d_xy, g)``; away from the entry position it leans back toward
    it; a large ``d`` is met at ``hover_tilt_max``. Without ``hover_hold_xy`` it is level."""
    pytest.importorskip("casadi")
    from dataclasses import replace

    from hmas.control.landing import LandingController
    from hmas.control.landing.controller import outdoor_config
    from hmas.geometry import quat_integrate, quat_to_rotation
    from hmas.models.quadrotor import G, iris

    def settle(ctrl, n=300, dt=0.01):
        q = np.array([1.0, 0.0, 0.0, 0.0])
        for _ in range(n):
            q = quat_integrate(q, ctrl._safe_hover(q, "hover_safe", {}).body_rates, dt)
        return quat_to_rotation(q)[:, 2]

    cfg = outdoor_config(iris())
    ctrl = LandingController(cfg, iris(), backend="casadi")
    ctrl.kf.update([0.0, 0.0, 2.0])
    assert np.allclose(settle(ctrl, 1), [0.0, 0.0, 1.0])  # the entry: (0, 0), d = 0
    ctrl.kf.x[6:8] = [1.0, -0.5]  # m/s², the state's d
    want = np.array([-1.0, 0.5, G]) / np.linalg.norm([-1.0, 0.5, G])
    np.testing.assert_allclose(settle(ctrl), want, rtol=0, atol=1e-3)
    ctrl.kf.x[6:8] = 0.0
    ctrl.kf.x[0:2] = [0.5, 0.0]  # 0.5 m along +x of the entry: lean toward -x
    z = settle(ctrl)
    assert z[0] < -0.02 and abs(z[1]) < 1e-9
    ctrl.kf.x[0:2] = 0.0
    ctrl.kf.x[6:8] = [0.0, 30.0]
    z = settle(ctrl)
    assert z[1] < 0 and math.acos(z[2]) == pytest.approx(cfg.hover_tilt_max, abs=1e-3)
    level = LandingController(replace(cfg, hover_hold_xy=False), iris(), backend="casadi")
    level.kf.update([0.0, 0.0, 2.0])
    level.kf.x[6:8] = [1.0, -0.5]
    np.testing.assert_allclose(settle(level), [0.0, 0.0, 1.0], rtol=0, atol=1e-12)


def test_a_failing_nmpc_past_max_hover_safe_aborts_with_the_hover_command():
    """The giving-up beyond ``max_hover_safe`` ends the mission: the command of that step is
    already the safe hover, flagged not valid, in ``aborted`` with the reason in ``info``,
    and it is not counted as a ``hover_safe`` step; the next steps hover the same way."""
    pytest.importorskip("casadi")
    from hmas.control.landing import LandingController
    from hmas.control.landing.controller import outdoor_config
    from hmas.models.quadrotor import iris

    cfg = outdoor_config(iris())
    ctrl = LandingController(cfg, iris(), backend="casadi")
    q, down = np.array([1.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, -1.0])
    t = 0.0
    for _ in range(5):
        ctrl.step(t, down, 2.0, q)
        t += TS
    ctrl.supervisor.phase = "tracking"
    ctrl.supervisor.hover_safe_entries = cfg.supervisor.max_hover_safe
    ctrl.solver.inject_fault(cfg.max_fallback_steps)
    cmds = []
    for _ in range(cfg.max_fallback_steps + 3):
        cmds.append(ctrl.step(t, down, 2.0, q))
        t += TS
    k = cfg.max_fallback_steps - 1
    assert [c.phase for c in cmds[:k]] == ["tracking"] * k
    assert all(c.info["fallback"] for c in cmds[:k])
    for c in cmds[k:]:
        assert c.phase == "aborted" and not c.valid
        assert "NMPC failing" in c.info["abort_reason"]
    # the give-up step reports its failed solve; the hover steps after it solve nothing
    assert cmds[k].info["fallback"] and cmds[k].info["solver_lost"]
    assert cmds[k].info["status"] == 4
    for c in cmds[k + 1:]:
        assert "status" not in c.info and c.info["solve_ms"] == 0.0 and not c.info["fallback"]
    assert ctrl.counters["solver_lost"] == 1 and ctrl.counters["hover_safe_steps"] == 0
    assert ctrl.supervisor.abort_reason == cmds[k].info["abort_reason"]


def test_a_restart_in_a_gap_restarts_the_slow_disturbance_too():
    """A held filter whose estimate drifted away restarts from the measurement (after
    ``gate_max_rejects`` refused samples): ``d`` is restarted at 0 and so is ``d_slow``, the
    holds end, and a gap right after holds 0, not the disturbance of the wrong track."""
    kf = _kf(1.0)
    rng = np.random.default_rng(3)
    _noisy_track(kf, rng, 200)
    for _ in range(10):
        kf.predict(TS)
    assert kf.gap_holds.tolist() == [1, 1, 1] and np.any(kf.d != 0)
    far = kf.p_r + np.array([30.0, -30.0, 5.0])
    for _ in range(kf.p.gate_max_rejects):
        assert not kf.update(far, 1e-4 * np.eye(3))
    assert kf.update(far, 1e-4 * np.eye(3)) and kf.restarts[3] == 1
    np.testing.assert_array_equal(kf.d, np.zeros(3))
    for _ in range(4):
        kf.predict(TS)
    assert kf.gap_holds.tolist() == [2, 2, 2]
    np.testing.assert_array_equal(kf.d, np.zeros(3))


def test_reset_forgets_the_gap_state():
    """After a held gap, :meth:`RelativeKF.reset` gives a filter that runs the same floats
    and holds as a new one (the slow disturbance, the holds and their count are forgotten)."""
    used, new = _kf(1.0), _kf(1.0)
    _noisy_track(used, np.random.default_rng(4), 100)
    for _ in range(10):
        used.predict(TS)
    assert used.gap_holds.tolist() == [1, 1, 1]
    used.reset()
    assert used.gap_holds.tolist() == [0, 0, 0]
    for kf in (used, new):
        _noisy_track(kf, np.random.default_rng(6), 100)
        for _ in range(10):
            kf.predict(TS)
        _noisy_track(kf, np.random.default_rng(8), 20, 100)
    assert used.x.tobytes() == new.x.tobytes() and used.P.tobytes() == new.P.tobytes()
    assert used.gap_holds.tolist() == new.gap_holds.tolist() == [1, 1, 1]


def test_a_slow_sensor_needs_a_longer_gap_after():
    """A 5 Hz altimeter with the outdoor KF's 0.1 s ``gap_after``: every interval between two
    samples would be a gap, so the mission refuses it with a typed error that names the
    accepted value; with ``gap_after`` 0.3 s it builds."""
    from dataclasses import replace

    from hmas.control.landing.controller import outdoor_config
    from hmas.models.quadrotor import iris
    from hmas.models.target import make_path
    from hmas.sensing.landing_sensors import AltitudeSensorParams
    from hmas.sim.systems.landing import LandingMission

    cfg = outdoor_config(iris())
    slow = AltitudeSensorParams(rate_hz=5.0, sigma=0.02)
    path = make_path("straight", speed=1.0)
    with pytest.raises(InvalidConfigError, match="gap_after >= 0.3"):
        LandingMission(vehicle=iris(), controller=cfg, path=path, altitude=slow,
                       plant_dt=0.005)
    ok = replace(cfg, kf=replace(cfg.kf, gap_after=0.3))
    LandingMission(vehicle=iris(), controller=ok, path=path, altitude=slow, plant_dt=0.005)
