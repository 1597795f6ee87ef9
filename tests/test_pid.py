"""Discrete PID (hmas.control.pid): gains, filter, saturation, anti-windup, CasADi parity."""

import numpy as np
import pytest

from hmas.control.pid import Pid, PidConfig, pid_step
from hmas.errors import InvalidConfigError


def test_proportional_only_is_static_gain():
    cfg = PidConfig(P=2.0)
    u, i, f = pid_step(0.0, 0.0, 0.5, cfg)
    assert u == pytest.approx(1.0)
    assert i == 0.0 and f == 0.0


def test_integrator_accumulates_forward_euler():
    cfg = PidConfig(P=0.0, I=3.0, dt=0.01)
    pid = Pid(cfg)
    outs = [float(pid(np.array([1.0]))[0]) for _ in range(5)]
    # forward Euler: output at step k uses the integral of steps < k
    assert outs == pytest.approx([0.0, 0.03, 0.06, 0.09, 0.12])


def test_filtered_derivative_of_a_ramp_tends_to_D_times_slope():
    cfg = PidConfig(P=0.0, D=0.2, N_d=100.0, dt=1e-3)
    integ, filt, u = 0.0, 0.0, 0.0
    for k in range(2000):  # 2 s = 200 filter time constants
        u, integ, filt = pid_step(integ, filt, 0.5 * k * cfg.dt, cfg)
    assert u == pytest.approx(0.2 * 0.5, rel=1e-3)


def test_saturation_and_back_calculation_limit_windup():
    base = dict(P=1.0, I=10.0, dt=1e-3, u_min=-1.0, u_max=1.0)
    for K_b, bounded in ((0.0, False), (10.0, True)):
        pid = Pid(PidConfig(K_b=K_b, **base))
        for _ in range(3000):
            u = pid(np.array([5.0]))
        assert u[0] == pytest.approx(1.0)
        # with back-calculation the integrator settles where I e = K_b (u_raw - u_sat)
        if bounded:
            assert pid.integ[0] == pytest.approx(10.0 * 5.0 / 10.0 + 1.0 - 5.0, abs=0.05)
        else:
            assert pid.integ[0] > 100.0


def test_casadi_symbolic_step_matches_numeric():
    ca = pytest.importorskip("casadi")
    cfg = PidConfig(P=0.3, I=2.0, D=0.01, N_d=50.0, dt=1e-3, u_min=-0.2, u_max=0.2, K_b=5.0)
    e, i, f = ca.SX.sym("e"), ca.SX.sym("i"), ca.SX.sym("f")
    F = ca.Function("pid", [i, f, e], list(pid_step(i, f, e, cfg)))
    for args in ((0.1, -0.02, 0.5), (0.0, 0.0, -3.0), (-0.1, 0.3, 0.05)):
        num = pid_step(*args, cfg)
        sym = [float(v) for v in F(*args)]
        assert sym == pytest.approx([float(v) for v in num], rel=1e-12, abs=1e-15)


def test_invalid_configs_are_rejected():
    with pytest.raises(InvalidConfigError):
        PidConfig(P=1.0, dt=0.0)
    with pytest.raises(InvalidConfigError):
        PidConfig(P=1.0, D=1.0, N_d=3000.0, dt=1e-3)  # forward-Euler filter unstable
    with pytest.raises(InvalidConfigError):
        PidConfig(P=1.0, u_min=1.0, u_max=-1.0)
