"""Batched FL worlds of the tilting experiment (issue 18): each world of a batch is its
one-world run bit for bit (logs, metrics, stop times, fallbacks), and the experiment's
results do not depend on the batching."""

import json
from pathlib import Path

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

from hmas.control.tilting.fl import BatchFeedbackLinearization, FeedbackLinearization  # noqa: E402
from hmas.control.tilting.limits import ActuatorLimitsBatch, actuator_limits  # noqa: E402
from hmas.control.tilting.trajectory import trajectory  # noqa: E402
from hmas.errors import InvalidConfigError, InvalidInputError  # noqa: E402
from hmas.models.tilting.params import get_params, with_mismatch  # noqa: E402
from hmas.sim.systems.tilting import SimConfig, simulate, simulate_many  # noqa: E402

P = get_params("authors_code")
TIMING = ("wall_time_s", "real_time_factor")


def _same(a, b) -> None:
    assert a.t.tobytes() == b.t.tobytes()
    assert a.x.tobytes() == b.x.tobytes()
    assert a.p_ref.tobytes() == b.p_ref.tobytes()
    ma = {k: v for k, v in a.metrics.items() if k not in TIMING}
    mb = {k: v for k, v in b.metrics.items() if k not in TIMING}
    assert ma == mb


def test_each_world_of_a_batch_is_its_one_world_run():
    # trajectory 6 diverges after ~0.4 s, nominal and with m_b + 10 % (the batch goes on
    # without them); plants with other parameters and the other model variant share it
    cfg = SimConfig(controller="FL", duration=0.6, t_start=0.3)
    thesis = SimConfig(controller="FL", duration=0.6, t_start=0.2, variant="thesis")
    runs = [(trajectory(1), P, P, cfg), (trajectory(6), P, P, cfg),
            (trajectory(2), P, with_mismatch(P, k_m=0.2), thesis),
            (trajectory(6), P, with_mismatch(P, m_b=0.1), cfg)]
    many = simulate_many(runs)
    one = [simulate(*r) for r in runs]
    assert [m.metrics["diverged"] for m in one] == [False, True, False, True]
    assert one[1].metrics["diverged_at_s"] < one[3].metrics["diverged_at_s"] < 0.5
    for a, b in zip(many, one):
        _same(a, b)


def _golden_fl_batch(keys) -> None:
    """The --quick golden's FL cells ``(table, key)`` as one batch of the experiment's run
    function: metrics bit for bit, discrete outcomes exactly."""
    from hmas.scenarios.config import from_mapping
    from hmas.scenarios.tilting import TiltingConfig, cells
    from hmas.scenarios.tilting.run import run_many

    golden = json.loads((Path(__file__).parent / "golden" / "tilting_reproduce_quick.json")
                        .read_text())
    config = dict(golden["config"], backend=golden["backend"])
    cfg = from_mapping(TiltingConfig, config, "tilting")
    want = [c for c in cells(cfg) if c["variant"] == golden["variant"]
            and c["column"] == "FL" and (c["table"], c["key"]) in keys]
    assert len(want) == len(keys)
    got = run_many(cfg, want, golden["seed"])
    for cell, m in zip(want, got):
        g = golden[cell["table"]]["FL"][cell["key"]]
        for k in ("e_p_cm", "e_p_max_cm", "e_theta_mrad", "diverged", "diverged_at_s",
                  "fallbacks", "plant_params", "variant"):
            if k in g:
                assert m.get(k) == g[k], (cell["key"], k, m.get(k), g[k])


def test_batched_cells_reproduce_the_golden_fl_cells():
    """FL trajectory 3 (a divergence) and trajectory 1 of the --quick golden in one batch."""
    _golden_fl_batch({("table_4_4", "1"), ("table_4_4", "3")})


@pytest.mark.slow
def test_every_golden_fl_cell_in_one_batch():
    """All five FL cells of the --quick golden (two mismatched plants among them)."""
    _golden_fl_batch({("table_4_4", "1"), ("table_4_4", "2"), ("table_4_4", "3"),
                      ("table_4_5", "m_b+20"), ("table_4_5", "k_m+20")})


def test_nmpc_runs_and_lone_fl_runs_take_the_one_world_path(monkeypatch):
    import hmas.sim.systems.tilting as st

    seen = []
    monkeypatch.setattr(st, "simulate", lambda *a: seen.append(a[3].controller) or a[3])
    cfg = SimConfig(controller="FL", duration=0.1, t_start=0.0)
    out = st.simulate_many([(trajectory(1), P, None, SimConfig(duration=0.1, t_start=0.0)),
                            (trajectory(1), P, None, cfg),
                            (trajectory(2), P, None, SimConfig(controller="FL", duration=0.2,
                                                               t_start=0.0))])
    assert seen == ["NMPC", "FL", "FL"]  # the two FL runs differ in duration: no batch
    assert [o.duration for o in out] == [0.1, 0.1, 0.2]


def test_batched_controller_counts_a_failed_world_like_the_one_world_controller():
    x0 = P.hover_state()
    rng = np.random.default_rng(5)
    X = np.stack([x0 + 0.02 * rng.standard_normal(25) for _ in range(3)])
    X[:, 3:7] /= np.linalg.norm(X[:, 3:7], axis=1, keepdims=True)
    X[1, 7] = np.nan  # world 1 fails (non-finite state): zero input, one fallback
    ref = 0.1 * rng.standard_normal((3, 4, 3))
    batch = BatchFeedbackLinearization(P, 3, dt=1e-3)
    batch.reset(np.tile(x0, (3, 1)))
    worlds = [FeedbackLinearization(P, dt=1e-3) for _ in range(3)]
    for w in worlds:
        w.reset(x0)
    for _ in range(3):
        ad, wr = batch.control(X, ref)
        for b, w in enumerate(worlds):
            a1, w1 = w.control(X[b], ref[b])
            assert ad[b].tobytes() == a1.tobytes() and wr[b].tobytes() == w1.tobytes()
            assert batch.u_c[b].tobytes() == w.u_c.tobytes()
    assert batch.fallbacks.tolist() == [w.fallbacks for w in worlds] == [0, 3, 0]
    # a subset of worlds: the others keep their integrator and get zero outputs
    keep = batch.u_c[2].copy()
    ad, wr = batch.control(X, ref, np.array([0], dtype=np.int64))
    a1, w1 = worlds[0].control(X[0], ref[0])
    assert ad[0].tobytes() == a1.tobytes() and wr[0].tobytes() == w1.tobytes()
    assert not ad[2].any() and not wr[2].any() and batch.u_c[2].tobytes() == keep.tobytes()


def test_batched_actuator_limits_are_the_one_world_limits():
    params = [P, with_mismatch(P, k_m=0.2), get_params("thesis_text")]
    lim = ActuatorLimitsBatch(params)
    rng = np.random.default_rng(2)
    for _ in range(20):
        ad = 10 * rng.standard_normal((3, 4))
        wr = 1500 * rng.standard_normal((3, 4))
        X = np.tile(P.hover_state(), (3, 1))
        X[:, 13:17] = rng.choice([-1.0, 0.0, 1.0], (3, 4)) * np.array(
            [[p.alpha_max] for p in params]) + 0.01 * rng.standard_normal((3, 4)) * (
            rng.random((3, 4)) < 0.5)
        a, w = lim(ad, wr, X)
        for b, p in enumerate(params):
            a1, w1 = actuator_limits(ad[b], wr[b], X[b], p)
            assert a[b].tobytes() == a1.tobytes() and w[b].tobytes() == w1.tobytes()


def test_native_batch_rows_are_one_world_calls(tmp_path):
    from hmas.control.nmpc.native import native_batch_function, native_function

    x = ca.SX.sym("x", 3)
    y = ca.SX.sym("y", 2)
    f = ca.Function("f_b", [x, y], [ca.sin(x) * y[0] + x[1] / y[1], ca.vertcat(x[0] * y[1])])
    g = ca.Function("g_b", [x, y], [ca.cos(x) - y[0], ca.vertcat(x[2] ** 2)])
    nb = native_batch_function([f, g, f], tmp_path)
    if nb is None:
        pytest.skip("no C compiler here")
    nf, ng = native_function(f, tmp_path), native_function(g, tmp_path)
    rng = np.random.default_rng(1)
    X = rng.standard_normal((3, 5))[:, 1:4]  # rows of a wider array
    Y = rng.standard_normal(2)  # shared by every world
    o1, o2 = np.full((3, 3), 7.0), np.full((3, 1), 7.0)
    nb(np.array([2, 0], dtype=np.int64), [X, Y], [o1, o2])
    for b, fn in ((0, nf), (2, nf)):
        r = fn(X[b], Y)
        assert o1[b].tobytes() == r[0].tobytes() and o2[b].tobytes() == r[1].tobytes()
    assert (o1[1] == 7.0).all() and o2[1, 0] == 7.0  # row 1 not selected: untouched
    nb(None, [X, Y], [o1, o2])
    r = ng(X[1], Y)
    assert o1[1].tobytes() == r[0].tobytes() and o2[1].tobytes() == r[1].tobytes()
    with pytest.raises(InvalidInputError, match="contiguous rows"):
        nb(None, [np.asfortranarray(rng.standard_normal((3, 3))), Y], [o1, o2])
    with pytest.raises(InvalidInputError, match="float64"):
        nb(None, [X.astype(np.float32), Y], [o1, o2])
    with pytest.raises(InvalidInputError, match="row indices"):
        nb(np.array([3], dtype=np.int64), [X, Y], [o1, o2])
    with pytest.raises(InvalidInputError, match="one row per world|shaped"):
        nb(None, [X, Y], [o1[0], o2])
    with pytest.raises(InvalidInputError, match="2 inputs"):
        nb(None, [X], [o1, o2])


def test_tasks_cover_every_cell_once_and_batching_keeps_the_cells(tmp_path):
    from hmas.scenarios.config import from_mapping, to_dict
    from hmas.scenarios.tilting import TiltingConfig, cells
    from hmas.scenarios.tilting.run import run_cell, tasks

    base = {"duration_s": 0.4, "t_start_s": 0.2, "trajectories": [1, 3], "extended_N": [],
            "mismatch_pct": [20], "mismatch_params": ["k_m"], "variants": ["physical"],
            "controllers": ["FL"], "allocation": False}
    cfg = from_mapping(TiltingConfig, {**base, "fl_batch": 2}, "tilting")
    tl = tasks(cfg)
    assert sorted(i for _, g in tl for i in g) == list(range(len(cells(cfg)))) == [0, 1, 2]
    assert sorted(len(g) for _, g in tl) == [1, 2]  # 3 FL cells: batches of 2 and 1
    with_alloc = tasks(from_mapping(TiltingConfig, {**base, "allocation": True}, "tilting"))
    assert with_alloc[0] == ("allocation", ()) and with_alloc[1] == ("cells", (0, 1, 2))
    one = from_mapping(TiltingConfig, {**base, "fl_batch": 1}, "tilting")
    assert [g for _, g in tasks(one)] == [(0,), (1,), (2,)]
    batched = run_cell(to_dict(cfg), [j for j, (_, g) in enumerate(tl) if len(g) == 2][0], 4)
    singles = {g[0]: run_cell(to_dict(one), j, 4)["cells"][0]
               for j, (_, g) in enumerate(tasks(one))}
    idx = next(g for _, g in tl if len(g) == 2)
    for i, m in zip(idx, batched["cells"]):
        want = {k: v for k, v in singles[i].items() if k not in TIMING}
        assert {k: v for k, v in m.items() if k not in TIMING} == want
    with pytest.raises(InvalidConfigError, match="fl_batch"):
        from_mapping(TiltingConfig, {**base, "fl_batch": 0}, "tilting")


def test_without_the_compiled_batch_the_worlds_are_stepped_one_by_one(monkeypatch):
    # HMAS_NO_NATIVE: no batched library (the one-world parts keep what they cached), so the
    # batch takes its world-by-world fallbacks for the plant and the FL
    monkeypatch.setenv("HMAS_NO_NATIVE", "1")
    from hmas.sim.systems.tilting import build_fl_batch

    cfg = SimConfig(controller="FL", duration=0.15, t_start=0.05)
    runs = [(trajectory(1), P, P, cfg), (trajectory(4), P, with_mismatch(P, k_m=0.1), cfg)]
    sim, parts = build_fl_batch([(r[0], r[2], "physical") for r in runs], P, cfg)
    assert parts["plant"]._nb is None and parts["controller"]._front is None
    for a, b in zip(simulate_many(runs), [simulate(*r) for r in runs]):
        _same(a, b)
