"""Unit tests of the heterogeneous formation controllers (thesis §2.3-2.5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from hmas.control.formation import (
    MAController,
    MAParams,
    PIDGains,
    SAController,
    SAParams,
    check_feasible_shape,
    edge_topology,
    mean_bearing_error,
    measure_bearings,
    pid_step,
    planar_similarity,
    relative_geometry,
    sa_command,
    sa_command_matrix,
    trivial_twist_velocities,
    true_bearings,
    zelazo_se2_command,
)
from hmas.errors import (
    DegenerateGeometryError,
    InfeasibleShapeError,
    InvalidConfigError,
    InvalidInputError,
    NotRigidError,
)
from hmas.geometry import (
    isotropic_cov,
    perturb_bearings,
    quat_from_axis_angle,
    quat_to_rotation,
    skew,
)
from hmas.models.kinematics import (
    pack_commands,
    pose_rates,
    selection_arrays,
    step_poses,
    unpack_commands,
)
from hmas.rigidity import (
    GeneralizedFramework,
    SensingGraph,
    bearings,
    velocity_rigidity_matrix,
)
from hmas.sim.systems.formation import SimSettings, thesis_team
from hmas.sim.systems.formation import run_closed_loop as simulate

_TEAM = thesis_team()
UGV, UAV = (0, 1, 2, 3), (4, 5, 6)
LEADER = _TEAM.leader()


def desired_framework(which: str = "full") -> GeneralizedFramework:
    """The §2.5 desired framework with graph G (``"full"``) or the MA graph (``"ma"``)."""
    return _TEAM.desired if which == "full" else _TEAM.ma_framework()


def sub_framework(fw: GeneralizedFramework, agents) -> GeneralizedFramework:
    """The sub-framework induced by ``agents`` (edges among them only, local indices)."""
    agents = list(agents)
    loc = {a: k for k, a in enumerate(agents)}
    edges = [(loc[i], loc[j]) for i, j in fw.graph.edges.tolist() if i in loc and j in loc]
    return GeneralizedFramework(SensingGraph.from_edges(len(agents), edges),
                                fw.positions[agents], fw.quaternions[agents],
                                tuple(fw.actuation[a] for a in agents))


def test_thesis_team_leader_and_groups_derived_from_kinds():
    """MA's sub-formations and leader pair come from the kinds, not from fixed indices."""
    assert LEADER == (0, 4)
    g = _TEAM.agent_groups()
    assert g["ground"].tolist() == list(UGV) and g["aerial"].tolist() == list(UAV)


def _random_quats(rng, n):
    q = rng.standard_normal((n, 4))
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def _random_framework(rng, n=9, kinds=("uav", "ugv", "uav_4dof", "point3"), deg=3):
    edges = set()
    for i in range(n):
        for j in rng.choice(np.delete(np.arange(n), i), deg, replace=False):
            edges.add((i, int(j)))
    g = SensingGraph.from_edges(n, sorted(edges))
    acts = [kinds[i % len(kinds)] for i in range(n)]
    q = _random_quats(rng, n)
    # planar kinds keep a yaw-only attitude
    for i, a in enumerate(acts):
        if a == "ugv":
            q[i] = quat_from_axis_angle([0.0, 0.0, 1.0], rng.uniform(-np.pi, np.pi))
    return GeneralizedFramework(g, rng.uniform(-5, 5, (n, 3)), q, tuple(acts))


# ---------------------------------------------------------------------------- SA law
@pytest.mark.parametrize("seed", [0, 1, 2])
def test_sa_law_equals_kc_BT_bstar(seed):
    """(2.25) per agent == (2.13) k_c B_G^T b* with B_G from hmas.rigidity (errata rows)."""
    rng = np.random.default_rng(seed)
    fw = _random_framework(rng)
    # desired bearings: those of another random configuration (any unit vectors work here)
    b_star = bearings(fw.with_configuration(rng.uniform(-5, 5, (fw.n, 3))))
    topo = edge_topology(fw.graph)
    sel = selection_arrays(fw.actuation)
    b, d = true_bearings(topo, fw.positions, fw.rotations)
    d2, rel = relative_geometry(topo, fw.positions, fw.quaternions)
    np.testing.assert_allclose(d, d2, rtol=1e-14)
    k_c = 1.7
    dp, do = sa_command(topo, sel, b, b_star, d, rel, k_c)
    ours = pack_commands(sel, dp, do)
    ref = sa_command_matrix(fw, b_star, k_c)
    # two evaluations of the same sums in different orders: rounding only
    np.testing.assert_allclose(ours, ref, rtol=1e-12, atol=1e-12)
    # and through the controller class
    ctl = SAController(fw.graph, fw.actuation, b_star, SAParams(k_c))
    np.testing.assert_allclose(ctl.command(b, d, rel).packed(sel), ref, atol=1e-12)


def test_sa_distance_scaled_variant_matches_printed_formula():
    """scaling="distance" is (2.25) as printed (weights d_ij), evaluated here edge by edge."""
    rng = np.random.default_rng(5)
    fw = _random_framework(rng, n=6)
    b_star = bearings(fw.with_configuration(rng.uniform(-5, 5, (fw.n, 3))))
    topo = edge_topology(fw.graph)
    sel = selection_arrays(fw.actuation)
    b, d = true_bearings(topo, fw.positions, fw.rotations)
    _, rel = relative_geometry(topo, fw.positions, fw.quaternions)
    dp, do = sa_command(topo, sel, b, b_star, d, rel, 0.8, scaling="distance")
    R = fw.rotations
    ref_p = np.zeros((fw.n, 3))
    ref_o = np.zeros((fw.n, 3))
    for k, (i, j) in enumerate(fw.graph.edges):
        P = np.eye(3) - np.outer(b[k], b[k])
        Spi, Spj = fw.actuation[i].S_p, fw.actuation[j].S_p
        ref_p[i, :Spi.shape[1]] -= 0.8 * d[k] * Spi.T @ P.T @ b_star[k]
        ref_p[j, :Spj.shape[1]] += 0.8 * d[k] * Spj.T @ R[j].T @ R[i] @ P.T @ b_star[k]
        So = fw.actuation[i].S_o
        if So.shape[1]:
            ref_o[i, :So.shape[1]] += 0.8 * So.T @ skew(b[k]).T @ b_star[k]
    np.testing.assert_allclose(dp, ref_p, atol=1e-12)
    np.testing.assert_allclose(do, ref_o, atol=1e-12)


def test_sa_invalid_inputs():
    fw = desired_framework()
    with pytest.raises(InvalidConfigError):
        SAParams(k_c=-1.0)
    with pytest.raises(InvalidConfigError):
        SAParams(scaling="squared")
    with pytest.raises(InvalidInputError):
        SAController(fw.graph, fw.actuation, np.ones((fw.graph.m, 3)))  # not unit
    with pytest.raises(InvalidInputError):
        SAController(fw.graph, fw.actuation, bearings(fw)[:-1])  # wrong shape


def test_non_rigid_graph_is_rejected():
    """A formation whose sensing graph is not IBR at x* -> NotRigidError naming the reason."""
    fw = desired_framework()
    keep = [(i, j) for i, j in fw.graph.edges.tolist() if not (i in UAV and j in UGV)
            and not (i in UGV and j in UAV)][:-2] + [(4, 0), (0, 4)]
    bad = fw.with_graph(SensingGraph.from_edges(7, keep))
    with pytest.raises(NotRigidError, match="not infinitesimally bearing rigid"):
        SAController.from_framework(bad)
    ma_bad = fw.with_graph(SensingGraph.from_edges(7, [(0, 1), (1, 0), (1, 2), (2, 1), (2, 3),
                                                       (3, 2), (3, 0), (0, 3), (4, 5), (5, 4),
                                                       (5, 6), (6, 5), (6, 4), (4, 6)]))
    with pytest.raises(NotRigidError, match="UGV sub-formation"):
        MAController(ma_bad, UAV, UGV, LEADER)


def test_infeasible_shape_is_rejected():
    """Bearings that no configuration realises -> InfeasibleShapeError."""
    fw = desired_framework()
    b = bearings(fw)
    assert check_feasible_shape(fw.graph, b, fw.quaternions).shape == (7, 3)
    bad = b.copy()
    k = 0  # edge (0, 1): tilt it by 20 degrees out of the others' agreement
    c, s = math.cos(0.35), math.sin(0.35)
    bad[k] = np.array([[c, -s, 0], [s, c, 0], [0, 0, 1.0]]) @ b[k]
    with pytest.raises(InfeasibleShapeError, match="infeasible"):
        SAController(fw.graph, fw.actuation, bad, desired_quaternions=fw.quaternions)
    flipped = b.copy()
    flipped[[0, 1]] = -flipped[[0, 1]]  # i sees j behind it and j sees i behind it
    with pytest.raises(InfeasibleShapeError):
        check_feasible_shape(fw.graph, flipped, fw.quaternions)


def test_agents_starting_at_same_point_rejected():
    fw = desired_framework()
    ctl = SAController.from_framework(fw)
    p0 = fw.positions.copy()
    p0[3] = p0[1]
    with pytest.raises(DegenerateGeometryError, match="agents 1 and 3"):
        simulate(ctl, p0, fw.quaternions, fw.graph, bearings(fw), np.random.default_rng(0))


# ---------------------------------------------------------------------------- Lyapunov
def _perturbed_start(fw, rng, dp=0.4, dyaw=8.0):
    p = fw.positions + rng.uniform(-dp, dp, fw.positions.shape)
    p[list(UGV), 2] = 0.0
    yaw = np.deg2rad(rng.uniform(-dyaw, dyaw, fw.n))
    q = quat_from_axis_angle(np.tile([0, 0, 1.0], (fw.n, 1)), yaw)
    return p, q


def test_noiseless_sa_lyapunov_decreases_and_converges():
    """Prop. 2.6/2.7: V = ½‖b_G - b*‖² (2.15) decreases monotonically and the bearing error
    goes to zero from a neighbourhood of x* (noiseless, k_c dt = 0.02 so the sampled loop
    follows the continuous flow)."""
    fw = desired_framework()
    rng = np.random.default_rng(3)
    p0, q0 = _perturbed_start(fw, rng)
    ctl = SAController.from_framework(fw, SAParams(1.0))
    st = SimSettings(dt=0.02, horizon=60.0, sigma=0.0, stop_at_settle=False, record=True)
    res = simulate(ctl, p0, q0, fw.graph, bearings(fw), rng, st)
    topo = edge_topology(fw.graph)
    b_star = bearings(fw)
    V = np.array([0.5 * np.sum((true_bearings(topo, P, quat_to_rotation(Q))[0] - b_star) ** 2)
                  for P, Q in zip(res.positions, res.quaternions)])
    assert V[0] > 1e-3
    assert np.all(np.diff(V) <= 1e-12 * V[0])  # non-increasing up to rounding
    assert V[-1] < 1e-6 * V[0]  # converging to zero (exponentially near x*)
    assert res.alpha[-1] < 2e-4
    # UGVs stayed on their plane with yaw-only attitudes; quaternions unit
    assert np.all(res.positions[:, list(UGV), 2] == 0.0)
    assert np.allclose(res.quaternions[:, list(UGV), 1:3], 0.0, atol=1e-14)
    assert np.allclose(np.linalg.norm(res.quaternions, axis=-1), 1.0, atol=1e-14)


# ---------------------------------------------------------------------------- MA pieces
def test_ma_ugv_subformation_law_converges_alone():
    """Zelazo et al. 2015 SE(2) law (angle form) on the UGV square (K4) from near x*."""
    fw = sub_framework(desired_framework(), UGV)
    rng = np.random.default_rng(4)
    p = fw.positions + np.c_[rng.uniform(-0.5, 0.5, (4, 2)), np.zeros(4)]
    q = quat_from_axis_angle(np.tile([0, 0, 1.0], (4, 1)), np.deg2rad(rng.uniform(-10, 10, 4)))
    topo = edge_topology(fw.graph)
    sel = selection_arrays(fw.actuation)
    bs = bearings(fw)
    beta_star = np.arctan2(bs[:, 1], bs[:, 0])
    a0 = mean_bearing_error(true_bearings(topo, p, quat_to_rotation(q))[0], bs)
    for _ in range(3000):
        b, d = true_bearings(topo, p, quat_to_rotation(q))
        _, rel = relative_geometry(topo, p, q)
        v, w = zelazo_se2_command(topo, b, beta_star, d, rel, 1.0)
        p, q = step_poses(p, q, v, w, 0.02, sel.planar)
    a1 = mean_bearing_error(true_bearings(topo, p, quat_to_rotation(q))[0], bs)
    assert a0 > 0.05 and a1 < 1e-3 * a0
    assert np.all(p[:, 2] == 0.0)
    # the chordal form (ma_ugv_law="chordal", the experiment's default) is the SA law on G_G
    st = SimSettings(dt=0.05, horizon=80.0, sigma=0.0, stop_at_settle=False)
    p0 = fw.positions + np.c_[rng.uniform(-0.5, 0.5, (4, 2)), np.zeros(4)]
    res = simulate(SAController.from_framework(fw, SAParams(1.0)), p0, q, fw.graph, bs, rng, st)
    assert res.alpha[0] > 0.05 and res.alpha[-1] < 1e-3 * res.alpha[0]  # 80 s


def test_ma_uav_subformation_law_converges_alone():
    """Michieletto & Cenedese 2019 law (k B_A^T b*_A) on the UAV triangle in R3xS3."""
    fw = sub_framework(desired_framework(), UAV)
    rng = np.random.default_rng(6)
    p = fw.positions + rng.uniform(-0.4, 0.4, (3, 3))
    q = _random_quats(rng, 3) * 0.15 + np.array([1.0, 0, 0, 0])
    q /= np.linalg.norm(q, axis=1, keepdims=True)
    ctl = SAController.from_framework(fw, SAParams(1.0))
    st = SimSettings(dt=0.02, horizon=80.0, sigma=0.0, stop_at_settle=False)
    res = simulate(ctl, p, q, fw.graph, bearings(fw), rng, st)
    assert res.alpha[0] > 0.05 and res.alpha[-1] < 1e-6


def test_leader_follower_actions_are_trivial_motions():
    """(2.29): common translation + scaling + rotation of the UAVs leaves their bearings
    unchanged: ḃ_A = B_u(x_A) u = 0 for any v̄, ω̄, s (checked at random states)."""
    rng = np.random.default_rng(7)
    fwA = sub_framework(desired_framework(), UAV)
    for _ in range(5):
        fw = fwA.with_configuration(rng.uniform(-4, 4, (3, 3)), _random_quats(rng, 3))
        v, w = trivial_twist_velocities(fw.positions, fw.rotations, rng.standard_normal(3),
                                        rng.standard_normal(3), float(rng.standard_normal()))
        bdot = velocity_rigidity_matrix(fw) @ np.concatenate([v.ravel(), w.ravel()])
        assert np.max(np.abs(bdot)) < 1e-12 * max(1.0, np.max(np.abs(v)))
        assert np.max(np.abs(v)) > 0.1  # the motion is not trivially zero


def test_ma_leader_follower_does_not_change_uav_bearings():
    """With the UAV sub-formation law switched off (k_uav tiny), an MA step moves the UAVs
    only by trivial motions: their mutual bearings are constant to first order."""
    fw = desired_framework(which="ma")
    rng = np.random.default_rng(8)
    p, q = _perturbed_start(fw, rng, dp=1.0, dyaw=20.0)
    p[list(UAV), 2] += 1.0
    ctl = MAController(fw, UAV, UGV, LEADER, MAParams(k_uav=1e-12))
    topo = edge_topology(fw.graph)
    b, d = true_bearings(topo, p, quat_to_rotation(q))
    _, rel = relative_geometry(topo, p, q)
    cmd = ctl.step(b, d, rel, p, q, 0.05)
    fwA = sub_framework(fw.with_configuration(p, q), UAV)
    u = np.concatenate([cmd.v[list(UAV)].ravel(), cmd.w[list(UAV)].ravel()])
    assert np.linalg.norm(u) > 1e-2
    assert np.max(np.abs(velocity_rigidity_matrix(fwA) @ u)) < 1e-10


def test_ma_noiseless_converges_near_desired_shape():
    fw_full = desired_framework()
    fw = desired_framework(which="ma")
    rng = np.random.default_rng(9)
    p0, q0 = _perturbed_start(fw, rng, dp=0.5, dyaw=10.0)
    ctl = MAController(fw, UAV, UGV, LEADER, MAParams())
    st = SimSettings(dt=0.05, horizon=120.0, sigma=0.0, stop_at_settle=False)
    res = simulate(ctl, p0, q0, fw_full.graph, bearings(fw_full), rng, st)
    assert res.alpha[-1] < 1e-3


def test_pid_and_planar_similarity():
    g = PIDGains(2.0, 1.0, 0.5, i_limit=0.3)
    out, integ = pid_step(g, 1.0, np.array([1.0, -1.0]), np.zeros(2), None, 0.1)
    np.testing.assert_allclose(integ, [0.1, -0.1])
    np.testing.assert_allclose(out, [2.1, -2.1])  # no derivative on the first sample
    out, integ = pid_step(g, 1.0, np.array([1.0, -1.0]), np.array([0.3, -0.3]),
                          np.array([0.5, -0.5]), 0.1)
    np.testing.assert_allclose(integ, [0.3, -0.3])  # clamped (anti-windup)
    np.testing.assert_allclose(out, [2.0 + 0.3 + 2.5, -(2.0 + 0.3 + 2.5)])
    with pytest.raises(InvalidConfigError):
        PIDGains(-1.0)
    rng = np.random.default_rng(1)
    src = rng.standard_normal((5, 3))
    s, psi, t = 1.7, 0.6, np.array([0.3, -2.0, 0.0])
    Rz = np.array([[math.cos(psi), -math.sin(psi), 0], [math.sin(psi), math.cos(psi), 0],
                   [0, 0, 1]])
    dst = s * src @ Rz.T + t
    s2, psi2, t2 = planar_similarity(src, dst)
    assert abs(s2 - s) < 1e-12 and abs(psi2 - psi) < 1e-12
    np.testing.assert_allclose(t2[:2], t[:2], atol=1e-12)


# ---------------------------------------------------------------------------- kinematics
def test_kinematics_zoh_step_matches_fine_integration_and_rates():
    rng = np.random.default_rng(11)
    n = 5
    p = rng.standard_normal((n, 3))
    q = _random_quats(rng, n)
    v = rng.standard_normal((n, 3))
    w = rng.standard_normal((n, 3))
    p1, q1 = step_poses(p, q, v, w, 0.5)
    pf, qf = p, q
    for _ in range(5000):  # many small exact steps = the same flow
        pf, qf = step_poses(pf, qf, v, w, 1e-4)
    np.testing.assert_allclose(p1, pf, atol=1e-9)
    np.testing.assert_allclose(q1, qf, atol=1e-9)
    pdot, qdot = pose_rates(q, v, w)
    p2, q2 = step_poses(p, q, v, w, 1e-7)
    np.testing.assert_allclose((p2 - p) / 1e-7, pdot, atol=1e-5)
    np.testing.assert_allclose((q2 - q) / 1e-7, qdot, atol=1e-5)
    with pytest.raises(InvalidInputError):
        step_poses(p, q, v, w, 0.0)


def test_pack_unpack_and_network_commands():
    fw = desired_framework()
    sel = selection_arrays(fw.actuation)
    assert sel.c == fw.c == 4 * 3 + 3 * 6
    delta = np.arange(sel.c, dtype=float)
    dp, do = unpack_commands(sel, delta)
    np.testing.assert_array_equal(pack_commands(sel, dp, do), delta)
    with pytest.raises(InvalidInputError):
        unpack_commands(sel, delta[:-1])
    assert list(sel.planar) == [True] * 4 + [False] * 3


def test_fast_noise_equals_perturb_bearings():
    """measure_bearings' fast exp-map path draws the same numbers as perturb_bearings."""
    rng = np.random.default_rng(0)
    b = rng.standard_normal((30, 3))
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    sigma = math.radians(0.5)
    a = measure_bearings(b, sigma, np.random.default_rng(42))
    ref = perturb_bearings(b, isotropic_cov(sigma), np.random.default_rng(42), "exp")
    np.testing.assert_allclose(a, ref, atol=1e-15)
    assert measure_bearings(b, 0.0, rng) is b


def test_relative_state_input_can_be_replaced():
    """The distances / relative attitudes fed to the controller are an explicit input: an
    'estimator' returning the true values reproduces the default run exactly, and a biased
    one changes it."""
    fw = desired_framework()
    p0, q0 = _perturbed_start(fw, np.random.default_rng(12))
    st = SimSettings(dt=0.05, horizon=5.0, stop_at_settle=False)

    def exact(p, q, src, dst):
        R = quat_to_rotation(q)
        return (np.linalg.norm(p[dst] - p[src], axis=1),
                np.einsum("kji,kjl->kil", R[src], R[dst]))

    def biased(p, q, src, dst):
        d, rel = exact(p, q, src, dst)
        return 1.5 * d, rel

    runs = [simulate(SAController.from_framework(fw), p0, q0, fw.graph, bearings(fw),
                     np.random.default_rng(1), st, relative_state=f)
            for f in (None, exact, biased)]
    np.testing.assert_allclose(runs[0].alpha, runs[1].alpha, rtol=1e-12, atol=1e-15)
    assert not np.allclose(runs[0].alpha, runs[2].alpha)


def test_network_rates_equal_D_S_delta():
    """(2.10) ẋ = D(q) S δ against the selection matrix of hmas.rigidity (independent)."""
    from hmas.geometry import quat_M
    from hmas.models.kinematics import network_rates
    from hmas.rigidity import selection_matrix

    rng = np.random.default_rng(13)
    fw = _random_framework(rng, n=6)
    delta = rng.standard_normal(fw.c)
    pdot, qdot = network_rates(selection_arrays(fw.actuation), fw.quaternions, delta)
    u = selection_matrix(fw) @ delta  # [v_1..v_n, ω_1..ω_n]
    v, w = u[: 3 * fw.n].reshape(-1, 3), u[3 * fw.n:].reshape(-1, 3)
    R = fw.rotations
    np.testing.assert_allclose(pdot, np.einsum("nij,nj->ni", R, v), atol=1e-12)
    np.testing.assert_allclose(qdot, 0.5 * np.einsum("nij,nj->ni", quat_M(fw.quaternions), w),
                               atol=1e-12)
