"""Your own team: 3 ground robots and 2 quadrotors in a bearing formation, SA vs MA.

Nothing here comes from the thesis experiment (``hmas.scenarios``): the team, its sensing
graph and its desired shape are built with the public builders of
:mod:`hmas.sim.systems.formation`:

* :meth:`Team.build`: agent kinds (``ugv`` = planar, yaw-rate; ``uav`` = fully actuated),
  desired positions (UGVs on the ground plane z = 0) and the directed sensing edges;
* :func:`sample_start`: a random start that respects each kind (UGVs on the ground and level;
  the UAVs here take off from 0.5-1.5 m);
* :func:`sa_controller` (the single-action law on the whole graph) and :func:`ma_controller`
  (the hierarchical baseline, whose ground / aerial sub-formations and leader pair are derived
  from the kinds);
* :func:`simulate`: the closed loop on the engine, with bearing noise σ = 0.5°.

Run::

    MPLBACKEND=Agg python examples/own_team.py --out /tmp/own_team

It prints the settling time and effort of both controllers and saves ``own_team.png``
(α(t) of both, and the SA trajectories seen from above).
"""

from __future__ import annotations

import argparse
import math
from pathlib import Path

import numpy as np

from hmas.control.formation import MAParams
from hmas.sim.systems.formation import (
    SimSettings,
    Team,
    ma_controller,
    sa_controller,
    sample_start,
    simulate,
)


def build_team() -> Team:
    """3 UGVs on a triangle, 2 UAVs above its edges; every UAV sees two UGVs."""
    kinds = ["ugv", "ugv", "ugv", "uav", "uav"]
    positions = [[0.0, 0.0, 0.0], [4.0, 0.0, 0.0], [2.0, 3.0, 0.0],   # ground triangle
                 [1.0, 1.0, 2.0], [3.0, 1.0, 2.5]]                     # two UAVs above it
    edges = [(0, 1), (1, 2), (2, 0),            # ground sub-formation (both ways below)
             (3, 4),                            # aerial pair
             (3, 0), (3, 2), (4, 1), (4, 2)]    # each UAV sees two UGVs
    return Team.build(kinds, positions, edges, undirected=True,
                      names=["ugv_a", "ugv_b", "ugv_c", "uav_a", "uav_b"])


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("hmas-results") / "examples",
                    help="folder for the PNG (default: hmas-results/examples/ in the "
                         "working directory)")
    ap.add_argument("--seed", type=int, default=3, help="seed of the start and of the noise")
    ap.add_argument("--horizon", type=float, default=60.0, help="longest simulated time [s]")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    team = build_team()
    # G must be IBR at x* (NotRigidError otherwise). Two UAVs alone are a degenerate
    # framework (Def. 2.13 needs 3 agents), so the MA baseline runs here without its own
    # sub-formation rigidity check: its aerial pair only has to keep one bearing.
    team.check_rigid(groups=False)
    start = sample_start(team, np.random.default_rng(args.seed), half_width=5.0,
                         height=(0.5, 1.5))
    settings = SimSettings(dt=0.05, horizon=args.horizon, sigma=math.radians(0.5),
                           record=True)
    runs = {}
    for name, ctl in (("SA", sa_controller(team, k_c=2.0)),
                      ("MA", ma_controller(team, MAParams(k_ugv=2.0, k_uav=2.0,
                                                          ugv_law="chordal"),
                                           check_rigidity=False))):
        run = simulate(team, ctl, start, np.random.default_rng(args.seed + 1), settings)
        runs[name] = run
        ts = "not settled" if run.t_s is None else f"{run.t_s:.2f} s"
        effort = "-" if run.E_s is None else f"{run.E_s:.2f}"
        print(f"{name}: settling time t_s = {ts}, effort E_s = {effort}, "
              f"final alpha = {math.degrees(run.alpha[-1]):.3f} deg")

    import matplotlib.pyplot as plt  # headless under MPLBACKEND=Agg

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 4))
    for name, run in runs.items():
        ax.semilogy(run.time, np.degrees(run.alpha), label=name)
    ax.axhline(math.degrees(settings.threshold), color="k", ls="--", lw=0.8, label="ᾱ")
    ax.set_xlabel("t [s]")
    ax.set_ylabel("α(t) [deg]")
    ax.legend()
    P = runs["SA"].positions
    for i in range(team.n):
        ax2.plot(P[:, i, 0], P[:, i, 1], color="black" if team.planar[i] else "tab:blue")
        ax2.plot(*P[-1, i, :2], "o", color="black" if team.planar[i] else "tab:blue")
    ax2.set_aspect("equal")
    ax2.set_xlabel("x [m]")
    ax2.set_ylabel("y [m]")
    ax2.set_title("SA trajectories (UGVs black, UAVs blue)")
    fig.tight_layout()
    png = args.out / "own_team.png"
    fig.savefig(png, dpi=100)
    plt.close(fig)
    print(f"figure: {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
