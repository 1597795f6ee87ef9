"""The allocation matrix of the tilting quadrotor without per-call matrix products (issue 18).

:func:`hmas.models.tilting.allocation.allocation_matrix` computes ``z_i = Rz(β_i) Rx(α_i) e3``
in closed form and the columns with scalar products instead of ``np.cross``. The reference
below is the implementation it replaced (two 3x3 products and ``np.cross`` per rotor); the
results must have the same bytes, signed zeros included, and the allocation study built on
them (SLSQP over ``F(α)``) the same iterates.
"""

import json
import math

import numpy as np
import pytest

from hmas.errors import InvalidInputError
from hmas.models.tilting import allocation
from hmas.models.tilting.params import get_params

SETS = ("authors_code", "thesis_text")
SPECIAL = (0.0, -0.0, 5e-324, -5e-324, 1e-320, 1e-160, -1e-160, math.pi / 2, -math.pi / 2,
           math.pi, 1.04, -math.pi / 3)


def _ref_rz(b):
    c, s = math.cos(b), math.sin(b)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _ref_rx(a):
    c, s = math.cos(a), math.sin(a)
    return np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])


def _ref_columns(z, P, sigma, params):
    JBinv = 1.0 / np.asarray(params.J_B)
    F = np.zeros((6, z.shape[0]))
    for i in range(z.shape[0]):
        F[0:3, i] = params.k_t / params.m_b * z[i]
        F[3:6, i] = JBinv * (params.k_t * np.cross(P[i], z[i]) - sigma[i] * params.k_m * z[i])
    return F


def reference_matrix(alpha, params):
    """The replaced ``allocation_matrix``: matrix products and ``np.cross``."""
    alpha = np.asarray(alpha, dtype=float).reshape(-1)
    z = np.stack([_ref_rz(params.beta[i]) @ _ref_rx(alpha[i]) @ np.array([0.0, 0.0, 1.0])
                  for i in range(4)])
    return _ref_columns(z, params.P, params.sigma, params)


def reference_hexarotor(gamma, params):
    L = float(np.linalg.norm(params.P[0]))
    z, P, sig = [], [], []
    for k in range(6):
        b = k * math.pi / 3
        P.append(L * np.array([math.cos(b), math.sin(b), 0.0]))
        z.append(_ref_rz(b) @ _ref_rx(gamma * (-1) ** k) @ np.array([0.0, 0.0, 1.0]))
        sig.append((-1) ** k)
    return _ref_columns(np.stack(z), np.stack(P), sig, params)


def _tilts(rng, n):
    out = [rng.uniform(-1.2, 1.2, 4) for _ in range(n)]
    out += [rng.choice(SPECIAL, 4) for _ in range(n // 10)]
    out += [np.where(rng.random(4) < 0.5, rng.choice(SPECIAL, 4), rng.uniform(-3.5, 3.5, 4))
            for _ in range(n // 10)]
    return out


@pytest.mark.parametrize("name", SETS)
def test_allocation_matrix_same_bytes_as_the_matrix_products(name):
    p = get_params(name)
    rng = np.random.default_rng(18)
    for a in _tilts(rng, 1500):
        got, want = allocation.allocation_matrix(a, p), reference_matrix(a, p)
        assert got.dtype == want.dtype and got.flags.c_contiguous
        assert got.tobytes() == want.tobytes(), a


def test_signed_zeros_follow_the_matrix_products():
    """α = ±0 gives exact zeros in ``z``; their signs are those of the replaced products."""
    p = get_params("authors_code")
    for a in ([0.0] * 4, [-0.0] * 4, [0.0, -0.0, 5e-324, -5e-324]):
        got, want = allocation.allocation_matrix(a, p), reference_matrix(a, p)
        assert np.signbit(got).tolist() == np.signbit(want).tolist()
        assert got.tobytes() == want.tobytes()


@pytest.mark.parametrize("name", SETS)
def test_hexarotor_same_bytes(name):
    p = get_params(name)
    gammas = np.r_[0.0, -0.0, np.radians([10.0, 20.0, 30.0, 40.0]),
                   np.random.default_rng(3).uniform(-1.0, 1.0, 40)]
    for g in gammas:
        assert allocation.hexarotor_allocation(g, p).tobytes() == \
            reference_hexarotor(g, p).tobytes(), g


def test_min_effort_tilt_same_iterates_as_with_the_reference_matrix(monkeypatch):
    """The SLSQP problem sees the same constraint values: same solution bits."""
    p = get_params("authors_code")
    phi = math.pi / 9
    a_t = p.g * np.array([0.0, math.sin(phi), math.cos(phi)])
    fast = allocation.min_effort_tilt(a_t, np.zeros(3), p, starts=2)
    monkeypatch.setattr(allocation, "_quad_matrix", lambda alpha, consts:
                        reference_matrix(alpha, p))
    ref = allocation.min_effort_tilt(a_t, np.zeros(3), p, starts=2)
    assert fast.alpha.tobytes() == ref.alpha.tobytes()
    assert fast.wbar.tobytes() == ref.wbar.tobytes()
    assert (fast.effort, fast.residual, fast.feasible) == (ref.effort, ref.residual,
                                                           ref.feasible)
    assert fast.feasible


@pytest.mark.parametrize("bad", [[0.1, 0.2, 0.3], [0.0, 0.0, 0.0, 0.0, 0.0],
                                 [0.0, math.nan, 0.0, 0.0], [math.inf, 0.0, 0.0, 0.0]])
def test_bad_tilts_are_typed(bad):
    with pytest.raises(InvalidInputError, match="alpha"):
        allocation.allocation_matrix(bad, get_params("authors_code"))


@pytest.mark.slow
def test_study_same_numbers_as_with_the_reference_matrices(monkeypatch):
    """``compare_platforms`` (14 SLSQP problems, the LPs of five hexarotors) with the fast and
    with the replaced matrices, every float compared by its repr.

    Both in this process: SLSQP's iterates depend on the BLAS thread count (a campaign worker
    pinned to one thread gives other last digits than an unpinned process), not on the matrix
    code."""
    p = get_params("authors_code")
    fast = allocation.compare_platforms(p)
    monkeypatch.setattr(allocation, "_quad_matrix", lambda alpha, consts:
                        reference_matrix(alpha, p))
    monkeypatch.setattr(allocation, "hexarotor_allocation", reference_hexarotor)
    ref = allocation.compare_platforms(p)
    assert json.dumps(fast, sort_keys=True) == json.dumps(ref, sort_keys=True)
