"""Tilting-quadrotor models (thesis (4.1)-(4.30)) and the allocation analysis (§4.2.1)."""

from dataclasses import replace

import numpy as np
import pytest

pytest.importorskip("casadi")

from hmas.errors import InvalidConfigError, InvalidInputError  # noqa: E402
from hmas.models.tilting import (  # noqa: E402
    VARIANTS,
    accurate_dynamics,
    accurate_dynamics_reference,
    accurate_function,
    accurate_internals,
    angular_momentum,
    get_params,
    kinetic_energy,
    nmpc_dynamics,
    simplified_dynamics,
    with_mismatch,
)
from hmas.models.tilting.allocation import (  # noqa: E402
    allocation_matrix,
    allocation_rank,
    extended_rank,
    hexarotor_allocation,
    min_effort_tilt,
)

SETS = ("thesis_text", "authors_code")


def random_state(rng, p, spin=1.0):
    x = p.hover_state()
    q = rng.normal(size=4)
    x[0:3] = rng.normal(size=3)
    x[3:7] = q / np.linalg.norm(q)
    x[7:10] = rng.normal(size=3)
    x[10:13] = rng.normal(size=3)
    x[13:17] = rng.uniform(-1.0, 1.0, 4)
    x[17:21] = rng.normal(size=4) * 2.0
    x[21:25] *= spin * rng.uniform(0.5, 1.5, 4)
    return x


@pytest.mark.parametrize("name", SETS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_reaction_torques_enforce_joint_constraint_4_12(name, variant):
    """(4.12): the rotor's y-angular acceleration from its own Euler equation (with the
    reaction torque τ_y of the 4x4 system (4.17)-(4.21)) equals the one imposed by the body
    motion; and the CasADi 4x4 reduction equals an independent numpy 15x15 solve."""
    p = get_params(name)
    rng = np.random.default_rng(1)
    for _ in range(5):
        x = random_state(rng, p)
        u = rng.normal(size=8) * 0.05
        it = accurate_internals(x, u, p, variant)
        rot_y = it["omega_rotor_dot"][1]
        scale = np.abs(rot_y).max() + 1.0
        assert np.abs(rot_y - it["constraint_rate"]).max() < 1e-9 * scale
        xdot_ref, tau_y_ref = accurate_dynamics_reference(x, u, p, variant)
        assert np.allclose(it["tau_y"], tau_y_ref, rtol=1e-9, atol=1e-14)
        assert np.allclose(it["xdot"], xdot_ref, rtol=1e-9, atol=1e-9)


@pytest.mark.parametrize("name", SETS)
@pytest.mark.parametrize("variant", VARIANTS)
def test_hover_is_an_equilibrium(name, variant):
    p = get_params(name)
    x = p.hover_state()
    u = np.r_[np.zeros(4), p.k_m * x[21:25] * np.abs(x[21:25])]
    xdot = accurate_dynamics(x, u, p, variant)
    assert np.abs(xdot).max() < 1e-12
    xm = np.r_[x[0:17], np.full(4, p.wbar_hover)]
    assert np.abs(nmpc_dynamics(xm, np.zeros(8), p)).max() < 1e-12


def test_vanishing_rotor_inertia_limit_matches_simplified_model():
    """With J_i -> 0 and torques that hold α̈ = ẇ = 0 (perfect low-level tracking), the
    accurate accelerations equal those of (4.23) with ω × Jω (the thesis drops that term;
    with ``gyro=True`` it is kept)."""
    p0 = get_params("authors_code")
    rng = np.random.default_rng(2)
    for scale in (1e-6,):
        p = replace(p0, J_r=tuple(j * scale for j in p0.J_r))
        f = accurate_function(p, "physical")
        x = random_state(rng, p)
        # xdot is affine in u: find u with α̈ = ẇ = 0
        x0 = np.asarray(f(x, np.zeros(8))[0]).reshape(-1)
        J = np.column_stack([np.asarray(f(x, e)[0]).reshape(-1) - x0 for e in np.eye(8)])
        u = np.linalg.solve(J[17:25], -x0[17:25])
        xdot = np.asarray(f(x, u)[0]).reshape(-1)
        assert np.abs(xdot[17:25]).max() < 1e-9 * np.abs(x0[17:25]).max()
        xs = x[0:17]
        us = np.r_[x[17:21], x[21:25]]
        ref = simplified_dynamics(xs, us, p, gyro=True)
        assert np.allclose(xdot[0:13], ref[0:13], rtol=1e-5, atol=1e-5)


def _rk4(f, x, u, dt):
    def g(z):
        return np.asarray(f(z, u)[0]).reshape(-1)

    k1 = g(x)
    k2 = g(x + 0.5 * dt * k1)
    k3 = g(x + 0.5 * dt * k2)
    k4 = g(x + dt * k3)
    return x + dt / 6 * (k1 + 2 * k2 + 2 * k3 + k4)


def _drift(variant, steps=2000, dt=2.5e-4):
    p0 = get_params("authors_code")
    p = replace(p0, k_t=0.0, k_m=0.0)  # torque- and drag-free
    rng = np.random.default_rng(3)
    x = random_state(rng, p0)
    x[17:21] = rng.uniform(-3, 3, 4)
    f = accurate_function(p, variant)
    H0, E0 = angular_momentum(x, p), kinetic_energy(x, p, translational=False)
    dH, dE = 0.0, 0.0
    u = np.zeros(8)
    for _ in range(steps):
        x = _rk4(f, x, u, dt)
        dH = max(dH, float(np.linalg.norm(angular_momentum(x, p) - H0)))
        dE = max(dE, abs(kinetic_energy(x, p, translational=False) - E0))
    return dH, dE, float(np.linalg.norm(H0)), E0


def test_physical_variant_conserves_momentum_and_energy_thesis_variant_does_not():
    """REFERENCE errata (4.13)-(4.16): with the corrected frame-rate and gyroscopic terms a
    torque-free, drag-free vehicle conserves H and E (here to RK4 accuracy over 0.5 s at
    0.25 ms: < 1e-9 relative); with the printed terms it does not (REFERENCE quotes drifts up
    to 0.07 N m s and 0.17 W; we require at least 1e-4 relative, far above integration
    error)."""
    dH, dE, H0, E0 = _drift("physical")
    assert dH < 1e-9 * H0 and dE < 1e-9 * E0
    dHt, dEt, _, _ = _drift("thesis")
    assert dHt > 1e-4 * H0 or dEt > 1e-4 * E0


def test_nmpc_model_equals_simplified_model_with_normalised_rates():
    p = get_params("authors_code")
    rng = np.random.default_rng(4)
    x = random_state(rng, p)
    w = x[21:25]
    xs = x[0:17]
    xm = np.r_[xs, w**2 / p.w_max**2]
    um = np.r_[rng.normal(size=4), x[17:21]]
    a = nmpc_dynamics(xm, um, p)
    b = simplified_dynamics(xs, np.r_[x[17:21], w], p)
    assert np.allclose(a[0:17], b, rtol=1e-12, atol=1e-12)
    assert np.allclose(a[17:21], um[0:4])


def test_simplified_linear_accel_equals_accurate_model():
    """Thrust enters both models identically: linear accelerations agree exactly (REFERENCE)."""
    p = get_params("thesis_text")
    rng = np.random.default_rng(5)
    x = random_state(rng, p)
    for variant in VARIANTS:
        a = accurate_dynamics(x, rng.normal(size=8) * 0.01, p, variant)
        b = simplified_dynamics(x[0:17], np.r_[x[17:21], x[21:25]], p)
        assert np.allclose(a[7:10], b[7:10], rtol=1e-12, atol=1e-12)


def test_allocation_rank_facts():
    """§4.2.1 / Table 1.1 (errata): rank F(α) = 4 at every fixed tilt, tilting restores the
    full 6-D image, a fixed-tilt hexarotor has rank 6 for γ > 0 and 4 when coplanar."""
    p = get_params("authors_code")
    rng = np.random.default_rng(6)
    for _ in range(10):
        assert allocation_rank(rng.uniform(-1, 1, 4), p) == 4
    assert extended_rank(np.zeros(4), np.full(4, p.w_hover**2), p) == 6
    assert np.linalg.matrix_rank(hexarotor_allocation(np.radians(20.0), p)) == 6
    s = np.linalg.svd(hexarotor_allocation(0.0, p), compute_uv=False)
    assert s[4] < 1e-12 * s[0]


def test_allocation_matches_simplified_model():
    p = get_params("authors_code")
    rng = np.random.default_rng(7)
    al = rng.uniform(-1, 1, 4)
    w = np.asarray(p.sigma) * rng.uniform(300, 900, 4)
    xs = np.zeros(17)
    xs[3] = 1.0
    xs[13:17] = al
    d = simplified_dynamics(xs, np.r_[np.zeros(4), w], p)
    F = allocation_matrix(al, p)
    acc = F @ (w**2)
    assert np.allclose(acc[0:3] - [0, 0, p.g], d[7:10], atol=1e-12)
    assert np.allclose(acc[3:6], d[10:13], atol=1e-12)


def test_min_effort_hover_is_coplanar_and_tilted_hover_needs_tilt():
    p = get_params("authors_code")
    hov = min_effort_tilt([0, 0, p.g], [0, 0, 0], p, starts=2)
    assert hov.feasible
    assert np.abs(hov.alpha).max() < 1e-4
    assert hov.thrust_ratio == pytest.approx(1.0, abs=1e-6)
    tilt = min_effort_tilt(p.g * np.array([0, np.sin(0.3), np.cos(0.3)]), [0, 0, 0], p,
                           starts=2)
    assert tilt.feasible and np.abs(tilt.alpha).max() > 0.1


def test_parameter_sets_and_validation():
    a, t = get_params("authors_code"), get_params("thesis_text")
    assert a.wbar_hover == pytest.approx(1 / 3, rel=1e-3)  # REFERENCE: hover ≈ 1/3
    assert a.tau_z_max == pytest.approx(0.9638, rel=1e-3)
    assert np.linalg.norm(a.P[0]) == pytest.approx(0.2828, rel=1e-3)
    assert np.linalg.norm(t.P[0]) == pytest.approx(0.2)
    m = with_mismatch(a, k_m=0.1)
    assert m.k_m == pytest.approx(1.1 * a.k_m) and m.m_b == a.m_b
    with pytest.raises(InvalidConfigError):
        get_params("nope")
    with pytest.raises(InvalidConfigError):
        accurate_dynamics(a.hover_state(), np.zeros(8), a, "bogus")
    with pytest.raises(InvalidInputError):
        accurate_dynamics(np.zeros(3), np.zeros(8), a)
