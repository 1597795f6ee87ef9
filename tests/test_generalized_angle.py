"""Generalized SA gradient law with distance and angle terms
(hmas.control.formation.generalized)."""

from __future__ import annotations

import numpy as np
import pytest

from hmas.control.formation.generalized import GeneralizedSAController
from hmas.control.formation.sa import SAParams
from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.rigidity import GeneralizedFramework, SensingGraph, load_framework
from hmas.rigidity.matrix import bearings, command_offsets
from test_rigidity_mixed import _moved  # the configuration after a command, first order


def _inputs(fw):
    e = fw.graph.edges
    R = fw.rotations
    rel = np.einsum("kji,kjl->kil", R[e[:, 0]], R[e[:, 1]])
    d = np.linalg.norm(fw.positions[e[:, 1]] - fw.positions[e[:, 0]], axis=1)
    return bearings(fw), d, rel


def _flat(fw, cmd):
    op, oo = command_offsets(fw)
    out = np.zeros(fw.c)
    for a, act in enumerate(fw.actuation):
        out[op[a]:op[a] + act.c_p] = cmd.delta_p[a, :act.c_p]
        out[oo[a]:oo[a] + act.c_o] = cmd.delta_o[a, :act.c_o]
    return out


def _angle_pairs(graph: SensingGraph) -> np.ndarray:
    """At every agent, the first two of its sensing edges."""
    e = graph.edges
    out = []
    for i in range(graph.n):
        k = np.flatnonzero(e[:, 0] == i)
        if len(k) >= 2:
            out.append((k[0], k[1]))
    return np.array(out)


@pytest.mark.parametrize("k_d,k_a", [(0.0, 1.3), (0.7, 0.0), (0.7, 1.3)])
def test_command_is_minus_kc_times_the_gradient_of_the_potential(k_d, k_a):
    des = load_framework("formation_sec2_5")
    rng = np.random.default_rng(3)
    planar = np.array([[1.0, 1.0, 0.0]] * 4 + [[1.0, 1.0, 1.0]] * 3)
    yaw = rng.uniform(-0.4, 0.4, 7)
    q = np.column_stack([np.cos(yaw / 2), np.zeros((7, 2)), np.sin(yaw / 2)])
    cur = des.with_configuration(des.positions + 0.4 * rng.standard_normal((7, 3)) * planar, q)
    pairs = _angle_pairs(des.graph)
    ctl = GeneralizedSAController(des, [0, 5, 13], SAParams(1.7), k_d=k_d, angle_edges=pairs,
                                  k_a=k_a)
    got = _flat(cur, ctl.command(*_inputs(cur)))
    eps = 1e-6
    fd = np.zeros(cur.c)
    for c in range(cur.c):
        u = np.zeros(cur.c)
        u[c] = 1.0
        vp = ctl.potential(*_inputs(_moved(cur, u, eps))[:2])
        vm = ctl.potential(*_inputs(_moved(cur, -u, eps))[:2])
        fd[c] = (vp - vm) / (2 * eps)
    np.testing.assert_allclose(got, -1.7 * fd, rtol=1e-5, atol=1e-7)
    assert ctl.potential(*_inputs(des)[:2]) == 0.0


def test_law_with_angles_converges_on_a_small_rigid_example():
    # R2 quadrilateral: bearings on a cycle and one diagonal, one distance, two angles
    p_star = 0.5 * np.array([[0.0, 0.0], [3.0, 0.0], [3.5, 2.0], [0.5, 2.5]])
    g = SensingGraph.undirected(4, [(0, 1), (1, 2), (2, 3), (3, 0), (0, 2)])
    des = GeneralizedFramework.homogeneous("R2", g, p_star)
    pairs = _angle_pairs(g)
    ctl = GeneralizedSAController(des, [0], SAParams(2.0), k_d=3.0, angle_edges=pairs, k_a=1.0)
    rng = np.random.default_rng(0)
    cur = des.with_configuration(1.4 * p_star + 0.3 * rng.standard_normal((4, 2)) + [2.0, -1.0])
    v0 = ctl.potential(*_inputs(cur)[:2])
    dt = 0.05
    for _ in range(800):  # 40 s; V falls by about 1e3 every 10 s here
        cur = _moved(cur, _flat(cur, ctl.command(*_inputs(cur))), dt)
    v1 = ctl.potential(*_inputs(cur)[:2])
    assert v1 < 1e-10 * v0
    # shape and scale reached (up to a translation): distances equal the desired ones
    d = np.linalg.norm(cur.positions[:, None] - cur.positions[None], axis=2)
    d_star = np.linalg.norm(des.positions[:, None] - des.positions[None], axis=2)
    np.testing.assert_allclose(d, d_star, atol=1e-5)


def test_bad_arguments_are_typed():
    des = load_framework("formation_sec2_5")
    e = des.graph.edges
    other = int(np.flatnonzero(e[:, 0] != e[0, 0])[0])
    with pytest.raises(InvalidInputError, match="same agent"):
        GeneralizedSAController(des, [], angle_edges=[[0, other]])
    with pytest.raises(InvalidInputError, match="same agent"):
        GeneralizedSAController(des, [], angle_edges=[[0, 0]])
    with pytest.raises(InvalidInputError, match="edge indices"):
        GeneralizedSAController(des, [], angle_edges=[[0, 99]])
    with pytest.raises(InvalidConfigError, match="k_a"):
        GeneralizedSAController(des, [], k_a=-1.0)
    with pytest.raises(InvalidConfigError, match="inverse"):
        GeneralizedSAController(des, [], SAParams(1.0, "distance"))
