"""Land on a moving platform with your own vehicle model (thesis ch. 5, §5.2-5.4).

:class:`hmas.sim.systems.landing.LandingMission` is the whole mission: the vehicle the
controller assumes, the platform path, the bearing/altitude/attitude sensors, the controller
(decoder (5.8), Kalman filter (5.9), NMPC (5.10)-(5.12), supervisor), the ground contact, and
the plant. Its ``run(seed, plant=...)`` flies it on the closed-loop engine of hmas and returns
the metrics and the recorded arrays.

The plant here is written in this file on purpose (:class:`ToyQuadrotor`): a rigid body with
thrust along body z whose body rates follow the commanded ones with a first-order lag,
semi-implicit Euler at 5 ms. Any object with a step ``dt`` [s] and ``step(x, command, t) ->
x`` works: ``x`` is the 13-state ``[p, v, q (w, x, y, z), ω]`` (world z up, body z up) and
``command`` a :class:`~hmas.control.landing.LandingCommand` (``thrust_n`` [N], ``body_rates``
[rad/s]). Replace it by a wrapper of your simulator's step (RotorPy:
:class:`hmas.interop.rotorpy_adapter.RotorPyPlant`; PX4 SITL via ``hmas.interop.mavlink``).

Needs CasADi (``pip install "hmas[nmpc]"``). Run::

    MPLBACKEND=Agg python examples/landing_controller.py --out /tmp/landing

It prints the phase transitions, the largest horizontal error while tracking and the
horizontal misalignment at touchdown, and saves ``landing_controller.png``.
"""

from __future__ import annotations

import argparse
import importlib.util
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hmas.geometry import quat_integrate, quat_to_rotation
from hmas.models.quadrotor import G


@dataclass(frozen=True)
class ToyQuadrotor:
    """A deliberately simple vehicle as an engine plant: thrust along body z, first-order
    body-rate response (time constant ``tau_rate`` [s]), ``mass`` [kg], step ``dt`` [s]."""

    mass: float = 1.5
    tau_rate: float = 0.05
    dt: float = 0.005
    name: str = "toy"

    def step(self, x: np.ndarray, command, t: float) -> np.ndarray:
        dt = self.dt
        w = x[10:13] + dt / self.tau_rate * (np.asarray(command.body_rates) - x[10:13])
        q = quat_integrate(x[6:10], w, dt)
        acc = quat_to_rotation(q) @ np.array([0.0, 0.0, command.thrust_n / self.mass])
        acc[2] -= G
        v = x[3:6] + dt * acc
        return np.concatenate([x[0:3] + dt * v, v, q, w])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("hmas-results") / "examples",
                    help="folder for the PNG (default: hmas-results/examples/ in the "
                         "working directory)")
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--tracking", type=float, default=6.0,
                    help="seconds of converged tracking before the landing command")
    ap.add_argument("--horizon", type=int, default=50, help="NMPC horizon N (Table 5.1: 50)")
    ap.add_argument("--backend", default="casadi", help="casadi, acados, ipopt or auto")
    args = ap.parse_args(argv)
    if importlib.util.find_spec("casadi") is None:
        print('this example needs CasADi: pip install "hmas[nmpc]"')
        return 2
    args.out.mkdir(parents=True, exist_ok=True)

    from hmas.control.landing import LandingControllerConfig, SupervisorConfig
    from hmas.models import iris
    from hmas.models.target import StraightPath
    from hmas.sensing.landing_sensors import AltitudeSensorParams, BearingSensorParams
    from hmas.sim.systems.landing import LandingMission

    vehicle = iris()  # the mass the NMPC model assumes (1.5 kg)
    config = LandingControllerConfig(N=args.horizon,
                                     supervisor=SupervisorConfig(tracking_duration=args.tracking))
    mission = LandingMission(
        vehicle=vehicle, controller=config, start=(1.0, -0.5), target_delay=0.0,
        path=StraightPath(speed=0.8, ramp_s=1.0),  # starts moving when tracking starts
        bearing=BearingSensorParams(rate_hz=1 / config.Ts, sigma=np.deg2rad(0.5)),
        altitude=AltitudeSensorParams(rate_hz=1 / config.Ts, sigma=0.01),
        t_max=60.0, backend=args.backend)
    result = mission.run(args.seed, plant=ToyQuadrotor(mass=vehicle.mass))
    m, rec = result.metrics, result.records

    for tt, a, b in m["transitions"]:
        print(f"t = {tt:6.2f} s: {a} -> {b}")
    print(f"largest horizontal error while tracking/landing: "
          f"{m['max_xy_error_tracking_after_start_m']:.3f} m")
    if not m["landed"]:
        print(f"did not land within {result.sim.t:.1f} s ({result.sim.stop_reason})")
        return 1
    print(f"landed at t = {m['t_landed']:.2f} s, horizontal misalignment "
          f"{100 * m['touchdown_error_m']:.1f} cm; NMPC fallbacks {m['fallbacks']}")

    import matplotlib.pyplot as plt  # the backend is the caller's (MPLBACKEND)

    t, p, pt = rec["t"], rec["p"], rec["p_t"]
    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    a1.plot(t, p[:, 2], label="UAV altitude")
    a1.plot(t, np.linalg.norm(p[:, :2] - pt[:, :2], axis=1), label="horizontal error")
    for tr, _, b in m["transitions"]:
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
