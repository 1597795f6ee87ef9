"""MuJoCo cross-check of the tilting quadrotor (issue 19): hmas.interop.mujoco_tilting.

The MJCF model is an independent multibody plant (MuJoCo's own Newton-Euler / CRB
algorithms on bodies and hinge joints); hmas's accurate model is the thesis's (4.1)-(4.21)
with the reaction torques solved by hand. Both are exact rigid-body dynamics in double
precision, so the acceleration tolerances are round-off ones; the thesis variant (with the
printed frame-rate and gyroscopic terms) is shown to fail them, so the tests can fail.
"""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

mujoco = pytest.importorskip("mujoco")

from hmas.control.tilting.trajectory import trajectory  # noqa: E402
from hmas.errors import BackendUnavailableError, InvalidConfigError, InvalidInputError  # noqa: E402
from hmas.interop import mujoco_tilting as mt  # noqa: E402
from hmas.models.tilting import accurate_dynamics, angular_momentum, get_params  # noqa: E402
from hmas.sim.engine import Plant  # noqa: E402
from hmas.sim.systems.tilting import SimConfig, build_loop, fly  # noqa: E402

# Round-off bound for the relative acceleration error (max |err| / rms value). Observed at
# most 2e-11 (tilt: J_x = 1.35e-5 kg m² against J_B ~ 0.03 amplifies round-off in both
# solves); 1e-8 leaves three orders for other BLAS/compilers, while any wrong term in either
# model shows at >= 1e-3 (the thesis variant: ~1e-1, test below).
REL_TOL = 1e-8


@pytest.fixture(scope="module", params=["authors_code", "thesis_text"])
def params(request):
    return get_params(request.param)


def test_total_mass_and_angular_momentum_match_the_parameters(params):
    """Mass split and frames: MuJoCo's subtree mass is m_b and its angular momentum about the
    CoM equals hmas's ``angular_momentum`` (J_B ω + Σ R_i J_r ω_i) at random states."""
    sim = mt.MujocoTilting(params)
    body = mujoco.mj_name2id(sim.model, mujoco.mjtObj.mjOBJ_BODY, "body")
    assert sim.model.body_subtreemass[body] == pytest.approx(params.m_b, rel=1e-14)
    rng = np.random.default_rng(3)
    for _ in range(5):
        x, _u = mt.random_state_input(rng, params)
        sim.set_state(x)
        mujoco.mj_forward(sim.model, sim.data)
        mujoco.mj_subtreeVel(sim.model, sim.data)
        np.testing.assert_allclose(sim.data.subtree_com[body], x[0:3], rtol=0, atol=1e-12)
        H = angular_momentum(x, params)
        # relative round-off of a sum of products of O(1) terms
        np.testing.assert_allclose(sim.data.subtree_angmom[body], H, rtol=0,
                                   atol=1e-12 * np.linalg.norm(H))


def test_state_round_trip(params):
    sim = mt.MujocoTilting(params)
    x, _u = mt.random_state_input(np.random.default_rng(0), params)
    sim.set_state(x)
    np.testing.assert_array_equal(sim.get_state(), x)


def test_accelerations_agree_per_component(params):
    rows = mt.acceleration_table(params, n_states=12, seed=1)
    assert [r.component for r in rows] == list(mt.COMPONENTS)
    for r in rows:
        assert r.rms_value > 1.0, r  # the sampled states excite every component
        assert r.max_rel_err < REL_TOL, r


def test_rotor_mass_split_does_not_change_the_dynamics():
    """hmas lumps the rotor point masses into m_b, J_B; the split given to MuJoCo must not
    matter (0.01 kg and 0.1 kg per rotor)."""
    p = get_params("authors_code")
    for m_r in (0.01, 0.1):
        for r in mt.acceleration_table(p, n_states=4, seed=2, rotor_mass=m_r):
            assert r.max_rel_err < REL_TOL, (m_r, r)


def test_the_thesis_variant_is_told_apart():
    """The comparison is sharp enough to see the printed (4.13)-(4.16) terms: the thesis
    variant disagrees with MuJoCo by > 1e-3 relative in the angular and tilt rows."""
    p = get_params("authors_code")
    sim = mt.MujocoTilting(p)
    rng = np.random.default_rng(4)
    errs = {"angular": [], "tilt": []}
    scale = {"angular": [], "tilt": []}
    for _ in range(6):
        x, u = mt.random_state_input(rng, p)
        a, b = sim.accelerations(x, u), accurate_dynamics(x, u, p, "thesis")
        for k, sl in (("angular", slice(10, 13)), ("tilt", slice(17, 21))):
            errs[k].append(np.abs(a[sl] - b[sl]).max())
            scale[k].append(np.abs(b[sl]).max())
    for k in errs:
        assert max(errs[k]) / max(scale[k]) > 1e-3, k


def test_held_thrust_drift_is_first_order_in_the_mujoco_step():
    """The only closed-form difference of the plants: MuJoCo holds thrust/drag over its RK4
    step. The 1 s open-loop drift must halve when the step halves (first order: ratio 2,
    accepted 1.6-2.4 for the higher-order remainder) and stay below 1 mm."""
    rows = mt.hold_convergence("authors_code", substeps=(1, 2), duration=1.0)
    assert rows[0]["max_dp_m"] < 1e-3
    ratio = rows[0]["max_dp_m"] / rows[1]["max_dp_m"]
    assert 1.6 < ratio < 2.4, ratio


def test_plant_is_an_engine_plant():
    p = get_params("authors_code")
    plant = mt.MujocoTiltingPlant(p, 1e-3, 0.01)
    assert isinstance(plant, Plant) and plant.dt == pytest.approx(0.01)
    xs = plant.initial_state()
    r = np.concatenate([np.zeros(4), xs[21:25]])
    xn = plant.step(xs, r, 0.0)
    assert xn.shape == (41,)
    # hover with the PIDs in equilibrium: 10 ms of hover stays at the origin (round-off)
    np.testing.assert_allclose(xn[0:3], 0.0, atol=1e-9)


def test_short_fl_flight_matches_the_hmas_plant():
    """1 s of FL on trajectory 1 through the engine loop on both plants. The positions may
    differ by the held-thrust drift only: observed 0.03 mm, bound 0.1 mm. The mean errors
    are small numbers (e_p ~ 0.5 mm, e_theta ~ 18 mrad here) and agree to 1.2 % and 0.6 %
    observed; bounds 5 % and 2 %."""
    (row,) = mt.flight_comparison((1,), ("FL",), duration=1.0, t_start=0.0)
    h, m = row["hmas"], row["mujoco"]
    assert h["stop_reason"] == m["stop_reason"] == "timeout"
    assert row["max_dp_cm"] < 0.01
    assert m["e_p_cm"] == pytest.approx(h["e_p_cm"], rel=0.05)
    assert m["e_theta_mrad"] == pytest.approx(h["e_theta_mrad"], rel=0.02)


def test_invalid_inputs():
    p = get_params("authors_code")
    with pytest.raises(InvalidConfigError):
        mt.mjcf_xml(p, rotor_mass=0.0)
    with pytest.raises(InvalidConfigError):
        mt.mjcf_xml(p, rotor_mass=2.0)
    with pytest.raises(InvalidConfigError):
        mt.MujocoTiltingPlant(p, 1e-3, 0.0105)
    sim = mt.MujocoTilting(p)
    with pytest.raises(InvalidInputError):
        sim.set_state(np.zeros(24))
    with pytest.raises(InvalidInputError):
        sim.set_input(np.zeros(7))
    with pytest.raises(InvalidInputError):
        mt.acceleration_table(p, n_states=0)
    with pytest.raises(InvalidConfigError):
        mt.fly_on("gazebo", 1, "FL")
    with pytest.raises(InvalidConfigError):  # FL runs at 1 ms, the plant steps 10 ms
        build_loop(trajectory(1), p, p, SimConfig(controller="FL"),
                   plant_step=mt.MujocoTiltingPlant(p, 1e-3, 0.01))


def test_missing_mujoco_raises_backend_unavailable(monkeypatch):
    monkeypatch.setitem(sys.modules, "mujoco", None)
    with pytest.raises(BackendUnavailableError, match=r'hmas\[mujoco\]'):
        mt.require_mujoco()


def test_offscreen_gif(tmp_path):
    """A few frames rendered offscreen with EGL in a fresh process (MuJoCo reads MUJOCO_GL at
    import); skipped where no EGL is available."""
    out = tmp_path / "hover.gif"
    code = (
        "import numpy as np, sys\n"
        "from hmas.errors import BackendUnavailableError\n"
        "from hmas.interop.mujoco_tilting import render_gif\n"
        "from hmas.models.tilting import get_params\n"
        "p = get_params('authors_code')\n"
        "x = np.tile(p.hover_state(), (3, 1)); x[:, 13] = [0.0, 0.3, 0.6]\n"
        "try:\n"
        f"    render_gif({str(out)!r}, x, p, width=96, height=72)\n"
        "except BackendUnavailableError as e:\n"
        "    print(e); sys.exit(3)\n"
    )
    env = dict(os.environ, MUJOCO_GL="egl")
    proc = subprocess.run([sys.executable, "-c", code], env=env, capture_output=True,
                          text=True, timeout=120)
    if proc.returncode == 3:
        pytest.skip(f"no offscreen rendering: {proc.stdout.strip()}")
    assert proc.returncode == 0, proc.stderr
    from PIL import Image

    with Image.open(out) as im:
        assert im.size == (96, 72) and im.n_frames == 3
        frames = []
        for k in range(3):
            im.seek(k)
            frames.append(np.asarray(im.convert("RGB"), dtype=float))
    assert frames[0].std() > 1.0  # not a blank image
    assert np.abs(frames[2] - frames[0]).max() > 0  # the tilting arm moves


@pytest.mark.slow
def test_full_flights_trajectories_1_to_3():
    """NMPC and FL, 20 s on trajectories 1-3: the MuJoCo plant is flown as the hmas plant.

    Where the hmas plant completes the run, so does MuJoCo, with mean position and attitude
    errors within 5 % plus an absolute 0.1 mm / 0.5 mrad (observed: at most 0.03 mm apart on
    FL trajectory 1, where e_p is 0.5 mm, and 2.6 % on the NMPC attitude of trajectory 3).
    Where the hmas plant diverges (FL on trajectory 3, the '-' of Table 4.4), MuJoCo diverges
    too. The "hmas" column is the library's own closed loop and metrics (``fly``)."""
    rows = mt.flight_comparison((1, 2, 3), ("NMPC", "FL"), duration=20.0, t_start=5.0)
    ref = fly(1, "FL").metrics
    h1 = next(r["hmas"] for r in rows if r["traj"] == 1 and r["controller"] == "FL")
    assert h1["e_p_cm"] == ref["e_p_cm"] and h1["e_theta_mrad"] == ref["e_theta_mrad"]
    for row in rows:
        h, m = row["hmas"], row["mujoco"]
        assert m["stop_reason"] == h["stop_reason"], row
        if h["stop_reason"] != "timeout":
            continue
        assert abs(m["e_p_cm"] - h["e_p_cm"]) <= 0.05 * h["e_p_cm"] + 0.01, row
        assert abs(m["e_theta_mrad"] - h["e_theta_mrad"]) <= 0.05 * h["e_theta_mrad"] + 0.5, row
