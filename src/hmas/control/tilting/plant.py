"""Plant of the tilting experiment: accurate model (RK4, 1 ms) with the low-level PIDs.

The low-level loop (§4.3.2, (4.33)) runs at the plant rate: per propeller, one PID maps the
tilt-rate error ``α̇_r - α̇`` to the servo torque ``τ_x`` and one maps the spin-rate error
``w_r - w`` to the motor torque ``τ_z``. Saturations come from the parameter set
(``thesis_text``: ``|τ_x| <= 0.1``, ``|τ_z| <= 1``; ``authors_code``: ``|τ_z| <= k_m
w_max²`` with back-calculation ``K_b = 10``, ``τ_x`` unsaturated minus ``1e-4 α̇``).

Speed: one plant step (PIDs, then one RK4 step of the accurate model, then quaternion
renormalisation) is a CasADi SX function; :func:`plant_function` wraps ``substeps`` of them
(a controller interval) into one CasADi Function, so Python is entered once per interval.
:func:`plant_interval` (the engine's plant) runs the same SX step compiled to C
(:mod:`hmas.control.nmpc.native`, the same bits) ``substeps`` times on preallocated buffers:
one compiled library per parameter set and variant serves every controller period, and a
call costs a few microseconds of Python instead of the CasADi call's tens.

PID state layout ``s`` (16,): ``[i_tilt (4), f_tilt (4), i_spin (4), f_spin (4)]``.
Reference layout ``r`` (8,): ``[α̇_r (4), w_r (4)]`` (held over the interval).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np

from hmas.control.pid import PidConfig, pid_step
from hmas.errors import InvalidInputError
from hmas.models.integrators import rk4_step
from hmas.models.tilting._sym import require_casadi
from hmas.models.tilting.accurate import accurate_rhs_sx
from hmas.models.tilting.params import TiltingParams

__all__ = ["pid_configs", "plant_function", "plant_step_function", "plant_interval",
           "PlantInterval", "initial_pid_state", "TiltingPlant", "NS_PID"]

NS_PID = 16


def pid_configs(params: TiltingParams, dt: float = 1e-3) -> tuple[PidConfig, PidConfig]:
    """(tilt, spin) PID configurations of the parameter set at step ``dt``."""
    gt, gs = params.pid_tilt, params.pid_spin
    tx = np.inf if params.tau_x_max is None else params.tau_x_max
    tilt = PidConfig(P=gt.P, I=gt.I, D=gt.D, N_d=gt.N_d, dt=dt, u_min=-tx, u_max=tx,
                     K_b=gt.K_b if np.isfinite(tx) else 0.0)
    spin = PidConfig(P=gs.P, I=gs.I, D=gs.D, N_d=gs.N_d, dt=dt, u_min=-params.tau_z_max,
                     u_max=params.tau_z_max, K_b=gs.K_b)
    return tilt, spin


@lru_cache(maxsize=32)
def _single_step(params: TiltingParams, variant: str, dt: float):
    ca = require_casadi()
    x = ca.SX.sym("x", 25)
    s = ca.SX.sym("s", NS_PID)
    r = ca.SX.sym("r", 8)
    tilt, spin = pid_configs(params, dt)
    ald, w = x[17:21], x[21:25]
    tau_x, it, ft = pid_step(s[0:4], s[4:8], r[0:4] - ald, tilt)
    tau_x = tau_x - params.tau_x_damping * ald
    tau_z, is_, fs = pid_step(s[8:12], s[12:16], r[4:8] - w, spin)
    u = ca.vertcat(tau_x, tau_z)
    xs = ca.SX.sym("xs", 25)
    uu = ca.SX.sym("uu", 8)
    rhs = ca.Function("rhs", [xs, uu], [accurate_rhs_sx(xs, uu, params, variant)[0]])
    xn = rk4_step(lambda xx, uu_, _p: rhs(xx, uu_), x, u, None, dt)
    qn = xn[3:7] / ca.norm_2(xn[3:7])
    xn = ca.vertcat(xn[0:3], qn, xn[7:25])
    sn = ca.vertcat(it, ft, is_, fs)
    return ca.Function("plant_step", [x, s, r], [xn, sn, u], ["x", "s", "r"], ["xn", "sn", "u"])


@lru_cache(maxsize=32)
def plant_function(params: TiltingParams, variant: str = "physical", dt: float = 1e-3,
                   substeps: int = 10):
    """CasADi Function ``(x (25), s (16), r (8)) -> (x', s', u_mean (8))`` advancing
    ``substeps`` plant steps of ``dt`` seconds with the PIDs in the loop."""
    ca = require_casadi()
    one = _single_step(params, variant, float(dt))
    x = ca.MX.sym("x", 25)
    s = ca.MX.sym("s", NS_PID)
    r = ca.MX.sym("r", 8)
    xk, sk = x, s
    usum = 0
    for _ in range(int(substeps)):
        xk, sk, uk = one(xk, sk, r)
        usum = usum + uk
    return ca.Function("plant_interval", [x, s, r], [xk, sk, usum / substeps],
                       ["x", "s", "r"], ["xn", "sn", "u_mean"])


@lru_cache(maxsize=32)
def plant_step_function(params: TiltingParams, variant: str = "physical", dt: float = 1e-3,
                        substeps: int = 10):
    """CasADi Function ``(xs (41), r (8)) -> xs' (41)``: :func:`plant_function` on the
    stacked state ``xs = [x (25), s (16)]`` (one input and one output to convert per call,
    the same arithmetic)."""
    ca = require_casadi()
    one = _single_step(params, variant, float(dt))
    xs = ca.MX.sym("xs", 25 + NS_PID)
    r = ca.MX.sym("r", 8)
    xk, sk = xs[0:25], xs[25:25 + NS_PID]
    for _ in range(int(substeps)):
        xk, sk, _u = one(xk, sk, r)
    return ca.Function("plant_interval_stacked", [xs, r], [ca.vertcat(xk, sk)], ["xs", "r"],
                       ["xs_next"])


class PlantInterval:
    """``(xs (41), r (8)) -> xs' (41)``: ``substeps`` plant steps with ``r`` held.

    Parameters
    ----------
    params : TiltingParams
    variant : {"physical", "thesis"}
    dt : float
        Plant/PID step [s].
    substeps : int
        Plant steps per call.

    Uses the compiled single step when :func:`hmas.control.nmpc.native.native_function`
    can build it, else :func:`plant_step_function` (CasADi's virtual machine); both give
    the same bits. :attr:`native` says which.
    """

    def __init__(self, params: TiltingParams, variant: str = "physical", dt: float = 1e-3,
                 substeps: int = 10) -> None:
        from hmas.control.nmpc.casadi_backend import default_cache_dir
        from hmas.control.nmpc.native import native_function

        self.substeps = int(substeps)
        self._nf = native_function(_single_step(params, variant, float(dt)),
                                   default_cache_dir())
        self.native = self._nf is not None
        if self._nf is None:
            self._f = plant_step_function(params, variant, float(dt), self.substeps)

    def __call__(self, xs: np.ndarray, r: np.ndarray) -> np.ndarray:
        nf = self._nf
        if nf is None:
            return self._f(xs, r).full().reshape(-1)
        x, s, rr = nf.inputs
        xn, sn, _u = nf.outputs
        x[:] = xs[0:25]
        s[:] = xs[25:25 + NS_PID]
        rr[:] = np.ravel(r)
        for _ in range(self.substeps):
            nf.call()
            x[:] = xn
            s[:] = sn
        return np.concatenate([x, s])


@lru_cache(maxsize=64)
def plant_interval(params: TiltingParams, variant: str = "physical", dt: float = 1e-3,
                   substeps: int = 10) -> PlantInterval:
    """The cached :class:`PlantInterval` of these settings (its buffers are reused: call it
    from one thread at a time)."""
    return PlantInterval(params, variant, float(dt), int(substeps))


def initial_pid_state(params: TiltingParams, x: np.ndarray) -> np.ndarray:
    """PID state in equilibrium with ``x``: spin integrators hold the drag torque
    ``k_m w|w|`` of the plant (so a hover start has no transient), the rest zero."""
    s = np.zeros(NS_PID)
    w = np.asarray(x, dtype=float)[21:25]
    s[8:12] = params.k_m * w * np.abs(w)
    return s


class TiltingPlant:
    """Accurate plant + low-level PIDs, advanced one controller interval at a time.

    Parameters
    ----------
    params : TiltingParams
        Plant parameters (may differ from the controller's: mismatch studies).
    variant : {"physical", "thesis"}
        Accurate-model variant.
    dt : float
        Plant/PID step [s] (1 ms in the thesis).
    substeps : int
        Plant steps per controller interval (10 for the 10 ms NMPC).
    """

    def __init__(self, params: TiltingParams, variant: str = "physical", dt: float = 1e-3,
                 substeps: int = 10, x0: np.ndarray | None = None):
        self.params = params
        self.variant = variant
        self.dt = float(dt)
        self.substeps = int(substeps)
        self._f = plant_function(params, variant, self.dt, self.substeps)
        self.reset(params.hover_state() if x0 is None else x0)

    @property
    def interval(self) -> float:
        """Controller interval [s]."""
        return self.dt * self.substeps

    def reset(self, x0: np.ndarray) -> None:
        x0 = np.asarray(x0, dtype=float).reshape(-1)
        if x0.shape != (25,):
            raise InvalidInputError(f"plant state must have length 25, got {x0.shape}")
        self.x = x0.copy()
        self.s = initial_pid_state(self.params, x0)
        self.u_mean = np.zeros(8)
        self.t = 0.0

    def advance(self, alpha_dot_ref, w_ref) -> np.ndarray:
        """Hold the references ``α̇_r`` (4,) [rad/s], ``w_r`` (4,) [rad/s] for one interval;
        return the new state (25,)."""
        r = np.concatenate([np.asarray(alpha_dot_ref, float).reshape(4),
                            np.asarray(w_ref, float).reshape(4)])
        xn, sn, um = self._f(self.x, self.s, r)
        self.x = np.asarray(xn).reshape(-1)
        self.s = np.asarray(sn).reshape(-1)
        self.u_mean = np.asarray(um).reshape(-1)
        self.t += self.interval
        return self.x
