"""Bearing-only target localization and active sensing with your own seekers (thesis ch. 3).

1. Build a :class:`~hmas.sim.systems.active_sensing.SeekerTeam` (seeker positions + bearing
   noise), localize a target from one set of noisy bearings (Algorithm 1, IWLS) and print the
   estimate, the covariance (3.19) at the estimate, J = det(Σ⁻¹) (3.20) and c_Σ.
2. Check the geometry with a small Monte Carlo (empirical mean and covariance vs (3.19)).
3. Run active sensing (§3.4, T = 0.1 s, k = 0.002, reward det) on the closed-loop engine and
   print J before and after.

Run::

    MPLBACKEND=Agg python examples/localize_target.py --duration 5 --out /tmp/loc

Replace ``SEEKERS`` / the bearings with your own data: seekers shaped (n, 3) in metres, bearings
(n, 3) unit vectors from each seeker towards the target, ``sigma`` the bearing noise standard
deviation in radians. Saves ``localize_target.png`` (J(t) and the seekers' paths). Imports
nothing from ``hmas.scenarios``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hmas.sim.systems.active_sensing import ActiveSensingParams, SeekerTeam

SEEKERS = np.array([[-15.0, 0.0, 0.0], [-15.0, 3.0, 0.0], [-15.0, 0.0, -1.0]])  # clustered [m]
TARGET = np.zeros(3)  # only used to simulate the measurements [m]
SIGMA = np.deg2rad(1.0)  # bearing noise standard deviation [rad]


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("hmas-results") / "examples",
                    help="folder for the PNG (default: hmas-results/examples/ in the "
                         "working directory)")
    ap.add_argument("--seed", type=int, default=3)
    ap.add_argument("--duration", type=float, default=5.0, help="active sensing time [s]")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    rng = np.random.default_rng(args.seed)
    team = SeekerTeam(SEEKERS, sigma=SIGMA)

    # --- 1. one-shot localization from given seekers and bearings -----------------------
    fix = team.localize(team.measure(TARGET, rng))
    np.set_printoptions(precision=4, suppress=False)
    print(f"estimate p_t = {fix.estimate} m  ({fix.iterations} IWLS iterations, converged: "
          f"{fix.converged}; true target {TARGET})")
    print("covariance (3.19) at the estimate [m^2]:")
    print(fix.covariance)
    print(f"J = det(Sigma^-1) = {fix.J:.4g} 1/m^6, c_Sigma = {fix.cond:.3g}; at the true target "
          f"J = {np.linalg.det(team.information(TARGET)):.4g}")

    # --- 2. how good is this geometry? ------------------------------------------------
    st = team.monte_carlo(TARGET, rng, runs=500)
    print(f"500 trials: mean {st['empirical_mean']} m (SE {st['empirical_mean_se']}), "
          f"tr empirical cov {st['trace_empirical']:.3g} m^2 vs tr (3.19) "
          f"{st['trace_theoretical']:.3g} m^2, at most {st['max_iterations']} iterations")

    # --- 3. active sensing on the engine ---------------------------------------------------
    run = team.active_sensing(TARGET, rng, ActiveSensingParams(duration=args.duration),
                              seed=args.seed)
    print(f"active sensing {args.duration:g} s: J (at the estimate) {run.J_estimate[0]:.4g} -> "
          f"{run.J_estimate[-1]:.4g}; J (true target) {run.J_true[0]:.4g} -> "
          f"{run.J_true[-1]:.4g}; c_Sigma {run.cond_true[0]:.3g} -> {run.cond_true[-1]:.3g}")
    print(f"final estimate {run.estimates[-1]} m; smallest distance change of a seeker per step "
          f"{run.motion_distance_change.min():.2e} m (>= 0: no seeker approaches the estimate)")

    import matplotlib.pyplot as plt

    fig, (a1, a2) = plt.subplots(1, 2, figsize=(9, 3.6))
    a1.semilogy(run.t, run.J_estimate, label="J at the estimate")
    a1.semilogy(run.t, run.J_true, label="J at the true target")
    a1.set_xlabel("t [s]")
    a1.set_ylabel("J = det(Σ⁻¹) [1/m⁶]")
    a1.legend()
    for i in range(team.n):
        a2.plot(run.seekers[:, i, 0], run.seekers[:, i, 1], label=f"seeker {i}")
        a2.plot(*run.seekers[0, i, :2], "k.")
    a2.plot(*TARGET[:2], "r*", ms=10, label="target")
    a2.set_xlabel("x [m]")
    a2.set_ylabel("y [m]")
    a2.axis("equal")
    a2.legend(fontsize=8)
    fig.tight_layout()
    png = args.out / "localize_target.png"
    fig.savefig(png, dpi=110)
    plt.close(fig)
    print(f"figure: {png}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
