"""Flop counts of the QP of one NMPC step (hmas.control.nmpc.flops)."""

from __future__ import annotations

import pytest

from hmas.control.nmpc.flops import (
    qp_flops_per_iteration,
    riccati_flops,
    stage_riccati_flops,
    step_flop_summary,
)
from hmas.errors import InvalidInputError


def test_stage_count_by_hand():
    # nx = 2, nu = 1, m = 2: n = 3; trmm 4*3 = 12, syrk 2*9 = 18, potrf 27/3 = 9,
    # two substitutions 2 * (4*2*3 + 2*9) = 84
    assert stage_riccati_flops(2, 1, 2) == pytest.approx(12 + 18 + 9 + 84)
    assert stage_riccati_flops(2, 1, 2, substitutions=0) == pytest.approx(39)


def test_horizon_sum_and_first_stage_convention():
    nx, nu, N = 21, 8, 30
    stage = stage_riccati_flops(nx, nu, nx)
    terminal = nx**3 / 3 + 2 * 2 * nx * nx
    assert riccati_flops(nx, nu, N) == pytest.approx(N * stage + terminal)
    eliminated = riccati_flops(nx, nu, N, nx0=0)
    assert eliminated == pytest.approx((N - 1) * stage + stage_riccati_flops(0, nu, nx)
                                       + terminal)
    assert qp_flops_per_iteration(nx, nu, N, "acados") == riccati_flops(nx, nu, N)
    assert qp_flops_per_iteration(nx, nu, N, "casadi") == eliminated
    # linear in N, cubic in the stage size
    assert riccati_flops(nx, nu, 60) - riccati_flops(nx, nu, 30) == pytest.approx(30 * stage)
    assert riccati_flops(2 * nx, 2 * nu, N) / riccati_flops(nx, nu, N) > 6


def test_summary_and_bad_input():
    s = step_flop_summary([1.0, 2.0, 3.0], [3, 4, 5], 1e6)
    assert s == {"qp_iter": 4.0, "mflop_qp": 4.0, "gflop_s": 2.0}
    c = step_flop_summary([1.0, 2.0, 3.0], [3, 4, 5], 1e6, cpu_ms=[0.5, 1.0, 4.0])
    assert c["cpu_ms"] == 1.0 and c["gflop_s_cpu"] == 4.0 and c["gflop_s"] == 2.0
    assert step_flop_summary([], [], 1e6)["gflop_s"] is None
    with pytest.raises(InvalidInputError, match="N >= 1"):
        riccati_flops(3, 1, 0)
    with pytest.raises(InvalidInputError, match="acados"):
        qp_flops_per_iteration(3, 1, 5, "ipopt")


def test_nmpc_bench_row_reports_its_flops():
    from hmas.bench.harness import run_benchmarks

    rep = run_benchmarks(only=["nmpc_landing_N50_casadi"], quick=True)
    row = next(r for r in rep["benchmarks"] if r["name"] == "nmpc_landing_N50_casadi")
    extra = row["extra"]
    assert extra["qp_iter"] >= 1
    per_iter = qp_flops_per_iteration(10, 4, 50, "casadi")
    assert extra["mflop_qp"] == pytest.approx(per_iter * extra["qp_iter"] / 1e6, rel=1e-2)
    assert extra["gflop_s"] > 0 and extra["gflop_s_cpu"] > 0 and extra["cpu_ms"] > 0


def test_matmul_peak_row_runs_single_threaded():
    from hmas.bench.harness import run_benchmarks

    rep = run_benchmarks(only=["matmul_peak_gflops_1thread"], quick=True)
    row = rep["benchmarks"][0]
    assert row["name"] == "matmul_peak_gflops_1thread" and row["unit"] == "GFLOP/s"
    assert row["median"] > 0 and row["extra"] == {"n": 1024, "threads": 1}
