"""The RotorPy plant's integrator setting (issue 14: the RotorPy plant's cost).

``rk4`` (one fixed-step RK4 step of RotorPy's own derivative a plant step) must fly like
RotorPy's default ``rk45`` (scipy ``solve_ivp``): tolerances below are set from the sensors
the landing controller has to beat (altitude noise sigma 2 cm, bearing 1 deg) and the success
bounds (0.25 m from the platform centre, |v_z| <= 0.5 m/s).
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
import pytest

from hmas.errors import InvalidConfigError

pytest.importorskip("rotorpy")

from hmas.interop.rotorpy_adapter import (  # noqa: E402
    ROTORPY_INTEGRATORS,
    RotorPyPlant,
    _private_rk4_available,
    rotorpy_params,
    rotorpy_plant,
    run_landing_mission_rotorpy,
)

DT = 0.005
OPEN_LOOP_TOL_M = 1.0e-3
"""Open loop, 1 s: 1 mm, a twentieth of the 2 cm altitude noise the controller filters (the
measured rk4 - rk45 difference is a few 1e-5 m; a first-order or wrongly weighted step is off
by more than this)."""


def _fly(plant: RotorPyPlant, mass: float, seconds: float) -> np.ndarray:
    """Positions (n, 3) [m] of an open-loop flight from a 2 m hover: thrust and body-rate
    sines (the same command sequence for every plant)."""
    x = np.zeros(13)
    x[2], x[6] = 2.0, 1.0
    plant.rotor_speeds = np.full(4, math.sqrt(mass * 9.81 / (4 * plant.quad.k_eta)))
    out = []
    for k in range(int(round(seconds / DT))):
        t = k * DT
        u = SimpleNamespace(thrust_n=mass * 9.81 * (1.0 + 0.2 * math.sin(1.3 * t)),
                            body_rates=np.array([0.6 * math.sin(2.0 * t),
                                                 0.4 * math.sin(3.1 * t), 0.2]))
        x = plant.step(x, u, t)
        out.append(x[0:3].copy())
    return np.array(out)


class _Wind:
    def update(self, t, position):
        return np.array([0.0, 2.0 + 0.5 * math.sin(t), 0.0])


@pytest.mark.parametrize("vehicle", ["hummingbird", "crazyflie"])
def test_rk4_flies_like_rotorpys_rk45_open_loop(vehicle):
    ref, veh = rotorpy_plant(vehicle, 25.0, True, DT, wind=_Wind(), integrator="rk45")
    p_ref = _fly(ref, veh.mass, 1.0)
    for integ in ("rk4", "rk23"):
        plant, _ = rotorpy_plant(vehicle, 25.0, True, DT, wind=_Wind(), integrator=integ)
        assert plant.integrator == integ
        d = np.abs(_fly(plant, veh.mass, 1.0) - p_ref).max()
        assert d < OPEN_LOOP_TOL_M, (integ, d)
    assert np.abs(p_ref - p_ref[0]).max() > 0.05  # the flight does move (not a trivial hover)


def test_a_first_order_step_would_fail_the_tolerance(monkeypatch):
    """The open-loop tolerance can fail: an explicit Euler step of the same derivative is
    outside it (so the test above measures the integrator, not nothing)."""
    plant, veh = rotorpy_plant("hummingbird", 25.0, True, DT, wind=_Wind(), integrator="rk4")
    ref, _ = rotorpy_plant("hummingbird", 25.0, True, DT, wind=_Wind(), integrator="rk45")

    def euler(state, control):
        q = plant.quad
        cmd = np.clip(q.get_cmd_motor_speeds(state, control), q.rotor_speed_min,
                      q.rotor_speed_max)
        s = type(q)._pack_state(state)
        s = s + DT * q._s_dot_fn(0.0, s, cmd)
        return {"x": s[0:3], "v": s[3:6], "q": s[6:10] / np.linalg.norm(s[6:10]),
                "w": s[10:13], "rotor_speeds": s[16:]}

    monkeypatch.setattr(plant, "_rk4", euler)
    d = np.abs(_fly(plant, veh.mass, 1.0) - _fly(ref, veh.mass, 1.0)).max()
    assert d > OPEN_LOOP_TOL_M, d


@pytest.mark.parametrize("bad", ["RK45", "euler", "", None, 4])
def test_bad_integrator_is_rejected(bad):
    with pytest.raises(InvalidConfigError, match="accepted: rk45, rk23, rk4"):
        rotorpy_plant("hummingbird", integrator=bad)
    with pytest.raises(InvalidConfigError, match="integrator"):
        run_landing_mission_rotorpy({"integrator": bad}, seed=0)


@pytest.mark.parametrize("bad", ["euler", "RK4", 4])
def test_study_setting_is_checked(bad):
    from hmas.scenarios.registry import get_experiment, validate_config

    exp = get_experiment("landing_outdoor")

    def cfg(over):
        c = validate_config(exp.defaults, over, "landing_outdoor")
        exp.check(c)
        return c

    assert cfg({})["rotorpy_integrator"] == "rk4"
    for ok in ROTORPY_INTEGRATORS:
        assert cfg({"rotorpy_integrator": ok})["rotorpy_integrator"] == ok
    with pytest.raises(InvalidConfigError, match="rotorpy_integrator"):
        cfg({"rotorpy_integrator": bad})


def test_rk4_falls_back_to_rk45_when_rotorpys_private_api_is_absent(monkeypatch):
    from rotorpy.vehicles.multirotor import Multirotor

    assert _private_rk4_available(SimpleNamespace()) is not None
    monkeypatch.delattr(Multirotor, "_s_dot_fn")
    with pytest.warns(RuntimeWarning, match="falling back"):
        plant, _ = rotorpy_plant("hummingbird", integrator="rk4")
    assert plant.integrator == "rk45"


def test_motor_noise_needs_a_generator_and_is_seeded():
    qp = rotorpy_params("hummingbird")
    qp["k_w"] = 25.0
    qp["motor_noise_std"] = 5.0
    with pytest.raises(InvalidConfigError, match="global RNG"):
        RotorPyPlant(qp, integrator="rk4")
    with pytest.raises(InvalidConfigError, match="Generator"):
        RotorPyPlant(qp, motor_noise_rng=np.random.RandomState(0))
    runs = []
    for seed in (3, 3, 4):
        p = RotorPyPlant(qp, integrator="rk4", motor_noise_rng=np.random.default_rng(seed))
        before = np.random.get_state()[1].copy()  # noqa: NPY002 (checks it is unused)
        runs.append(_fly(p, float(qp["mass"]), 0.2))
        assert np.array_equal(np.random.get_state()[1], before)  # noqa: NPY002
    assert np.array_equal(runs[0], runs[1]) and not np.array_equal(runs[0], runs[2])


@pytest.mark.parametrize("integrator", ROTORPY_INTEGRATORS)
def test_no_integrator_moves_numpys_global_rng(integrator):
    # RotorPy's own step draws its (zero) motor noise from numpy's global RNG: the plant puts
    # the global stream back, so a caller's np.random sequence is the same with or without it
    qp = rotorpy_params("hummingbird")
    qp["k_w"] = 25.0
    np.random.seed(11)  # noqa: NPY002 - the caller's global stream under test
    want = np.random.random(3)  # noqa: NPY002
    np.random.seed(11)  # noqa: NPY002
    _fly(RotorPyPlant(qp, integrator=integrator), float(qp["mass"]), 0.05)
    assert np.array_equal(np.random.random(3), want)  # noqa: NPY002


def test_same_seed_same_mission_on_rotorpy():
    """Two short RotorPy missions of one seed give the same metrics, bit for bit (RotorPy's
    vehicles have no motor noise; sensor noise comes from the seed)."""
    cfg = {"tracking_duration": 1.0, "t_max": 2.0, "bearing_sigma_deg": 1.0,
           "altitude_sigma": 0.02, "integrator": "rk4"}
    a = run_landing_mission_rotorpy(cfg, seed=7)
    b = run_landing_mission_rotorpy(cfg, seed=7)
    assert a["rotorpy_integrator"] == "rk4"
    timing = {k for k in a if k.startswith("solve_ms")}  # wall-clock solver timings
    assert timing and {k: v for k, v in a.items() if k not in timing} == \
        {k: v for k, v in b.items() if k not in timing}


def test_the_study_puts_the_integrator_on_rotorpy_cells_only():
    """The setting reaches the RotorPy plant through the RotorPy cells (their campaign
    configuration), never the hmas-plant cells (whose stored runs it must not invalidate)."""
    from hmas.scenarios.landing_outdoor.cells import (
        MISSION_KEYS,
        build_mission,
        fault_cells,
        nominal_cells,
    )
    from hmas.scenarios.registry import get_experiment, validate_config

    exp = get_experiment("landing_outdoor")
    c = validate_config(exp.defaults, {"rotorpy_integrator": "rk23", "faults": ["mass_plus"],
                                       "winds_mps": [2.0]}, "landing_outdoor")
    cells = nominal_cells(c) + fault_cells(c)
    assert {x.get("rotorpy_integrator") for x in cells if x["plant"] == "rotorpy"} == {"rk23"}
    assert all("rotorpy_integrator" not in x for x in cells if x["plant"] == "hmas")
    assert "rotorpy_integrator" not in MISSION_KEYS
    s = {k: c[k] for k in MISSION_KEYS}
    for x in cells:
        if x["plant"] == "rotorpy" and x["vehicle"] == "hummingbird":
            _, plant, _ = build_mission(x, s, 0)
            inner = getattr(plant, "plant", plant)  # ThrustScaledPlant wraps it
            assert inner.integrator == "rk23"


MISSION_TD_TOL_M = 0.01
"""Touchdown error, rk4 vs rk45: 1 cm, half the altitude noise and 1/25 of the 0.25 m success
radius (measured: <= 6e-5 m on the hummingbird, ~1e-9 m on the crazyflie)."""
MISSION_VZ_TOL_MPS = 0.05
"""Contact speed, rk4 vs rk45: 0.05 m/s, a tenth of the 0.5 m/s success bound (measured:
<= 3.3e-4 m/s)."""


@pytest.mark.slow
@pytest.mark.parametrize("vehicle,seed", [("hummingbird", 0), ("hummingbird", 3),
                                          ("crazyflie", 1)])
def test_rk4_missions_match_rk45(vehicle, seed):
    """A study mission (RotorPy with drag, 2 m/s wind with gusts, platform on a line at
    1 m/s) flown with rk4 and with RotorPy's rk45: same outcome, touchdown error and contact
    speed within the tolerances above (about 25 CPU-s each)."""
    from hmas.scenarios.landing_outdoor.cells import MISSION_KEYS, nominal_cells
    from hmas.scenarios.landing_outdoor.run import one_run
    from hmas.scenarios.registry import get_experiment, validate_config

    exp = get_experiment("landing_outdoor")
    out = {}
    for integ in ("rk45", "rk4"):
        c = validate_config(exp.defaults, {"rotorpy_integrator": integ, "winds_mps": [2.0],
                                           "faults": []}, "landing_outdoor")
        cell = next(x for x in nominal_cells(c) if x["plant"] == "rotorpy"
                    and x["vehicle"] == vehicle and x["path"] == "straight"
                    and x["platform_speed_mps"] == 1.0)
        assert cell["rotorpy_integrator"] == integ
        out[integ] = one_run({"cell": cell, "settings": {k: c[k] for k in MISSION_KEYS}},
                             0, seed)
    a, b = out["rk45"], out["rk4"]
    assert a["outcome_kind"] == b["outcome_kind"] and a["success"] == b["success"]
    if a["touchdown_error_m"] is not None:
        assert abs(a["touchdown_error_m"] - b["touchdown_error_m"]) < MISSION_TD_TOL_M
        assert abs(a["contact_vz_mps"] - b["contact_vz_mps"]) < MISSION_VZ_TOL_MPS
