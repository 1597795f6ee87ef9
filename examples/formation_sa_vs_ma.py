"""SA vs MA formation control on the §2.5 formation, one seeded run (thesis ch. 2).

Four UGVs and three fully actuated UAVs (:func:`hmas.sim.systems.formation.thesis_team`)
start at random positions on the ground plane (one seeded draw of
:func:`hmas.sim.systems.formation.sample_start`) and are driven to the desired formation (UGV
square, UAV triangle above it) by

* the single-action law SA (2.13)/(2.25) on the whole sensing graph G, and
* the hierarchical multi-action baseline MA (UGV and UAV sub-formations plus the PIDs
  (2.26)-(2.28)) on G_G ∪ G_A,

both with bearings corrupted by the exp-map noise model (σ = 0.5° per tangent axis) and the
same noise seed. The metric α(t) (2.30) is evaluated on the true bearings of G for both.

Run::

    MPLBACKEND=Agg python examples/formation_sa_vs_ma.py --seed 7 --out /tmp/formation

It prints the settling time t_s (α < 0.75°) and the effort E_s = ∫‖δ‖dt of each controller and
saves ``formation_sa_vs_ma.png`` (α(t) of both, log scale). The MA gains are the experiment's
defaults (``ma_*`` of ``hmas.scenarios.formation.FormationConfig``); the SA gain is ``--k-c`` (4 by
default, which happens to give SA about the MA effort on seed 7; the printed ratios tell). Only
``hmas reproduce formation`` tunes k_c over a Monte Carlo batch for the equal-effort /
equal-settling comparisons of Table 2.1; a single run shows one sample of them.
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from hmas.control.formation import MAParams, PIDGains
from hmas.scenarios.formation import FormationConfig
from hmas.sim.systems.formation import (
    SimSettings,
    ma_controller,
    sa_controller,
    sample_start,
    simulate,
    thesis_team,
)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("hmas-results") / "examples",
                    help="folder for the PNG (default: hmas-results/examples/ in the "
                         "working directory)")
    ap.add_argument("--seed", type=int, default=7, help="seed of the start and of the noise")
    ap.add_argument("--horizon", type=float, default=80.0, help="simulated time [s]")
    ap.add_argument("--k-c", type=float, default=4.0,
                    help="SA gain k_c (default 4; the experiment tunes it, see the docstring)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    c = FormationConfig()  # the experiment's defaults (sizes, MA gains, noise)

    team = thesis_team(c.ugv_side, c.uav_radius, c.uav_height, c.ugv_graph)
    team.check_rigid()  # SA needs G IBR at x*, MA each sub-formation
    sa = sa_controller(team, k_c=args.k_c, scaling=c.sa_scaling)
    pid = PIDGains(c.ma_kp, c.ma_ki, c.ma_kd, c.ma_i_limit)
    ma = ma_controller(team, MAParams(k_ugv=c.ma_k_ugv, k_uav=c.ma_k_uav, pid_v=pid,
                                      pid_q=pid, pid_rho=pid, ugv_law=c.ma_ugv_law))
    settings = SimSettings(dt=c.dt, horizon=args.horizon, sigma=math.radians(c.sigma_deg),
                           threshold=math.radians(c.threshold_deg), stop_at_settle=False)

    ss = np.random.SeedSequence(args.seed)
    rng_init, rng_noise = (np.random.default_rng(s) for s in ss.spawn(2))
    start = sample_start(team, rng_init, c.init_half_width, c.yaw0_deg, c.min_separation)
    noise_seed = int(rng_noise.integers(2**63))

    results = {}
    for name, ctl in (("SA", sa), ("MA", ma)):
        rng = np.random.default_rng(noise_seed)  # the same noise draws for both
        res = simulate(team, ctl, start, rng, settings)
        results[name] = res
        ts = "not settled" if res.t_s is None else f"{res.t_s:.2f} s"
        es = "-" if res.E_s is None else f"{res.E_s:.1f}"
        sub = ", ".join(f"{g} {'-' if v is None else f'{v:.2f} s'}"
                        for g, v in res.t_s_groups.items())
        print(f"{name}: t_s = {ts}, E_s = {es}, final alpha = "
              f"{math.degrees(res.alpha[-1]):.3f} deg, sub-formations t_s: {sub}")

    sa_r, ma_r = results["SA"], results["MA"]
    if sa_r.t_s is not None and ma_r.t_s is not None:
        print(f"ratios SA/MA: t_s {sa_r.t_s / ma_r.t_s:.2f}, E_s {sa_r.E_s / ma_r.E_s:.2f}")

    import matplotlib.pyplot as plt  # headless under MPLBACKEND=Agg

    fig, ax = plt.subplots(figsize=(6.5, 3.8))
    for name, res in results.items():
        ax.semilogy(res.time, np.degrees(res.alpha), label=name)
    ax.axhline(c.threshold_deg, color="k", ls="--", lw=0.8, label=f"{c.threshold_deg}° threshold")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("α(t) [deg]")
    ax.set_title(f"§2.5 formation, seed {args.seed}, σ = {c.sigma_deg}°")
    ax.legend()
    fig.tight_layout()
    png = args.out / "formation_sa_vs_ma.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    print(f"figure: {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
