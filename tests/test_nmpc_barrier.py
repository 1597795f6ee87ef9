"""The clear-guess barrier start of the RTI QPs (hmas.control.nmpc.barrier, issue 18).

The rule's geometry, its option checks, and on the CasADi backend (the acados twin is in
tests/test_nmpc_acados.py): the same QP solution with and without it, the counters, and the
re-solve from the default barrier when the small one fails.
"""

from __future__ import annotations

import numpy as np
import pytest

from hmas.control.nmpc.barrier import (
    CLEAR_MARGIN,
    MU0_CLEAR,
    ClearGuessRule,
    clear_thresholds,
)
from hmas.errors import InvalidConfigError

ca = pytest.importorskip("casadi")

from hmas.control.nmpc import build_solver  # noqa: E402
from hmas.control.nmpc.examples import rate_quadrotor, rate_quadrotor_reference  # noqa: E402


def test_thresholds_inside_each_finite_bound():
    lo, hi = clear_thresholds(np.array([0.0, -np.inf, -2.0]), np.array([10.0, 1.0, np.inf]),
                              0.1)
    np.testing.assert_array_equal(lo, [1.0, -np.inf, -1.9])
    np.testing.assert_array_equal(hi, [9.0, 0.9, np.inf])


def test_clear_needs_every_entry_inside_the_margin():
    rule = ClearGuessRule(1e-3, 0.1)
    lbu, ubu = np.array([-1.0, 0.0]), np.array([1.0, 10.0])
    lbx, ubx = np.array([0.0]), np.array([1.0])
    U = np.array([[0.0, 5.0], [0.5, 2.0]])
    Xb = np.array([[0.5], [0.2]])
    assert rule.clear(U, Xb, lbu, ubu, lbx, ubx)
    for bad_u, bad_x in (((0, 0), None), ((1, 1), None), (None, (1, 0))):
        U2, X2 = U.copy(), Xb.copy()
        if bad_u:
            U2[bad_u] = 0.85 if bad_u == (0, 0) else 0.95  # 0.85 > 1 - 0.1*2; 0.95 < 0 + 1
        if bad_x:
            X2[bad_x] = 0.05
        assert not rule.clear(U2, X2, lbu, ubu, lbx, ubx), (bad_u, bad_x)


def test_thresholds_follow_replaced_bounds():
    rule = ClearGuessRule(1e-3, 0.1)
    U, Xb = np.array([[0.5]]), np.zeros((1, 0))
    empty = np.zeros(0)
    assert rule.clear(U, Xb, np.array([0.0]), np.array([1.0]), empty, empty)
    # a new (tighter) bound array is seen even though the first thresholds were cached
    assert not rule.clear(U, Xb, np.array([0.0]), np.array([0.52]), empty, empty)


@pytest.mark.parametrize("kwargs", [
    {"mu0_clear": 0.0}, {"mu0_clear": -1.0}, {"mu0_clear": float("nan")},
    {"mu0_clear": "small"}, {"margin": 0.0}, {"margin": 0.5}, {"margin": float("inf")},
])
def test_bad_rule_options_are_typed_errors(kwargs):
    with pytest.raises(InvalidConfigError):
        ClearGuessRule(**kwargs)


def test_defaults_and_off_switch():
    assert ClearGuessRule().mu0_clear == MU0_CLEAR and ClearGuessRule().margin == CLEAR_MARGIN
    assert ClearGuessRule(None).mu0_clear is None


def _hover_case(N: int = 20):
    d = rate_quadrotor(N=N)
    yref, yN = rate_quadrotor_reference(d, [0.3, -0.2, 2.0])
    x0 = np.zeros(10)
    x0[2], x0[6] = 1.8, 1.0
    return d, x0, yref, yN


def test_casadi_same_solution_fewer_iterations():
    # rate_quadrotor near hover: thrust ~ 15 N inside [0, 30], rates ~ 0 inside ±3, so the
    # guess is clear after the first step and the small barrier start is used. The QP
    # solution is the same to HPIPM's tolerance (1e-6 on N and rad/s, as the acados/CasADi
    # agreement test), with fewer IPM iterations in total.
    d, x0, yref, yN = _hover_case()
    on = build_solver(d, "casadi")
    off = build_solver(d, "casadi", options={"qp_mu0_clear": None})
    for _ in range(8):
        s_on, s_off = on.step(x0, yref, yN), off.step(x0, yref, yN)
        assert s_on.status == 0 and s_off.status == 0
        np.testing.assert_allclose(s_on.U, s_off.U, atol=1e-6)
    assert on.stats["clear_qps"] >= 6 and off.stats["clear_qps"] == 0
    assert on.stats["clear_retries"] == 0
    assert sum(on.stats["iterations"]) < sum(off.stats["iterations"])


def test_casadi_failed_clear_qp_is_solved_again_from_the_default_barrier():
    d, x0, yref, yN = _hover_case()
    solver = build_solver(d, "casadi")
    solver.step(x0, yref, yN)  # the first guess (hover thrust 0) is not clear
    assert solver.stats["clear_qps"] == 0
    # a clear-barrier QP that cannot succeed (one IPM iteration allowed)
    qp_opts = {"N": d.N, "nx": [0] + [d.nx] * d.N, "nu": [d.nu] * d.N + [0],
               "ng": [0] * (d.N + 1), "inf": 1e4, "error_on_fail": False,
               "hpipm": {"mode": "speed_abs", "mu0": 1e-3, "iter_max": 1}}
    solver._qp_clear = ca.conic("broken", "hpipm", {"h": solver._qp_clear.sparsity_in("h"),
                                                    "a": solver._qp_clear.sparsity_in("a")},
                                qp_opts)
    ref = build_solver(d, "casadi", options={"qp_mu0_clear": None})
    ref.step(x0, yref, yN)
    s, r = solver.step(x0, yref, yN), ref.step(x0, yref, yN)
    assert s.status == 0 and not s.fallback
    assert solver.stats["clear_qps"] == 1 and solver.stats["clear_retries"] == 1
    np.testing.assert_allclose(s.U, r.U, atol=1e-9)


def test_casadi_rule_off_for_other_qp_solvers():
    if not ca.has_conic("qrqp"):
        pytest.skip("qrqp plugin missing")
    d, x0, yref, yN = _hover_case(N=10)
    solver = build_solver(d, "casadi", options={"qp_solver": "qrqp"})
    for _ in range(3):
        assert solver.step(x0, yref, yN).status == 0
    assert solver.stats["clear_qps"] == 0


def test_casadi_bad_rule_option_is_typed_error():
    d, *_ = _hover_case(N=5)
    with pytest.raises(InvalidConfigError, match="qp_mu0_clear"):
        build_solver(d, "casadi", options={"qp_mu0_clear": -1})
    with pytest.raises(InvalidConfigError, match="clear_margin"):
        build_solver(d, "casadi", options={"clear_margin": 2.0})


def test_ab_tool_flies_both_sides_on_the_same_problems(capsys):
    from hmas.bench.barrier_ab import format_row, main, run
    from hmas.errors import InvalidInputError

    r = run("casadi", N=10, traj=2, steps=70, warmup=50)
    assert r["backend"] == "casadi" and r["fallbacks"] == [0, 0]
    assert r["ratio_ci95"][0] <= r["ratio"] <= r["ratio_ci95"][1]
    assert 0.0 < r["clear_share"] <= 1.0
    # the same QPs: the first controls agree to the QP tolerance
    assert r["max_rel_du0"] < 1e-4
    assert "ratio" in format_row(r)
    with pytest.raises(InvalidInputError, match="steps"):
        run("casadi", N=10, steps=10, warmup=50)
    assert main(["--backend", "casadi", "--N", "10", "--steps", "5"]) == 2
    assert "error: steps" in capsys.readouterr().out


def test_tilting_sim_passes_nmpc_options():
    from hmas.errors import InvalidConfigError as ICE
    from hmas.sim.systems.tilting import SimConfig, fly

    with pytest.raises(ICE, match="nmpc_options"):
        SimConfig(nmpc_options=["qp_mu0_clear"])
    kw = {"duration": 0.3, "t_start": 0.1, "N": 10, "backend": "casadi"}
    on = fly(2, "NMPC", **kw)
    off = fly(2, "NMPC", nmpc_options={"qp_mu0_clear": None}, **kw)
    assert off.metrics["fallbacks"] == on.metrics["fallbacks"] == 0
    # the same QPs solved from two barrier starts: the errors agree to the QP tolerance
    assert off.metrics["e_p_cm"] == pytest.approx(on.metrics["e_p_cm"], rel=1e-6)
    with pytest.raises(ICE):
        fly(2, "NMPC", nmpc_options={"no_such_option": 1}, **kw)
