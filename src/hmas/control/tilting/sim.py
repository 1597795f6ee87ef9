"""Closed loop of the tilting experiment: trajectory -> controller -> PIDs -> accurate plant.

Timing: the plant (accurate model, RK4) and the PIDs run at ``dt = 1 ms``; the NMPC at
``Ts = 10 ms`` (one RTI step per sample); the FL at ``fl_period`` (1 ms by default, as in the
authors' FL initialisation; 10 ms is accepted). The vehicle starts in coplanar hover at the
origin, where the smoothed reference also starts.

Actuator limits applied to every controller's commands (the same for NMPC and FL): tilt-rate
references clipped to ``±α̇_max`` and stopped at the tilt limit ``±α_max`` (a servo with end
stops), spin references clipped to ``[w_min, w_max]`` in magnitude.

Divergence (the '-' of Tables 4.4-4.5): the run is declared diverged, and stopped, as soon as
the state is not finite, the position error exceeds ``diverge_pos_m`` (2 m) or the attitude
error exceeds ``diverge_att_rad`` (1 rad).

Metrics over the window ``[t_start, duration]``: ``e_p_cm`` mean position error norm [cm] and
``e_theta_mrad`` mean attitude error angle ``2 acos|(q ∘ q_r^-1)_w|`` [mrad].
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np

from hmas.control.tilting.fl import FeedbackLinearization
from hmas.control.tilting.nmpc import TiltingNmpc, nmpc_references
from hmas.control.tilting.plant import TiltingPlant
from hmas.control.tilting.trajectory import InfinityTrajectory
from hmas.errors import InvalidConfigError
from hmas.models.tilting.params import TiltingParams

__all__ = ["SimConfig", "SimResult", "simulate", "actuator_limits", "attitude_error_angle"]


@dataclass(frozen=True)
class SimConfig:
    """Settings of one closed-loop run (see module docstring; times in seconds)."""

    controller: str = "NMPC"  # "NMPC" or "FL"
    duration: float = 20.0
    t_start: float = 5.0
    dt: float = 1e-3
    Ts: float = 0.01
    fl_period: float = 1e-3
    N: int = 30
    backend: str = "casadi"
    variant: str = "physical"
    rotor_feedback: str = "command"
    weights: str = "table_4_3"  # NMPC weight set: "table_4_3" or "authors_repo"
    diverge_pos_m: float = 2.0
    diverge_att_rad: float = 1.0
    fault_at_step: int = -1  # inject one solver fault at this NMPC step (-1: none)
    fault_count: int = 1
    log_every: int = 1  # controller samples between stored states

    def __post_init__(self) -> None:
        if self.controller not in ("NMPC", "FL"):
            raise InvalidConfigError(f"controller must be 'NMPC' or 'FL', got {self.controller!r}")
        from hmas.models.tilting.params import WEIGHT_SETS

        if self.weights not in WEIGHT_SETS:
            raise InvalidConfigError(
                f"unknown NMPC weight set {self.weights!r}; accepted: {', '.join(WEIGHT_SETS)}"
            )
        if not 0 <= self.t_start < self.duration:
            raise InvalidConfigError("need 0 <= t_start < duration")


@dataclass
class SimResult:
    """Outcome of a closed-loop run: metrics plus logged arrays at the controller rate."""

    metrics: dict
    t: np.ndarray
    x: np.ndarray  # (K, 25)
    p_ref: np.ndarray  # (K, 3)
    solve_s: np.ndarray = field(default_factory=lambda: np.zeros(0))


def attitude_error_angle(q: np.ndarray, q_r: np.ndarray | None = None) -> np.ndarray:
    """Rotation angle between ``q`` (..., 4) and ``q_r`` (identity default) [rad]."""
    q = np.asarray(q, dtype=float)
    q = q / np.linalg.norm(q, axis=-1, keepdims=True)
    if q_r is None:
        c = np.abs(q[..., 0])
    else:
        c = np.abs(np.sum(q * np.asarray(q_r, dtype=float), axis=-1))
    return 2.0 * np.arccos(np.clip(c, 0.0, 1.0))


def actuator_limits(alpha_dot_r, w_r, x, params: TiltingParams):
    """Clip tilt-rate and spin references to the physical limits (module docstring)."""
    ad = np.clip(np.asarray(alpha_dot_r, float), -params.alpha_dot_max, params.alpha_dot_max)
    al = x[13:17]
    ad = np.where((al >= params.alpha_max) & (ad > 0), 0.0, ad)
    ad = np.where((al <= -params.alpha_max) & (ad < 0), 0.0, ad)
    sig = np.asarray(params.sigma, dtype=float)
    w = sig * np.clip(np.abs(np.asarray(w_r, float)), params.w_min, params.w_max)
    return ad, w


def simulate(traj: InfinityTrajectory, ctrl_params: TiltingParams, plant_params: TiltingParams,
             cfg: SimConfig = SimConfig()) -> SimResult:
    """Run one closed loop; never raises on controller failure (counted in the metrics)."""
    is_nmpc = cfg.controller == "NMPC"
    period = cfg.Ts if is_nmpc else cfg.fl_period
    sub = int(round(period / cfg.dt))
    if sub < 1 or abs(sub * cfg.dt - period) > 1e-12:
        raise InvalidConfigError(f"controller period {period} must be a multiple of dt {cfg.dt}")
    plant = TiltingPlant(plant_params, cfg.variant, cfg.dt, sub)
    x = plant.x.copy()
    steps = int(round(cfg.duration / period))
    if is_nmpc:
        from hmas.models.tilting.params import WEIGHT_SETS

        ctrl = TiltingNmpc(ctrl_params, N=cfg.N, Ts=cfg.Ts, backend=cfg.backend,
                           rotor_feedback=cfg.rotor_feedback, weights=WEIGHT_SETS[cfg.weights])
        ctrl.reset(x)
    else:
        ctrl = FeedbackLinearization(ctrl_params, dt=period)
        ctrl.reset(x)
    log_every = max(1, int(cfg.log_every) if is_nmpc else int(round(cfg.Ts / period)))
    ts, xs, prs = [0.0], [x.copy()], [traj.position([0.0])[0]]
    diverged, reason, t_div = False, "", None
    wall0 = time.perf_counter()
    # references on the whole time grid at once (NMPC nodes are spaced by Ts = period)
    grid = np.arange(steps + (cfg.N if is_nmpc else 0) + 1) * period
    D = traj.derivatives(grid, 1 if is_nmpc else 3)
    for k in range(steps):
        if is_nmpc:
            Y, YN, P = nmpc_references(D[0, k:k + cfg.N + 1], D[1, k:k + cfg.N + 1])
            if k == cfg.fault_at_step:
                ctrl.solver.inject_fault(cfg.fault_count)
            ad, wr = ctrl.control(x, Y, YN, P)
        else:
            ad, wr = ctrl.control(x, D[:, k, :])
        ad, wr = actuator_limits(ad, wr, x, plant_params)
        x = plant.advance(ad, wr)
        tk = (k + 1) * period
        pr = D[0, k + 1]
        bad = not np.all(np.isfinite(x))
        if not bad:
            ep = float(np.linalg.norm(x[0:3] - pr))
            ea = float(attitude_error_angle(x[3:7]))
            if ep > cfg.diverge_pos_m:
                bad, reason = True, f"position error {ep:.2f} m > {cfg.diverge_pos_m} m"
            elif ea > cfg.diverge_att_rad:
                bad, reason = True, f"attitude error {ea:.2f} rad > {cfg.diverge_att_rad} rad"
        else:
            reason = "non-finite state"
        if (k + 1) % log_every == 0 or bad:
            ts.append(tk)
            xs.append(x.copy())
            prs.append(pr)
        if bad:
            diverged, t_div = True, tk
            break
    wall = time.perf_counter() - wall0
    t_arr, x_arr, pr_arr = np.asarray(ts), np.asarray(xs), np.asarray(prs)
    metrics: dict = {"controller": cfg.controller, "diverged": diverged,
                     "diverged_reason": reason, "diverged_at_s": t_div,
                     "duration_s": cfg.duration, "window_s": [cfg.t_start, cfg.duration],
                     "wall_time_s": wall, "plant_params": plant_params.name,
                     "ctrl_params": ctrl_params.name, "variant": cfg.variant,
                     "weights": cfg.weights if is_nmpc else None}
    finite = np.all(np.isfinite(x_arr), axis=1)
    win = (t_arr >= cfg.t_start) & finite
    if diverged or not np.any(win):
        metrics["e_p_cm"] = None
        metrics["e_theta_mrad"] = None
    else:
        ep = np.linalg.norm(x_arr[win, 0:3] - pr_arr[win], axis=1)
        metrics["e_p_cm"] = float(100.0 * ep.mean())
        metrics["e_theta_mrad"] = float(1000.0 * attitude_error_angle(x_arr[win, 3:7]).mean())
        metrics["e_p_max_cm"] = float(100.0 * ep.max())
    solve = np.zeros(0)
    if is_nmpc:
        st = ctrl.stats
        solve = np.asarray(st["solve_times_s"], dtype=float)
        metrics.update({
            "N": cfg.N, "backend": ctrl.backend,
            "solve_ms_median": float(1e3 * np.median(solve)) if solve.size else None,
            "solve_ms_p99": float(1e3 * np.percentile(solve, 99)) if solve.size else None,
            "solve_ms_max": float(1e3 * solve.max()) if solve.size else None,
            "fallbacks": int(st["fallbacks"]), "nmpc_steps": int(st["steps"]),
        })
    else:
        metrics["fallbacks"] = int(ctrl.fallbacks)
    sim_time = float(t_arr[-1])
    metrics["simulated_s"] = sim_time
    metrics["real_time_factor"] = sim_time / wall if wall > 0 else None
    return SimResult(metrics=metrics, t=t_arr, x=x_arr, p_ref=pr_arr, solve_s=solve)
