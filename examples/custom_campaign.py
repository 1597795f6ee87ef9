"""A Monte Carlo campaign with your own run function (``hmas.campaign``).

``run_campaign(name, fn, config, runs, seed, store, options)`` calls
``fn(config, run_index, seed)`` for every run, with a per-run seed derived from the campaign
seed (:func:`hmas.campaign.derive_seed`), on a local process pool (or serially, or on Dask),
and writes every run's metrics into a SQLite store. With ``CampaignOptions(resume=True)`` runs
already in the store are not recomputed: an interrupted campaign continues where it stopped,
and asking for more runs computes only the new ones.

The run function here is a user-defined study: the error of bearing-only localization
(:func:`hmas.estimation.localize`) for seekers of your choice and a bearing noise σ, one noisy
trial per run. It must be a *module-level* function (the workers import it by name) that
returns a JSON-serialisable dict.

Run::

    python examples/custom_campaign.py --out /tmp/campaign

It runs 20 trials, then resumes the same campaign with 40 (only 20 are computed), prints the
mean error and bias, and leaves ``custom_campaign.db`` in ``--out``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from hmas.campaign import CampaignOptions, run_campaign
from hmas.estimation import localize
from hmas.geometry import isotropic_cov, normalize, perturb_bearings


def localization_trial(config: dict, run_index: int, seed: int) -> dict:
    """One noisy trial: draw bearings from ``config["seekers"]`` to ``config["target"]``
    with σ = ``config["sigma_deg"]``, localize, return the error (metrics only, JSON types)."""
    rng = np.random.default_rng(seed)
    seekers = np.asarray(config["seekers"], dtype=float)
    target = np.asarray(config["target"], dtype=float)
    sigma = np.deg2rad(config["sigma_deg"])
    b = perturb_bearings(normalize(target - seekers), isotropic_cov(sigma), rng, model="exp")
    res = localize(seekers, b, sigma=sigma, eps=1e-4)
    err = res.estimate - target
    return {"error": err.tolist(), "error_norm": float(np.linalg.norm(err)),
            "iterations": int(res.iterations), "trace_cov": float(np.trace(res.covariance))}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--out", type=Path, default=Path("hmas-results") / "examples",
                    help="folder for the SQLite store (default: hmas-results/examples/ in the "
                         "working directory)")
    ap.add_argument("--seed", type=int, default=2024)
    ap.add_argument("--workers", type=int, default=2)
    ap.add_argument("--backend", default="process", choices=["process", "serial", "dask"])
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    store = args.out / "custom_campaign.db"
    if store.exists():
        store.unlink()  # start fresh so the resume below is visible

    config = {  # JSON-serialisable; hashed into the store key
        "seekers": [[0.0, 15.0, 0.0], [-15.0, -1.0, 0.0], [-15.0, 0.0, 0.0]],  # S_b of §3.5
        "target": [0.0, 0.0, 0.0],
        "sigma_deg": 1.0,
    }
    opts = CampaignOptions(workers=args.workers, backend=args.backend, resume=True,
                           progress=False)
    first = run_campaign("examples/localization", localization_trial, config, runs=20,
                         seed=args.seed, store=store, options=opts)
    print(f"first call: {first.runs} runs, {first.computed} computed, "
          f"{first.n_failed} failed, {first.wall_time_s:.2f} s")
    more = run_campaign("examples/localization", localization_trial, config, runs=40,
                        seed=args.seed, store=store, options=opts)
    print(f"resumed:    {more.runs} runs, {more.computed} computed (the first 20 came from "
          f"{store.name}), {more.wall_time_s:.2f} s")
    same = [a == b for a, b in zip(first.metrics, more.metrics[:20])]
    print(f"first 20 runs identical after resume: {all(same)}")

    err = np.array(more.column("error"))
    print(f"mean |error| = {np.mean(more.column('error_norm')):.3f} m, bias = "
          f"{np.round(err.mean(axis=0), 3).tolist()} m, empirical trace(cov) = "
          f"{np.trace(np.cov(err.T)):.3f} m^2, mean trace (3.19) = "
          f"{np.mean(more.column('trace_cov')):.3f} m^2")
    print(f"per-run seeds (first 3): {more.seeds[:3]}; store: {store}")
    return 0 if all(same) and more.computed == 20 and more.n_failed == 0 else 1


if __name__ == "__main__":
    raise SystemExit(main())
