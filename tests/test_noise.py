"""Bearing perturbation models of §3.2 ((3.4)-(3.7)) in ``hmas.geometry.noise``.

Statistical tests use a fixed seed, so they are deterministic; the stated significance is
what the test would have for a fresh seed: a Kolmogorov-Smirnov test at α = 0.001 rejects a
correct sampler once in a thousand seeds, and mean/covariance checks at 5 standard errors
essentially never. A broken model (wrong scale, a missing projection, the additive model in
place of the exponential one) fails them by a wide margin (checked below).
"""

from __future__ import annotations

import numpy as np
import pytest
from scipy import stats

from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.geometry import (
    NOISE_MODELS,
    geodesic_angle,
    isotropic_cov,
    normalize,
    perturb_bearings,
    projector,
    sphere_log,
    tangent_covariance,
)

N = 20000
SIGMA = np.deg2rad(5.0)
ALPHA = 1e-3


def _bearings(n, seed=0):
    return normalize(np.random.default_rng(seed).standard_normal((n, 3)))


def test_exp_model_angle_is_rayleigh():
    """(3.7) with Σ_v̄ = σ² I: the arc length |P(b) n| is the norm of a 2-D N(0, σ² I) vector,
    so the angle between b and its perturbation is Rayleigh(σ)."""
    b = _bearings(N)
    rng = np.random.default_rng(2024)
    b3 = perturb_bearings(b, isotropic_cov(SIGMA), rng, model="exp")
    ang = geodesic_angle(b, b3)
    p = stats.kstest(ang, "rayleigh", args=(0.0, SIGMA)).pvalue
    assert p > ALPHA
    # mean σ sqrt(π/2), standard error σ sqrt((4 - π)/2) / sqrt(N)
    se = SIGMA * np.sqrt((4 - np.pi) / 2) / np.sqrt(N)
    assert abs(ang.mean() - SIGMA * np.sqrt(np.pi / 2)) < 5 * se
    # the same test rejects a wrong scale (10 % too large) and the additive model at 45° noise,
    # so it has power against the errors it is meant to catch
    assert stats.kstest(ang, "rayleigh", args=(0.0, 1.1 * SIGMA)).pvalue < ALPHA
    big = np.deg2rad(45.0)
    b1 = perturb_bearings(b, isotropic_cov(big), np.random.default_rng(1), model="additive")
    assert stats.kstest(geodesic_angle(b, b1), "rayleigh", args=(0.0, big)).pvalue < ALPHA


def test_exp_model_tangent_components_are_gaussian_with_covariance_3_4():
    """log_b(b3) = P(b) n exactly, so for a fixed b its covariance is (3.4) P Σ P^T, even for
    an anisotropic Σ_v̄; each coordinate in a tangent basis is Gaussian."""
    b0 = normalize(np.array([1.0, 2.0, -0.5]))
    A = np.array([[2.0, 0.3, 0.0], [0.3, 1.0, -0.4], [0.0, -0.4, 0.5]])
    cov_bar = (np.deg2rad(3.0) ** 2) * A
    b = np.tile(b0, (N, 1))
    b3 = perturb_bearings(b, cov_bar, np.random.default_rng(7), model="exp")
    v = sphere_log(b, b3)
    assert np.allclose(v @ b0, 0.0, atol=1e-12)
    emp = np.cov(v.T)
    theory = tangent_covariance(b0, cov_bar)
    # standard error of a sample covariance entry: sqrt((C_ii C_jj + C_ij²) / N)
    d = np.sqrt(np.diag(theory))
    se = np.sqrt((np.outer(d, d) ** 2 + theory**2) / N)
    assert np.all(np.abs(emp - theory) < 5 * se + 1e-18)
    assert np.allclose(v.mean(axis=0), 0.0, atol=5 * d.max() / np.sqrt(N))
    # coordinates along an orthonormal tangent basis are normal with the predicted variances
    P = projector(b0)
    t1 = normalize(P @ np.array([1.0, 0.0, 0.0]))
    t2 = np.cross(b0, t1)
    for t in (t1, t2):
        x = v @ t
        assert stats.kstest(x, "norm", args=(0.0, np.sqrt(t @ theory @ t))).pvalue > ALPHA


def test_models_agree_with_their_definitions_draw_by_draw():
    """With the same seed the three models see the same n: (3.5) angle atan2(|Pn|, 1 + b·n),
    (3.6) angle atan(|Pn|), (3.7) angle |Pn| (the exponential map keeps the arc length)."""
    b = _bearings(500, seed=3)
    cov = isotropic_cov(0.3)
    out = {m: perturb_bearings(b, cov, np.random.default_rng(11), model=m) for m in NOISE_MODELS}
    theta = geodesic_angle(b, out["exp"])
    assert np.allclose(geodesic_angle(b, out["tangent"]), np.arctan(theta), atol=1e-12)
    # recover n from the exp model's tangent vector: same direction for the tangent model
    v = sphere_log(b, out["exp"])
    assert np.allclose(normalize(out["tangent"] - b * np.sum(out["tangent"] * b, axis=1,
                                                                keepdims=True)),
                       normalize(v), atol=1e-9)
    for m in NOISE_MODELS:
        assert np.allclose(np.linalg.norm(out[m], axis=1), 1.0, atol=1e-12)


def test_same_seed_same_draws_and_shapes():
    b = _bearings(8).reshape(2, 4, 3)
    cov = isotropic_cov(0.01)
    for m in NOISE_MODELS:
        a1 = perturb_bearings(b, cov, np.random.default_rng(5), model=m)
        a2 = perturb_bearings(b, cov, np.random.default_rng(5), model=m)
        a3 = perturb_bearings(b, cov, np.random.default_rng(6), model=m)
        assert a1.shape == (2, 4, 3)
        assert np.array_equal(a1, a2)
        assert not np.array_equal(a1, a3)
    # zero noise returns the bearings
    assert np.allclose(perturb_bearings(b, isotropic_cov(0.0), np.random.default_rng(0)), b)


def test_default_model_is_exp():
    b = _bearings(10)
    cov = isotropic_cov(0.1)
    assert np.array_equal(perturb_bearings(b, cov, np.random.default_rng(1)),
                          perturb_bearings(b, cov, np.random.default_rng(1), model="exp"))


def test_tangent_covariance_is_rank_2_in_the_tangent_plane():
    b = _bearings(6)
    C = tangent_covariance(b, isotropic_cov(0.2))
    assert C.shape == (6, 3, 3)
    assert np.allclose(np.einsum("kij,kj->ki", C, b), 0.0, atol=1e-15)
    assert np.allclose(C, np.swapaxes(C, 1, 2))
    assert np.allclose(np.linalg.matrix_rank(C), 2)
    assert np.allclose(np.trace(C, axis1=1, axis2=2), 2 * 0.2**2)


def test_bad_noise_input_is_typed():
    b = _bearings(3)
    with pytest.raises(InvalidInputError):
        perturb_bearings(b, isotropic_cov(0.1), np.random.RandomState(0))  # legacy RNG
    with pytest.raises(InvalidInputError):
        perturb_bearings(b, isotropic_cov(0.1), 42)
    with pytest.raises(InvalidConfigError, match="accepted"):
        perturb_bearings(b, isotropic_cov(0.1), np.random.default_rng(0), model="gauss")
    with pytest.raises(InvalidInputError):
        perturb_bearings(b, -np.eye(3), np.random.default_rng(0))
    with pytest.raises(InvalidInputError):
        perturb_bearings(b, np.array([[1.0, 2.0, 0], [0, 1.0, 0], [0, 0, 1.0]]),
                         np.random.default_rng(0))
    with pytest.raises(InvalidInputError):
        isotropic_cov(-1.0)
    with pytest.raises(InvalidInputError):
        isotropic_cov(float("nan"))
