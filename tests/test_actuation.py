"""Actuation classes of §1 (Table 1.1 with the REFERENCE errata) from allocation matrices.

The allocation matrices ``F = [F_1; F_2]`` (1.3) are built here from first principles: rotor
``i`` at body position ``r_i`` with unit thrust direction ``n_i`` and spin sign ``σ_i`` gives
the column ``[n_i; r_i × n_i + σ_i (k_m / k_t) n_i]`` per unit of thrust (force and torque per
newton, the propeller drag torque acting along the thrust axis; (5.4) errata). Inputs are the
rotor thrusts ``f_i = k_t w_i²``.
"""

from __future__ import annotations

import numpy as np
import pytest

from hmas.errors import InvalidInputError
from hmas.geometry import quat_from_axis_angle, quat_rotate
from hmas.rigidity import ActuationClass, classify_actuation

KM_KT = 0.05  # k_m / k_t of Table 4.1 [m]


def rotor_column(r, n, spin: int) -> np.ndarray:
    n = np.asarray(n, float) / np.linalg.norm(n)
    return np.r_[n, np.cross(r, n) + spin * KM_KT * n]


def star_rotors(k: int, arm: float = 0.2):
    """``k`` arms at equal angles in the body xy-plane, alternating spin directions."""
    ang = 2 * np.pi * np.arange(k) / k
    r = arm * np.column_stack([np.cos(ang), np.sin(ang), np.zeros(k)])
    spin = np.where(np.arange(k) % 2 == 0, 1, -1)
    return r, spin


def coplanar(k: int) -> np.ndarray:
    r, spin = star_rotors(k)
    return np.column_stack([rotor_column(r[i], [0, 0, 1], spin[i]) for i in range(k)])


def tilted(k: int, tilt: float) -> np.ndarray:
    """Each thrust axis tilted by ±``tilt`` about its own arm (alternating signs)."""
    r, spin = star_rotors(k)
    cols = []
    for i in range(k):
        q = quat_from_axis_angle(r[i], tilt * (1 if i % 2 == 0 else -1))
        cols.append(rotor_column(r[i], quat_rotate(q, [0.0, 0.0, 1.0]), spin[i]))
    return np.column_stack(cols)


def test_coplanar_quadrotor_is_under_actuated_rank_4():
    """Table 1.1 errata: coplanar quadrotor, rank F = 4 < 6 (thrust and three torques)."""
    F = coplanar(4)
    assert F.shape == (6, 4)
    c = classify_actuation(F)
    assert isinstance(c, ActuationClass)
    assert (c.rank, c.nullity, c.label) == (4, 0, "under-actuated")
    # no lateral force at all: rows f_x, f_y are zero
    assert np.allclose(F[:2], 0.0)


def test_tilted_hexarotor_is_fully_actuated_rank_6():
    """Table 1.1 errata: a hexarotor with alternately tilted propellers has rank 6 and no
    redundancy (6 inputs)."""
    c = classify_actuation(tilted(6, np.deg2rad(20.0)))
    assert (c.rank, c.nullity, c.label) == (6, 0, "fully-actuated")
    assert c.smallest_singular_value > 1e-3
    # the same airframe without tilt is a coplanar multirotor: rank 4
    assert classify_actuation(coplanar(6)).rank == 4


def test_tilted_octorotor_is_over_actuated():
    c = classify_actuation(tilted(8, np.deg2rad(25.0)))
    assert (c.rank, c.nullity, c.label) == (6, 2, "over-actuated")


def test_tilting_quadrotor_fixed_and_variable_tilt():
    """Errata: at a fixed tilt the tilting quadrotor's F has rank 4; with the tilt angles as
    inputs (each rotor's thrust split into its in-plane and vertical parts, 8 virtual inputs)
    the wrench map has rank 6 and nullity 2 (over-actuated)."""
    beta = np.array([-np.pi / 4, 3 * np.pi / 4, np.pi / 4, -3 * np.pi / 4])  # §4.4 X layout
    r = 0.2 * np.column_stack([np.cos(beta), np.sin(beta), np.zeros(4)])
    spin = np.array([1, 1, -1, -1])  # propellers 1, 2 counter-clockwise; 3, 4 clockwise
    alpha = np.deg2rad([10.0, -5.0, 15.0, 0.0])
    cols, virtual = [], []
    for i in range(4):
        q = quat_from_axis_angle(r[i], alpha[i])  # tilt about the arm
        cols.append(rotor_column(r[i], quat_rotate(q, [0, 0, 1.0]), spin[i]))
        side = np.cross(r[i] / np.linalg.norm(r[i]), [0, 0, 1.0])  # horizontal, ⟂ arm
        virtual += [rotor_column(r[i], [0, 0, 1.0], spin[i]), rotor_column(r[i], -side, spin[i])]
    fixed = classify_actuation(np.column_stack(cols))
    assert (fixed.rank, fixed.label) == (4, "under-actuated")
    var = classify_actuation(np.column_stack(virtual))
    assert (var.rank, var.nullity, var.label) == (6, 2, "over-actuated")


def test_rank_tolerance_and_degenerate_matrices():
    assert classify_actuation(np.zeros((6, 4))).rank == 0
    F = tilted(6, np.deg2rad(20.0))
    F[:, 5] = F[:, 4] + 1e-14  # numerically dependent column
    assert classify_actuation(F).rank == 5
    assert classify_actuation(np.eye(6)).label == "fully-actuated"


@pytest.mark.parametrize("bad", [np.zeros((3, 4)), np.zeros(6), np.full((6, 4), np.nan)])
def test_bad_allocation_matrix_is_typed(bad):
    with pytest.raises(InvalidInputError):
        classify_actuation(bad)
