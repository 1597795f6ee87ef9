"""Integrated motor-level NMPC of the tilting quadrotor, thesis §4.3.1 and §4.4.2.

OCP (4.27)-(4.29): the NMPC model of :mod:`hmas.models.tilting.simplified` (state
``[p, q, v, ω_B, α, w̄]`` (21), input ``[w̄̇, α̇]`` (8), ``w̄ = w²/w_max²``), explicit RK4 at
``Ts = 10 ms``, ``N = 30`` intervals, least-squares residual (§4.4.2)::

    h_k = [p - p_r, vec(q ∘ q_r^-1), v - v_r, ω_B - ω_r, α - α_r, w̄ - w̄_r, w̄̇ - w̄̇_r, α̇ - α̇_r]
    h_N = the first 20 entries (terminal weights = stage weights on the state, as in the
          authors' code)

with the weights of Table 4.3 (the authors' repository uses ``W_p = 50``), input bounds ``|w̄̇| <=
10 1/s``, ``|α̇| <= 6 rad/s`` and state bounds ``|α| <= α_max``, ``w̄ ∈ [w̄_min, 1]``. The
attitude reference ``q_r`` is the per-stage parameter (4). References (§4.4.3): ``p_r, v_r``
from the analytic trajectory, ``q_r`` constant, ``α_r = 0``, ``w̄_r = 0`` and zero input
references.

Output path (§4.3.1): ``α̇_r = u0[4:8]`` goes to the servo PIDs; ``w̄̇_r = u0[0:4]`` is
integrated (controller state ``w̄_c``, clipped to its bounds), denormalised and square-rooted,
``w_r = σ_i w_max sqrt(w̄_c)``, for the spin PIDs. The NMPC's rotor state is ``w̄_c`` (the
commanded value, ``rotor_feedback="command"``) or the measured ``w²/w_max²``
(``"measured"``).
"""

from __future__ import annotations

import numpy as np

from hmas.control.nmpc.problem import OcpDescription
from hmas.errors import InvalidConfigError
from hmas.models.tilting._sym import quat_conj_sx, quat_mul_sx, require_casadi
from hmas.models.tilting.params import NmpcWeights, TiltingParams
from hmas.models.tilting.simplified import (
    MPC_INPUT_LABELS,
    MPC_STATE_LABELS,
    NU_MPC,
    NX_MPC,
    nmpc_rhs_sx,
)

__all__ = ["tilting_ocp", "weight_vectors", "nmpc_references", "TiltingNmpc", "NY", "NY_N"]

NY = 28
NY_N = 20


def weight_vectors(w: NmpcWeights) -> tuple[np.ndarray, np.ndarray]:
    """Diagonals of ``W`` (28,) and ``W_N`` (20,) in the residual order of the module."""
    state = np.concatenate([np.full(3, w.p), np.full(3, w.q), np.full(3, w.v),
                            np.full(3, w.omega), np.full(4, w.alpha), np.full(4, w.wbar)])
    stage = np.concatenate([state, np.full(4, w.wbar_dot), np.full(4, w.alpha_dot)])
    return stage, state.copy()


def tilting_ocp(params: TiltingParams, N: int = 30, Ts: float = 0.01,
                weights: NmpcWeights | None = None, gyro: bool = False,
                name: str | None = None,
                terminal_weights: NmpcWeights | None = None) -> OcpDescription:
    """The NMPC problem (4.27)-(4.29) as a solver-independent :class:`OcpDescription`.

    Parameters
    ----------
    params : TiltingParams
        Controller (nominal) model parameters and bounds.
    N : int
        Horizon (30 in the thesis; 50/60 for the extended NMPCe).
    Ts : float
        Shooting interval [s] (10 ms).
    weights : NmpcWeights, optional
        Defaults to ``params.weights``.
    gyro : bool
        Keep ``ω × J ω`` in the prediction model (the thesis drops it).
    terminal_weights : NmpcWeights, optional
        Weights of the terminal residual (default: the stage weights ``weights``, as in the
        authors' code).
    """
    require_casadi()
    if int(N) < 1:
        raise InvalidConfigError(f"NMPC horizon N must be >= 1, got {N}")
    w = params.weights if weights is None else weights
    W, WN = weight_vectors(w)
    if terminal_weights is not None:
        WN = weight_vectors(terminal_weights)[1]

    def f(x, u, p):
        return nmpc_rhs_sx(x, u, params, gyro)

    def state_res(x, p):
        import casadi as ca

        qe = quat_mul_sx(x[3:7], quat_conj_sx(p[0:4]))
        return ca.vertcat(x[0:3], qe[1:4], x[7:21])

    def y(x, u, p):
        import casadi as ca

        return ca.vertcat(state_res(x, p), u[0:4], u[4:8])

    def yN(x, p):
        return state_res(x, p)

    a = params.alpha_max
    return OcpDescription(
        name=name or f"tilting_N{int(N)}", nx=NX_MPC, nu=NU_MPC, dynamics=f, residual=y,
        residual_terminal=yN, ny=NY, ny_terminal=NY_N, W=np.diag(W), W_terminal=np.diag(WN),
        lbu=np.concatenate([np.full(4, -params.wbar_dot_max), np.full(4, -params.alpha_dot_max)]),
        ubu=np.concatenate([np.full(4, params.wbar_dot_max), np.full(4, params.alpha_dot_max)]),
        Ts=float(Ts), N=int(N), n_params=4, idxbx=np.arange(13, 21),
        lbx=np.concatenate([np.full(4, -a), np.full(4, params.wbar_min)]),
        ubx=np.concatenate([np.full(4, a), np.ones(4)]), integrator_steps=1,
        x_labels=tuple(MPC_STATE_LABELS), u_labels=tuple(MPC_INPUT_LABELS),
    )


def nmpc_references(p_r: np.ndarray, v_r: np.ndarray, q_r: np.ndarray | None = None,
                    omega_r: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray,
                                                                np.ndarray]:
    """Stage references (N, 28), terminal reference (20,) and parameters (N+1, 4).

    Parameters
    ----------
    p_r, v_r : ndarray, shape (N+1, 3)
        Position [m] and velocity [m/s] references at the N+1 shooting nodes.
    q_r : ndarray, shape (N+1, 4), optional
        Attitude references (identity by default, (4.35)).
    omega_r : ndarray, shape (N+1, 3), optional
        Body-rate references (zero by default).
    """
    n1 = p_r.shape[0]
    if q_r is None:
        q_r = np.tile([1.0, 0.0, 0.0, 0.0], (n1, 1))
    if omega_r is None:
        omega_r = np.zeros((n1, 3))
    Y = np.zeros((n1, NY))
    Y[:, 0:3] = p_r
    Y[:, 6:9] = v_r
    Y[:, 9:12] = omega_r
    return Y[:-1], Y[-1, :NY_N].copy(), np.asarray(q_r, dtype=float)


class TiltingNmpc:
    """RTI NMPC controller with the §4.3.1 output path.

    Parameters
    ----------
    params : TiltingParams
        Nominal (controller) parameters.
    N, Ts : int, float
        Horizon and sampling time [s].
    backend : str
        Passed to :func:`hmas.control.nmpc.build_solver` (``casadi``, ``acados``, ``ipopt``,
        ``auto``).
    rotor_feedback : {"command", "measured"}
        Which rotor state the NMPC starts from (see module docstring).
    weights, terminal_weights : NmpcWeights, optional
        Stage and terminal weights (see :func:`tilting_ocp`).
    options : dict, optional
        Backend options.
    casadi_codegen : bool
        When the solver is CasADi's (``backend="casadi"``, or ``"auto"`` where acados is not
        usable), compile its QP-data function to C (the ``codegen`` option: the same bits as
        CasADi's virtual machine, several times faster; the first build of a problem compiles it
        into the cache, seconds to a minute).
    """

    def __init__(self, params: TiltingParams, N: int = 30, Ts: float = 0.01,
                 backend: str = "casadi", rotor_feedback: str = "command",
                 weights: NmpcWeights | None = None, options: dict | None = None,
                 terminal_weights: NmpcWeights | None = None, casadi_codegen: bool = False):
        from hmas.control.nmpc import _acados_usable, build_solver

        if rotor_feedback not in ("command", "measured"):
            raise InvalidConfigError(
                f"rotor_feedback must be 'command' or 'measured', got {rotor_feedback!r}"
            )
        self.params = params
        self.N = int(N)
        self.Ts = float(Ts)
        self.rotor_feedback = rotor_feedback
        self.desc = tilting_ocp(params, N=self.N, Ts=self.Ts, weights=weights,
                                terminal_weights=terminal_weights)
        if casadi_codegen and (backend == "casadi"
                               or (backend == "auto" and not _acados_usable()[0])):
            backend, options = "casadi", {"codegen": True, **(options or {})}
        self.solver = build_solver(self.desc, backend=backend, options=options)
        self.backend = getattr(self.solver, "backend", backend)
        self.sigma = np.asarray(params.sigma, dtype=float)
        self.wbar_c = np.full(4, params.wbar_hover)
        self.last_step = None

    def mpc_state(self, x: np.ndarray) -> np.ndarray:
        """NMPC state (21,) from the plant state (25,)."""
        xm = np.empty(NX_MPC)
        xm[0:17] = x[0:17]
        if self.rotor_feedback == "measured":
            xm[17:21] = x[21:25] ** 2 / self.params.w_max**2
        else:
            xm[17:21] = self.wbar_c
        return xm

    def reset(self, x: np.ndarray) -> None:
        """Start from plant state ``x`` (25,): integrator at its measured rotor state and a
        guess that holds the current state."""
        self.wbar_c = np.clip(np.asarray(x[21:25]) ** 2 / self.params.w_max**2,
                              self.params.wbar_min, 1.0)
        xm = self.mpc_state(np.asarray(x, dtype=float))
        self.solver.reset(X_guess=np.tile(xm, (self.N + 1, 1)),
                          U_guess=np.zeros((self.N, NU_MPC)))

    def control(self, x: np.ndarray, yref: np.ndarray, yref_N: np.ndarray,
                params: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """One sample: returns ``(α̇_r (4), w_r (4))`` for the low-level PIDs."""
        xm = self.mpc_state(np.asarray(x, dtype=float))
        # a measured state may sit a hair outside the state bounds: clip for the QP
        # (the ndarray.clip method: the same values as np.clip at half its call overhead)
        a = float(self.params.alpha_max)
        wmin = float(self.params.wbar_min)
        xm[13:17].clip(-a, a, out=xm[13:17])
        xm[17:21].clip(wmin, 1.0, out=xm[17:21])
        step = self.solver.step(xm, yref, yref_N, params)
        self.last_step = step
        u0 = np.asarray(step.u0, dtype=float)
        self.wbar_c = (self.wbar_c + self.Ts * u0[0:4]).clip(wmin, 1.0)
        w_r = self.sigma * self.params.w_max * np.sqrt(self.wbar_c)
        return u0[4:8].copy(), w_r

    @property
    def stats(self) -> dict:
        return self.solver.stats
