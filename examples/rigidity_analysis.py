"""Bearing rigidity of a heterogeneous framework (thesis ch. 2, §2.2-2.4).

Builds a framework of three ground robots (UGVs, SE(2): ``S_p = [e1 e2]``, ``S_o = e3``) and two
fully actuated UAVs (R³×S³) in code, tests infinitesimal bearing rigidity (Def. 2.12 with the
non-degeneracy check of Def. 2.2), prints the trivial motions and the non-trivial (flexible)
infinitesimal motion with the names of the commands it moves, then adds one sensing edge and
shows that the framework becomes rigid.

Run::

    MPLBACKEND=Agg python examples/rigidity_analysis.py --out /tmp/rigidity

It prints the two reports and saves ``rigidity_analysis.png`` (the framework, its sensing edges
and the flexible motion as arrows) into ``--out`` (default:
``hmas-results/examples/`` in the working directory).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hmas.rigidity import (
    GeneralizedFramework,
    SensingGraph,
    analyze,
    command_offsets,
    rigidity_matrix,
)


def bidirectional(pairs):
    """Both directed edges ``(i, j)`` and ``(j, i)`` of every pair."""
    out = []
    for i, j in pairs:
        out += [(i, j), (j, i)]
    return out


def build_framework(extra_edges=()) -> GeneralizedFramework:
    """Three UGVs on the ground, two UAVs above them; ``extra_edges`` are added to the graph."""
    names = ("ugv0", "ugv1", "ugv2", "uav0", "uav1")
    kinds = ("ugv", "ugv", "ugv", "uav", "uav")
    positions = np.array([
        [2.0, 0.0, 0.0],      # UGVs on the plane z = 0 [m]
        [-1.0, 1.7, 0.0],
        [-1.0, -1.7, 0.0],
        [0.5, 0.3, 2.5],      # UAVs above [m]
        [-0.4, -0.6, 3.0],
    ])
    quaternions = np.tile([1.0, 0.0, 0.0, 0.0], (5, 1))  # [w, x, y, z], all aligned with world
    # (i, j): agent i measures the bearing of agent j in its own body frame
    edges = bidirectional([(0, 1), (1, 2), (3, 4), (3, 0), (4, 2)]) + list(extra_edges)
    graph = SensingGraph.from_edges(5, edges)
    return GeneralizedFramework(graph, positions, quaternions, kinds, names)


def motion_velocities(fw: GeneralizedFramework, delta: np.ndarray) -> np.ndarray:
    """World-frame linear velocity of every agent for the command vector ``delta`` (c,)."""
    off_p, _ = command_offsets(fw)
    R = fw.rotations
    v = np.zeros((fw.n, 3))
    for i, a in enumerate(fw.actuation):
        v[i] = R[i] @ a.S_p @ delta[off_p[i]:off_p[i] + a.c_p]
    return v


def plot(fw: GeneralizedFramework, flexible: np.ndarray, added, path: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = fw.positions
    fig = plt.figure(figsize=(6, 5))
    ax = fig.add_subplot(projection="3d")
    for i, j in fw.graph.edges.tolist():
        ax.plot(*p[[i, j]].T, color="0.6", lw=1)
    for i, j in added:
        ax.plot(*p[[i, j]].T, color="tab:green", lw=2.5, label=f"added edge {fw.names[i]}->"
                f"{fw.names[j]}")
    for i, name in enumerate(fw.names):
        ax.scatter(*p[i], color="tab:blue" if name.startswith("uav") else "tab:orange", s=40)
        ax.text(*p[i], f" {name}")
    if flexible.size:
        v = motion_velocities(fw, flexible[:, 0])
        ax.quiver(*p.T, *v.T, length=2.0, color="tab:red",
                  label="flexible motion before (linear velocities)")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.set_zlabel("z [m]")
    ax.legend(loc="upper left", fontsize=8)
    ax.set_title("heterogeneous framework: 3 UGVs + 2 UAVs")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("hmas-results") / "examples",
                    help="folder for the PNG (default: hmas-results/examples/ in the "
                         "working directory)")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)

    fw = build_framework()
    B = rigidity_matrix(fw)  # sparse (3m x c), rows of (2.24)
    print(f"bearing rigidity matrix B_G: {B.shape[0]} x {B.shape[1]} (3 x {fw.graph.m} edges, "
          f"{fw.c} command dofs)")
    rep = analyze(fw)
    print("--- before ---")
    print(rep.summary())
    print("trivial motions:", ", ".join(rep.trivial_labels))
    labels = rep.command_labels
    for k in range(rep.flexible_dim):
        v = rep.flexible_basis[:, k]
        moved = [f"{labels[t]} {v[t]:+.3f}" for t in np.argsort(-np.abs(v)) if abs(v[t]) > 0.05]
        print(f"flexible motion {k + 1} (commands with |component| > 0.05):")
        print("   " + ", ".join(moved))

    # try every missing edge; keep the first one that makes the framework rigid
    present = {tuple(e) for e in fw.graph.edges.tolist()}
    added = None
    for i in range(fw.n):
        for j in range(fw.n):
            if i == j or (i, j) in present:
                continue
            if analyze(build_framework([(i, j)])).infinitesimally_rigid:
                added = (i, j)
                break
        if added:
            break
    if added is None:
        print("no single edge makes this framework rigid")
        return 1
    fw2 = build_framework([added])
    rep2 = analyze(fw2)
    print(f"--- after adding edge {fw.names[added[0]]} -> {fw.names[added[1]]} "
          f"({added[0]}, {added[1]}) ---")
    print(rep2.summary())
    png = args.out / "rigidity_analysis.png"
    plot(fw2, rep.flexible_basis, [added], png)
    print(f"figure: {png}")
    return 0 if rep2.infinitesimally_rigid and not rep.infinitesimally_rigid else 1


if __name__ == "__main__":
    raise SystemExit(main())
