"""The fast :meth:`BearingEKF.update` (scalar and array paths) reproduces the trajectories of the
first implementation (stored in tests/data/tracking_reference.json, computed before the speed
work) to 1e-12 relative, on an open-loop sequence (scalar and per-seeker sigma, NaN rows, steps
with no bearing at all, varying dt) and on closed tracking loops with active sensing."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest

from hmas.estimation import tracking
from hmas.estimation.tracking import BearingEKF
from hmas.models.target import MovingTarget3D
from hmas.scenarios.localization.config import SCENARIOS
from hmas.sim.systems.tracking import TrackingParams, run_tracking

REF = json.loads((Path(__file__).parent / "data" / "tracking_reference.json").read_text())
STEPS = 40


def ekf_sequence(ekf_class=BearingEKF) -> dict:
    """The open-loop inputs of the reference (seeded), run through ``ekf_class``."""
    rng = np.random.default_rng(123)
    out = {}
    for case, sigma in (("scalar", float(np.deg2rad(1.0))),
                        ("array", np.deg2rad(np.linspace(0.5, 2.0, 10)))):
        seekers = rng.normal(size=(10, 3)) * 15
        target, v = np.zeros(3), np.array([1.0, 0.5, -0.2])
        ekf = ekf_class(0.05, sigma)
        ekf.initialize(seekers, target - seekers + rng.normal(scale=0.3, size=(10, 3)),
                       v_sigma=2.0)
        xs, Ps, nis = [], [], []
        for k in range(STEPS):
            dt = 0.1 if k % 7 else 0.05
            target = target + dt * v
            seekers = seekers + rng.normal(scale=0.1, size=(10, 3))
            b = target - seekers + rng.normal(scale=0.15, size=(10, 3))
            if k % 5 == 2:
                b[k % 10] = np.nan
            if k % 11 == 3:
                b[:] = np.nan
            ekf.predict(dt)
            up = ekf.update(seekers, b)
            xs.append(ekf.x.tolist())
            Ps.append(ekf.P.tolist())
            nis.append(up.nis)
        out[case] = {"x": xs, "P": Ps, "nis": nis}
    return out


LOOPS = (("constant_velocity", True), ("maneuvering", True), ("maneuvering", False))


def loop(motion: str, active: bool):
    model = (MovingTarget3D(motion, q=0.05) if motion == "constant_velocity"
             else MovingTarget3D(motion, a_max=0.5, hold_s=2.0))
    return run_tracking(np.asarray(SCENARIOS["S_a"]), np.zeros(3), [1.0, 0.5, 0.0], model,
                        float(np.deg2rad(1.0)), 7,
                        TrackingParams(duration=3.0, active=active, q_filter=0.25))


def _close(a, b) -> None:
    a, b = np.asarray(a, float), np.asarray(b, float)
    assert np.array_equal(np.isnan(a), np.isnan(b))
    ok = ~np.isnan(a)
    assert np.all(np.abs(a[ok] - b[ok]) <= 1e-12 * np.maximum(1.0, np.abs(b[ok])))


@pytest.mark.parametrize("scalar_rows", [tracking.SCALAR_ROWS, 0])
def test_open_loop_sequence_matches_the_first_implementation(monkeypatch, scalar_rows):
    monkeypatch.setattr(tracking, "SCALAR_ROWS", scalar_rows)  # 0: the array path
    got = ekf_sequence()
    for case, ref in REF["ekf"].items():
        for key in ("x", "P", "nis"):
            _close(got[case][key], ref[key])


@pytest.mark.parametrize("motion,active", LOOPS)
def test_closed_loop_matches_the_first_implementation(motion, active):
    r = loop(motion, active)
    ref = REF["loop"][f"{motion}/{int(active)}"]
    _close(r.estimate, ref["estimate"])
    _close(r.nees, ref["nees"])
    _close(r.J_true, ref["J_true"])


def test_scalar_and_array_sums_agree_with_missing_rows():
    rng = np.random.default_rng(4)
    x = np.r_[rng.normal(size=3), np.zeros(3)]
    P = rng.normal(size=(40, 3)) * 10
    B = x[:3] - P + rng.normal(scale=0.2, size=(40, 3))
    B[3] = np.nan
    B[7] = 0.0
    B[11, 1] = np.inf
    P[20] = np.nan
    P[25] = x[:3]  # seeker on the estimate
    inv = 1.0 / np.linspace(0.01, 0.03, 40) ** 2
    a = tracking._sums_scalar(x, P, B, inv)
    b = tracking._sums_vector(x, P, B, inv)
    assert a[0].tolist() == b[0].tolist() and a[1] == b[1] == 35
    assert not a[0][[3, 7, 11, 20, 25]].any()
    _close(a[2], b[2])
    _close(a[3], b[3])
    _close(a[4], b[4])
