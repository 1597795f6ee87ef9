"""BearingFormationEnv: PettingZoo API, per-kind spaces, seeding, and the SA law as policy."""

from __future__ import annotations

import numpy as np
import pytest

pytest.importorskip("pettingzoo")

from hmas.envs.formation import BearingFormationEnv, SAFormationPolicy  # noqa: E402
from hmas.errors import InvalidConfigError, InvalidInputError  # noqa: E402
from hmas.sim.systems.formation import (  # noqa: E402
    SimSettings,
    Team,
    sa_controller,
    sample_start,
    simulate,
    thesis_team,
)


def _mixed_team() -> Team:
    return Team.build(["ugv", "uav_4dof", "uav", "point3"],
                      positions=[[0, 0, 0], [3, 0, 2], [0, 3, 2], [3, 3, 1]], edges="complete")


def test_parallel_api_and_seed_tests_pass():
    from pettingzoo.test import parallel_api_test, parallel_seed_test

    parallel_api_test(BearingFormationEnv(), num_cycles=50)
    parallel_seed_test(BearingFormationEnv, num_cycles=20)
    parallel_api_test(BearingFormationEnv(_mixed_team(), observe_relative_state=False),
                      num_cycles=50)


def test_action_spaces_follow_the_actuation_classes():
    env = BearingFormationEnv(_mixed_team())
    shapes = {a: env.action_space(a).shape for a in env.possible_agents}
    # UGV: planar velocity + yaw rate; UAV 4 DOF: velocity + yaw rate; UAV: 6; point3: 3
    assert list(shapes.values()) == [(3,), (4,), (6,), (3,)]
    obs, _ = env.reset(seed=0)
    for a in env.agents:
        assert obs[a]["bearings"].shape == (3, 3)  # complete graph: 3 neighbours each
        assert obs[a]["relative_rotations"].shape == (3, 3, 3)
    env = BearingFormationEnv(thesis_team())
    assert [env.action_space(a).shape[0] for a in env.possible_agents] == [3] * 4 + [6] * 3


def test_actions_move_each_agent_as_its_kind_allows():
    st = SimSettings(dt=0.05, sigma=0.0)
    env = BearingFormationEnv(_mixed_team(), st, max_speed=2.0, max_rate=1.0)
    env.reset(seed=1)
    x0 = env.state()
    acts = {a: np.ones(env.action_space(a).shape, np.float32) for a in env.agents}
    acts["agent3"] = np.array([1.0, 0.0, 0.0], np.float32)  # point3: body x = world x
    env.step(acts)
    x1 = env.state()
    assert x1[0, 2] == 0.0 and x0[0, 2] == 0.0  # the UGV stays on the ground
    assert np.allclose(x1[3, :3] - x0[3, :3], [2.0 * 0.05, 0.0, 0.0])  # v = S_p δ_p, held
    assert np.allclose(x1[3, 3:], x0[3, 3:])  # no rotational actuation
    assert not np.allclose(x1[0, 3:], x0[0, 3:])  # the UGV turned (yaw rate 1 rad/s)


def test_same_seed_same_episode_and_bad_input():
    env = BearingFormationEnv()

    def roll(seed):
        obs, _ = env.reset(seed=seed)
        out = [np.concatenate([o["bearings"].ravel() for o in obs.values()])]
        for _ in range(5):
            acts = {a: np.full(env.action_space(a).shape, 0.3, np.float32) for a in env.agents}
            obs, *_ = env.step(acts)
            out.append(np.concatenate([o["bearings"].ravel() for o in obs.values()]))
        return np.array(out)

    assert np.array_equal(roll(4), roll(4))
    assert not np.allclose(roll(4), roll(5))
    env.reset(seed=0)
    acts = {a: np.zeros(env.action_space(a).shape, np.float32) for a in env.agents}
    with pytest.raises(InvalidInputError):
        env.step({k: v for k, v in acts.items() if k != "ugv0"})
    with pytest.raises(InvalidInputError):
        env.step({**acts, "uav0": np.zeros(4)})
    with pytest.raises(InvalidConfigError):  # agent 2 measures nobody
        BearingFormationEnv(Team.build(["ugv", "ugv", "ugv"], [[0, 0, 0], [2, 0, 0], [0, 2, 0]],
                                       edges=[(0, 1), (1, 2), (0, 2), (1, 0)]))
    with pytest.raises(InvalidConfigError):
        SAFormationPolicy(BearingFormationEnv(observe_relative_state=False))
    with pytest.raises(InvalidConfigError):
        BearingFormationEnv(max_speed=0.0)


def test_sa_policy_settles_as_the_library_loop():
    """The SA law through the env API settles the §2.5 team as ``simulate`` does, seed 2.

    With an action box wide enough that no command is clipped (8 m/s, 8 rad/s: a power of
    two, so the normalisation is exact) and the same generator (start, then the bearing noise
    in the same order), the env reproduces the library's run: the same settling times (overall
    and per group) and the same final poses to rounding.
    """
    team = thesis_team()
    rng = np.random.default_rng(2)
    ref = simulate(team, sa_controller(team, k_c=2.0), sample_start(team, rng), rng)
    assert ref.t_s is not None

    env = BearingFormationEnv(team, max_speed=8.0, max_rate=8.0)
    pol = SAFormationPolicy(env, k_c=2.0)
    obs, _ = env.reset(seed=2)
    total = 0.0
    while env.agents:
        obs, rew, term, trunc, infos = env.step(pol.act(obs))
        total += rew["ugv0"]
    info = infos["ugv0"]
    assert all(term.values()) and info["phase"] == "settled"
    assert pol.clipped == 0
    assert info["t_s"] == pytest.approx(ref.t_s, abs=1e-9)
    for g, t in ref.t_s_groups.items():
        assert info["t_s_groups"][g] == pytest.approx(t, abs=1e-9)
    x = env.state()
    assert np.allclose(x[:, :3], ref.final_positions, atol=1e-9)
    assert total < 0.0


def _head_on(env, x1: float, seed: int = 0):
    """Agents 0 and 1 (point2) driven at each other at 1 m/s from ``x1`` m apart; returns the
    steps as (observations, rewards, terminations, infos) until the episode ends."""
    from hmas.sim.systems.formation import Start

    st = Start(np.array([[0.0, 0, 0], [x1, 0, 0], [1, 2, 0]]), np.tile([1.0, 0, 0, 0], (3, 1)))
    obs, _ = env.reset(seed=seed, options={"start": st})
    out = [(obs, None, None, None)]
    go = {"agent0": np.array([1, 0], np.float32), "agent1": np.array([-1, 0], np.float32),
          "agent2": np.zeros(2, np.float32)}
    for _ in range(20):
        obs, r, te, _, inf = env.step(go)
        out.append((obs, r, te, inf))
        if not env.agents:
            break
    return out


def _point_team():
    from hmas.sim.systems.formation import Team

    return Team.build(["point2", "point2", "point2"], positions=[[0, 0, 0], [2, 0, 0], [1, 2, 0]])


def test_collision_radius_ends_the_episode_before_agents_pass_through_each_other():
    env = BearingFormationEnv(_point_team(), collision_radius=0.1)
    steps = _head_on(env, 0.23)
    obs, r, te, inf = steps[-1]
    assert te["agent0"] and inf["agent0"]["phase"] == "collision"
    assert r["agent0"] == -env.collision_penalty
    # ended at the first sample closer than 0.1 m: the agents had not crossed yet
    assert len(steps) - 1 <= 3
    # the agents are still apart: the observation is the true one, unit bearings
    for o in obs.values():
        assert np.allclose(np.linalg.norm(o["bearings"], axis=1), 1.0, atol=1e-6)
    # without the radius the same drive passes through (the thesis' point agents)
    steps0 = _head_on(BearingFormationEnv(_point_team()), 0.23)
    assert all(s[3]["agent0"]["phase"] != "collision" for s in steps0[1:])


def test_agents_meeting_at_one_point_end_with_the_last_observation_deterministically():
    env = BearingFormationEnv(_point_team())
    a, b = _head_on(env, 0.2, seed=3), _head_on(env, 0.2, seed=3)
    obs, r, te, inf = a[-1]
    assert inf["agent0"]["phase"] == "collision" and inf["agent0"]["alpha"] is None
    for agent, o in obs.items():
        for key, v in o.items():
            assert np.array_equal(v, a[-2][0][agent][key])  # the step before
            assert np.array_equal(v, b[-1][0][agent][key])  # the same seed, the same
        assert env.observation_space(agent).contains(o)


def test_reset_infos_carry_every_documented_key_and_bad_radius_is_refused():
    env = BearingFormationEnv()
    _, infos = env.reset(seed=0)
    assert set(next(iter(infos.values()))) == {"t", "alpha", "t_s", "t_s_groups", "phase"}
    for bad in (-0.1, float("nan"), "0.3", True):
        with pytest.raises(InvalidConfigError, match="collision_radius"):
            BearingFormationEnv(collision_radius=bad)
