"""Module-level toy run functions and a toy experiment for the campaign/report tests.

They live in a module (not in the test files) so that worker processes (process pool, Dask)
can unpickle them by reference; the tests put this folder on ``PYTHONPATH`` for subprocesses.
"""

from __future__ import annotations

import json
import os
import time
from pathlib import Path

import numpy as np

from hmas.campaign import RunOutput, run_campaign, run_rng

__all__ = [
    "toy_metrics", "toy_fail", "toy_sleep", "toy_arrays", "toy_crash", "toy_cpu",
    "toy_noop", "toy_bad_return", "register_toy", "register_boom", "TOY_NAME",
]

TOY_NAME = "toy"


def toy_metrics(config: dict, i: int, seed: int) -> dict:
    """Three numbers drawn from the run's generator (and its index)."""
    rng = run_rng(seed)
    x = rng.normal(config.get("mu", 0.0), config.get("sigma", 1.0), 3)
    return {"i": i, "x": float(x[0]), "v": x.tolist(), "seed": seed}


def toy_fail(config: dict, i: int, seed: int) -> dict:
    """Like :func:`toy_metrics` but raises for the indices in ``config["fail"]``."""
    if i in config["fail"]:
        raise ValueError(f"toy failure of run {i}")
    return toy_metrics(config, i, seed)


def toy_sleep(config: dict, i: int, seed: int) -> dict:
    """Sleep ``config["sleep"]`` seconds, then :func:`toy_metrics`."""
    time.sleep(config["sleep"])
    return toy_metrics(config, i, seed)


def toy_arrays(config: dict, i: int, seed: int) -> RunOutput:
    """Metrics plus a (10, 3) trajectory array."""
    rng = run_rng(seed)
    traj = rng.normal(size=(10, 3))
    return RunOutput({"i": i, "last": float(traj[-1, 0])}, {"traj": traj})


def toy_crash(config: dict, i: int, seed: int) -> dict:
    """Kill the worker process (not an exception) for ``i == config["crash"]``."""
    if i == config["crash"]:
        os._exit(13)
    return toy_metrics(config, i, seed)


def toy_cpu(config: dict, i: int, seed: int) -> dict:
    """CPU-bound pure-Python loop of ``config["n"]`` iterations."""
    acc = 0
    for k in range(int(config["n"])):
        acc = (acc * 31 + k + i) % 1_000_003
    return {"acc": acc}


def toy_bad_return(config: dict, i: int, seed: int):
    """Returns a list for even runs and an unserialisable dict for odd ones (both errors)."""
    return [i] if i % 2 == 0 else {"o": object()}


def toy_noop(config: dict, i: int, seed: int) -> dict:
    """Nearly nothing (measures the runner's own overhead)."""
    return {"i": i}


# ----------------------------------------------------------------------------- toy experiment


def _toy_run(ctx) -> dict:
    cfg = ctx.config
    res = run_campaign(f"{TOY_NAME}/main", toy_fail if cfg["fail"] else toy_sleep,
                       {"sleep": cfg["sleep"], "fail": list(cfg["fail"]), "mu": cfg["mu"],
                        "sigma": cfg["noise"]["sigma"]},
                       cfg["runs"], ctx.seed, ctx.out / "campaign.db", ctx.campaign)
    x = res.column("x")
    results = {"mean_x": float(np.mean(x)) if len(x) else None, "n_ok": len(x),
               "xs": [float(v) for v in x],
               "failed_runs": res.n_failed, "seed": ctx.seed, "config": cfg}
    figures = []
    if cfg["figure"]:
        import matplotlib

        matplotlib.use("Agg")
        import matplotlib.pyplot as plt

        fig, ax = plt.subplots(figsize=(4, 3), dpi=80)
        ax.add_patch(plt.Rectangle((0, 0), 1, 1, color=(1.0, 0.0, 0.0)))
        ax.plot(np.arange(len(x)) / max(len(x), 1), (x - x.min()) / (np.ptp(x) + 1e-9), "b.")
        fig.savefig(ctx.out / "toy.png")
        plt.close(fig)
        figures.append("toy.png")
    results["figures"] = figures
    (ctx.out / "results.json").write_text(json.dumps(results))
    return results


def _toy_report(results: dict, out: Path):
    from hmas.report.comparison import (
        Section,
        Tolerance,
        claim,
        info,
        number,
        one_sample_test,
    )

    ours = results["mean_x"]
    xs = results.get("xs") or []
    rows = [
        number("mean of x", "Toy 1.1", 0.0, ours,
               Tolerance("absolute", 0.5, "the toy draws x around mu = 0 (a test band)"),
               precision=4),
        info("runs ok", "", None, results["n_ok"]),
        claim("claim: x above -10", "Toy 1.2", "x > -10", ours,
              one_sample_test(xs, -10.0, "greater") if len(xs) >= 2 else None,
              reason="" if len(xs) >= 2 else "fewer than 2 runs"),
    ]
    return Section(TOY_NAME, "Toy experiment", rows=rows,
                   figures=[out / f for f in results["figures"]],
                   text="A toy experiment for the tests.", params={"mu": results["config"]["mu"]})


def register_toy() -> None:
    """Register the toy experiment (idempotent)."""
    from hmas.scenarios.registry import Experiment, register

    register(Experiment(
        TOY_NAME, "Toy experiment", _toy_run, _toy_report,
        defaults={"runs": 40, "sleep": 0.0, "fail": [], "mu": 0.0, "figure": True,
                  "noise": {"sigma": 1.0}},
        quick={"runs": 12}, chapter="0",
    ))


def _boom_run(ctx) -> dict:
    raise RuntimeError("toy experiment exploded")


def register_boom() -> None:
    """Register ``toy_boom``, an experiment whose ``run`` raises."""
    from hmas.scenarios.registry import Experiment, register

    register(Experiment("toy_boom", "Exploding toy", _boom_run, None,
                        defaults={"runs": 3}, quick={}))


if __name__ == "__main__":  # pragma: no cover - used by the SIGKILL test
    import sys

    from hmas.cli import main

    register_toy()
    sys.exit(main(sys.argv[1:]))


class CountedUnpickle(dict):
    """A config (a dict) that counts, per process, how often it is unpickled."""

    loads = 0

    def __reduce__(self):
        return (_counted_unpickle, (dict(self),))


def _counted_unpickle(d: dict) -> CountedUnpickle:
    CountedUnpickle.loads += 1
    return CountedUnpickle(d)


def toy_worker_facts(config: dict, i: int, seed: int) -> dict:
    """The worker's pid, how often it unpickled the config, and its OpenBLAS threads."""
    import ctypes

    from hmas.campaign.blas import _openblas_libraries

    threads = []
    for path in _openblas_libraries():
        lib = ctypes.CDLL(path)
        for name in ("scipy_openblas_get_num_threads64_", "scipy_openblas_get_num_threads",
                     "openblas_get_num_threads64_", "openblas_get_num_threads"):
            getter = getattr(lib, name, None)
            if getter is not None:
                threads.append(int(getter()))
                break
    return {"pid": os.getpid(), "loads": CountedUnpickle.loads, "blas_threads": threads,
            "env": os.environ.get("OPENBLAS_NUM_THREADS")}
