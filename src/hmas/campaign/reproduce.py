"""``hmas reproduce``: run registered experiments into one output folder, then the report."""

from __future__ import annotations

import json
import platform
import sys
import time
from datetime import datetime
from pathlib import Path

from hmas import __version__
from hmas.campaign.runner import CampaignOptions
from hmas.campaign.store import to_jsonable
from hmas.errors import InvalidConfigError
from hmas.rigidity.io import read_structured_file
from hmas.scenarios.registry import (
    EXPERIMENT_MODULES,
    ExperimentContext,
    available_experiments,
    get_experiment,
    validate_config,
)

__all__ = ["reproduce", "default_out_dir"]


def default_out_dir() -> Path:
    """``hmas-results/YYYYmmdd-HHMMSS`` in the current directory."""
    return Path("hmas-results") / datetime.now().strftime("%Y%m%d-%H%M%S")


def reproduce(
    names: list[str],
    out: Path | None = None,
    quick: bool = False,
    seed: int = 2024,
    runs: int | None = None,
    options: CampaignOptions | None = None,
    config_file: Path | None = None,
) -> tuple[Path, dict]:
    """Run the experiments ``names`` (or ``["all"]``) and build the report.

    Returns the output folder and a status per experiment (``ok``, ``skipped: why``).
    """
    options = options or CampaignOptions()
    if names == ["all"] or "all" in names:
        names = list(EXPERIMENT_MODULES)
    for n in names:
        if n not in EXPERIMENT_MODULES:
            raise InvalidConfigError(
                f"unknown experiment {n!r}; accepted: {', '.join(EXPERIMENT_MODULES)}, all"
            )
    user_cfg: dict = {}
    if config_file is not None:
        user_cfg = read_structured_file(config_file)
        bad = set(user_cfg) - set(EXPERIMENT_MODULES)
        if bad:
            raise InvalidConfigError(
                f"{config_file}: unknown table(s) {sorted(bad)}; accepted: "
                f"{', '.join(EXPERIMENT_MODULES)}"
            )
    out = Path(out) if out is not None else default_out_dir()
    out.mkdir(parents=True, exist_ok=True)
    avail = available_experiments()
    status: dict[str, str] = {}
    for n in names:
        if avail[n] != "ok":
            status[n] = f"skipped: {avail[n]}"
            print(f"hmas: {n}: {status[n]}", file=sys.stderr)
            continue
        exp = get_experiment(n)
        cfg = dict(exp.defaults)
        if quick:
            cfg = validate_config(exp.defaults, exp.quick, f"{n} (quick)")
        if runs is not None:
            if "runs" not in exp.defaults:
                raise InvalidConfigError(f"experiment {n!r} has no 'runs' setting")
            cfg["runs"] = int(runs)
        cfg = validate_config(cfg, user_cfg.get(n, {}), f"[{n}]")
        sub = out / n
        sub.mkdir(parents=True, exist_ok=True)
        ctx = ExperimentContext(out=sub, config=cfg, seed=int(seed), quick=quick,
                                campaign=options)
        t0 = time.time()
        print(f"hmas: running {n} ({exp.title}) ...", file=sys.stderr, flush=True)
        results = exp.run(ctx)
        wall = time.time() - t0
        meta = {
            "experiment": n, "seed": int(seed), "quick": quick, "config": cfg,
            "wall_time_s": wall, "hmas_version": __version__,
            "python": platform.python_version(), "finished": datetime.now().isoformat(),
        }
        (sub / "meta.json").write_text(json.dumps(to_jsonable(meta), indent=2))
        if not (sub / "results.json").exists():
            (sub / "results.json").write_text(json.dumps(to_jsonable(results), indent=2))
        status[n] = "ok"
        print(f"hmas: {n} done in {wall:.1f} s", file=sys.stderr, flush=True)
    (out / "status.json").write_text(json.dumps(status, indent=2))
    from hmas.report.build import build_report

    build_report(out)
    return out, status
