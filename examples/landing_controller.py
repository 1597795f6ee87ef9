"""Plug the landing controller into your own simulator (thesis ch. 5, §5.2-5.4).

:class:`hmas.control.landing.LandingController` is simulator-independent: once per sample
(Ts = 30 ms) you give it

* ``t``: time [s],
* ``bearing_body``: unit vector from the UAV to the platform in the body frame (x forward,
  y left, z up), or None when the camera did not see it,
* ``altitude``: height above the ground [m] (or None),
* ``q_att``: the autopilot's attitude estimate [w, x, y, z], body -> world, world z up,

and it returns a :class:`~hmas.control.landing.LandingCommand`: collective thrust [N] and body
rates [rad/s] for the vehicle's rate controller, plus the mission phase (takeoff, approach,
tracking, landing, landed, hover_safe). Inside: decoder (5.8), Kalman filter (5.9), NMPC
(5.10)-(5.12) and the mission supervisor.

The "other simulator" here is written in this file on purpose (:class:`ToyQuadrotor`): a rigid
body with thrust along body z whose body rates follow the commanded ones with a first-order lag,
semi-implicit Euler at 5 ms, and a platform driving a straight line at 0.8 m/s once tracking has
started. Replace it by your simulator's step (Gazebo, RotorPy, PX4 SITL via
``hmas.interop``, ...): only the four inputs and the two outputs above cross the boundary.

Needs CasADi (``pip install "hmas[nmpc]"``). Run::

    MPLBACKEND=Agg python examples/landing_controller.py --out /tmp/landing

It prints the phase transitions, the largest horizontal error while tracking and the
horizontal misalignment at touchdown, and saves ``landing_controller.png``.
"""

from __future__ import annotations

import argparse
import importlib.util
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hmas.geometry import isotropic_cov, perturb_bearings, quat_integrate, quat_to_rotation

G = 9.81  # m/s^2


@dataclass
class ToyQuadrotor:
    """A deliberately simple vehicle: thrust along body z, first-order body-rate response.

    State: position p, velocity v (world, z up) [m, m/s], attitude q [w, x, y, z], body rates
    w [rad/s]. ``tau_rate`` [s] is the rate-loop time constant, ``mass`` [kg].
    """

    mass: float = 1.5
    tau_rate: float = 0.05
    p: np.ndarray = field(default_factory=lambda: np.zeros(3))
    v: np.ndarray = field(default_factory=lambda: np.zeros(3))
    q: np.ndarray = field(default_factory=lambda: np.array([1.0, 0.0, 0.0, 0.0]))
    w: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def step(self, thrust: float, rates_cmd: np.ndarray, dt: float) -> None:
        self.w = self.w + dt / self.tau_rate * (np.asarray(rates_cmd) - self.w)
        self.q = quat_integrate(self.q, self.w, dt)
        acc = quat_to_rotation(self.q) @ np.array([0.0, 0.0, thrust / self.mass])
        acc[2] -= G
        self.v = self.v + dt * acc
        self.p = self.p + dt * self.v
        if self.p[2] <= 0.0:  # ground
            self.p[2] = 0.0
            self.v = np.where(np.arange(3) == 2, max(self.v[2], 0.0), self.v * 0.5)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path(__file__).resolve().parent,
                    help="folder for the PNG (default: next to this script)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--tracking", type=float, default=6.0,
                    help="seconds in tracking before the landing command (thesis mission: 26.7)")
    ap.add_argument("--horizon", type=int, default=50, help="NMPC horizon N (Table 5.1: 50)")
    ap.add_argument("--backend", default="casadi", help="casadi, acados, ipopt or auto")
    args = ap.parse_args(argv)
    if importlib.util.find_spec("casadi") is None:
        print('this example needs CasADi: pip install "hmas[nmpc]"')
        return 2
    args.out.mkdir(parents=True, exist_ok=True)

    from hmas.control.landing import LandingController, LandingControllerConfig, SupervisorConfig
    from hmas.models import iris

    vehicle = iris()  # the mass the NMPC model assumes (1.5 kg)
    config = LandingControllerConfig(N=args.horizon,
                                     supervisor=SupervisorConfig(tracking_duration=args.tracking))
    ctrl = LandingController(config, vehicle, backend=args.backend)
    ctrl.reset(t0=0.0)

    rng = np.random.default_rng(args.seed)
    sim = ToyQuadrotor(mass=vehicle.mass, p=np.array([1.0, -0.5, 0.0]))
    dt, Ts = 0.005, config.Ts
    sub = int(round(Ts / dt))
    target0, target_v = np.zeros(3), np.array([0.8, 0.0, 0.0])
    t_move = None  # the platform starts moving when tracking starts
    sigma_b, sigma_z = np.deg2rad(0.5), 0.01  # sensor noise: bearing [rad], altitude [m]

    log = {"t": [], "p": [], "p_t": [], "phase": []}
    max_xy_tracking, touchdown_xy, t = 0.0, None, 0.0
    cmd = None
    for k in range(int(60.0 / Ts)):
        t = k * Ts
        p_t = target0 + (0.0 if t_move is None else (t - t_move)) * target_v
        # --- what your simulator measures -------------------------------------------------
        d = p_t - sim.p
        b_world = d / np.linalg.norm(d)
        b_body = quat_to_rotation(sim.q).T @ b_world
        b_body = perturb_bearings(b_body[None], isotropic_cov(sigma_b), rng)[0]
        altitude = sim.p[2] + sigma_z * rng.standard_normal()
        # --- the controller sample ---------------------------------------------------------
        cmd = ctrl.step(t, b_body, altitude, sim.q)
        if cmd.phase == "tracking" and t_move is None:
            t_move = t
        if cmd.phase in ("tracking", "landing"):
            max_xy_tracking = max(max_xy_tracking, float(np.linalg.norm(d[:2])))
        log["t"].append(t)
        log["p"].append(sim.p.copy())
        log["p_t"].append(p_t.copy())
        log["phase"].append(cmd.phase)
        if cmd.phase == "landed":
            touchdown_xy = float(np.linalg.norm(d[:2]))
            break
        # --- your simulator advances with the command held for one sample ------------------
        for _ in range(sub):
            sim.step(cmd.thrust_n, cmd.body_rates, dt)

    for tt, a, b in ctrl.transitions:
        print(f"t = {tt:6.2f} s: {a} -> {b}")
    print(f"largest horizontal error while tracking/landing: {max_xy_tracking:.3f} m")
    if touchdown_xy is None:
        print(f"did not land within {t:.1f} s (phase {cmd.phase})")
        return 1
    print(f"landed at t = {t:.2f} s, horizontal misalignment {100 * touchdown_xy:.1f} cm; "
          f"NMPC fallbacks {ctrl.counters['fallbacks']} of {ctrl.counters['steps']} steps")

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tt = np.array(log["t"])
    p, pt = np.array(log["p"]), np.array(log["p_t"])
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    a1.plot(tt, p[:, 2], label="UAV altitude")
    a1.plot(tt, np.linalg.norm(p[:, :2] - pt[:, :2], axis=1), label="horizontal error")
    for tr, _, b in ctrl.transitions:
        a1.axvline(tr, color="0.7", lw=0.8)
        a1.text(tr, 2.3, b, rotation=90, fontsize=7, va="top")
    a1.set_xlabel("t [s]")
    a1.set_ylabel("[m]")
    a1.legend(fontsize=8)
    a2.plot(p[:, 0], p[:, 1], label="UAV")
    a2.plot(pt[:, 0], pt[:, 1], "--", label="platform")
    a2.set_xlabel("x [m]")
    a2.set_ylabel("y [m]")
    a2.legend(fontsize=8)
    fig.tight_layout()
    png = args.out / "landing_controller.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    print(f"figure: {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
