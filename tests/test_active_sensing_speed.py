"""The speed paths of the active-sensing loop change no number: a checked read-only noise
covariance is not re-checked (a writable one always is), and the sensor that factors Σ_v̄ once
draws the bearings of perturb_bearings bit for bit."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.errors import InvalidInputError
from hmas.estimation import localization as loc
from hmas.geometry import perturb_bearings
from hmas.sim.systems.active_sensing import BearingSensor


def test_read_only_covariance_checked_once_writable_always():
    C = np.array([np.diag([1.0, 2.0, 3.0]) * 1e-4] * 3)
    C.setflags(write=False)
    assert loc.noise_covariances(3, cov=C) is C and loc._trusted(C, 3)
    assert not loc._trusted(C, 4)  # another seeker count is checked again (and fails)
    with pytest.raises(InvalidInputError, match="shaped"):
        loc.noise_covariances(4, cov=C)
    V = np.array(C)[:]  # a read-only view of a writable array is checked at every call
    V.setflags(write=False)
    assert loc.noise_covariances(3, cov=V) is V and not loc._trusted(V, 3)
    W = np.array(C)  # writable: checked at every call, so a later bad edit is caught
    assert loc.noise_covariances(3, cov=W) is W and not loc._trusted(W, 3)
    W[0, 0, 1] = 1.0
    with pytest.raises(InvalidInputError, match="symmetric"):
        loc.noise_covariances(3, cov=W)
    assert np.array_equal(loc._weights(C), np.linalg.inv(C))
    assert loc._weights(C) is loc._weights(C)  # kept while C lives


@pytest.mark.parametrize("model", ["exp", "tangent", "additive"])
def test_sensor_draws_the_bearings_of_perturb_bearings(model):
    rng = np.random.default_rng(5)
    x = rng.normal(size=(4, 3)) * 10
    C = np.array([np.diag([1.0, 2.0, 0.5]) * 3e-4] * 4)
    s = BearingSensor(0.1, np.zeros(3), C, np.random.default_rng(9), model)
    ref_rng = np.random.default_rng(9)
    for _ in range(3):
        got = s.measure(0.0, x, {})
        ref = perturb_bearings(loc.bearing_function(np.zeros(3), x), C, ref_rng, model)
        assert np.array_equal(got, ref)
    with pytest.raises(InvalidInputError, match="symmetric"):
        BearingSensor(0.1, np.zeros(3), C + np.triu(np.ones(3), 1) * 1e-3,
                      np.random.default_rng(0))
