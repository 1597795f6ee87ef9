"""Issue 14: the camera's view constraint of the outdoor landing NMPC on the acados backend,
against the CasADi backend on the same problem (skipped when acados is absent, like
``tests/test_nmpc_acados.py``).

The constraint is a soft one whose slack is eliminated: ``max(0, c(x))`` is one more entry
of the NONLINEAR_LS residual (:func:`hmas.control.landing.ocp.landing_ocp`), so acados builds
it as any other residual. Both backends linearise at the same guess and solve the same
Gauss-Newton QP (acados scales the stage cost by ``Ts``, compensated by passing ``W / Ts``),
so their iterates agree up to the QP solvers' tolerances (HPIPM in both; CasADi's exit at
complementarity 1e-11, acados' default ``qp_tol``). Tolerance 1e-6 as in the other acados
tests; measured on these problems: 1e-8 on the first controls of the 15 RTI iterates of the
constrained plan and 2e-10 on its states (1e-10 and 1e-13 without the constraint, not
tested here), 1.3e-7 on the commands of 60 controller steps.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

pytest.importorskip("casadi")

from hmas.control.landing import LandingController, outdoor_config  # noqa: E402
from hmas.control.landing.ocp import fov_violation  # noqa: E402
from hmas.control.nmpc.acados_backend import acados_available  # noqa: E402
from hmas.models.quadrotor import AeroParams, iris  # noqa: E402
from test_landing_outdoor_controller import plan_problem  # noqa: E402

_OK, _WHY = acados_available()
pytestmark = pytest.mark.skipif(not _OK, reason=f"acados unavailable: {_WHY}")

DEG = math.pi / 180
#: The outdoor study's IRIS drag (``hmas.scenarios.landing_outdoor.config.IRIS_AERO``).
IRIS_AERO = AeroParams(k_d=3.57e-4, k_z=6.96e-4, c_d=(0.005, 0.005, 0.01))


@pytest.fixture(scope="module")
def pair(tmp_path_factory):
    """The outdoor controller of the IRIS with the study's drag and a 25° view constraint,
    on CasADi and on acados (acados code generated into a temporary cache)."""
    mp = pytest.MonkeyPatch()
    mp.setenv("HMAS_CACHE_DIR", str(tmp_path_factory.mktemp("hmas_cache")))
    veh = iris()
    cfg = outdoor_config(veh, aero=IRIS_AERO, fov_half_angle=25 * DEG, disturbance_rate=True)
    try:
        out = {b: LandingController(cfg, veh, backend=b) for b in ("casadi", "acados")}
    finally:
        mp.undo()
    return out


def _angle_deg(p_r, q) -> float:
    c = 1.0 - float(fov_violation(np.asarray(p_r, float), np.asarray(q, float), 1.0))
    return math.degrees(math.acos(min(max(c, -1.0), 1.0)))


def _plan(ctrl, iterations: int = 15):
    """The RTI steps of ``iterations`` iterations on one problem: the plan test's of
    ``tests/test_landing_outdoor_controller.py`` (0.85 m beside the platform at 2 m) with
    the drag model and a disturbance (0.3, -0.2, 0.1) m/s²."""
    ctrl.reset()
    problem = plan_problem(ctrl, (0.3, -0.2, 0.1))
    return [ctrl.solver.step(*problem) for _ in range(iterations)]


def test_acados_builds_and_solves_the_view_constraint_as_casadi(pair):
    assert pair["acados"].backend == "acados" and pair["casadi"].backend == "casadi"
    assert pair["acados"].desc.ny == 12
    sa, sc = _plan(pair["acados"]), _plan(pair["casadi"])
    for a, c in zip(sa, sc):  # every RTI iterate, not only the last
        assert a.status == 0 and c.status == 0
        np.testing.assert_allclose(a.u0, c.u0, atol=1e-6)
    Xa, Xc = np.asarray(sa[-1].X), np.asarray(sc[-1].X)
    np.testing.assert_allclose(Xa, Xc, atol=1e-6)
    np.testing.assert_allclose(np.asarray(sa[-1].U), np.asarray(sc[-1].U), atol=1e-6)
    # the compared plan has the constraint active (the platform at the cone's edge): the
    # hinge's active side is exercised, and acados keeps the bearing within 1° of the
    # 25° edge as CasADi does (measured 25.94°; 35.7° on this problem without the
    # constraint)
    ang = [_angle_deg(x[0:3], x[6:10]) for x in Xa]
    assert 25.0 < max(ang) < 26.0


def test_acados_controller_steps_as_casadi_with_the_view_weight_switching(pair):
    """60 controller steps (1.8 s) on the same synthetic measurements (level attitude, the
    altitude climbing from 1.6 m to 2 m, the platform 0.85 m off): the end of the take-off
    (view weight 0), then the approach (weight ``e_fov`` set through ``set_weights`` on both
    backends). The commands feed back into the KF's disturbance estimate, so differences
    could grow along the run; measured at most 1.3e-7 (with the thrust's lower bound
    active in the take-off, where the two interior-point QPs stop at different distances
    from the bound), 1e-6 asserted."""
    cmds = {}
    for b, ctrl in pair.items():
        ctrl.reset(0.0)
        out = []
        p_t = np.array([0.8, 0.3, 0.0])
        for k in range(60):
            t = 0.03 * k
            z = min(2.0, 1.6 + 0.01 * k)
            d = p_t - np.array([0.0, 0.0, z])
            c = ctrl.step(t, d / np.linalg.norm(d), z, [1.0, 0.0, 0.0, 0.0])
            out.append((c.phase, c.thrust_n, *c.body_rates, ctrl.solver.W[-1, -1]))
        cmds[b] = out
    phases = [o[0] for o in cmds["acados"]]
    assert phases == [o[0] for o in cmds["casadi"]]
    assert "takeoff" in phases and set(phases) - {"takeoff"}, phases
    wa = np.array([o[1:] for o in cmds["acados"]], float)
    wc = np.array([o[1:] for o in cmds["casadi"]], float)
    assert {0.0, 1e4} <= set(wa[:, -1])  # the view weight switched on during the run
    np.testing.assert_allclose(wa, wc, atol=1e-6)
