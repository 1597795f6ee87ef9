"""Public builders of :mod:`hmas.sim.systems.formation` for any team (issue 12).

Random teams (kinds, sizes 3-20) are built through the public API and simulated with SA on a
short horizon; bad input is a typed error and nothing is simulated.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from hmas.errors import DegenerateGeometryError, InvalidConfigError, InvalidInputError
from hmas.rigidity import analyze
from hmas.sim.systems.formation import (
    SimSettings,
    Start,
    Team,
    ma_controller,
    sa_controller,
    sample_start,
    simulate,
    thesis_team,
)

KINDS = ("uav", "uav_4dof", "ugv", "point2", "point3")


def _random_team(rng: np.random.Generator, n: int) -> Team:
    """A random IBR team of ``n`` agents of random kinds (planar ones on z = 0)."""
    while True:
        kinds = [KINDS[k] for k in rng.integers(0, len(KINDS), n)]
        p = rng.uniform(-5.0, 5.0, (n, 3))
        planar = np.array([k in ("ugv", "point2") for k in kinds])
        p[planar, 2] = 0.0
        yaw = rng.uniform(-np.pi, np.pi, n)
        yaw[[k in ("point2", "point3") for k in kinds]] = 0.0
        edges = {(i, int(j)) for i in range(n)
                 for j in rng.choice(np.delete(np.arange(n), i), min(4, n - 1), replace=False)}
        team = Team.build(kinds, p, sorted(edges), yaw=yaw, undirected=True)
        if analyze(team.desired).infinitesimally_rigid:
            return team


@pytest.mark.parametrize("seed", range(6))
def test_random_teams_simulate_sa(seed):
    """Sizes 3-20, any kinds: SA runs on the engine; planar agents stay on z = 0 and level,
    agents without rotation keep their attitude, and α decreases from its start."""
    rng = np.random.default_rng(seed)
    n = int(rng.integers(3, 21))
    team = _random_team(rng, n)
    start = sample_start(team, rng, half_width=6.0, height=(0.5, 2.0))
    st = SimSettings(dt=0.05, horizon=3.0, sigma=math.radians(0.5), record=True)
    run = simulate(team, sa_controller(team, k_c=1.0), start, np.random.default_rng(seed), st)
    assert run.engine.stop_reason in ("timeout", "settled")
    assert run.steps == 60 and run.positions.shape == (61, n, 3)
    pl = team.planar
    assert np.all(run.positions[:, pl, 2] == 0.0)
    np.testing.assert_allclose(run.quaternions[:, pl, 1:3], 0.0, atol=1e-12)
    fixed = np.array([a.c_o == 0 for a in team.desired.actuation])
    assert np.array_equal(run.quaternions[:, fixed], np.broadcast_to(
        team.desired.quaternions[fixed], run.quaternions[:, fixed].shape))
    assert run.alpha[-1] < run.alpha[0]
    # the energy is the sum of the recorded command norms times dt (ZOH)
    nrm = run.engine.records["norm"][:run.steps]
    assert run.E_total == pytest.approx(float(np.sum(nrm)) * st.dt, rel=1e-12)


def test_same_seed_same_run_and_seed_changes_it():
    team = thesis_team()
    st = SimSettings(horizon=2.0)
    runs = [simulate(team, sa_controller(team, 2.0), sample_start(team, np.random.default_rng(s)),
                     np.random.default_rng(s), st) for s in (4, 4, 5)]
    assert np.array_equal(runs[0].alpha, runs[1].alpha)
    assert not np.array_equal(runs[0].alpha, runs[2].alpha)


def test_ma_groups_come_from_the_kinds():
    """A mixed 7-agent team with the UAVs first: MA finds its sub-formations by kind."""
    t = thesis_team()
    order = [4, 5, 6, 0, 1, 2, 3]  # UAVs first
    inv = np.argsort(order)
    edges = [(int(inv[i]), int(inv[j])) for i, j in t.graph.edges.tolist()]
    team = Team.build([t.kinds[i] for i in order], t.desired.positions[order], edges)
    ma = ma_controller(team)
    assert ma.ugv.tolist() == [3, 4, 5, 6] and ma.uav.tolist() == [0, 1, 2]
    assert team.leader() in {(g, a) for g in range(3, 7) for a in range(3)}


def test_team_from_the_rigidity_file_format(tmp_path):
    f = tmp_path / "team.toml"
    f.write_text('edges = [[0, 1], [1, 2], [2, 0], [1, 0], [2, 1], [0, 2]]\n'
                 '[[agents]]\nkind = "ugv"\nposition = [0.0, 0.0, 0.0]\n'
                 '[[agents]]\nkind = "ugv"\nposition = [2.0, 0.0, 0.0]\n'
                 '[[agents]]\nkind = "uav"\nposition = [1.0, 1.0, 2.0]\n')
    team = Team.from_file(f)
    assert team.kinds == ("ugv", "ugv", "uav") and team.graph.m == 6
    assert Team.from_file("formation_sec2_5").n == 7  # a bundled file by name


@pytest.mark.parametrize("build, err, text", [
    (lambda: Team.build(["ugv", "tank"], [[0, 0, 0], [1, 0, 0]]), InvalidConfigError,
     "unknown agent kind 'tank'"),
    (lambda: Team.build(["uav", "uav"], [[0, 0, 0], [1, 0, 1]], [(0, 2)]), InvalidInputError,
     "missing agent"),
    (lambda: Team.build(["uav", "uav"], [[0, 0, 0], [np.nan, 0, 1]]), InvalidInputError,
     "NaN"),
    (lambda: Team.build(["ugv", "uav"], [[0, 0, 1.0], [1, 0, 1]]), InvalidInputError,
     "ground z = 0"),
    (lambda: Team.build(["uav"], [[0, 0, 0], [1, 0, 1]]), InvalidInputError, r"\(n, 3\)"),
    (lambda: Team.build(["uav"] * 3, np.eye(3), [(0, 1.5)]), InvalidInputError, "integers"),
])
def test_bad_team_is_a_typed_error(build, err, text):
    with pytest.raises(err, match=text):
        build()


def _no_sim(monkeypatch):
    """Make any engine run fail the test: a bad start must be refused before simulating."""
    import hmas.sim.systems.formation as F

    def boom(*a, **k):
        raise AssertionError("simulated despite bad input")

    monkeypatch.setattr(F, "engine_simulate", boom)


@pytest.mark.parametrize("edit, err, text", [
    (lambda p, q: p.__setitem__((0, 2), 0.5), InvalidInputError, "must start on the ground"),
    (lambda p, q: q.__setitem__(0, [0.9, 0.4, 0.0, 0.0]), InvalidInputError, "level"),
    (lambda p, q: p.__setitem__((5, 1), np.nan), InvalidInputError, "NaN"),
    (lambda p, q: p.__setitem__(1, p[0]), DegenerateGeometryError, "same position"),
])
def test_bad_start_is_refused_before_simulating(monkeypatch, edit, err, text):
    team = thesis_team()
    st = sample_start(team, np.random.default_rng(0))
    p, q = st.positions.copy(), st.quaternions.copy()
    edit(p, q)
    _no_sim(monkeypatch)
    with pytest.raises(err, match=text):
        simulate(team, sa_controller(team), Start(p, q), np.random.default_rng(0))


def test_controller_for_another_team_is_refused():
    team = thesis_team()
    other = Team.build(["uav"] * 3, [[0, 0, 0], [1, 0, 0], [0, 1, 1]])
    st = sample_start(team, np.random.default_rng(0))
    with pytest.raises(InvalidInputError, match="not built for this team"):
        simulate(team, sa_controller(other), st, np.random.default_rng(0))


def test_ma_needs_both_kinds():
    team = Team.build(["uav"] * 3, [[0, 0, 0], [1, 0, 0], [0, 1, 1]])
    with pytest.raises(InvalidInputError, match="planar agents"):
        ma_controller(team)


def test_doc_snippet_runs():
    """The first Python block of docs/formation.md ("use it for your own robots") runs."""
    import re
    from pathlib import Path

    text = (Path(__file__).resolve().parents[1] / "docs" / "formation.md").read_text()
    code = re.search(r"```python\n(.*?)```", text, re.S).group(1)
    ns: dict = {}
    exec(compile(code, "docs/formation.md", "exec"), ns)
    assert ns["run"].t_s is not None and ns["run"].E_s > 0
    assert ns["ma"].ugv.tolist() == [0, 1, 2] and ns["ma"].uav.tolist() == [3, 4]


def test_collision_ends_the_run_unsettled():
    """A controller that drives agent 0 into agent 1 at 1 m/s: the run stops at the sample
    where they meet (t = 1 s at dt = 0.05 s), nothing is recorded there, ``collided`` is set."""
    from hmas.control.formation import FormationCommand
    from hmas.models.kinematics import selection_arrays

    team = Team.build(["point3"] * 3, [[0, 0, 0], [1, 0, 0], [0, 1, 0]], "complete")

    class Ram:
        graph, sel = team.graph, selection_arrays(team.desired.actuation)

        def reset(self):
            pass

        def step(self, b, d, rel, p, q, dt):
            v = np.zeros((3, 3))
            v[0, 0] = 1.0
            return FormationCommand(v, np.zeros((3, 3)), v, np.zeros((3, 3)))

    start = Start(np.array([[0.0, 0, 0], [1, 0, 0], [0.5, -1, 0]]), np.tile([1.0, 0, 0, 0], (3, 1)))
    run = simulate(team, Ram(), start, np.random.default_rng(0),
                   SimSettings(dt=0.05, horizon=5.0, sigma=0.0))
    assert run.collided and run.t_s is None and run.engine.stop_reason == "collision"
    assert len(run.alpha) == 20 and run.engine.steps == 20  # samples t = 0 .. 0.95 s
    assert run.E_total == pytest.approx(20 * 0.05)  # ‖δ‖ = 1 for 1 s
