"""The tilting closed loop on the engine (:mod:`hmas.sim.systems.tilting`): the public builder
``fly``, the engine parts, typed errors on bad input."""

import numpy as np
import pytest

pytest.importorskip("casadi")

from hmas.control.tilting import trajectory  # noqa: E402
from hmas.errors import InvalidConfigError, InvalidInputError  # noqa: E402
from hmas.models.tilting import get_params  # noqa: E402
from hmas.sim.engine import Simulation  # noqa: E402
from hmas.sim.systems.tilting import SimConfig, TiltingPlantStep, build_loop, fly  # noqa: E402

P = get_params("authors_code")


def test_fly_fl_short_run_logs_every_ts_and_matches_simulate_through_the_engine():
    res = fly(1, "FL", duration=1.0, t_start=0.5, fl_period=0.01)
    m = res.metrics
    assert not m["diverged"] and m["e_p_cm"] is not None
    # logged every Ts = 10 ms, 0 .. 1 s inclusive (final sample)
    assert res.t.shape == (101,) and res.x.shape == (101, 25) and res.p_ref.shape == (101, 3)
    np.testing.assert_allclose(np.diff(res.t), 0.01, rtol=0, atol=1e-12)
    np.testing.assert_array_equal(res.p_ref, trajectory(1).position(res.t))


def test_build_loop_gives_an_engine_simulation_with_named_parts():
    sim, parts = build_loop(trajectory(2), P, cfg=SimConfig(controller="FL", duration=0.1,
                                                            t_start=0.0, fl_period=0.01))
    assert isinstance(sim, Simulation)
    assert [s.name for s, _ in sim.stages] == ["state", "reference"]
    assert [c.name for c, _ in sim.controllers] == ["fl", "actuators"]
    assert sim.dt == pytest.approx(0.01) and parts["plant"].substeps == 10
    res = sim.run(0.1)
    assert res.steps == 10 and res.stop_reason == "timeout"
    assert res.signals["actuators"].shape == (8,)


def test_divergence_event_stops_the_run_with_its_reason():
    res = fly(3, "FL", duration=6.0, t_start=3.0, fl_period=0.01, diverge_att_rad=0.3)
    m = res.metrics
    assert m["diverged"] and m["e_p_cm"] is None
    assert m["diverged_reason"].startswith("attitude error") \
        and "> limit 0.3 rad" in m["diverged_reason"]
    assert res.t[-1] == pytest.approx(m["diverged_at_s"]) and m["diverged_at_s"] < 6.0


def test_plant_step_keeps_hover():
    plant = TiltingPlantStep(P, interval=0.01)
    xs = plant.initial_state()
    u = np.concatenate([np.zeros(4), xs[21:25]])
    xn = plant.step(xs, u, 0.0)
    assert xn.shape == (41,)
    np.testing.assert_allclose(xn[:3], 0.0, atol=1e-6)


def test_bad_input_raises_typed_errors():
    with pytest.raises(InvalidConfigError, match="unknown setting.*accepted"):
        fly(1, "NMPC", horizon=30)
    with pytest.raises(InvalidInputError, match="trajectory id"):
        fly("one")
    with pytest.raises(InvalidConfigError, match="accepted: 1-6"):
        fly(7)
    with pytest.raises(InvalidConfigError, match="controller"):
        fly(1, "LQR")
    with pytest.raises(InvalidConfigError, match="whole multiple"):
        TiltingPlantStep(P, dt=1e-3, interval=0.0105)
    with pytest.raises(InvalidInputError, match="length 25"):
        TiltingPlantStep(P).initial_state(np.zeros(3))


def test_terminal_weights_change_the_terminal_cost_only():
    from hmas.control.tilting import tilting_ocp
    from hmas.models.tilting import AUTHORS_REPO_WEIGHTS

    d = tilting_ocp(P, N=5, terminal_weights=AUTHORS_REPO_WEIGHTS)
    base = tilting_ocp(P, N=5)
    np.testing.assert_array_equal(d.W, base.W)
    assert d.W_terminal[0, 0] == AUTHORS_REPO_WEIGHTS.p != base.W_terminal[0, 0]
    np.testing.assert_array_equal(d.W_terminal[3:, 3:], base.W_terminal[3:, 3:])
    with pytest.raises(InvalidConfigError, match="weight set"):
        SimConfig(terminal_weights="mine")
