"""acados backend against the CasADi RTI backend and IPOPT (skipped when acados is absent).

The acados solvers are generated and compiled once per test module into a temporary cache
(a few seconds each).
"""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("casadi")

from hmas.control.nmpc import build_solver  # noqa: E402
from hmas.control.nmpc.acados_backend import acados_available  # noqa: E402
from hmas.control.nmpc.examples import (  # noqa: E402
    double_integrator,
    rate_quadrotor,
    rate_quadrotor_reference,
    unicycle,
)

_OK, _WHY = acados_available()
pytestmark = pytest.mark.skipif(not _OK, reason=f"acados unavailable: {_WHY}")


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("acados_cache")


def unicycle_case():
    d = unicycle()
    x0 = np.array([1.0, -0.5, 0.3])
    P = np.full((d.N + 1, 1), 1.3)
    return d, x0, np.zeros((d.N, d.ny)), np.zeros(d.ny_terminal), P


def quad_case(p_ref, z0: float, N: int = 20):
    """``rate_quadrotor`` with its hover reference at ``p_ref``, level at height ``z0``:
    ``(desc, x0, yref, yref_N)``."""
    d = rate_quadrotor(N=N)
    yref, yN = rate_quadrotor_reference(d, p_ref)
    x0 = np.zeros(10)
    x0[2], x0[6] = z0, 1.0
    return d, x0, yref, yN


def test_same_first_control_as_casadi(cache):
    # Both backends linearise at the same guess and solve the same Gauss-Newton QP (acados
    # scales stage costs by Ts, compensated by passing W/Ts), so the first controls agree up
    # to the QP solvers' tolerances: 1e-6 (observed ~1e-14 on the unicycle, ~1e-8 on the
    # quadrotor; HPIPM stops at complementarity 1e-10..1e-11).
    d, x0, yref, yN, P = unicycle_case()
    a = build_solver(d, "acados", cache_dir=cache)
    c = build_solver(d, "casadi")
    for _ in range(5):  # several receding-horizon steps with shifting
        sa, sc = a.step(x0, yref, yN, P), c.step(x0, yref, yN, P)
        assert sa.status == 0 and sc.status == 0
        np.testing.assert_allclose(sa.u0, sc.u0, atol=1e-6)
        x0 = sa.X[1]
    dq = rate_quadrotor(N=30)
    yr, yNq = rate_quadrotor_reference(dq, [0.5, -0.3, 2.0])
    xq = np.zeros(10)
    xq[2], xq[6] = 1.0, 1.0
    aq = build_solver(dq, "acados", cache_dir=cache)
    cq = build_solver(dq, "casadi")
    for _ in range(5):
        sa, sc = aq.step(xq, yr, yNq), cq.step(xq, yr, yNq)
        assert sa.status == 0 and sc.status == 0
        np.testing.assert_allclose(sa.u0, sc.u0, atol=1e-6)
        xq = sa.X[1]


def test_iterated_rti_converges_to_ipopt(cache):
    # As for the CasADi backend: without shifting, SQP_RTI iterated on a fixed x0 is
    # Gauss-Newton SQP and converges to the IPOPT solution (tolerance as in test_nmpc.py).
    d, x0, yref, yN, P = unicycle_case()
    a = build_solver(d, "acados", cache_dir=cache, options={"shift": False})
    for _ in range(30):
        s = a.step(x0, yref, yN, P)
    r = build_solver(d, "ipopt", options={"shift": False}).step(x0, yref, yN, P)
    np.testing.assert_allclose(s.U, r.U, atol=1e-5)


def test_runtime_weights_bounds_and_fallback(cache):
    d = double_integrator(umax=0.5, vmax=0.3)
    x0, yref, yN = np.array([2.0, 0.0]), np.zeros((d.N, 3)), np.zeros(2)
    a = build_solver(d, "acados", cache_dir=cache, options={"shift": False})
    c = build_solver(d, "casadi", options={"shift": False})
    for solver in (a, c):
        solver.set_bounds(lbu=[-0.2], ubu=[0.2], lbx=[-0.1], ubx=[0.1])
        solver.set_weights(W=[10.0, 1.0, 5.0])
    sa, sc = a.step(x0, yref, yN), c.step(x0, yref, yN)
    assert np.all(np.abs(sa.U) <= 0.2 + 1e-6)
    assert np.all(np.abs(sa.X[1:, 1]) <= 0.1 + 1e-6)
    np.testing.assert_allclose(sa.U, sc.U, atol=1e-6)
    a.inject_fault()
    bad = a.step(x0, yref, yN)
    assert bad.fallback and bad.status != 0
    assert a.stats["fallbacks"] == 1 and a.stats["steps"] == 2


def test_code_is_cached_and_rebuilt_on_change(cache):
    d = double_integrator(N=8)
    first = build_solver(d, "acados", cache_dir=cache)
    again = build_solver(d, "acados", cache_dir=cache)
    assert again.folder == first.folder and not again.rebuilt
    other = build_solver(double_integrator(N=9), "acados", cache_dir=cache)
    assert other.folder != first.folder and other.rebuilt
    assert str(first.folder).startswith(str(cache))


def test_c_step_loop_matches_the_per_stage_path(cache):
    # The compiled loop (one C call per step) and the per-stage ctypes path set the same
    # data in the same order, so the iterates are bit for bit the same.
    d, x0, yref, yN, P = unicycle_case()
    fast = build_solver(d, "acados", cache_dir=cache)
    slow = build_solver(d, "acados", cache_dir=cache, options={"c_loop": False})
    assert fast.c_loop and not slow.c_loop
    for _ in range(6):
        sf, ss = fast.step(x0, yref, yN, P), slow.step(x0, yref, yN, P)
        assert sf.status == 0 and ss.status == 0
        np.testing.assert_array_equal(sf.X, ss.X)
        np.testing.assert_array_equal(sf.U, ss.U)
        x0 = sf.X[1] + 0.01
    # QP iterations come from acados' statistics table, the same on both paths, > 0
    assert fast.stats["iterations"] == slow.stats["iterations"]
    assert min(fast.stats["iterations"]) >= 1
    assert fast._qp_iterations() == fast._qp_iterations_table() == fast.stats["iterations"][-1]


def test_solver_options_are_baked_and_checked(cache):
    from hmas.errors import InvalidConfigError

    d = double_integrator(N=5)
    with pytest.raises(InvalidConfigError, match="accepted"):
        build_solver(d, "acados", cache_dir=cache, options={"qp_warm": 1})
    a = build_solver(d, "acados", cache_dir=cache)
    b = build_solver(d, "acados", cache_dir=cache, options={"qp_solver_warm_start": 1})
    assert a.folder != b.folder  # an option baked into the code gets its own folder
    c = build_solver(d, "acados", cache_dir=cache, options={"c_loop": False})
    assert c.folder == a.folder  # the step loop is not part of the generated code


def test_discrete_rk4_matches_acados_erk(cache):
    # Default integrator DISCRETE: CasADi's RK4 map and its Jacobian as acados' discrete
    # dynamics; acados' own ERK (4 stages, the same steps) integrates the same map, so the
    # iterates agree to rounding (observed ~1e-14 on the quadrotor).
    from hmas.errors import InvalidConfigError

    dq, xq, yr, yNq = quad_case([0.5, -0.3, 2.0], 1.0)
    disc = build_solver(dq, "acados", cache_dir=cache)
    erk = build_solver(dq, "acados", cache_dir=cache, options={"integrator": "ERK"})
    assert disc.folder != erk.folder
    for _ in range(5):
        sd, se = disc.step(xq, yr, yNq), erk.step(xq, yr, yNq)
        assert sd.status == 0 and se.status == 0
        np.testing.assert_allclose(sd.X, se.X, atol=1e-10)
        np.testing.assert_allclose(sd.U, se.U, atol=1e-10)
        xq = sd.X[1]
    with pytest.raises(InvalidConfigError, match="DISCRETE, ERK"):
        build_solver(dq, "acados", cache_dir=cache, options={"integrator": "IRK"})


def test_qp_at_its_iteration_limit_falls_back_like_casadi(cache):
    # SQP_RTI reports success when HPIPM stops at qp_solver_iter_max; hmas counts that QP as
    # not solved (fallback), as the casadi backend does with HPIPM's max-iteration status.
    # A cold first QP of the rate quadrotor needs more than 2 interior-point iterations.
    dq, xq, yr, yNq = quad_case([0.5, -0.3, 2.0], 1.0)
    a = build_solver(dq, "acados", cache_dir=cache, options={"qp_solver_iter_max": 2})
    c = build_solver(dq, "casadi", options={"hpipm": {"iter_max": 2}})
    sa, sc = a.step(xq, yr, yNq), c.step(xq, yr, yNq)
    assert sa.fallback and sc.fallback
    assert "iteration" in sa.message and a.stats["iterations"][-1] == 2
    assert a.stats["fallbacks"] == c.stats["fallbacks"] == 1
    full = build_solver(dq, "acados", cache_dir=cache)
    ok = full.step(xq, yr, yNq)
    assert not ok.fallback and 2 < full.stats["iterations"][-1] < 50


def _steps(solver, x0, yref, yN, P, n, drift):
    out = []
    for _ in range(n):
        s = solver.step(x0, yref, yN, P)
        out.append(s)
        x0 = s.X[1] + drift
    return out


def test_partial_condensing_bypass_gives_the_same_bits(cache):
    # With qp_solver_cond_N = N acados' partial condensing only copies the x0-reduced QP
    # into a second QP of the same dimensions; the bypass hands HPIPM the reduced QP itself.
    # It changes no operation on the numbers, so every iterate and QP iteration count is
    # the same bits as acados' own path. Cases: parameters (unicycle), active input and state
    # bounds (double integrator with a velocity bound), a cold start with many HPIPM
    # iterations (rate quadrotor), and a QP stopped at its iteration limit (fallback).
    d, x0, yref, yN, P = unicycle_case()
    di = double_integrator(N=12, umax=0.4, vmax=0.3)
    dq, xq, yr, yNq = quad_case([0.5, -0.3, 2.0], 1.0)
    cases = ((d, x0, yref, yN, P, 0.01, {}),
             (di, np.array([2.0, 0.0]), np.zeros((di.N, di.ny)), np.zeros(di.ny_terminal),
              None, 0.0, {}),
             (dq, xq, yr, yNq, None, 0.001, {}),
             (dq, xq, yr, yNq, None, 0.001, {"qp_solver_iter_max": 3}))
    off = {"skip_pcond": False}
    for desc, x, Y, YN, PP, drift, extra in cases:
        fast = build_solver(desc, "acados", cache_dir=cache, options=extra or None)
        plain = build_solver(desc, "acados", cache_dir=cache, options={**off, **extra})
        assert fast.pcond_skipped and fast.pcond_skip_code == 1
        assert not plain.pcond_skipped and plain.pcond_skip_code == 0
        assert fast.folder == plain.folder  # not part of the generated code
        runs = [_steps(s, x, Y, YN, PP, 8, drift) for s in (fast, plain)]
        for sa, sb in zip(*runs):
            assert sa.status == sb.status
            assert extra or sa.status == 0
            np.testing.assert_array_equal(sa.X, sb.X)
            np.testing.assert_array_equal(sa.U, sb.U)
        assert fast.stats["iterations"] == plain.stats["iterations"]
        if extra:  # the capped QPs fell back (the cold first one at least)
            assert fast.stats["fallbacks"] == plain.stats["fallbacks"] >= 1
        if desc is di:  # the bounds were active (else this case would be unconstrained)
            assert np.abs(runs[0][0].U).max() > 0.4 - 1e-6
            assert np.abs(runs[0][-1].X[:, 1]).max() > 0.3 - 1e-6
    # partial condensing into fewer blocks is a different QP: no bypass
    cond = build_solver(di, "acados", cache_dir=cache, options={"qp_solver_cond_N": 4})
    assert not cond.pcond_skipped and cond.pcond_skip_code == 0


def test_timing_helper_reports_acados_timers():
    from hmas.control.nmpc.timing import ACADOS_TIMERS, step_times

    d = double_integrator(N=10)
    r = step_times(d, "acados", [1.0, 0.0], np.zeros((10, 3)), np.zeros(2), steps=12,
                   warmup=2)
    assert r.backend == "acados" and r.fallbacks == 0
    assert set(r.acados_ms) == set(ACADOS_TIMERS)
    t = r.acados_ms
    assert t["time_lin"] > 0 and t["time_qp_solver_call"] > 0
    # the parts are timed inside the total (medians of each, so compare with some slack)
    assert t["time_qp_solver_call"] <= t["time_qp"] <= t["time_tot"] * 1.5
    assert t["time_lin"] <= t["time_tot"] * 1.5
    c = step_times(d, "casadi", [1.0, 0.0], np.zeros((10, 3)), np.zeros(2), steps=5,
                   warmup=1)
    assert c.acados_ms is None


@pytest.mark.parametrize("text", ["{skip_pcond: false}", "[1]", "3"])
def test_timing_helper_rejects_acados_options_that_are_not_a_json_object(text):
    from hmas.control.nmpc.timing import main
    from hmas.errors import InvalidConfigError

    with pytest.raises(InvalidConfigError, match="--acados-options"):
        main(["--acados-options", text, "--backends", "acados", "--steps", "1"])


def test_the_acados_shortcuts_refuse_an_acados_they_were_not_checked_against(tmp_path):
    # the bypass relies on what one acados version's condensing functions do: another version
    # (or an unreadable one) keeps acados' own path instead of compiling against its headers
    from hmas.control.nmpc._acados_loop import VERIFIED_ACADOS, load_pcond_skip
    from hmas.control.nmpc.acados_backend import _acados_version, acados_paths

    install = acados_paths()["install"]
    for version in ("0.2.2.post91", "0.2.3", "unknown"):
        assert version not in VERIFIED_ACADOS
        assert load_pcond_skip(tmp_path, install, version, "hmas_skip_pcond") is None
    assert not list(tmp_path.rglob("*.so"))  # nothing was compiled for them
    if _acados_version() in VERIFIED_ACADOS:
        assert load_pcond_skip(tmp_path, install, _acados_version(), "hmas_skip_pcond")


def test_acados_clear_guess_barrier(cache):
    # The clear-guess rule (hmas.control.nmpc.barrier): near hover the guess is clear of
    # the thrust and rate bounds, the QPs start from qp_mu0_clear, give the solution of
    # the default start to HPIPM's tolerance (1e-6) in fewer IPM iterations; a failed
    # clear-start QP is solved again from qp_mu0 instead of falling back.
    d, x0, yref, yN = quad_case([0.3, -0.2, 2.0], 1.8)
    on = build_solver(d, "acados", cache_dir=cache)
    off = build_solver(d, "acados", cache_dir=cache, options={"qp_mu0_clear": None})
    assert on.folder == off.folder  # run-time settings: the same generated solver
    for _ in range(8):
        s_on, s_off = on.step(x0, yref, yN), off.step(x0, yref, yN)
        assert s_on.status == 0 and s_off.status == 0
        np.testing.assert_allclose(s_on.U, s_off.U, atol=1e-6)
    assert on.stats["clear_qps"] >= 6 and off.stats["clear_qps"] == 0
    assert sum(on.stats["iterations"]) < sum(off.stats["iterations"])

    real = on._run
    calls = []

    def first_fails(*args):
        calls.append(on._mu0_now)
        status, iters, X, U = real(*args)
        return (4, iters, X, U) if len(calls) == 1 else (status, iters, X, U)

    on._run = first_fails
    s = on.step(x0, yref, yN)
    assert s.status == 0 and not s.fallback
    assert calls == [on._rule.mu0_clear, on._mu0]
    assert on.stats["clear_retries"] == 1


def test_acados_bad_barrier_options(cache):
    from hmas.errors import InvalidConfigError

    d = double_integrator()
    for opts in ({"qp_mu0": 0}, {"qp_mu0_clear": float("nan")}, {"clear_margin": 0.7}):
        with pytest.raises(InvalidConfigError):
            build_solver(d, "acados", cache_dir=cache, options=opts)
