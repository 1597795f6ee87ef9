"""hmas.estimation.localization.covariance_ellipsoid: surface points of a k-σ ellipsoid."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.errors import InvalidInputError
from hmas.estimation.localization import covariance_ellipsoid


def test_points_lie_on_the_scaled_mahalanobis_sphere():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(3, 3))
    C = A @ A.T + 0.1 * np.eye(3)
    c = np.array([1.0, -2.0, 0.5])
    x, y, z = covariance_ellipsoid(C, c, scale=3.0, m=16)
    assert x.shape == y.shape == z.shape == (8, 16)
    d = np.stack([x, y, z], axis=-1).reshape(-1, 3) - c
    maha = np.einsum("ki,ij,kj->k", d, np.linalg.inv(C), d)
    np.testing.assert_allclose(maha, 9.0, rtol=1e-10)


def test_principal_axes_have_the_sigma_lengths():
    C = np.diag([4.0, 1.0, 0.25])
    x, y, z = covariance_ellipsoid(C, np.zeros(3), scale=2.0, m=64)
    # the grid's poles lie on the largest axis (eigh sorts ascending), the others are sampled
    assert np.max(np.abs(x)) == pytest.approx(4.0, rel=1e-12)   # 2 * sqrt(4)
    assert np.max(np.abs(y)) == pytest.approx(2.0, rel=5e-3)
    assert np.max(np.abs(z)) == pytest.approx(1.0, rel=5e-3)


def test_singular_covariance_gives_a_flat_ellipsoid():
    x, y, z = covariance_ellipsoid(np.diag([1.0, 1.0, 0.0]), [0.0, 0.0, 2.0])
    np.testing.assert_allclose(z, 2.0, atol=1e-12)


@pytest.mark.parametrize("C,center,kw", [
    (np.eye(2), np.zeros(3), {}),
    ([[1.0, 0.5, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]], np.zeros(3), {}),
    (np.full((3, 3), np.nan), np.zeros(3), {}),
    (np.eye(3), np.zeros(2), {}),
    (np.eye(3), [0.0, np.inf, 0.0], {}),
    (np.eye(3), np.zeros(3), {"scale": 0.0}),
    (np.eye(3), np.zeros(3), {"m": 3}),
    ("abc", np.zeros(3), {}),
])
def test_bad_input_is_a_typed_error(C, center, kw):
    with pytest.raises(InvalidInputError):
        covariance_ellipsoid(C, center, **kw)
