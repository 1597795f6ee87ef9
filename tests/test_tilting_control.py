"""Tilting-quadrotor control: OCP, plant + PIDs, closed loops (short), fault survival.

Closed-loop tests are short (a few seconds of simulated flight) and check thesis claims
qualitatively with stated margins; the full tables are produced by ``hmas reproduce tilting``.
"""

import numpy as np
import pytest

pytest.importorskip("casadi")

from hmas.control.tilting import (  # noqa: E402
    TABLE_4_4_LIMITS,
    TiltingPlant,
    actuator_limits,
    fl_potential_gradient,
    nmpc_references,
    tilting_ocp,
    trajectory,
)
from hmas.errors import InvalidConfigError  # noqa: E402
from hmas.models.tilting import AUTHORS_REPO_WEIGHTS, get_params  # noqa: E402
from hmas.sim.systems.tilting import SimConfig, simulate  # noqa: E402

P = get_params("authors_code")


def _backend_ok():
    try:
        from hmas.control.nmpc import build_solver  # noqa: F401
    except ImportError:
        return False
    return True


needs_solver = pytest.mark.skipif(not _backend_ok(), reason="NMPC backends not available")


def test_ocp_description_matches_table_4_3_and_bounds():
    d = tilting_ocp(P, N=30)
    assert (d.nx, d.nu, d.ny, d.ny_terminal, d.N, d.Ts) == (21, 8, 28, 20, 30, 0.01)
    W = np.diag(d.W)
    # order: p, q, v, ω, α, w̄, w̄̇, α̇ (Table 4.3)
    assert np.allclose(W[0:3], 5.0) and np.allclose(W[3:6], 1.0)
    assert np.allclose(W[6:9], 0.5) and np.allclose(W[9:12], 10.0)
    assert np.allclose(W[12:16], 1e-2) and np.allclose(W[16:20], 1e-3)
    assert np.allclose(W[20:24], 1e-1) and np.allclose(W[24:28], 1e-3)
    assert np.allclose(np.diag(d.W_terminal), W[:20])
    assert np.allclose(d.ubu, [10] * 4 + [6] * 4)
    assert np.allclose(d.lbx[4:], 0.01) and np.allclose(d.ubx[:4], np.pi / 3)
    Wa = np.diag(tilting_ocp(P, weights=AUTHORS_REPO_WEIGHTS).W)
    assert np.allclose(Wa[0:3], 50.0) and np.allclose(Wa[3:], W[3:])  # authors' repository


def test_references_follow_section_4_4_3():
    tr = trajectory(2)
    t = np.arange(31) * 0.01 + 1.0
    d = tr.derivatives(t, 1)
    Y, YN, Pq = nmpc_references(d[0], d[1])
    assert Y.shape == (30, 28) and YN.shape == (20,) and Pq.shape == (31, 4)
    assert np.allclose(Y[:, 0:3], d[0][:-1]) and np.allclose(Y[:, 6:9], d[1][:-1])
    assert np.all(Y[:, 12:] == 0) and np.all(Y[:, 3:6] == 0)
    assert np.allclose(Pq, [1, 0, 0, 0])


def test_trajectories_start_at_rest_and_match_table_4_4():
    for tid in range(1, 7):
        tr = trajectory(tid)
        d = tr.derivatives([0.0], 2)[:, 0]
        assert np.abs(d).max() < 1e-12
        v, a = tr.peak_speed_accel()
        th_v, th_a = TABLE_4_4_LIMITS[tid]
        # Table 4.4 prints one decimal (two for 6.45): rounding allows ±0.05, plus slack
        assert abs(v - th_v) < 0.06 and abs(a - th_a) < 0.06
    with pytest.raises(InvalidConfigError):
        trajectory(7)


def test_plant_with_pids_holds_hover():
    plant = TiltingPlant(P)
    x0 = plant.x.copy()
    for _ in range(100):  # 1 s
        x = plant.advance(np.zeros(4), x0[21:25])
    assert np.abs(x - x0).max() < 1e-9


def test_spin_pid_tracks_a_step_in_reference():
    plant = TiltingPlant(P)
    w_r = plant.x[21:25] * 1.05
    for _ in range(30):  # 0.3 s
        x = plant.advance(np.zeros(4), w_r)
    assert np.allclose(x[21:25], w_r, rtol=2e-3)


def test_actuator_limits():
    x = P.hover_state()
    x[13] = P.alpha_max + 0.01
    ad, w = actuator_limits([10, -10, 1, 0], [1e5, 1, -1e5, -1], x, P)
    assert np.allclose(ad, [0, -6, 1, 0])
    assert np.allclose(w, [P.w_max, P.w_min, -P.w_max, -P.w_min])


def test_fl_potential_is_a_barrier_with_minimum_at_rest():
    u_min, u_rest, u_max = 1e2, 3.6e5, 1.1e6
    g = fl_potential_gradient(np.array([u_min * 1.5, u_rest, 0.5 * (u_rest + u_max),
                                        0.99 * u_max]), u_min, u_rest, u_max)
    assert g[0] < 0 and g[1] == pytest.approx(0.0, abs=1e-9) and 0 < g[2] < g[3]


@needs_solver
def test_nmpc_tracks_trajectory_1_within_a_few_cm():
    """Table 4.4: NMPC ê_p = 1.5 cm on trajectory 1; we require < 5 cm on a 4 s run with the
    error averaged over [2, 4] s (the smoothing transient is part of the window)."""
    r = simulate(trajectory(1), P, P, SimConfig(controller="NMPC", duration=4.0, t_start=2.0))
    m = r.metrics
    assert not m["diverged"]
    assert m["e_p_cm"] < 5.0
    assert m["e_theta_mrad"] < 60.0
    assert m["fallbacks"] == 0
    assert m["solve_ms_median"] is not None


def test_fl_tracks_trajectory_1():
    """Table 4.4: FL ê_p = 0.9 cm on trajectory 1; require < 5 cm (FL at 10 ms for speed)."""
    r = simulate(trajectory(1), P, P, SimConfig(controller="FL", duration=4.0, t_start=2.0,
                                                fl_period=0.01))
    assert not r.metrics["diverged"]
    assert r.metrics["e_p_cm"] < 5.0


@needs_solver
def test_injected_solver_faults_are_survived_and_counted():
    cfg = SimConfig(controller="NMPC", duration=2.0, t_start=1.0, fault_at_step=50,
                    fault_count=5)
    r = simulate(trajectory(1), P, P, cfg)
    assert r.metrics["fallbacks"] == 5
    assert not r.metrics["diverged"]
    assert r.metrics["e_p_cm"] < 10.0


def test_fl_loses_trajectory_3():
    """Table 4.4: FL does not track trajectory 3 ('-')."""
    r = simulate(trajectory(3), P, P, SimConfig(controller="FL", duration=6.0, t_start=3.0,
                                                fl_period=0.01))
    assert r.metrics["diverged"]


def test_sim_config_validation():
    with pytest.raises(InvalidConfigError):
        SimConfig(controller="LQR")
    with pytest.raises(InvalidConfigError):
        SimConfig(duration=1.0, t_start=2.0)
    with pytest.raises(InvalidConfigError):
        SimConfig(weights="mine")


def _acados_ok():
    try:
        from hmas.control.nmpc import available_backends

        return available_backends().get("acados") == "ok"
    except Exception:  # noqa: BLE001
        return False


@pytest.mark.skipif(not _acados_ok(), reason="acados backend not available here")
def test_acados_and_casadi_give_the_same_first_control():
    """Same OCP, same warm start, one RTI step each: the two Gauss-Newton RTI backends solve
    the same QP, so the first controls agree to QP tolerance (1e-5 rad/s, 1e-4 rad/s)."""
    from hmas.control.tilting import TiltingNmpc

    x = P.hover_state()
    Y, YN, Pq = nmpc_references(np.tile([0.05, 0.0, 0.0], (31, 1)), np.zeros((31, 3)))
    out = []
    for backend in ("casadi", "acados"):
        c = TiltingNmpc(P, backend=backend)
        c.reset(x)
        out.append(c.control(x, Y, YN, Pq))
    assert np.abs(out[0][0] - out[1][0]).max() < 1e-5
    assert np.abs(out[0][1] - out[1][1]).max() < 1e-4


@pytest.mark.parametrize("backend,acados_ok,want", [
    ("casadi", True, ("casadi", True)),     # asked for casadi: compiled QP data
    ("auto", False, ("casadi", True)),      # auto without acados resolves to casadi here
    ("auto", True, ("auto", False)),        # auto with acados: acados, no casadi option
    ("acados", False, ("acados", False)),
])
def test_casadi_codegen_reaches_only_the_casadi_solver(monkeypatch, backend, acados_ok, want):
    import hmas.control.nmpc as nmpc

    seen = []
    monkeypatch.setattr(nmpc, "_acados_usable", lambda: (acados_ok, ""))
    monkeypatch.setattr(nmpc, "build_solver", lambda desc, backend, options=None:
                        seen.append((backend, bool((options or {}).get("codegen")))))
    from hmas.control.tilting.nmpc import TiltingNmpc

    TiltingNmpc(P, N=5, backend=backend, casadi_codegen=True)
    assert seen == [want]


@pytest.mark.slow
def test_casadi_codegen_gives_the_same_bits_in_closed_loop():
    # the compiled QP data is the VM's arithmetic (the golden tilting run uses it)
    a = simulate(trajectory(1), P, P, SimConfig(duration=0.5, t_start=0.1, backend="casadi"))
    b = simulate(trajectory(1), P, P, SimConfig(duration=0.5, t_start=0.1, backend="casadi",
                                                codegen=True))
    assert np.array_equal(a.x, b.x)
