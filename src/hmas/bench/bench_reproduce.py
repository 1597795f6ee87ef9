"""End-to-end wall time of ``hmas reproduce`` (issue 18), per experiment.

* ``reproduce_quick_all``: ``hmas reproduce --quick all`` in a subprocess (a fresh
  interpreter, as a user runs it), into a temporary folder.
* ``reproduce_all``: ``hmas reproduce thesis`` at thesis size: the four thesis chapters'
  experiments (target 180 s, issue 18). The beyond-the-thesis studies are left out: the full
  ``landing_outdoor`` study alone runs for hours (docs/landing_outdoor.md).

The value is the subprocess's wall time (s); ``extra`` holds each experiment's own wall time
as recorded in its ``meta.json`` (``wall_<experiment>_s``, the figure the report shows; with the
process pool an experiment's figures are drawn in the background while the next one runs, so
these overlap and add up to more than the value), the time its figures took
(``figures_<experiment>_s``), the exit code, and ``children_max_rss_mb``: the largest
resident size of any child process waited for so far (``RUSAGE_CHILDREN``, monotonic over this
process: an upper bound when other rows ran subprocesses before). Both rows are long and run
only in the full set (``hmas bench`` without ``--quick``); they are never traced for memory
(``trace_memory=False``).
"""

from __future__ import annotations

import json
import resource
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from hmas.bench.harness import Benchmark, SkipBenchmark, register_benchmark

__all__ = ["reproduce_wall_times"]


def reproduce_wall_times(out: Path, key: str = "wall_time_s") -> dict[str, float]:
    """``{experiment: meta[key]}`` (default the wall time [s]) from the
    ``<experiment>/meta.json`` files under ``out`` that hold a number under ``key``."""
    walls = {}
    for meta in sorted(Path(out).glob("*/meta.json")):
        try:
            w = json.loads(meta.read_text(encoding="utf-8")).get(key)
        except (OSError, json.JSONDecodeError):
            continue
        if isinstance(w, (int, float)) and not isinstance(w, bool):
            walls[meta.parent.name] = float(w)
    return walls


class _Reproduce:
    def __init__(self, quick_size: bool, experiments: tuple[str, ...] = ("all",)) -> None:
        self.args = ["--quick"] if quick_size else []
        self.experiments = list(experiments)
        self.tmp = Path(tempfile.mkdtemp(prefix="hmas-bench-reproduce-"))
        self.k = 0

    def __call__(self) -> dict:
        self.k += 1
        out = self.tmp / f"r{self.k}"
        cmd = [sys.executable, "-m", "hmas", "reproduce", *self.args, *self.experiments, "--out",
               str(out), "--no-progress"]
        t0 = time.perf_counter()
        proc = subprocess.run(cmd, capture_output=True, text=True)
        wall = time.perf_counter() - t0
        walls = reproduce_wall_times(out)
        if not walls:
            raise RuntimeError(f"hmas reproduce wrote no meta.json (exit {proc.returncode}): "
                               f"{proc.stderr.strip()[-400:]}")
        figs = reproduce_wall_times(out, "figures_s")
        peak = resource.getrusage(resource.RUSAGE_CHILDREN).ru_maxrss / 1024.0
        return {"value": wall, "exit_code": proc.returncode, "children_max_rss_mb": peak,
                **{f"wall_{k}_s": v for k, v in walls.items()},
                **{f"figures_{k}_s": v for k, v in figs.items()}}

    def close(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)


def _setup(quick_size: bool):
    def setup(quick: bool):
        if quick:
            raise SkipBenchmark("runs hmas reproduce end to end (minutes); in the full set "
                                "only (hmas bench without --quick)")
        return _Reproduce(quick_size, ("all",) if quick_size else ("thesis",))
    return setup


register_benchmark(Benchmark(
    name="reproduce_quick_all", setup=_setup(True), unit="s", target=None,
    repeat=1, quick_repeat=1, warmup=0, trace_memory=False,
    description="hmas reproduce --quick all in a subprocess; extra: wall time per experiment"))
register_benchmark(Benchmark(
    name="reproduce_all", setup=_setup(False), unit="s", target=180.0,
    repeat=1, quick_repeat=1, warmup=0, trace_memory=False,
    description="hmas reproduce thesis (the four chapters, thesis size) in a subprocess; "
                "extra: wall time per experiment"))
