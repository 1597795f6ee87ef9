"""hmas/BearingLanding-v0: Gymnasium API, seeding, options, and the NMPC as reference policy."""

from __future__ import annotations

import importlib
import sys
from pathlib import Path

import numpy as np
import pytest

gym = pytest.importorskip("gymnasium")

# importing hmas.envs registers hmas/BearingLanding-v0
from hmas.envs import INSTALL_HINT, LANDING_ENV_ID, require_backend  # noqa: E402
from hmas.envs.landing import OBS_BASE, OBS_ESTIMATE, BearingLandingEnv  # noqa: E402
from hmas.errors import BackendUnavailableError, InvalidConfigError, InvalidInputError  # noqa: E402
from hmas.sim.systems.landing import LandingMission  # noqa: E402


def _thrust_action(env: BearingLandingEnv, over: float) -> np.ndarray:
    """Level action with ``over`` x the true vehicle's weight as collective thrust."""
    m = env.mission
    veh = m.plant_vehicle or m.vehicle
    return env.command_to_action(over * veh.mass * 9.81 * m.vehicle.k_t / veh.k_t, np.zeros(3))


def test_registered_and_check_env_passes():
    from gymnasium.utils.env_checker import check_env

    assert LANDING_ENV_ID in gym.registry
    env = gym.make(LANDING_ENV_ID, kind="experiment")
    check_env(env.unwrapped)
    check_env(BearingLandingEnv(kind="experiment", observe_estimate=True))
    assert env.observation_space.shape == (OBS_BASE,)
    assert env.action_space.shape == (4,)


def test_same_seed_same_episode_other_seed_other_noise():
    env = BearingLandingEnv(kind="experiment")
    acts = np.random.default_rng(0).uniform(-0.2, 0.2, (40, 4)).astype(np.float32)
    acts[:, 0] += 0.3

    def roll(seed):
        obs = [env.reset(seed=seed)[0]]
        for a in acts:
            obs.append(env.step(a)[0])
        return np.array(obs)

    a, b, c = roll(7), roll(7), roll(8)
    assert np.array_equal(a, b)
    assert not np.allclose(a, c)
    env = BearingLandingEnv(kind="experiment", start_jitter=0.5)
    starts = [env.reset(seed=s)[1]["p_rel"][:2] for s in (7, 7, 8)]
    assert np.array_equal(starts[0], starts[1]) and not np.allclose(starts[0], starts[2])
    assert np.all(np.abs(starts[2] - np.asarray(env.mission.start)) <= 0.5)


def test_action_scaling_and_bad_input():
    env = BearingLandingEnv(kind="simulation")
    f, w = env.action_to_command([1.0, -1.0, 0.5, 2.0])  # 2.0 is clipped to 1
    assert f == pytest.approx(env.thrust_max) and env.thrust_max == 20.0  # Table 5.2 (sim)
    assert np.allclose(w, [-1.5, 0.75, 1.5])  # rate_max 1.5 rad/s, Table 5.1
    env.reset(seed=0)
    with pytest.raises(InvalidInputError):
        env.step(np.zeros(3))
    with pytest.raises(InvalidInputError):
        env.step(np.array([np.nan, 0, 0, 0]))
    for bad in ({"wind_force": (1.0, 2.0)}, {"bearing_dropout_prob": 1.5},
                {"success_radius": 0.0}, {"path": 3}, {"kind": "lab"}):
        with pytest.raises(InvalidConfigError):
            BearingLandingEnv(**bad)
    with pytest.raises(InvalidConfigError):
        BearingLandingEnv().step(np.zeros(4))  # before reset


def test_path_option_replaces_the_platform_path():
    from hmas.models.target import StillPath

    moving = BearingLandingEnv(kind="experiment", platform_start_s=0.0)
    still = BearingLandingEnv(kind="experiment", platform_start_s=0.0, path="still")
    assert isinstance(still.mission.path, StillPath)
    a = np.zeros(4, np.float32)  # half thrust: stays on the ground (the contact rule holds it)
    moving.reset(seed=0)
    still.reset(seed=0)
    for _ in range(100):  # 3 s
        _, _, _, _, im = moving.step(a)
        _, _, _, _, is_ = still.step(a)
    assert np.allclose(is_["p_rel"][:2], still.mission.start)  # platform still at the origin
    assert not np.allclose(im["p_rel"][:2], moving.mission.start, atol=0.1)


def test_dropouts_truncation_and_missing_backend(monkeypatch):
    env = BearingLandingEnv(kind="experiment", bearing_dropouts=[(0.0, 10.0)], t_max=0.3)
    env.reset(seed=1)
    a = _thrust_action(env, 1.3)
    flags, n, trunc = [], 0, False
    while not trunc:
        obs, _, term, trunc, info = env.step(a)
        flags.append(obs[3])
        n += 1
        assert not term
    assert n == 10 and info["success"] is False  # 0.3 s / Ts = 30 ms
    assert not any(flags)  # every bearing sample lost
    with pytest.raises(BackendUnavailableError, match="hmas\\[envs\\]"):
        require_backend("hmas_no_such_package")
    monkeypatch.setitem(sys.modules, "gymnasium", None)
    monkeypatch.delitem(sys.modules, "hmas.envs.landing")
    with pytest.raises(BackendUnavailableError) as err:
        importlib.import_module("hmas.envs.landing")
    assert INSTALL_HINT in str(err.value)


def test_wind_drift_matches_constant_force():
    """A steady 0.5 N wind along x: the drift relative to the calm run is F t² / (2 m)."""
    calm = BearingLandingEnv(kind="experiment")
    windy = BearingLandingEnv(kind="experiment", wind_force=(0.5, 0.0, 0.0))
    a = _thrust_action(calm, 1.2)
    calm.reset(seed=2)
    windy.reset(seed=2)
    for _ in range(34):  # 1.02 s
        _, _, _, _, ic = calm.step(a)
        _, _, _, _, iw = windy.step(a)
    drift = iw["p_rel"][0] - ic["p_rel"][0]  # p_rel = UAV - platform
    m = (windy.mission.plant_vehicle or windy.mission.vehicle).mass
    t = iw["t"]
    assert drift == pytest.approx(0.5 * 0.5 / m * t * t, rel=0.05)


def test_kf_estimate_follows_true_relative_position():
    env = BearingLandingEnv(kind="experiment", observe_estimate=True)
    obs, info = env.reset(seed=3)
    assert obs.shape == (OBS_ESTIMATE,)
    a = _thrust_action(env, 1.15)
    for _ in range(40):
        obs, _, _, _, info = env.step(a)
    est = env.decode_observation(obs)
    assert est["p_r"] is not None
    assert np.linalg.norm(est["p_r"] - info["p_rel"]) < 0.05  # decoded at 0.2° bearing noise


def test_nmpc_reference_policy_lands_like_the_mission():
    """The hmas NMPC through the env API lands as LandingMission does (§5.4.5 lab preset):
    the snippet of docs/envs.md ("Reference policy"), tracking 4 s, seed 1.

    The env starts the platform at the time the mission's supervisor started it (the env has
    no supervisor) and sees the same sensor streams (same seed); the one remaining difference
    is the float32 rounding of the normalised actions (~1e-7 relative), so the two flights
    agree closely (measured: touchdown errors 1.9e-10 m apart, contact speeds 1e-8 m/s, the
    same touchdown step). Tolerances: the same touchdown time (one step grid), errors within
    1e-8 m, contact speeds within 1e-6 m/s (50 x and 100 x the measured differences, far
    below anything a change of the loop would give); both errors below the 5 cm printed in
    §5.4.5. The numbers docs/envs.md prints for this run are compared at their printed
    precision (0.5 ms, 0.005 mm, 0.005 m/s).
    """
    import re

    pytest.importorskip("casadi")
    from hmas.envs.landing import NMPCLandingPolicy

    mission = LandingMission.thesis_experiment(tracking_duration=4.0)
    ref = mission.run(seed=1).metrics
    assert ref["landed"]
    start = ref["t_track"] + mission.target_delay
    env = BearingLandingEnv(mission, platform_start_s=start)
    pol = NMPCLandingPolicy(env)
    obs, info = env.reset(seed=1)
    pol.reset()
    done = False
    while not done:
        obs, _, term, trunc, info = env.step(pol.act(obs, info["t"]))
        done = term or trunc
    assert term and info["phase"] == "touchdown" and info["success"]
    td = info["touchdown"]
    assert td["xy_error"] < 0.05 and ref["touchdown_error_m"] < 0.05
    assert abs(td["xy_error"] - ref["touchdown_error_m"]) < 1e-8
    assert abs(td["vz"] - ref["contact_vz_mps"]) < 1e-6
    assert td["t"] == pytest.approx(ref["t_touchdown"], abs=1e-9)

    doc = (Path(__file__).resolve().parents[1] / "docs" / "envs.md").read_text()
    m = re.search(r"supervisor starts it \(([0-9.]+) s\): the env run touches down at "
                  r"([0-9.]+) s with ([0-9.]+) mm horizontal\s+error and (-?[0-9.]+) m/s", doc)
    assert m, "docs/envs.md no longer states the reference run's numbers in this form"
    assert float(m[1]) == pytest.approx(start, abs=0.05)
    assert float(m[2]) == pytest.approx(td["t"], abs=5e-4)
    assert float(m[3]) == pytest.approx(1e3 * td["xy_error"], abs=5e-3)
    assert float(m[4]) == pytest.approx(td["vz"], abs=5e-3)


def test_a_diverged_step_reports_the_documented_info_keys():
    env = BearingLandingEnv()
    env.reset(seed=0)
    env._sim.x[3] = np.nan  # a state that is no longer finite
    obs, r, term, trunc, info = env.step(np.zeros(env.action_space.shape, np.float32))
    assert term and not trunc and r == -env.failure_penalty
    assert info["phase"] == "diverged" and info["success"] is False
    assert {"t", "phase", "p_rel", "success"} <= set(info) and info["p_rel"].shape == (3,)
    assert env.observation_space.contains(obs.astype(env.observation_space.dtype))
