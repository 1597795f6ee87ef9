"""NMPC backends built from one OcpDescription (issues 5 and 6, shared machinery).

Toy problems from :mod:`hmas.control.nmpc.examples`; no thesis number is checked here, only
that the solvers solve the OCP they are given and behave as the API promises.
"""

from __future__ import annotations

import numpy as np
import pytest

ca = pytest.importorskip("casadi")

from hmas.control.nmpc import (  # noqa: E402
    BACKENDS,
    NmpcStep,
    OcpDescription,
    available_backends,
    build_solver,
)
from hmas.control.nmpc.examples import (  # noqa: E402
    double_integrator,
    rate_quadrotor,
    rate_quadrotor_reference,
    unicycle,
)
from hmas.errors import (  # noqa: E402
    BackendUnavailableError,
    InvalidConfigError,
    InvalidInputError,
)

QP_SOLVERS = [s for s in ("hpipm", "qrqp", "osqp") if ca.has_conic(s)]


def unicycle_case():
    d = unicycle()
    x0 = np.array([1.0, -0.5, 0.3])
    yref = np.zeros((d.N, d.ny))
    yN = np.zeros(d.ny_terminal)
    P = np.ones((d.N + 1, 1))
    return d, x0, yref, yN, P


def test_backends_listed():
    assert BACKENDS == ("auto", "casadi", "acados", "ipopt")
    av = available_backends()
    assert set(av) == {"casadi", "acados", "ipopt"}
    assert av["casadi"] == "ok"


@pytest.mark.parametrize("qp", QP_SOLVERS)
def test_rti_iterated_converges_to_ipopt(qp):
    # RTI = one Gauss-Newton SQP step per call; without shifting and with a fixed x0 it is
    # plain Gauss-Newton SQP, which converges (linearly, residuals are small) to the NLP
    # solution. IPOPT (tol 1e-10) gives that solution independently. Tolerance 1e-5 on the
    # inputs: GN converges linearly, 30 iterations leave ~1e-8, the QP solvers' own
    # tolerance (~1e-8..1e-6 for osqp) dominates.
    d, x0, yref, yN, P = unicycle_case()
    rti = build_solver(d, "casadi", options={"shift": False, "qp_solver": qp})
    for _ in range(30):
        s = rti.step(x0, yref, yN, P)
        assert s.status == 0, s.message
    ref = build_solver(d, "ipopt", options={"shift": False})
    r = ref.step(x0, yref, yN, P)
    assert r.status == 0, r.message
    assert isinstance(s, NmpcStep)
    assert s.U.shape == (d.N, d.nu) and s.X.shape == (d.N + 1, d.nx)
    np.testing.assert_allclose(s.U, r.U, atol=1e-5)
    np.testing.assert_allclose(s.X, r.X, atol=1e-5)
    np.testing.assert_allclose(s.X[0], x0)
    # the solution is nontrivial: some input bound is active at the start
    assert np.max(np.abs(r.U[0])) > 0.5


def test_linear_problem_one_rti_step_is_exact():
    # On a linear-quadratic OCP the first Gauss-Newton step is already the optimum.
    d = double_integrator()
    x0 = np.array([1.0, 0.0])
    yref, yN = np.zeros((d.N, 3)), np.zeros(2)
    s = build_solver(d, "casadi").step(x0, yref, yN)
    r = build_solver(d, "ipopt").step(x0, yref, yN)
    np.testing.assert_allclose(s.U, r.U, atol=1e-6)


def test_bounds_respected_and_changeable():
    d = double_integrator(umax=0.5, vmax=0.3)
    x0 = np.array([2.0, 0.0])
    yref, yN = np.zeros((d.N, 3)), np.zeros(2)
    solver = build_solver(d, "casadi", options={"shift": False})
    for _ in range(3):
        s = solver.step(x0, yref, yN)
    assert s.status == 0
    assert np.all(s.U >= -0.5 - 1e-7) and np.all(s.U <= 0.5 + 1e-7)
    assert np.all(np.abs(s.X[1:, 1]) <= 0.3 + 1e-6)
    assert np.isclose(np.abs(s.X[1:, 1]).max(), 0.3, atol=1e-4)  # the bound is active
    qp_before = solver._qp
    solver.set_bounds(lbu=[-0.2], ubu=[0.2], lbx=[-0.1], ubx=[0.1])
    s2 = solver.step(x0, yref, yN)
    assert solver._qp is qp_before  # no rebuild
    assert np.all(np.abs(s2.U) <= 0.2 + 1e-7)
    assert np.all(np.abs(s2.X[1:, 1]) <= 0.1 + 1e-6)
    with pytest.raises(InvalidConfigError):
        solver.set_bounds(lbu=[1.0], ubu=[0.0])
    with pytest.raises(InvalidConfigError):
        solver.set_bounds(lbx=[0.0, 1.0])


@pytest.mark.parametrize("backend", ["casadi", "ipopt"])
def test_set_weights_changes_solution_without_rebuild(backend):
    d, x0, yref, yN, P = unicycle_case()
    solver = build_solver(d, backend, options={"shift": False})
    inner = solver._qp if backend == "casadi" else solver._nlp
    for _ in range(10):
        a = solver.step(x0, yref, yN, P)
    solver.set_weights(W=[10.0, 10.0, 1.0, 50.0, 50.0])  # heavy input penalty
    for _ in range(10):
        b = solver.step(x0, yref, yN, P)
    assert (solver._qp if backend == "casadi" else solver._nlp) is inner
    assert a.status == b.status == 0
    assert np.abs(b.U).sum() < 0.7 * np.abs(a.U).sum()
    solver.set_weights(W_terminal=np.eye(3))
    with pytest.raises(InvalidConfigError):
        solver.set_weights(W=np.ones((4, 4)))
    with pytest.raises(InvalidConfigError):
        solver.set_weights(W=-np.eye(5))


def test_fallback_on_injected_fault_uses_shifted_solution():
    d, x0, yref, yN, P = unicycle_case()
    solver = build_solver(d, "casadi")
    good = solver.step(x0, yref, yN, P)
    assert not good.fallback and good.status == 0
    solver.inject_fault(2)
    bad = solver.step(x0, yref, yN, P)
    assert bad.fallback and bad.status != 0
    np.testing.assert_array_equal(bad.u0, good.U[1])  # shifted previous solution
    bad2 = solver.step(x0, yref, yN, P)
    assert bad2.fallback
    np.testing.assert_array_equal(bad2.u0, good.U[2])
    ok = solver.step(x0, yref, yN, P)
    assert not ok.fallback
    st = solver.stats
    assert st["steps"] == 4 and st["fallbacks"] == 2
    assert len(st["solve_times_s"]) == 4 and all(t > 0 for t in st["solve_times_s"])
    with pytest.raises(InvalidInputError):
        solver.inject_fault(-1)


@pytest.mark.parametrize("backend", ["casadi", "ipopt"])
def test_nan_in_model_falls_back_without_raising(backend):
    # sqrt(p) with p < 0 puts NaN in the dynamics: the step must survive and fall back.
    def f(x, u, p):
        return ca.vertcat(x[1], u[0] * ca.sqrt(p[0]))

    d = OcpDescription(
        name="nan_di", nx=2, nu=1, n_params=1, dynamics=f,
        residual=lambda x, u, p: ca.vertcat(x, u), residual_terminal=lambda x, p: x,
        ny=3, ny_terminal=2, W=np.ones(3), W_terminal=np.ones(2), lbu=[-1], ubu=[1],
        Ts=0.1, N=10,
    )
    solver = build_solver(d, backend)
    x0, yref, yN = np.array([1.0, 0.0]), np.zeros((10, 3)), np.zeros(2)
    good = solver.step(x0, yref, yN, np.ones((11, 1)))
    assert good.status == 0
    bad = solver.step(x0, yref, yN, -np.ones((11, 1)))
    assert bad.fallback and bad.status != 0
    assert np.all(np.isfinite(bad.u0)) and np.all(np.isfinite(bad.X))
    assert solver.stats["fallbacks"] == 1


def test_closed_loop_regulation_with_shift():
    # Receding horizon on the double integrator (exact plant = the model): the state goes
    # to the origin.
    d = double_integrator()
    solver = build_solver(d, "casadi")
    x = np.array([1.5, 0.0])
    yref, yN = np.zeros((d.N, 3)), np.zeros(2)
    for _ in range(60):
        s = solver.step(x, yref, yN)
        assert s.status == 0
        x = np.array([x[0] + d.Ts * x[1] + 0.5 * d.Ts**2 * s.u0[0], x[1] + d.Ts * s.u0[0]])
    assert np.linalg.norm(x) < 1e-2


def test_rate_quadrotor_hover():
    # Hover at the reference: thrust m g, zero rates (the landing NMPC's hover check).
    d = rate_quadrotor(N=20)
    yref, yN = rate_quadrotor_reference(d, [0.0, 0.0, 2.0])
    x0 = np.zeros(10)
    x0[2], x0[6] = 2.0, 1.0
    solver = build_solver(d, "casadi", options={"shift": False})
    for _ in range(3):
        s = solver.step(x0, yref, yN)
    assert s.status == 0
    np.testing.assert_allclose(s.u0, [1.5 * 9.81, 0, 0, 0], atol=1e-6)


def test_reset_and_guess():
    d, x0, yref, yN, P = unicycle_case()
    solver = build_solver(d, "casadi", options={"shift": False})
    for _ in range(20):
        a = solver.step(x0, yref, yN, P)
    solver.reset(X_guess=a.X, U_guess=a.U)
    b = solver.step(x0, yref, yN, P)
    np.testing.assert_allclose(b.U, a.U, atol=1e-6)  # already converged
    solver.reset()
    c = solver.step(x0, yref, yN, P)
    assert c.status == 0
    with pytest.raises(InvalidInputError):
        solver.reset(U_guess=np.zeros((3, 3)))


def test_bad_inputs_raise_typed_errors():
    d, x0, yref, yN, P = unicycle_case()
    solver = build_solver(d, "casadi")
    with pytest.raises(InvalidInputError, match="x0"):
        solver.step(np.zeros(2), yref, yN, P)
    with pytest.raises(InvalidInputError, match="yref"):
        solver.step(x0, yref[:-1], yN, P)
    with pytest.raises(InvalidInputError, match="yref_N"):
        solver.step(x0, yref, np.zeros(5), P)
    with pytest.raises(InvalidInputError, match="params"):
        solver.step(x0, yref, yN, np.ones((d.N, 1)))
    assert solver.stats["steps"] == 0  # nothing was solved
    with pytest.raises(InvalidInputError, match="X_guess"):
        solver.reset(X_guess=np.full((d.N + 1, 3), np.nan))


def test_non_finite_inputs_fall_back_without_solving():
    # A diverged estimate must not crash a control loop: status 5, shifted solution.
    d, x0, yref, yN, P = unicycle_case()
    solver = build_solver(d, "casadi")
    bad0 = solver.step(np.array([np.nan, 0, 0]), yref, yN, P)  # before any good step
    assert bad0.fallback and bad0.status == 5 and "x0" in bad0.message
    assert np.all(np.isfinite(bad0.u0)) and np.all(np.isfinite(bad0.X))
    good = solver.step(x0, yref, yN, P)
    assert good.status == 0
    yref_bad = yref.copy()
    yref_bad[3, 1] = np.inf
    bad = solver.step(x0, yref_bad, yN, P)
    assert bad.status == 5 and "yref" in bad.message
    np.testing.assert_array_equal(bad.u0, good.U[1])
    assert solver.stats["fallbacks"] == 2 and solver.stats["statuses"] == [5, 0, 5]


def test_bad_configuration_raises_typed_errors():
    d = double_integrator()
    with pytest.raises(InvalidConfigError, match="accepted: auto, casadi, acados, ipopt"):
        build_solver(d, "forces")
    with pytest.raises(InvalidConfigError, match="unknown casadi backend option"):
        build_solver(d, "casadi", options={"qp_solve": "hpipm"})
    with pytest.raises(InvalidConfigError, match="qp_solver"):
        build_solver(d, "casadi", options={"qp_solver": "gurobi2"})
    with pytest.raises(InvalidConfigError):
        build_solver("not a description", "casadi")
    wrong = OcpDescription(
        name="wrong", nx=2, nu=1, dynamics=lambda x, u, p: x,
        residual=lambda x, u, p: ca.vertcat(x, u, u), residual_terminal=lambda x, p: x,
        ny=3, ny_terminal=2, W=np.ones(3), W_terminal=np.ones(2), lbu=[-1], ubu=[1],
        Ts=0.1, N=5,
    )
    with pytest.raises(InvalidConfigError, match="residual returned 4 entries, expected 3"):
        build_solver(wrong, "casadi")


def test_missing_plugin_is_reported_with_fix(monkeypatch):
    # The slim casadi of comma-deps-acados lacks hpipm and ipopt (docs/nmpc.md).
    monkeypatch.setattr(ca, "has_conic", lambda name: False)
    monkeypatch.setattr(ca, "has_nlpsol", lambda name: False)
    d = double_integrator()
    with pytest.raises(BackendUnavailableError, match="force-reinstall --no-deps casadi"):
        build_solver(d, "casadi")
    with pytest.raises(BackendUnavailableError, match="force-reinstall --no-deps casadi"):
        build_solver(d, "ipopt")
    av = available_backends()
    assert av["casadi"] != "ok" and av["ipopt"] != "ok"


def test_auto_picks_a_working_backend():
    d = double_integrator()
    solver = build_solver(d, "auto")
    expected = "acados" if available_backends()["acados"] == "ok" else "casadi"
    assert solver.backend == expected
    assert solver.step(np.array([1.0, 0.0]), np.zeros((d.N, 3)), np.zeros(2)).status == 0


def test_codegen_cache_outside_source(tmp_path):
    # codegen compiles the QP-data function into the cache dir; same result as the SX VM.
    import shutil

    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler")
    d = double_integrator(N=5)
    x0, yref, yN = np.array([1.0, 0.0]), np.zeros((5, 3)), np.zeros(2)
    a = build_solver(d, "casadi", cache_dir=tmp_path, options={"codegen": True}).step(
        x0, yref, yN)
    b = build_solver(d, "casadi").step(x0, yref, yN)
    libs = list(tmp_path.rglob("*.so"))
    assert len(libs) == 1 and libs[0].parent.name.startswith("double_integrator-")
    np.testing.assert_allclose(a.U, b.U, atol=1e-10)


def test_codegen_leaves_only_the_library_and_reuses_it(tmp_path):
    # per-process source/temporary names, atomic rename, sources removed: a folder shared by
    # parallel workers only ever holds complete libraries; a second build loads, not compiles
    import shutil

    if shutil.which("gcc") is None and shutil.which("cc") is None:
        pytest.skip("no C compiler")
    d = double_integrator(N=4)
    build_solver(d, "casadi", cache_dir=tmp_path, options={"codegen": True})
    files = [p for p in tmp_path.rglob("*") if p.is_file()]
    assert len(files) == 1 and files[0].suffix == ".so", files
    stamp = files[0].stat().st_mtime_ns
    build_solver(d, "casadi", cache_dir=tmp_path, options={"codegen": True})
    assert [p for p in tmp_path.rglob("*") if p.is_file()] == files
    assert files[0].stat().st_mtime_ns == stamp


def test_auto_falls_back_to_casadi_when_acados_fails(monkeypatch):
    import hmas.control.nmpc as nmpc
    from hmas.control.nmpc import acados_backend

    def boom(self, *a, **k):
        raise RuntimeError("make: *** [Makefile] Error 1")

    monkeypatch.setattr(nmpc, "_acados_usable", lambda: (True, "ok"))
    monkeypatch.setattr(acados_backend, "acados_available", lambda refresh=False: (True, "ok"))
    monkeypatch.setattr(acados_backend.AcadosSolver, "__init__", boom)
    d = double_integrator()
    with pytest.warns(RuntimeWarning, match="using the casadi backend"):
        solver = build_solver(d, "auto")
    assert solver.backend == "casadi"
    with pytest.raises(BackendUnavailableError, match="could not generate or compile"):
        build_solver(d, "acados")


def test_timing_helper_reports_statistics():
    from hmas.control.nmpc.timing import step_times

    d = double_integrator(N=10)
    r = step_times(d, "casadi", [1.0, 0.0], np.zeros((10, 3)), np.zeros(2), steps=12,
                   warmup=2)
    assert r.backend == "casadi" and r.steps == 12 and r.fallbacks == 0
    assert 0 < r.median_ms <= r.max_ms and r.cpu_median_ms >= 0


def test_diagonal_weight_path_matches_dense_weights():
    # A description with diagonal weights gets QP data built from weight vectors (sparser
    # Gauss-Newton products); a full weight matrix (at build or later through set_weights)
    # uses the dense formula. Both are the same QP: same iterates to rounding.
    from dataclasses import replace

    d, x0, yref, yN, P = unicycle_case()
    Wfull = np.diag(d.W).copy() * np.eye(d.ny)
    Wfull[0, 1] = Wfull[1, 0] = 0.3 * min(Wfull[0, 0], Wfull[1, 1])
    a = build_solver(d, "casadi", options={"shift": False})
    b = build_solver(replace(d, W=Wfull), "casadi", options={"shift": False})
    assert a._diag_weights and not b._diag_weights
    b.set_weights(W=d.W)  # diagonal values, dense formula
    for _ in range(4):
        sa, sb = a.step(x0, yref, yN, P), b.step(x0, yref, yN, P)
        assert sa.status == sb.status == 0
        np.testing.assert_allclose(sa.U, sb.U, atol=1e-12)
    a.set_weights(W=Wfull)  # leaves the diagonal path: rebuilt with dense weights
    c = build_solver(replace(d, W=Wfull), "casadi", options={"shift": False})
    assert not a._diag_weights
    a.reset()
    for _ in range(4):
        sa, sc = a.step(x0, yref, yN, P), c.step(x0, yref, yN, P)
        assert sa.status == sc.status == 0
        np.testing.assert_allclose(sa.U, sc.U, atol=1e-12)
    assert np.abs(sa.U - sb.U).max() > 1e-6  # the off-diagonal weight changed the solution


def test_vm_qp_data_is_expanded_with_the_same_bits(monkeypatch):
    # Without codegen the QP-data function is expanded to one SX function (faster in
    # CasADi's virtual machine); it must compute exactly what the MX graph computes.
    from hmas.control.nmpc.casadi_backend import CasadiRtiSolver

    d = rate_quadrotor(N=12)
    sx = build_solver(d, "casadi")
    assert sx._data.is_a("SXFunction")
    monkeypatch.setattr(CasadiRtiSolver, "_maybe_compile", lambda self, fn: fn)
    mx = build_solver(d, "casadi")
    assert mx._data.is_a("MXFunction")
    z = np.random.default_rng(3).standard_normal(sx._data.nnz_in(0))
    for a, b in zip(sx._data(z), mx._data(z)):
        assert a.sparsity() == b.sparsity()
        np.testing.assert_array_equal(np.asarray(a.nonzeros()), np.asarray(b.nonzeros()))
