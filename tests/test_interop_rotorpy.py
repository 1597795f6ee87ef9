"""The landing controller flown on a RotorPy multirotor (cmd_ctbr, aerodynamics on)."""

import numpy as np
import pytest

from hmas.errors import InvalidConfigError

rotorpy = pytest.importorskip(
    "rotorpy", reason="rotorpy could not be installed here (pip install 'hmas[interop]')")

from hmas.interop.rotorpy_adapter import (  # noqa: E402
    quadrotor_params_from_rotorpy,
    rotorpy_params,
    run_landing_mission_rotorpy,
)


def test_params_are_copied_and_converted():
    from rotorpy.vehicles.hummingbird_params import quad_params

    qp = rotorpy_params("hummingbird")
    qp["k_w"] = 99.0
    qp["rotor_pos"]["r1"][0] = 42.0
    assert quad_params.get("k_w") != 99.0 and quad_params["rotor_pos"]["r1"][0] != 42.0
    veh = quadrotor_params_from_rotorpy(rotorpy_params("hummingbird"))
    assert veh.mass == quad_params["mass"] and veh.k_t == quad_params["k_eta"]


def test_yaw_torque_sign_matches_rotorpy():
    """Our mixer (5.4) and RotorPy's wrench agree on the same rotor speeds (independent
    computation of thrust and all three torques)."""
    from rotorpy.vehicles.multirotor import Multirotor

    from hmas.models.quadrotor import mixer_matrix

    qp = rotorpy_params("hummingbird")
    veh = quadrotor_params_from_rotorpy(qp)
    quad = Multirotor(qp, aero=False)
    w = np.array([400.0, 450.0, 500.0, 550.0])
    F, M = quad.compute_body_wrench(np.zeros(3), w, np.zeros(3))
    ours = mixer_matrix(veh) @ (w**2)
    assert np.allclose(ours, [F[2], *M], rtol=1e-9, atol=1e-12)


def test_bad_config_is_rejected():
    with pytest.raises(InvalidConfigError, match="unknown"):
        run_landing_mission_rotorpy({"no_such_key": 1}, 0)
    with pytest.raises(InvalidConfigError, match="rotorpy_vehicle"):
        run_landing_mission_rotorpy({"rotorpy_vehicle": 3}, 0)
    with pytest.raises(InvalidConfigError, match="unknown"):
        rotorpy_params("x500")


def test_lands_on_a_platform_moving_at_1_mps():
    """Hummingbird (0.5 kg), RotorPy drag on, k_w = 25; the platform starts 2 s after tracking
    and drives straight at 1 m/s (after a 2 s ramp) through the landing. Landing "on the
    platform": touchdown within 0.4 m of its centre, the thesis's bound on the xy error once
    tracking (§5.4.4, 0.4 m); the NMPC model has no drag, so the lag behind the platform is
    larger than on this library's drag-free plant (see docs/interop.md)."""
    r = run_landing_mission_rotorpy({"tracking_duration": 2.0, "t_max": 40.0}, seed=0)
    assert r["landed"], r["transitions"]
    assert r["target_speed_at_touchdown_mps"] == pytest.approx(1.0, abs=1e-6)
    assert r["touchdown_error_m"] < 0.4
    assert r["fallbacks"] == 0 and r["hover_safe_steps"] == 0
    assert r["plant"] == "rotorpy" and r["aero"] is True and r["rotorpy_k_w"] == 25.0


@pytest.mark.slow
def test_thesis_mission_on_rotorpy_rounded_rectangle():
    """§5.4.3 mission shape on RotorPy: rounded rectangle at 1.2 m/s, 20 s of tracking (the
    landing experiment's default), drag on. Lands on the 1 m deck (touchdown within 0.5 m);
    the tracking error is reported, not asserted against the thesis's 0.4 m: measured 0.61 m
    here (0.64 m with drag off: the corners, not the drag, dominate it)."""
    r = run_landing_mission_rotorpy({"path": "rounded_rectangle", "target_speed": 1.2,
                                     "tracking_duration": 20.0, "t_max": 70.0}, seed=0)
    assert r["landed"] and r["touchdown_error_m"] < 0.5
    assert r["hover_altitude_m"] == pytest.approx(2.0, abs=0.1)
