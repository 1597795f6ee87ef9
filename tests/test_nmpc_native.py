"""Compiled CasADi functions called through ctypes (:mod:`hmas.control.nmpc.native`).

The compiled code must give the same bits as CasADi's virtual machine: the tilting golden
test compares whole closed loops bitwise, and the plant and FL model run compiled there.
"""

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

from hmas.control.nmpc.native import native_function  # noqa: E402


@pytest.fixture
def cache(tmp_path):
    return tmp_path / "cache"


def _need(nf):
    if nf is None:
        pytest.skip("no C compiler here")
    return nf


def test_plant_step_is_bitwise_casadi(cache):
    from hmas.control.tilting.plant import _single_step, initial_pid_state
    from hmas.models.tilting.params import get_params

    p = get_params("authors_code")
    fn = _single_step(p, "physical", 1e-3)
    nf = _need(native_function(fn, cache))
    x0 = p.hover_state()
    rng = np.random.default_rng(3)
    for _ in range(50):
        x = x0 + 0.1 * rng.standard_normal(25)
        s = initial_pid_state(p, x0) + rng.standard_normal(16)
        r = np.r_[rng.standard_normal(4), x0[21:25] + 50 * rng.standard_normal(4)]
        want = [np.asarray(v).ravel() for v in fn(x, s, r)]
        got = nf(x, s, r)
        for w, g in zip(want, got):
            assert np.array_equal(w, g)


def test_fl_model_is_bitwise_casadi(cache):
    from hmas.control.tilting.fl import _flat_model_function
    from hmas.models.tilting.params import get_params

    fn = _flat_model_function(get_params("thesis_text"))
    nf = _need(native_function(fn, cache))
    rng = np.random.default_rng(4)
    for _ in range(50):
        q = rng.standard_normal(4)
        args = (q / np.linalg.norm(q), rng.standard_normal(3), 0.5 * rng.standard_normal(4),
                1e5 * rng.uniform(0.1, 2, 4))
        assert np.array_equal(fn(*args).full().ravel(), nf(*args)[0])


def test_outputs_are_buffers_and_objects_are_independent(cache):
    x = ca.SX.sym("x", 3)
    fn = ca.Function("f", [x], [ca.sin(x) * 2 + x[0]])
    a, b = _need(native_function(fn, cache)), native_function(fn, cache)
    ra = a(np.array([1.0, 2.0, 3.0]))[0]
    b(np.array([0.0, 0.0, 0.0]))
    assert np.array_equal(ra, np.sin([1.0, 2.0, 3.0]) * 2 + 1.0)  # b has its own buffers
    assert len(list((cache / "native").glob("f-*.so"))) == 1  # one library, built once


def test_sparse_output_or_matrix_input_or_opt_out_is_none(cache, monkeypatch):
    x = ca.SX.sym("x", 2)
    assert native_function(ca.Function("s", [x], [ca.vertcat(x[0], ca.SX(1, 1))]),
                           cache) is None
    M = ca.SX.sym("M", 2, 2)
    assert native_function(ca.Function("m", [M], [M[0, 0]]), cache) is None
    monkeypatch.setenv("HMAS_NO_NATIVE", "1")
    assert native_function(ca.Function("d", [x], [2 * x]), cache) is None


def test_plant_interval_native_equals_casadi_path(monkeypatch):
    from hmas.control.tilting.plant import PlantInterval, plant_step_function
    from hmas.models.tilting.params import get_params, with_mismatch

    p = with_mismatch(get_params("authors_code"), k_m=0.1)
    nat = PlantInterval(p, "thesis", 1e-3, 10)
    if not nat.native:
        pytest.skip("no C compiler here")
    monkeypatch.setenv("HMAS_NO_NATIVE", "1")
    ref = PlantInterval(p, "thesis", 1e-3, 10)
    assert not ref.native
    xs = np.concatenate([p.hover_state(), np.zeros(16)])
    r = np.r_[np.full(4, 0.3), p.hover_state()[21:25] * 1.01]
    want = plant_step_function(p, "thesis", 1e-3, 10)(xs, r).full().ravel()
    a, b = xs, xs
    for _ in range(20):
        a, b = nat(a, r), ref(b, r)
        assert np.array_equal(a, b)
    assert np.array_equal(nat(xs, r), want)


def test_fl_front_is_bitwise_the_numpy_lines():
    # the compiled FL front (model, ν, attitude error) against its numpy reference
    from hmas.control.tilting.fl import FeedbackLinearization
    from hmas.models.tilting.params import get_params

    p = get_params("thesis_text")
    fl = FeedbackLinearization(p, dt=1e-3)
    _need(fl._front)
    rng = np.random.default_rng(6)
    x0 = p.hover_state()
    for k in range(200):
        x = x0 + 0.2 * rng.standard_normal(25)
        x[3:7] /= np.linalg.norm(x[3:7])
        if k % 5 == 0:
            x[10:13] = 0.0  # zero body rates: the "0 - ω" terms stay exact zeros
        fl.u_c = np.abs(x0[21:25] ** 2 * (1 + 0.3 * rng.standard_normal(4)))
        ref = rng.standard_normal((4, 3))
        q_r = None if k % 2 else rng.standard_normal(4)
        out = fl._front(x, fl.u_c, ref, np.array([1.0, 0, 0, 0]) if q_r is None else q_r,
                        np.zeros(3))[0]
        A, b, nu = fl._front_numpy(x, ref, q_r)
        assert np.array_equal(np.ascontiguousarray(out[0:48].reshape(8, 6).T), A)
        assert np.array_equal(out[48:54], b) and np.array_equal(out[54:60], nu)
