"""Tilting-quadrotor NMPC tracking trajectory 1 on the accurate plant (thesis ch. 4, §4.3-4.4).

The closed loop of :func:`hmas.sim.systems.tilting.fly` (on the engine of :mod:`hmas.sim`): the
integrated motor-level NMPC (simplified model (4.29), RK4, Ts = 10 ms, N = 30, one real-time
iteration per sample) sends tilt-rate and spin references to the low-level PIDs (4.33) of the
accurate multibody plant (4.1)-(4.21), integrated with RK4 at 1 ms.
Trajectory 1 of Table 4.4 (a_x = 2 m, a_y = 1 m).
Controller and plant use the same parameter set (``authors_code`` by default, see
``hmas.models.tilting.PARAM_SETS``); pass ``--mismatch-mb 0.1`` for a plant 10 % heavier than
the controller's model (Table 4.5 style).

Needs CasADi (``pip install "hmas[nmpc]"``). Run::

    MPLBACKEND=Agg python examples/tilting_nmpc.py --duration 3 --out /tmp/tilting

It prints the mean position error ê_p [cm] and attitude error ê_θ [mrad] over
``[t_start, duration]`` (Table 4.4 reports them over 5-20 s: use ``--duration 20 --t-start 5``
for the comparable number, or ``hmas reproduce tilting``) and saves ``tilting_nmpc.png``.
"""

from __future__ import annotations

import argparse
import importlib.util
from pathlib import Path

import numpy as np


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("hmas-results") / "examples",
                    help="folder for the PNG (default: hmas-results/examples/ in the "
                         "working directory)")
    ap.add_argument("--duration", type=float, default=3.0, help="simulated time [s]")
    ap.add_argument("--t-start", type=float, default=1.0,
                    help="start of the error window [s]")
    ap.add_argument("--params", default="authors_code", help="thesis_text or authors_code")
    ap.add_argument("--backend", default="casadi", help="casadi, acados, ipopt or auto")
    ap.add_argument("--controller", default="NMPC", choices=["NMPC", "FL"],
                    help="NMPC (default) or the feedback-linearisation baseline FL")
    ap.add_argument("--mismatch-mb", type=float, default=0.0,
                    help="plant mass error as a fraction (e.g. 0.1 = +10 %%)")
    args = ap.parse_args(argv)
    if importlib.util.find_spec("casadi") is None:
        print('this example needs CasADi: pip install "hmas[nmpc]"')
        return 2
    args.out.mkdir(parents=True, exist_ok=True)

    from hmas.models.tilting import get_params, with_mismatch
    from hmas.sim.systems.tilting import fly

    ctrl_params = get_params(args.params)
    plant_params = with_mismatch(ctrl_params, m_b=args.mismatch_mb) if args.mismatch_mb else (
        ctrl_params)
    res = fly(1, args.controller, ctrl_params, plant_params, duration=args.duration,
              t_start=args.t_start, backend=args.backend, variant="physical")
    m = res.metrics
    if m["diverged"]:
        print(f"{args.controller} diverged at t = {m['diverged_at_s']} s: {m['diverged_reason']}")
        return 1
    print(f"{args.controller} on trajectory 1 ({m['plant_params']} plant, {m['variant']} model), "
          f"errors over [{args.t_start:g}, {args.duration:g}] s:")
    print(f"  mean position error e_p     = {m['e_p_cm']:.2f} cm (max {m['e_p_max_cm']:.2f} cm)")
    print(f"  mean attitude error e_theta = {m['e_theta_mrad']:.2f} mrad")
    if args.controller == "NMPC":
        print(f"  backend {m['backend']}: median solve {m['solve_ms_median']:.2f} ms, "
              f"p99 {m['solve_ms_p99']:.2f} ms, fallbacks {m['fallbacks']} of "
              f"{m['nmpc_steps']} steps")
    print(f"  simulated {m['simulated_s']:.2f} s in {m['wall_time_s']:.2f} s wall time")

    import matplotlib

    matplotlib.use("Agg")  # an example script (not library code) may pick the backend
    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    a1.plot(res.p_ref[:, 0], res.p_ref[:, 1], "k--", lw=1, label="reference")
    a1.plot(res.x[:, 0], res.x[:, 1], label=args.controller)
    a1.set_xlabel("x [m]")
    a1.set_ylabel("y [m]")
    a1.axis("equal")
    a1.legend()
    a2.plot(res.t, 100 * np.linalg.norm(res.x[:, 0:3] - res.p_ref, axis=1))
    a2.axvline(args.t_start, color="k", lw=0.8, ls=":")
    a2.set_xlabel("t [s]")
    a2.set_ylabel("position error [cm]")
    fig.tight_layout()
    png = args.out / "tilting_nmpc.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    print(f"figure: {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
