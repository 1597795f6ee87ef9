"""Step-time measurement of the NMPC backends on the same problem.

``python -m hmas.control.nmpc.timing [--steps 150] [--backends acados,casadi,casadi+codegen,ipopt]
[--acados-options JSON]`` prints median / p99 step times for the toy ``rate_quadrotor``
(landing NMPC size, N = 50) and, when :mod:`hmas.control.tilting` is importable, the tilting
NMPC at N = 30 and 60; for acados also the medians of acados' own timers (linearization,
QP, the partial-condensing module, the HPIPM call, total), i.e. where the C call's time
goes. ``--acados-options`` passes backend options, e.g. ``'{"skip_pcond": false}'`` for
acados' own QP path.
(The benchmarks of the tilting and landing issues live in ``hmas bench``; this is the
backend-level view used in ``docs/nmpc.md``.)
"""

from __future__ import annotations

import argparse
import time
from dataclasses import dataclass

import numpy as np

from hmas.control.nmpc import build_solver
from hmas.control.nmpc.problem import OcpDescription
from hmas.errors import InvalidConfigError

__all__ = ["ACADOS_TIMERS", "StepTimes", "step_times", "main"]


@dataclass(frozen=True)
class StepTimes:
    """Step-time statistics of one backend on one problem [ms].

    ``median_ms``/``p99_ms``/``max_ms`` are wall times; ``cpu_median_ms`` is the median
    process CPU time of a step, which a machine shared with other jobs inflates much less.
    ``acados_ms`` (acados only, else ``None``): medians of acados' timers per step,
    ``time_tot``, ``time_lin``, ``time_qp``, ``time_qp_xcond``, ``time_qp_solver_call`` [ms]
    (wall clock inside the C call).
    """

    problem: str
    backend: str
    median_ms: float
    p99_ms: float
    max_ms: float
    cpu_median_ms: float
    fallbacks: int
    steps: int
    acados_ms: dict | None = None


#: acados timers reported by :func:`step_times` (``get_stats`` fields)
ACADOS_TIMERS = ("time_tot", "time_lin", "time_qp", "time_qp_xcond", "time_qp_solver_call")


def step_times(desc: OcpDescription, backend: str, x0, yref, yref_N, params=None,
               steps: int = 150, warmup: int = 10, rollout: bool = True,
               options: dict | None = None, label: str | None = None) -> StepTimes:
    """Run ``steps`` NMPC steps and return their time statistics (``warmup`` discarded).

    With ``rollout`` the next ``x0`` is the predicted ``X[1]`` (a nominal closed loop), else
    ``x0`` stays fixed.
    """
    solver = build_solver(desc, backend, options=options)
    x = np.asarray(x0, dtype=float).copy()
    solver.reset(X_guess=np.tile(x, (desc.N + 1, 1)))
    cpu = []
    timers: dict[str, list[float]] | None = (
        {k: [] for k in ACADOS_TIMERS} if solver.backend == "acados" else None)
    for _ in range(int(steps)):
        c0 = time.process_time()
        s = solver.step(x, yref, yref_N, params)
        cpu.append(time.process_time() - c0)
        if timers is not None:  # read after the timed call
            for k, v in timers.items():
                v.append(1e3 * float(np.atleast_1d(solver._solver.get_stats(k))[0]))
        if rollout and s.status == 0:
            x = s.X[1]
    t = np.asarray(solver.stats["solve_times_s"][warmup:]) * 1e3
    c = np.asarray(cpu[warmup:]) * 1e3
    acados_ms = None if timers is None else {
        k: float(np.median(v[warmup:])) for k, v in timers.items()}
    return StepTimes(label or desc.name, backend + ("+codegen" if options and
                                                     options.get("codegen") else ""),
                     float(np.median(t)), float(np.percentile(t, 99)), float(t.max()),
                     float(np.median(c)), int(solver.stats["fallbacks"]), int(steps),
                     acados_ms)


def _cases():
    from hmas.control.nmpc.examples import rate_quadrotor, rate_quadrotor_reference

    d = rate_quadrotor(N=50)
    yr, yN = rate_quadrotor_reference(d, [0.5, 0.3, 2.0])
    x = np.zeros(10)
    x[2], x[6] = 1.0, 1.0
    yield "rate_quadrotor N=50", d, x, yr, yN, None, True
    try:
        from hmas.control.tilting.nmpc import NX_MPC, nmpc_references, tilting_ocp
        from hmas.models.tilting.params import get_params
    except ImportError:
        return
    par = get_params()
    for N in (30, 60):
        d = tilting_ocp(par, N=N)
        x = np.zeros(NX_MPC)
        x[3] = 1.0
        x[17:21] = par.wbar_hover
        t = np.arange(N + 1) * d.Ts
        pr = np.stack([0.2 * np.sin(t), 0 * t, 0 * t], 1)
        vr = np.stack([0.2 * np.cos(t), 0 * t, 0 * t], 1)
        yr, yN, q = nmpc_references(pr, vr)
        yield f"tilting N={N}", d, x, yr, yN, q, False


def main(argv: list[str] | None = None) -> int:
    """Command line (see the module docstring)."""
    ap = argparse.ArgumentParser(prog="python -m hmas.control.nmpc.timing")
    ap.add_argument("--steps", type=int, default=150)
    ap.add_argument("--backends", default="acados,casadi,casadi+codegen,ipopt")
    ap.add_argument("--acados-options", default="{}",
                    help="JSON object of acados backend options")
    args = ap.parse_args(argv)
    import json

    try:
        acados_opts = json.loads(args.acados_options)
    except json.JSONDecodeError as err:
        raise InvalidConfigError(f"--acados-options is not JSON ({err}); give a JSON object, "
                                 "e.g. '{\"skip_pcond\": false}'") from err
    if not isinstance(acados_opts, dict):
        raise InvalidConfigError("--acados-options must be a JSON object, e.g. "
                                 "'{\"skip_pcond\": false}'")
    for label, d, x, yr, yN, P, roll in _cases():
        for be in args.backends.split(","):
            name, _, extra = be.partition("+")
            opts = {"codegen": True} if extra == "codegen" else None
            if name == "acados":
                opts = dict(acados_opts) or None
            n = max(20, args.steps // 5) if name == "ipopt" else args.steps
            try:
                r = step_times(d, name, x, yr, yN, P, steps=n, rollout=roll, options=opts,
                               label=label)
            except Exception as exc:  # noqa: BLE001 - report and go on
                print(f"{label:22s} {be:16s} unavailable: {exc}")
                continue
            print(f"{r.problem:22s} {r.backend:16s} median {r.median_ms:7.2f} ms  "
                  f"p99 {r.p99_ms:7.2f} ms  max {r.max_ms:7.2f} ms  cpu median "
                  f"{r.cpu_median_ms:6.2f} ms  fallbacks {r.fallbacks}")
            if r.acados_ms:
                print(" " * 39 + "acados timers (medians): " + "  ".join(
                    f"{k[5:]} {v:.3f}" for k, v in r.acados_ms.items()) + " ms")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
