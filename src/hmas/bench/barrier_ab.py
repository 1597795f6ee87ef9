"""Same-process A/B of the clear-guess barrier start (:mod:`hmas.control.nmpc.barrier`).

Usage::

    python -m hmas.bench.barrier_ab [--backend acados|casadi] [--N 30] [--traj 2]
                                    [--steps 800] [--json out.json]
    python -m hmas.bench.barrier_ab --thesis-cells [--backend acados|casadi] [--json out.json]

Two tilting NMPCs (:class:`hmas.control.tilting.nmpc.TiltingNmpc`, ``authors_code``
parameters) are built in one process, one with ``qp_mu0_clear=None`` (every QP starts from the
backend's default barrier, the code before the rule) and one with the defaults. At every
10 ms sample both are given the same state and references, in alternating order, and the
plant (:class:`hmas.control.tilting.plant.TiltingPlant`) is advanced with the first one's
control, so both solve the same sequence of problems. The first 50 samples are warm-up.

Printed per side: the median step wall time, the mean HPIPM iterations per step; for the
rule: the ratio of the medians with a paired bootstrap 95 % interval (the per-sample pairs
resampled with replacement, seed 0), the share of QPs started from the small barrier, the
re-solves, the fallbacks, and the largest difference of the two controllers' first controls
relative to each control's largest magnitude (the QPs are the same, so this is the QP
tolerance, not a change of the controller).

``--thesis-cells`` flies every NMPC cell of the thesis-size ``hmas reproduce tilting``
configuration (Tables 4.4 and 4.5, both variants: 40 cells of 20 s) twice, rule off and on, and
reports the cells whose discrete outcome (diverged, fallbacks, NMPC steps) differs and the
largest relative change of ``e_p_cm``, ``e_p_max_cm`` and ``e_theta_mrad``. It takes several
minutes per backend.
"""

from __future__ import annotations

import argparse
import json
import time

import numpy as np


def run(backend: str = "acados", N: int = 30, traj: int = 2, steps: int = 800,
        warmup: int = 50, seed: int = 0) -> dict:
    """Fly the two controllers side by side and return the summary (see the module)."""
    from hmas.errors import InvalidInputError

    if int(steps) <= int(warmup) + 1 or int(warmup) < 0:
        raise InvalidInputError(f"steps must exceed warmup + 1 (warmup >= 0); got steps "
                                f"{steps}, warmup {warmup}")
    from hmas.control.tilting.limits import actuator_limits
    from hmas.control.tilting.nmpc import TiltingNmpc, nmpc_references
    from hmas.control.tilting.plant import TiltingPlant
    from hmas.control.tilting.trajectory import trajectory
    from hmas.models.tilting.params import get_params

    p = get_params("authors_code")
    plant = TiltingPlant(p)
    tr = trajectory(traj)
    ctrls = [TiltingNmpc(p, N=N, backend=backend, options={"qp_mu0_clear": None}),
             TiltingNmpc(p, N=N, backend=backend)]
    for c in ctrls:
        c.reset(plant.x)
    times = np.zeros((steps, 2))
    u0 = np.zeros((steps, 2, 8))
    for k in range(steps):
        t = (k + np.arange(N + 1)) * 0.01
        d = tr.derivatives(t, 1)
        Y, YN, P = nmpc_references(d[0], d[1])
        out = {}
        for i in ((0, 1) if k % 2 == 0 else (1, 0)):
            t0 = time.perf_counter()
            out[i] = ctrls[i].control(plant.x, Y, YN, P)
            times[k, i] = time.perf_counter() - t0
            u0[k, i] = np.concatenate([np.ravel(out[i][0]), np.ravel(out[i][1])])
        plant.advance(*actuator_limits(*out[0], plant.x, p))
    t_off, t_on = times[warmup:, 0], times[warmup:, 1]
    ratio = float(np.median(t_on) / np.median(t_off))
    rng = np.random.default_rng(seed)
    idx = rng.integers(0, t_on.size, size=(2000, t_on.size))
    boot = np.median(t_on[idx], axis=1) / np.median(t_off[idx], axis=1)
    scale = np.maximum(np.abs(u0[:, 0]).max(axis=0), 1e-12)
    s_off, s_on = ctrls[0].solver.stats, ctrls[1].solver.stats
    return {
        "backend": ctrls[1].backend, "N": N, "traj": traj, "steps": steps, "warmup": warmup,
        "seed": seed,
        "off_ms": 1e3 * float(np.median(t_off)), "on_ms": 1e3 * float(np.median(t_on)),
        "ratio": ratio, "ratio_ci95": [float(np.percentile(boot, 2.5)),
                                       float(np.percentile(boot, 97.5))],
        "off_iterations": float(np.mean(s_off["iterations"][warmup:])),
        "on_iterations": float(np.mean(s_on["iterations"][warmup:])),
        "clear_share": s_on["clear_qps"] / max(s_on["steps"], 1),
        "clear_retries": int(s_on["clear_retries"]),
        "fallbacks": [int(s_off["fallbacks"]), int(s_on["fallbacks"])],
        "max_rel_du0": float(np.max(np.abs(u0[:, 1] - u0[:, 0]) / scale)),
    }


def thesis_cells(backend: str = "acados") -> dict:
    """Every NMPC cell of the thesis tilting configuration, rule off and on (see the module).

    Returns
    -------
    dict
        ``cells``, ``discrete_differs`` (list of cell labels), ``max_rel_change``,
        ``fallbacks`` and ``diverged`` ([off, on] totals), and ``per_cell`` rows.
    """
    from dataclasses import replace

    from hmas.scenarios.tilting.config import TiltingConfig
    from hmas.scenarios.tilting.run import cells, sim_args
    from hmas.sim.systems.tilting import simulate

    cfg = TiltingConfig(backend=backend)
    rows, differs, worst = [], [], 0.0
    totals = {"fallbacks": [0, 0], "diverged": [0, 0]}
    for cell in (c for c in cells(cfg) if c["controller"] == "NMPC"):
        traj, ctrl_p, plant_p, sc = sim_args(cfg, cell)
        got = [simulate(traj, ctrl_p, plant_p, replace(sc, nmpc_options=o)).metrics
               for o in ({"qp_mu0_clear": None}, {})]
        label = f"{cell['column']} {cell['key']} {cell['variant']}"
        discrete = ("diverged", "fallbacks", "nmpc_steps")
        if any(got[0].get(k) != got[1].get(k) for k in discrete):
            differs.append(label)
        for i in (0, 1):
            totals["fallbacks"][i] += int(got[i].get("fallbacks") or 0)
            totals["diverged"][i] += int(bool(got[i].get("diverged")))
        rel = [abs(got[1][k] / got[0][k] - 1) for k in ("e_p_cm", "e_p_max_cm", "e_theta_mrad")
               if got[0].get(k) and got[1].get(k) is not None]
        worst = max([worst, *rel])
        rows.append({"cell": label, "max_rel_change": max(rel, default=0.0),
                     "solve_ms_median": [got[0].get("solve_ms_median"),
                                         got[1].get("solve_ms_median")]})
    return {"backend": backend, "cells": len(rows), "discrete_differs": differs,
            "max_rel_change": worst, **totals, "per_cell": rows}


def format_row(r: dict) -> str:
    """One table line of :func:`run`'s summary."""
    lo, hi = r["ratio_ci95"]
    return (f"{r['backend']:7s} N={r['N']:<3d} traj {r['traj']}  off {r['off_ms']:.3f} ms "
            f"({r['off_iterations']:.2f} it)  on {r['on_ms']:.3f} ms ({r['on_iterations']:.2f}"
            f" it)  ratio {r['ratio']:.3f} [{lo:.3f}, {hi:.3f}]  clear "
            f"{100 * r['clear_share']:.0f} %  retries {r['clear_retries']}  fallbacks "
            f"{r['fallbacks'][0]}/{r['fallbacks'][1]}  max rel du0 {r['max_rel_du0']:.1e}")


def main(argv: list[str] | None = None) -> int:
    """Command line entry point (see the module)."""
    ap = argparse.ArgumentParser(prog="python -m hmas.bench.barrier_ab",
                                 description=__doc__.split("\n\n")[0])
    ap.add_argument("--backend", default="acados", choices=("acados", "casadi"))
    ap.add_argument("--N", type=int, nargs="+", default=[30])
    ap.add_argument("--traj", type=int, nargs="+", default=[2])
    ap.add_argument("--steps", type=int, default=800)
    ap.add_argument("--json", default=None)
    ap.add_argument("--thesis-cells", action="store_true")
    a = ap.parse_args(argv)
    from hmas.errors import HmasError

    if a.thesis_cells:
        r = thesis_cells(a.backend)
        print(f"{r['backend']}: {r['cells']} NMPC cells; discrete outcome differs in "
              f"{len(r['discrete_differs'])} {r['discrete_differs']}; largest relative "
              f"metric change {r['max_rel_change']:.1e}; fallbacks off/on "
              f"{r['fallbacks'][0]}/{r['fallbacks'][1]}; diverged off/on "
              f"{r['diverged'][0]}/{r['diverged'][1]}")
        if a.json:
            with open(a.json, "w") as fh:
                json.dump(r, fh, indent=1)
        return 0
    rows = []
    for n in a.N:
        for t in a.traj:
            try:
                rows.append(run(a.backend, n, t, a.steps))
            except HmasError as exc:
                print(f"error: {exc}")
                return 2
            print(format_row(rows[-1]), flush=True)
    if a.json:
        with open(a.json, "w") as fh:
            json.dump(rows, fh, indent=1)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
