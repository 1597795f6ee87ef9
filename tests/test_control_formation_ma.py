"""MA baseline: the hot-path ``MAController.step`` against the reference functions.

``MAController.step`` precomputes the constants of ``x*`` and runs the PIDs and quaternion
products on floats; these tests replay the step as the composition of the public functions
of :mod:`hmas.control.formation.ma` (``sa_command``, ``zelazo_se2_command``,
``leader_follower_twist``, ``trivial_twist_velocities``, ``commands_to_body``,
``body_to_commands``) and require the same bits, step after step (the PID memories included).
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from hmas.control.formation import (
    MAController,
    MAParams,
    MAState,
    PIDGains,
    edge_topology,
    leader_follower_twist,
    measure_bearings,
    pid_step,
    relative_geometry,
    sa_command,
    trivial_twist_velocities,
    true_bearings,
    zelazo_se2_command,
)
from hmas.control.formation.ma import _pid_lists
from hmas.geometry import quat_from_axis_angle
from hmas.models.kinematics import body_to_commands, commands_to_body, rotations
from hmas.rigidity import GeneralizedFramework, SensingGraph
from hmas.sim.systems.formation import thesis_team

_TEAM = thesis_team()


def _reference_step(ctl: MAController, state: MAState, b, d, rel, p, q, dt):
    """The MA step composed from the public functions: ``(command arrays, state, errors)``."""
    prm = ctl.params
    n = ctl.sel.n
    v, w = np.zeros((n, 3)), np.zeros((n, 3))
    kG, kA = ctl.kG, ctl.kA
    if prm.ugv_law == "angle":
        vG, wG = zelazo_se2_command(ctl.topo_G, b[kG], ctl.betaG_star, d[kG], rel[kG],
                                    prm.k_ugv * prm.gain_scale)
    else:
        vG, wG = commands_to_body(ctl.sel_G, *sa_command(
            ctl.topo_G, ctl.sel_G, b[kG], ctl.bG_star, d[kG], rel[kG],
            prm.k_ugv * prm.gain_scale))
    v[ctl.ugv], w[ctl.ugv] = vG, wG
    vA, wA = commands_to_body(ctl.sel_A, *sa_command(
        ctl.topo_A, ctl.sel_A, b[kA], ctl.bA_star, d[kA], rel[kA], prm.k_uav * prm.gain_scale))
    v_bar, w_bar, s_A, new, errs = leader_follower_twist(prm, state, ctl.refs, p, q, ctl.uav,
                                                         ctl.ugv, ctl.leader, dt)
    vt, wt = trivial_twist_velocities(p[ctl.uav], rotations(q[ctl.uav]), v_bar, w_bar, s_A)
    v[ctl.uav] = vA + vt
    w[ctl.uav] = wA + wt
    dp, do = body_to_commands(ctl.sel, v, w)
    v, w = commands_to_body(ctl.sel, dp, do)
    return (dp, do, v, w), new, errs


def _permuted(fw: GeneralizedFramework, perm) -> GeneralizedFramework:
    """``fw`` with agent ``perm[k]`` renamed ``k`` (groups no longer contiguous)."""
    inv = np.argsort(perm)
    edges = [(int(inv[i]), int(inv[j])) for i, j in fw.graph.edges.tolist()]
    return GeneralizedFramework(SensingGraph.from_edges(fw.n, edges), fw.positions[perm],
                                fw.quaternions[perm], tuple(fw.actuation[i] for i in perm))


def _same(a, b) -> bool:
    return np.asarray(a).tobytes() == np.asarray(b).tobytes()


@pytest.mark.parametrize("law", ["chordal", "angle"])
@pytest.mark.parametrize("permute", [False, True])
def test_ma_step_is_bitwise_the_reference_composition(law, permute):
    """40 noisy steps from a perturbed start: every command, PID memory and error is the
    reference's, bit for bit (the simulator moves the agents along the commands)."""
    fw = _TEAM.ma_framework()
    groups = _TEAM.agent_groups()
    uav, ugv, leader = groups["aerial"], groups["ground"], _TEAM.leader()
    if permute:
        perm = np.array([4, 0, 5, 1, 6, 2, 3])
        fw = _permuted(fw, perm)
        inv = np.argsort(perm)
        uav, ugv, leader = inv[uav], inv[ugv], (int(inv[leader[0]]), int(inv[leader[1]]))
    prm = MAParams(ugv_law=law, pid_v=PIDGains(0.3, 0.4, 0.2, 0.05),
                   pid_q=PIDGains(0.3, 0.4, 0.2, 0.05), pid_rho=PIDGains(0.3, 0.4, 0.2, 0.05))
    ctl = MAController(fw, uav, ugv, leader, prm)
    assert all(isinstance(ix, slice) for ix in ctl._ix) != permute
    rng = np.random.default_rng(3)
    p = fw.positions + rng.uniform(-1.0, 1.0, fw.positions.shape)
    p[np.asarray(ugv), 2] = 0.0
    q = quat_from_axis_angle(np.tile([0, 0, 1.0], (fw.n, 1)),
                             np.deg2rad(rng.uniform(-30, 30, fw.n)))
    topo = edge_topology(fw.graph)
    state, dt = MAState(), 0.05
    clipped = False
    for _ in range(40):
        b_true, d = true_bearings(topo, p, rotations(q))
        b = measure_bearings(b_true, np.deg2rad(2.0), rng)
        _, rel = relative_geometry(topo, p, q)
        ref, state, errs = _reference_step(ctl, state, b, d, rel, p, q, dt)
        cmd = ctl.step(b, d, rel, p, q, dt)
        for x, y in zip((cmd.delta_p, cmd.delta_o, cmd.v, cmd.w), ref):
            assert _same(x, y)
        for f in ("i_v", "i_q", "e_v", "e_q"):
            assert _same(getattr(ctl.state, f), getattr(state, f)), f
        for f in ("i_rho", "e_rho"):
            assert repr(getattr(ctl.state, f)) == repr(getattr(state, f)), f
        assert repr(ctl.last_errors) == repr(errs)
        clipped |= bool(np.any(np.abs(state.i_v) == 0.05))
        p = p + dt * np.einsum("nij,nj->ni", rotations(q), cmd.v)
    assert clipped  # the anti-windup clamp was exercised
    assert np.max(np.abs(cmd.v)) > 1e-3  # the commands are not trivially zero


def test_pid_on_floats_is_numpy_pid_bit_for_bit():
    """The float PID of the hot path == :func:`pid_step` (np.clip) on NaN, ±inf, ±0 and
    values at the clamp, with and without a previous error, for i_limit 0 and > 0."""
    vals = [0.0, -0.0, 1.0, -1.0, 2.0, -2.0, 0.05, -0.05, np.nan, np.inf, -np.inf, 1e-300]
    for lim in (0.0, 0.05, 2.0):
        g = PIDGains(0.3, 0.02, 0.1, lim)
        for e, i, prev in itertools.product(vals, vals, vals + [None]):
            with np.errstate(invalid="ignore"):
                out, integ = pid_step(g, 1.3, np.array([e]), np.array([i]),
                                      None if prev is None else np.array([prev]), 0.1)
                out2, integ2 = _pid_lists(g, 1.3, [e], [i], None if prev is None else [prev],
                                          0.1)
            assert _same(out, np.array(out2)) and _same(integ, np.array(integ2)), (lim, e, i)


@pytest.mark.parametrize("law", ["chordal", "angle"])
def test_step_many_is_each_controllers_step_bit_for_bit(law):
    """``MAController.step_many`` on 5 worlds whose PIDs have different histories (one
    fresh, one with hand-made memories) == each controller's own ``step``, 8 steps in a row
    (two on a subset of the worlds);
    a controller of another setup is refused by ``same_setup``."""
    fw = _TEAM.ma_framework()
    groups = _TEAM.agent_groups()
    prm = MAParams(ugv_law=law, pid_v=PIDGains(0.3, 0.4, 0.2, 0.05),
                   pid_q=PIDGains(0.3, 0.4, 0.2, 0.05), pid_rho=PIDGains(0.3, 0.4, 0.2, 0.05))

    def make():
        return MAController(fw, groups["aerial"], groups["ground"], _TEAM.leader(), prm)

    k, dt = 5, 0.05
    many, one = [make() for _ in range(k)], [make() for _ in range(k)]
    assert all(many[0].same_setup(c) for c in many[1:] + one)
    assert not many[0].same_setup(MAController(fw, groups["aerial"], groups["ground"],
                                               _TEAM.leader(), prm.with_scale(2.0)))
    rng = np.random.default_rng(5)
    topo = edge_topology(fw.graph)
    P = fw.positions + rng.uniform(-1.5, 1.5, (k,) + fw.positions.shape)
    P[:, np.asarray(groups["ground"]), 2] = 0.0
    Q = quat_from_axis_angle(np.tile([0, 0, 1.0], (k * fw.n, 1)),
                             np.deg2rad(rng.uniform(-40, 40, k * fw.n))).reshape(k, fw.n, 4)

    def inputs(c):
        b_true, d = true_bearings(topo, P[c], rotations(Q[c]))
        return measure_bearings(b_true, np.deg2rad(2.0), rng), d, relative_geometry(
            topo, P[c], Q[c])[1]

    for c in range(1, k - 1):  # different histories, world by world (c = 0 stays fresh)
        for _ in range(c):
            b, d, rel = inputs(c)
            many[c].step(b, d, rel, P[c], Q[c], dt)
            one[c].step(b, d, rel, P[c], Q[c], dt)
    hand = MAState(np.array([0.05, -0.05, 0.0]), np.array([-0.0, 0.01, -0.05]), 0.05,
                   np.array([1.0, -2.0, 0.5]), np.array([0.1, 0.0, -0.1]), -0.3)
    many[-1].state = one[-1].state = hand
    for it in range(8):  # steps 3-4 on a subset of the worlds (others stopped), then all
        rows = [0, 2, 4] if it in (3, 4) else list(range(k))
        ins = [inputs(c) for c in rows]
        b, d, rel = (np.stack([x[j] for x in ins]) for j in range(3))
        out = MAController.step_many([many[c] for c in rows], b, d, rel, P[rows], Q[rows], dt)
        for r, c in enumerate(rows):
            cmd = one[c].step(b[r], d[r], rel[r], P[c], Q[c], dt)
            for x, y in zip(out, (cmd.delta_p, cmd.delta_o, cmd.v, cmd.w)):
                assert _same(x[r], y)
            for f in ("i_v", "i_q", "e_v", "e_q"):
                assert _same(getattr(many[c].state, f), getattr(one[c].state, f)), f
            for f in ("i_rho", "e_rho"):
                assert repr(getattr(many[c].state, f)) == repr(getattr(one[c].state, f))
            assert repr(many[c].last_errors) == repr(one[c].last_errors)
        P[rows] = P[rows] + dt * np.einsum("knij,knj->kni", rotations(
            Q[rows].reshape(-1, 4)).reshape(len(rows), fw.n, 3, 3), out[2])
    assert np.max(np.abs(out[2])) > 1e-3


def test_step_many_honours_a_subclass_step():
    """A subclass that overrides ``step`` is stepped through it (world by world)."""
    fw = _TEAM.ma_framework()
    groups = _TEAM.agent_groups()
    calls = []

    class Logged(MAController):
        def step(self, *args):
            calls.append(self)
            return super().step(*args)

    ctls = [Logged(fw, groups["aerial"], groups["ground"], _TEAM.leader()) for _ in range(2)]
    topo = edge_topology(fw.graph)
    R = rotations(fw.quaternions)
    b, d = true_bearings(topo, fw.positions + 0.1, R)
    rel = relative_geometry(topo, fw.positions, fw.quaternions)[1]
    out = MAController.step_many(ctls, np.stack([b, b]), np.stack([d, d]), np.stack([rel, rel]),
                                 np.stack([fw.positions] * 2), np.stack([fw.quaternions] * 2),
                                 0.05)
    assert calls == ctls and out[0].shape == (2, fw.n, 3)
