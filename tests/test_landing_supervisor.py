"""The landing mission always ends (issue 14): every supervisor exit, the typed outcome, the
innovation gate, timestamp and configuration validation, and a property test that random fault
sequences always reach ``landed`` or ``aborted`` within the mission time limit.

These tests drive :class:`~hmas.control.landing.MissionSupervisor` and the KF directly (no
plant, no solver): fast. The closed-loop fault runs are in ``tests/test_landing_faults.py``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hmas.control.landing import (
    OUTCOMES,
    TERMINAL_PHASES,
    LandingControllerConfig,
    MissionSupervisor,
    SupervisorConfig,
    mission_outcome,
)
from hmas.errors import InvalidConfigError
from hmas.estimation.landing import RelativeKF, RelativeKFParams
from hmas.sensing.landing_sensors import AltitudeSensor, AltitudeSensorParams

TS = 0.03
Z = np.zeros(3)


def _drive(sup, t0, t1, p_r, v_r=Z, measured=True, ok=True):
    """Feed constant estimates from t0 to t1 [s] every TS; return the time of the last call."""
    t = t0
    while t < t1 and sup.phase not in TERMINAL_PHASES:
        sup.update(t, np.asarray(p_r, float), np.asarray(v_r, float), measured, ok)
        t += TS
    return t


def _at(phase: str, cfg: SupervisorConfig | None = None) -> tuple[MissionSupervisor, float]:
    """A supervisor brought into ``phase`` by nominal estimates (0.5 m off in take-off, on
    the platform afterwards); returns it and the next time."""
    sup = MissionSupervisor(cfg or SupervisorConfig(tracking_duration=3.0))
    z = sup.c.z_track
    t = 0.0
    while sup.phase != phase and t < 60.0:
        p = [0.5, 0.0, z] if sup.phase == "takeoff" else [0.0, 0.0, z]
        sup.update(t, np.array(p), Z, True)
        t += TS
    assert sup.phase == phase
    return sup, t


def test_takeoff_timeout_aborts():
    """Issue 14: +20 % mass without integral action hovers at 1.25 m in take-off forever."""
    sup = MissionSupervisor(SupervisorConfig())
    _drive(sup, 0.0, 30.0, [0.0, 0.0, 1.25])
    assert sup.phase == "aborted" and sup.abort_reason.startswith("takeoff timeout")
    t_abort = sup.transitions[-1][0]
    assert sup.c.takeoff_timeout < t_abort <= sup.c.takeoff_timeout + TS + 1e-9


def test_approach_timeout_aborts():
    """A steady 0.4 m offset (wind, drag) never meets the 0.15 m gate: the approach ends."""
    sup, t = _at("approach")
    t_enter = sup.t_phase
    _drive(sup, t, t + 60.0, [0.4, 0.0, 2.0])
    assert sup.phase == "aborted" and "approach timeout" in sup.abort_reason
    ramp = 1.25 * 0.5 / sup.c.approach_speed
    assert sup.transitions[-1][0] - t_enter == pytest.approx(
        ramp + sup.c.approach_timeout_margin, abs=2 * TS)


def test_tracking_without_convergence_aborts():
    sup, t = _at("tracking")
    t_enter = sup.t_phase
    _drive(sup, t, t + 60.0, [0.5, 0.0, 2.0])  # 0.5 m > converge_xy
    assert sup.phase == "aborted" and "did not converge" in sup.abort_reason
    due = t_enter + sup.c.tracking_duration
    assert sup.transitions[-1][0] - due == pytest.approx(sup.c.converge_timeout, abs=2 * TS)


def test_tracking_timeout_when_landing_never_due():
    cfg = SupervisorConfig(tracking_duration=math.inf, tracking_timeout=10.0)
    sup, t = _at("tracking", cfg)
    _drive(sup, t, t + 30.0, [0.0, 0.0, 2.0])
    assert sup.phase == "aborted" and "tracking timeout" in sup.abort_reason


def test_landing_timeout_retries_then_aborts():
    """A descent that never reaches the ground goes back to tracking; after
    max_landing_attempts the mission is aborted."""
    sup, t = _at("landing")
    assert sup.phase == "landing"
    for _ in range(200):
        if sup.phase in TERMINAL_PHASES:
            break
        t = _drive(sup, t, t + 1.0, [0.0, 0.0, 1.0] if sup.phase == "landing"
                   else [0.0, 0.0, 2.0])
    assert sup.phase == "aborted" and "landing timeout" in sup.abort_reason
    assert sup.landing_attempts == sup.c.max_landing_attempts
    news = [b for _, _, b in sup.transitions]
    assert news.count("landing") == sup.c.max_landing_attempts


def test_landing_off_platform_goes_back_to_tracking():
    sup, t = _at("landing")
    _drive(sup, t, t + 0.1, [1.5, 0.0, 1.5])  # 1.5 m > abort_xy at 1.5 m height
    assert sup.phase == "tracking" and sup.landing_attempts == 1


def test_hover_safe_resumes_on_measurement():
    sup, t = _at("tracking")
    t = _drive(sup, t, t + 1.5, [0.0, 0.0, 2.0], measured=False)
    assert sup.phase == "hover_safe"
    _drive(sup, t, t + TS / 2, [0.0, 0.0, 2.0], measured=True)
    assert sup.phase == "approach"


def test_hover_safe_timeout_aborts():
    sup, t = _at("landing")
    t_last = t - TS
    _drive(sup, t, t + 30.0, [0.0, 0.0, 1.0], measured=False)
    assert sup.phase == "aborted" and "estimate lost" in sup.abort_reason
    t_abort = sup.transitions[-1][0]
    assert t_abort - t_last == pytest.approx(sup.c.estimate_timeout + sup.c.hover_safe_timeout,
                                             abs=2 * TS)


@pytest.mark.parametrize("phase", ["takeoff", "approach", "tracking", "landing", "hover_safe"])
def test_touchdown_detected_in_every_phase(phase):
    """Once airborne, a touchdown is declared whatever the phase (issue 14: it was not in
    hover_safe, where the vehicle then hovered on the ground at full thrust)."""
    sup, t = _at(phase if phase != "hover_safe" else "tracking")
    if phase == "takeoff":
        t = _drive(sup, t, 1.0, [0.0, 0.0, 0.5])
    if phase == "hover_safe":
        t = _drive(sup, t, t + 1.5, [0.0, 0.0, 1.0], measured=False)
    assert sup.phase == phase
    sup.update(t, np.array([0.0, 0.0, 0.01]), np.array([0.0, 0.0, -0.1]), False)
    assert sup.phase == "landed"


def _deck(sup, t, z, vz, n):
    """Feed ``n`` samples (every TS) of estimated altitudes ``z(k)`` and speeds ``vz(k)``."""
    for k in range(n):
        if sup.phase in TERMINAL_PHASES:
            break
        sup.update(t, np.array([0.0, 0.0, z(k)]), np.array([0.0, 0.0, vz(k)]), True)
        t += TS
    return t


def test_touchdown_with_dwell_reads_the_altitude_displacement_not_the_speed_estimate():
    """With a dwell, the speed of the touchdown rule is the estimated altitude's displacement
    over the dwell: a vehicle resting on the deck whose fast filter's v_z swings by ±0.3 m/s
    (measured on the deck with 1-2 cm altitude noise) lands after the dwell; one still
    descending at 0.3 m/s below the threshold does not."""
    cfg = SupervisorConfig(tracking_duration=3.0, touchdown_alt=0.06, touchdown_vz=0.15,
                           touchdown_dwell=0.5, z_land_end=-0.06)
    sup, t = _at("landing", cfg)
    rng = np.random.default_rng(3)
    zs = 0.005 + 0.01 * rng.standard_normal(200)
    t1 = _deck(sup, t, lambda k: zs[k], lambda k: 0.3 * (-1) ** k, 200)
    assert sup.phase == "landed"
    # in landing, not before the descent profile's end (it ends below the deck)
    t_end = sup.transition_time("landing") + cfg.landing_duration
    assert t + 0.5 < t_end - 1e-9 <= sup.transition_time("landed") <= t_end + 2 * TS, (t, t1)
    # in another phase (here tracking), after the dwell
    sup, t = _at("tracking", cfg)
    _deck(sup, t, lambda k: zs[k], lambda k: 0.3 * (-1) ** k, 200)
    assert t + 0.5 - 1e-9 <= sup.transition_time("landed") <= t + 0.5 + 2 * TS
    sup, t = _at("landing", cfg)
    _deck(sup, t, lambda k: 0.05 - 0.3 * TS * k, lambda k: -0.3, 40)
    assert sup.phase == "landing"
    # without a dwell the instantaneous estimate decides, as before
    cut = SupervisorConfig(tracking_duration=3.0)
    sup, t = _at("landing", cut)
    _deck(sup, t, lambda k: 0.01, lambda k: -0.7, 5)
    assert sup.phase == "landing"
    _deck(sup, t, lambda k: 0.01, lambda k: -0.5, 1)
    assert sup.phase == "landed"


def test_rms_convergence_lands_a_swing_inside_the_radius_and_not_one_outside():
    """``converge_rms``: a vehicle swinging ±0.22 m about the platform (RMS 0.156 m) never
    passes the every-sample test of a 0.18 m gate but passes its RMS over the dwell; a swing
    of ±0.3 m (RMS 0.21 m) passes neither."""
    def swing(cfg, amp):
        sup, t = _at("tracking", cfg)
        t0 = t
        while sup.phase == "tracking" and t < t0 + 12.0:
            x = amp * math.sin(2 * math.pi * (t - t0) / 5.0)
            sup.update(t, np.array([x, 0.0, 2.0]), Z, True)
            t += TS
        return sup
    kw = dict(tracking_duration=3.0, converge_xy=0.18, converge_timeout=8.0)
    assert swing(SupervisorConfig(**kw), 0.22).phase == "aborted"
    assert swing(SupervisorConfig(converge_rms=True, **kw), 0.22).phase == "landing"
    assert swing(SupervisorConfig(converge_rms=True, **kw), 0.30).phase == "aborted"
    with pytest.raises(InvalidConfigError, match="converge_rms"):
        SupervisorConfig(converge_rms=1)


def test_no_touchdown_before_airborne():
    sup = MissionSupervisor(SupervisorConfig())
    _drive(sup, 0.0, 2.0, [0.0, 0.0, 0.0])
    assert sup.phase == "takeoff"


def test_mission_timeout_aborts():
    cfg = SupervisorConfig(mission_timeout=8.0)
    sup = MissionSupervisor(cfg)
    # ping-pong between approach and hover_safe: no phase timeout fires, the mission one does
    t, k = 0.0, 0
    _drive(sup, 0.0, 10.0, [0.5, 0.0, 2.0])
    t = 10.0
    while sup.phase not in TERMINAL_PHASES and t < 100:
        k += 1
        sup.update(t, np.array([0.5, 0, 2.0]), Z, measured=(k % 50 == 0))
        t += TS
    assert sup.phase == "aborted"


# ------------------------------------------------------------------ outcome
@pytest.mark.parametrize("phase, reason, td, kind, success", [
    ("landed", None, {"xy_error": 0.1, "vz": -0.3}, "landed", True),
    ("landed", None, {"xy_error": 0.3, "vz": -0.3}, "landed", False),
    ("landed", None, {"xy_error": 0.1, "vz": -0.7}, "landed", False),
    ("landed", None, {"xy_error": 0.1, "vz": -1.2}, "crashed", False),
    ("hover_safe", None, {"xy_error": 0.1, "vz": -0.2}, "crashed", False),
    ("aborted", "takeoff timeout 15 s", None, "aborted", False),
    ("aborted", "x", {"xy_error": 2.0, "vz": -1.6}, "crashed", False),
    ("tracking", None, None, "timeout", False),
])
def test_mission_outcome(phase, reason, td, kind, success):
    out = mission_outcome(phase, reason, td)
    assert out["outcome_kind"] == kind and out["success"] is success
    assert out["outcome_kind"] in OUTCOMES
    if kind == "aborted":
        assert out["outcome"] == f"aborted: {reason}"
    else:
        assert out["outcome"] == kind


# ------------------------------------------------------------------ the property
_FAULT = st.tuples(st.sampled_from(["none", "no_meas", "no_est", "offset", "high", "nan_z"]),
                   st.floats(0.1, 8.0))


@settings(max_examples=60, deadline=None)
@given(st.lists(_FAULT, min_size=1, max_size=12), st.floats(0.0, 1.0))
def test_random_fault_sequences_always_end(faults, xy):
    """Random sequences of faults (no measurement, no estimate, offsets the gates never
    accept, climbs, NaN estimates) end in ``landed`` or ``aborted`` within the mission
    time limit, and after that the phase never changes."""
    cfg = SupervisorConfig(tracking_duration=5.0, mission_timeout=120.0)
    sup = MissionSupervisor(cfg)
    t, i = 0.0, 0
    plan = [(kind, t_end) for kind, t_end in faults]
    while sup.phase not in TERMINAL_PHASES:
        kind, dur = plan[i % len(plan)]
        t_end = t + dur
        while t < t_end and sup.phase not in TERMINAL_PHASES:
            p = np.array([xy, 0.0, 2.0])
            meas, ok = True, True
            if kind == "no_meas":
                meas = False
            elif kind == "no_est":
                meas = ok = False
            elif kind == "offset":
                p[0] = 0.6
            elif kind == "high":
                p[2] = 5.0
            elif kind == "nan_z":
                p[2] = np.nan
            sup.update(t, p, Z, meas, ok)
            t += TS
        i += 1
        assert t <= cfg.mission_timeout + 2 * TS
    end = sup.phase
    sup.update(t + 1.0, np.array([0.0, 0.0, 0.0]), Z, True)
    assert sup.phase == end


# ------------------------------------------------------------------ validation
@pytest.mark.parametrize("field, value", [
    ("rate_max", math.inf), ("k_integral", math.nan), ("hover_gain", -5.0),
    ("integral_limit", 1.0), ("Ts", 0.0), ("N", 0), ("min_vertical", 1.5),
    ("hover_kp", math.nan)])
def test_controller_config_rejects(field, value):
    with pytest.raises(InvalidConfigError, match=field):
        LandingControllerConfig(**{field: value})


@pytest.mark.parametrize("field, value", [
    ("takeoff_timeout", math.inf), ("mission_timeout", math.nan), ("hover_safe_timeout", 0.0),
    ("touchdown_alt", -0.01), ("abort_xy", math.nan), ("max_landing_attempts", 0),
    ("z_land_end", -3.0), ("converge_dwell", math.inf), ("tracking_duration", math.nan)])
def test_supervisor_config_rejects(field, value):
    with pytest.raises(InvalidConfigError, match=field):
        SupervisorConfig(**{field: value})


def test_kf_params_reject():
    with pytest.raises(InvalidConfigError, match="gate_prob"):
        RelativeKFParams(gate_prob=0.3)
    with pytest.raises(InvalidConfigError, match="gate_max_rejects"):
        RelativeKFParams(gate_max_rejects=0)


# ------------------------------------------------------------------ innovation gate
def _kf_at(z: float, gate: float = 0.9999) -> RelativeKF:
    kf = RelativeKF(RelativeKFParams(gate_prob=gate))
    kf.update([0.1, 0.2, z])
    for _ in range(20):
        kf.predict(TS)
        kf.update([0.1, 0.2, z])
    return kf


def test_gate_rejects_altitude_outlier():
    kf = _kf_at(2.0)
    kf.predict(TS)
    assert kf.update_altitude(1e6) is False
    assert kf.p_r[2] == pytest.approx(2.0, abs=1e-3)
    assert kf.rejected[1] == 1
    assert kf.update_altitude(2.01) is True


def test_gate_rejects_position_outlier_but_not_noise():
    kf = _kf_at(2.0)
    kf.predict(TS)
    assert kf.update([0.12, 0.19, 2.01]) is True
    kf.predict(TS)
    assert kf.update([3.0, 0.2, 2.0]) is False


def test_gate_off_accepts_outlier():
    kf = _kf_at(2.0, gate=1.0)
    kf.predict(TS)
    assert kf.update_altitude(1e6) is True


def test_gate_restarts_after_consecutive_rejections():
    """A real jump (the estimate was wrong) is accepted after gate_max_rejects samples."""
    kf = _kf_at(2.0)
    n = kf.p.gate_max_rejects
    acc = []
    for _ in range(n + 1):
        kf.predict(TS)
        acc.append(kf.update([0.1, 0.2, 12.0]))
    assert acc == [False] * n + [True]
    assert kf.p_r[2] == 12.0


# ------------------------------------------------------------------ sensor faults
def test_altitude_sensor_corrupt_window_draws_nothing():
    p = AltitudeSensorParams(sigma=0.02, corrupt=((1.0, 1.5, math.nan), (2.0, 2.1, 1e6)))
    clean = AltitudeSensor(AltitudeSensorParams(sigma=0.02), np.random.default_rng(3))
    bad = AltitudeSensor(p, np.random.default_rng(3))
    x = np.array([0.0, 0.0, 2.0])
    for k in range(100):
        t = k / 30.0
        a, b = clean.measure(t, x), bad.measure(t, x)
        if 1.0 <= t < 1.5:
            assert math.isnan(b)
        elif 2.0 <= t < 2.1:
            assert b == 1e6
        else:
            assert a == b


def test_sensor_corrupt_validation():
    with pytest.raises(InvalidConfigError, match="corrupt"):
        AltitudeSensorParams(corrupt=((1.0, 0.5, 0.0),))
    with pytest.raises(InvalidConfigError, match="corrupt"):
        AltitudeSensorParams(corrupt=((0.0, 1.0, math.inf),))


def test_bearing_sensor_counts_field_of_view_exits_and_returns():
    """Issue 14: how often the view is lost and recovered (a 30° cone looking down)."""
    from hmas.sensing.landing_sensors import BearingSensor, BearingSensorParams

    s = BearingSensor(BearingSensorParams(rate_hz=10.0, fov_half_angle=math.radians(30)),
                      np.random.default_rng(0))
    q = np.array([1.0, 0.0, 0.0, 0.0])
    p_t = np.zeros(3)
    # above the platform, then 2 m off at 2 m height (45° > 30°), then back, then off again
    xs = [0.0] * 5 + [2.0] * 5 + [0.0] * 5 + [2.0] * 3
    got = [s.measure(0.1 * k, np.array([x, 0.0, 2.0]), q, p_t) for k, x in enumerate(xs)]
    assert [g is None for g in got] == [x > 0 for x in xs]
    assert (s.fov_exits, s.fov_recoveries, s.fov_samples_lost) == (2, 1, 8)
