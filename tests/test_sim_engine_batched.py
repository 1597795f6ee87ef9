"""Batched worlds of the engine (hmas.sim.engine.BatchSimulation): each world of a batch is the
one-world run of the same parts (stop masks, per-world events and records, frozen states)."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.errors import InvalidInputError
from hmas.sim.engine import Event, OdePlant, Probe, simulate, simulate_batch


def _dyn(x, u, p):
    return p * x + u


class _Gain:
    """``u = -a x`` (per world ``a``): works on one world (1,) or a batch (B, 1)."""

    name, period = "ctl", 0.02

    def __init__(self, a):
        self.a = a

    def step(self, t, signals):
        return -self.a * signals["meas"]


class _Meas:
    name, period = "meas", 0.02

    def measure(self, t, x, signals):
        return x.copy()


def _parts(a, threshold):
    """The parts of one loop: a world with gain ``a`` decays, slower ones time out, a
    negative gain diverges (the plant produces inf past 1e6)."""
    plant = OdePlant(_dyn, 0.5, 0.01, method="euler",
                     post=lambda x: np.where(np.abs(x) > 1e6, np.inf, x))

    def probe(t, x, sig):
        return {"x": x[..., 0].copy(), "u2": (sig["ctl"][..., 0] ** 2)}

    def small(t, x, sig):
        v = np.abs(x[..., 0]) < threshold
        return v if v.ndim else (f"|x| below {threshold}" if v else None)

    def half(t, x, sig):
        v = np.abs(x[..., 0]) < 0.5
        return v if v.ndim else bool(v)

    events = [Event("half", half, terminal=False),
              Event("small", small, delay=0.05)]
    return plant, _Meas(), _Gain(a), [Probe(probe, 0.02)], events


def test_each_world_of_a_batch_is_its_one_world_run():
    """Worlds stopping at different times (delayed terminal event), a timeout and a diverging
    world: steps, stop reason, events (times and names), records and final state agree
    exactly with the one-world engine."""
    a = np.array([3.0, 1.5, 0.6, -6.0, 5.0])
    x0 = np.array([[1.0], [2.0], [1.0], [0.5], [-1.5]])
    plant, meas, ctl, probes, events = _parts(a[:, None], 0.05)
    bres = simulate_batch(plant, x0, 4.0, stages=[meas], controllers=[ctl], probes=probes,
                          events=events, final_sample=True)
    reasons = set()
    for b in range(len(a)):
        plant1, meas1, ctl1, probes1, events1 = _parts(a[b], 0.05)
        one = simulate(plant1, x0[b], 4.0, stages=[meas1], controllers=[ctl1],
                       probes=probes1, events=events1, final_sample=True)
        w = bres.world(b)
        assert w.steps == one.steps and w.stop_reason == one.stop_reason
        assert [(round(t, 12), n) for t, n, _ in w.events] == \
            [(round(t, 12), n) for t, n, _ in one.events]
        assert w.t == pytest.approx(one.t, abs=1e-12)
        np.testing.assert_array_equal(w.x, one.x)
        for ch in ("x", "u2"):
            np.testing.assert_array_equal(w.records[ch], one.records[ch])
        reasons.add(one.stop_reason)
    assert reasons == {"small", "timeout", "divergence"}
    assert len(set(bres.steps.tolist())) >= 3  # the worlds really stopped at different times


def test_stopped_world_freezes_and_is_not_sampled():
    """After its stop a world's state no longer changes and its controller output is not
    recorded for it."""
    a = np.array([[20.0], [0.1]])
    plant, meas, ctl, probes, events = _parts(a, 0.2)
    bres = simulate_batch(plant, np.array([[1.0], [1.0]]), 1.0, stages=[meas],
                          controllers=[ctl], probes=probes, events=events)
    assert bres.stop_reason == ["small", "timeout"]
    assert bres.steps[0] < bres.steps[1]
    fast = bres.world(0)
    assert len(fast.records["x"]) < len(bres.world(1).records["x"])
    longer = simulate_batch(plant, np.array([[1.0], [1.0]]), 3.0, stages=[meas],
                            controllers=[ctl], probes=probes, events=events)
    np.testing.assert_array_equal(longer.x[0], bres.x[0])
    assert longer.steps[0] == bres.steps[0] and longer.steps[1] > bres.steps[1]


def test_batch_needs_a_world_axis():
    plant = OdePlant(_dyn, 0.5, 0.01)
    with pytest.raises(InvalidInputError):
        simulate_batch(plant, 1.0, 1.0)
    with pytest.raises(InvalidInputError):
        simulate_batch(plant, np.zeros((0, 1)), 1.0)


def test_active_mask_is_one_object_until_a_world_stops():
    """``signals["active"]`` keeps its identity between stops (parts may cache by it) and
    always equals the running worlds; a stop hands out a new array, the old one unchanged."""
    a = np.array([[3.0], [1.5], [0.6]])
    plant, meas, ctl, probes, events = _parts(a, 0.05)
    seen: list = []

    class _Spy:
        name, period = "spy", 0.01

        def measure(self, t, x, signals):
            act = signals["active"]
            seen.append((act, act.copy()))

    bres = simulate_batch(plant, np.array([[1.0], [2.0], [1.0]]), 4.0,
                          stages=[meas, _Spy()], controllers=[ctl], probes=probes,
                          events=events)
    objs = {id(act) for act, _ in seen}
    stops = len(set(bres.stop_time.round(9).tolist()) - {round(bres.t, 9)})
    assert len(objs) == 1 + stops and stops >= 2
    for act, copy in seen:
        np.testing.assert_array_equal(act, copy)  # never modified after it was handed out
    np.testing.assert_array_equal(seen[0][1], [True, True, True])


def test_pending_delayed_stop_is_dropped_when_the_world_diverges_first():
    """A world whose delayed terminal event fired and which then diverges before the delay
    is over no longer counts as pending (the due-stop check stops running for the others),
    and both worlds still equal their one-world runs."""
    from hmas.sim.engine import BatchSimulation

    def big(t, x, sig):
        v = np.abs(x[..., 0]) > 100.0
        return v if v.ndim else bool(v)

    def parts(a):
        plant = OdePlant(_dyn, 0.5, 0.01, method="euler",
                         post=lambda x: np.where(np.abs(x) > 1e6, np.inf, x))
        return plant, _Meas(), _Gain(a), [Event("big", big, delay=2.0)]

    a = np.array([[-6.0], [0.6]])  # world 0 grows past 100 then diverges within 2 s
    x0 = np.array([[1.0], [1.0]])
    plant, meas, ctl, events = parts(a)
    sim = BatchSimulation(plant, x0, stages=[meas], controllers=[ctl], events=events)
    pending_seen = False
    while sim.k < 400 and sim.tick():
        pending_seen |= sim._n_pending == 1
        if sim.done[0]:
            break
    assert pending_seen and sim.reason[0] == "divergence"
    assert sim._n_pending == 0 and np.isnan(sim._stop_at).all()
    bres = sim.run(4.0)
    assert bres.stop_reason == ["divergence", "timeout"]
    for b in range(2):
        one = simulate(*parts(a[b])[:1], x0[b], 4.0, stages=[parts(a[b])[1]],
                       controllers=[parts(a[b])[2]], events=parts(a[b])[3])
        w = bres.world(b)
        assert (w.steps, w.stop_reason) == (one.steps, one.stop_reason)
        assert [n for _, n, _ in w.events] == [n for _, n, _ in one.events]
        np.testing.assert_array_equal(w.x, one.x)
