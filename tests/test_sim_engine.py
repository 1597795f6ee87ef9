"""The closed-loop engine (hmas.sim.engine): tick order, multi-rate, events, recorder, errors."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.errors import HmasError, InvalidConfigError
from hmas.sim import Event, OdePlant, Probe, Simulation, rk4_step, simulate


def _decay(x, u, p):
    return -p * x + u


class _Const:
    """Controller returning a constant and counting its calls."""

    def __init__(self, name, period, value):
        self.name, self.period, self.value, self.calls = name, period, value, []

    def step(self, t, signals):
        self.calls.append(t)
        return self.value


class _Sensor:
    def __init__(self, name, period):
        self.name, self.period, self.times = name, period, []

    def measure(self, t, x, signals):
        self.times.append(t)
        return float(x[0])


def test_ode_plant_matches_integrator_step_for_step():
    """The engine's plant steps are exactly rk4_step with the held command (no hidden stages)."""
    plant = OdePlant(_decay, 0.5, 0.01)
    ctl = _Const("c", 0.01, np.array([0.2]))
    res = simulate(plant, np.array([1.0]), 1.0, controllers=[ctl])
    x = np.array([1.0])
    for _ in range(100):
        x = rk4_step(_decay, x, np.array([0.2]), 0.5, 0.01)
    assert res.steps == 100 and res.stop_reason == "timeout"
    assert np.array_equal(res.x, x)


def test_multi_rate_periods_and_zero_order_hold():
    """A 30 ms controller on a 2 ms plant runs at t = 0, 0.03, ...; a 10 ms sensor at its rate;
    the command is held between controller samples."""
    plant = OdePlant(lambda x, u, p: u, None, 0.002)
    outer = _Const("outer", 0.03, np.array([1.0]))
    s = _Sensor("s", 0.01)
    res = simulate(plant, np.array([0.0]), 0.3, stages=[s], controllers=[outer])
    assert np.allclose(outer.calls, np.arange(10) * 0.03)
    assert np.allclose(s.times, np.arange(30) * 0.01)
    assert res.x[0] == pytest.approx(0.3, abs=1e-12)  # held u = 1 for 0.3 s


def test_inner_controller_reads_outer_command():
    plant = OdePlant(lambda x, u, p: u, None, 0.01)

    class Inner:
        name, period = "inner", 0.01

        def step(self, t, signals):
            return 2.0 * signals["outer"]

    res = simulate(plant, np.array([0.0]), 0.1, controllers=[_Const("outer", 0.05, 1.0),
                                                             Inner()])
    assert res.x[0] == pytest.approx(0.2)
    assert res.signals["inner"] == 2.0


def test_probe_recorder_and_final_sample():
    plant = OdePlant(_decay, 1.0, 0.1)
    probe = Probe(lambda t, x, s: {"t": t, "x": float(x[0])})
    res = simulate(plant, np.array([1.0]), 1.0, probes=[probe],
                   controllers=[_Const("c", 0.1, 0.0)], final_sample=True)
    t = res.records["t"]
    assert t.shape == (11,) and t[-1] == pytest.approx(1.0)
    assert np.allclose(res.records["x"], np.exp(-t), rtol=1e-5)
    res2 = simulate(plant, np.array([1.0]), 1.0, probes=[probe],
                    controllers=[_Const("c", 0.1, 0.0)])
    assert res2.records["t"].shape == (10,)


def test_terminal_event_with_delay_and_step_event():
    plant = OdePlant(lambda x, u, p: u, None, 0.01)
    ev = Event("crossed", lambda t, x, s: "x above 0.505" if x[0] > 0.505 else None, delay=0.1)
    res = simulate(plant, np.array([0.0]), 5.0, controllers=[_Const("c", 0.01, 1.0)],
                   events=[ev])
    t_hit = res.event_time("crossed")
    assert t_hit == pytest.approx(0.51)
    assert res.stop_reason == "crossed" and res.t == pytest.approx(0.61)
    assert res.events[0][2] == "x above 0.505"
    ev2 = Event("big", lambda t, x, s: x[0] >= 0.25, when="step")
    res2 = simulate(plant, np.array([0.0]), 5.0, controllers=[_Const("c", 0.01, 1.0)],
                    events=[ev2])
    assert res2.t == pytest.approx(0.25) and res2.stop_reason == "big"


def test_non_terminal_event_is_logged_once_and_run_continues():
    plant = OdePlant(lambda x, u, p: u, None, 0.1)
    ev = Event("half", lambda t, x, s: x[0] >= 0.5, terminal=False)
    res = simulate(plant, np.array([0.0]), 1.0, controllers=[_Const("c", 0.1, 1.0)], events=[ev])
    assert res.stop_reason == "timeout" and [e[1] for e in res.events] == ["half"]


def test_divergence_stops_the_run():
    plant = OdePlant(lambda x, u, p: x * x, None, 0.1)
    with np.errstate(over="ignore", invalid="ignore"):
        res = simulate(plant, np.array([10.0]), 100.0,
                       controllers=[_Const("c", 0.1, 0.0)])
    assert res.stop_reason == "divergence" and res.t < 100.0


def test_contact_rule_applied_after_each_step():
    plant = OdePlant(lambda x, u, p: np.array([-1.0]), None, 0.1)

    class Floor:
        def apply(self, t, x, signals):
            signals["contact"] = bool(x[0] <= 0)
            return np.maximum(x, 0.0)

    res = simulate(plant, np.array([0.35]), 1.0, controllers=[_Const("c", 0.1, 0.0)],
                   contact=Floor())
    assert res.x[0] == 0.0 and res.signals["contact"] is True


def test_tick_api_matches_run():
    plant = OdePlant(_decay, 0.3, 0.05)
    sim = Simulation(plant, np.array([2.0]), controllers=[_Const("c", 0.05, 0.1)])
    for _ in range(20):
        assert sim.tick()
    res = simulate(plant, np.array([2.0]), 1.0, controllers=[_Const("c", 0.05, 0.1)])
    assert np.array_equal(sim.x, res.x) and sim.t == pytest.approx(1.0)


@pytest.mark.parametrize("kwargs, match", [
    ({"controllers": [_Const("c", 0.015, 0.0)]}, "whole multiple"),
    ({"controllers": [_Const("c", -1.0, 0.0)]}, "finite number > 0"),
    ({"controllers": [_Const("c", 0.01, 0.0)], "command": "nope"}, "names no controller"),
    ({"stages": [_Sensor("s", float("nan"))]}, "finite number > 0"),
])
def test_bad_configuration_is_a_typed_error(kwargs, match):
    with pytest.raises(InvalidConfigError, match=match):
        Simulation(OdePlant(_decay, 1.0, 0.01), np.array([1.0]), **kwargs)


def test_bad_plant_and_event_are_typed_errors():
    with pytest.raises(HmasError):
        Simulation(object(), np.array([1.0]))
    with pytest.raises(HmasError):
        OdePlant(_decay, 1.0, 0.0)
    with pytest.raises(HmasError):
        OdePlant(_decay, 1.0, 0.01, method="rk45")
    with pytest.raises(HmasError):
        Event("e", lambda t, x, s: None, when="later")
    with pytest.raises(HmasError):
        simulate(OdePlant(_decay, 1.0, 0.01), np.array([1.0]), float("inf"),
                 controllers=[_Const("c", 0.01, 0.0)])


def test_batched_state_runs_through_the_same_engine():
    """A (B, n) state stepped by a vectorised f: each row equals its one-world run."""
    p = np.array([0.5, 1.0, 2.0])[:, None]
    plant_b = OdePlant(_decay, p, 0.01)
    res_b = simulate(plant_b, np.ones((3, 1)), 0.5, controllers=[_Const("c", 0.01, 0.0)])
    for i in range(3):
        r = simulate(OdePlant(_decay, float(p[i, 0]), 0.01), np.ones(1), 0.5,
                     controllers=[_Const("c", 0.01, 0.0)])
        assert np.array_equal(res_b.x[i], r.x)


def test_times_are_any_finite_real_number_and_nothing_else():
    plant = OdePlant(_decay, 0.5, 0.01)
    for t_end in (1, 1.0, np.int64(1), np.float32(1.0)):  # NumPy scalars are times too
        sim = Simulation(plant, np.array([1.0]), u0=np.zeros(1))
        sim.run(t_end)
        assert sim.t == pytest.approx(1.0)
    for bad in (True, float("nan"), float("inf"), "1", None):
        with pytest.raises(InvalidConfigError, match="t_end must be a finite time"):
            Simulation(plant, np.array([1.0])).run(bad)
        with pytest.raises(InvalidConfigError, match="t0 must be a finite time"):
            Simulation(plant, np.array([1.0]), t0=bad)
    assert Simulation(plant, np.array([1.0]), t0=np.float64(2.0)).t == 2.0
