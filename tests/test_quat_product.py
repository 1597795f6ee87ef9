"""quat_product: the one Hamilton-product formula behind quat_multiply, the MA PIDs and the
compiled FL front (floats, batches of components, CasADi scalars)."""

import numpy as np

from hmas.geometry import quat_multiply, quat_product


def test_floats_and_batches_give_quat_multiply_bits():
    rng = np.random.default_rng(3)
    p, q = rng.normal(size=(200, 4)), rng.normal(size=(200, 4))
    batch = np.stack(quat_product(p.T, q.T), axis=-1)
    assert batch.tobytes() == quat_multiply(p, q).tobytes()
    one = np.array(quat_product(p[7].tolist(), q[7].tolist()))
    assert one.tobytes() == quat_multiply(p[7], q[7]).tobytes()
    i, j = (0.0, 1.0, 0.0, 0.0), (0.0, 0.0, 1.0, 0.0)
    assert quat_product(i, j) == (0.0, 0.0, 0.0, 1.0)  # i j = k
    assert quat_product(j, i) == (0.0, 0.0, 0.0, -1.0)


def test_casadi_scalars():
    import pytest

    ca = pytest.importorskip("casadi")
    p, q = ca.SX.sym("p", 4), ca.SX.sym("q", 4)
    f = ca.Function("f", [p, q], [ca.vertcat(*quat_product([p[k] for k in range(4)],
                                                            [q[k] for k in range(4)]))])
    a, b = np.array([0.3, -0.1, 0.7, 0.2]), np.array([-0.5, 0.4, 0.1, 0.9])
    assert np.array_equal(np.asarray(f(a, b)).reshape(-1), quat_multiply(a, b))
