"""The one integrator module: rk4_step / euler_step on arrays, and the same steps traced onto
Python float lists (on_lists), which the quadrotor plant uses."""

from __future__ import annotations

import numpy as np

from hmas.models.integrators import euler_step, on_lists, rk4_step


def _f_list(x, u, p):
    a, b, c = x
    return [b * u[0] - 0.3 * a, -a * c + p, np.sin(a) * b - c * c]


def _f_array(x, u, p):
    return np.array(_f_list(x.tolist(), u, p))


def test_on_lists_gives_the_array_step_bit_for_bit():
    rng = np.random.default_rng(0)
    for step in (rk4_step, euler_step):
        g = on_lists(step)
        for _ in range(200):
            x = rng.standard_normal(3) * 10.0 ** rng.uniform(-3, 3, 3)
            u, p, dt = (float(rng.uniform(-2, 2)),), float(rng.uniform(-1, 1)), \
                float(rng.uniform(1e-4, 0.1))
            ref = step(_f_array, x, u, p, dt)
            got = g(_f_list, x.tolist(), u, p, dt)
            assert isinstance(got, list)
            assert np.array_equal(np.array(got), ref)


def test_on_lists_writes_the_rk4_tableau_once():
    """The traced step calls f four times and combines the stages as rk4_step does."""
    calls = []

    def f(x, u, p):
        calls.append(list(x))
        return [1.0 for _ in x]

    out = on_lists(rk4_step)(f, [0.0, 1.0], None, None, 0.1)
    assert len(calls) == 4
    assert calls[1] == [0.05, 1.05] and calls[3] == [0.1, 1.1]
    assert out == [0.0 + (0.1 / 6.0) * (((1.0 + 2.0) + 2.0) + 1.0),
                   1.0 + (0.1 / 6.0) * (((1.0 + 2.0) + 2.0) + 1.0)]


def test_quadrotor_step_is_rk4_step_on_the_dynamics():
    """quadrotor_step (traced RK4 on floats, mixer once per step) equals rk4_step on
    quadrotor_dynamics bit for bit (without the quaternion renormalisation)."""
    from hmas.models.quadrotor import iris, quadrotor_dynamics, quadrotor_step

    p = iris()
    rng = np.random.default_rng(1)
    for _ in range(50):
        x = np.concatenate([rng.standard_normal(6), rng.standard_normal(4),
                            rng.standard_normal(3)])
        x[6:10] /= np.linalg.norm(x[6:10])
        w2 = p.mixer_inv @ np.array([p.mass * 9.81 * rng.uniform(0.5, 1.5),
                                     *rng.uniform(-0.05, 0.05, 3)])
        ref = rk4_step(quadrotor_dynamics, x, w2, p, 0.01)
        got = quadrotor_step(x, w2, p, 0.01, normalize=False)
        assert np.array_equal(got, ref)
        assert np.array_equal(quadrotor_step(x, None, p, 0.01, wrench=p.mixer @ w2,
                                             normalize=False), ref)
