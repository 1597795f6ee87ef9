"""Benchmark harness behind ``hmas bench``.

A benchmark is registered with :func:`register_benchmark` by a module listed in
:data:`BENCH_MODULES`. Its ``setup(quick) -> callable`` prepares the work once and returns a
zero-argument function timed with warm-up and repetitions. A benchmark may name a
``baseline`` (another registered benchmark) measured in the same run; the ratio
``baseline_median / median`` is reported. Targets are reported, never asserted.

``fn()`` may return ``None`` (the elapsed time is the measurement), a float (its own measured
value, in ``unit``), or a dict ``{"value": float, **extra}`` whose other JSON-serialisable
entries (e.g. peak memory) are reported as ``extra`` (from the last repetition). If ``fn``
has a ``close`` attribute it is called once after the measurement (to stop a cluster, remove
a temporary folder). ``setup`` may raise :class:`SkipBenchmark` when an optional dependency is
missing: the benchmark is then reported as skipped, not as an error.

Memory (every row, two numbers, see ``docs/bench.md``)
------------------------------------------------------
* ``peak_rss_mb`` / ``rss_growth_mb``: the process's peak resident set size (Linux ``VmHWM``)
  during the timed repetitions, and its growth over the resident size before the call (the
  largest over the repetitions). Before each call the peak is reset (``/proc/self/clear_refs``
  ``5``, a few microseconds, so this costs the timing nothing); where that is not allowed
  (not Linux, or a locked-down kernel) ``VmHWM`` / ``ru_maxrss`` is monotonic over the whole
  process and the row says ``rss_peak_reset: false`` (the number is then an upper bound that
  includes earlier rows). It counts everything resident in *this* process, native
  allocations of SuperLU, BLAS, CasADi or acados included, but not worker processes of a pool.
* ``peak_mem_mb``: the peak of Python-tracked allocations (:mod:`tracemalloc`, which sees
  NumPy arrays and every Python object, not the native heap of compiled solvers) over one
  extra, untimed call after the timed ones (tracing slows Python code several times, so it
  never runs inside a timed repetition). ``Benchmark(trace_memory=False)`` skips that call
  for rows too long to run twice; the field is then None.
"""

from __future__ import annotations

import importlib
import importlib.metadata
import json
import os
import platform
import time
import tracemalloc
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from hmas.errors import InvalidConfigError

__all__ = ["Benchmark", "register_benchmark", "run_benchmarks", "machine_facts",
           "BENCH_MODULES", "format_table", "write_json", "SkipBenchmark", "rss_mb",
           "reset_peak_rss", "meets"]


class SkipBenchmark(Exception):
    """Raised by a benchmark's ``setup`` when it cannot run here (the message says why)."""

BENCH_MODULES = (
    "hmas.bench.bench_rigidity",
    "hmas.bench.bench_formation",
    "hmas.bench.bench_localization",
    "hmas.bench.bench_tilting",
    "hmas.bench.bench_landing",
    "hmas.bench.bench_campaign",
    "hmas.bench.bench_distributed",
    "hmas.bench.bench_mixed",
    "hmas.bench.bench_reproduce",
)


@dataclass(frozen=True)
class Benchmark:
    """One measured hot path.

    Attributes
    ----------
    name : str
        Stable name, e.g. ``iwls_batch_1000``.
    setup : callable
        ``setup(quick: bool) -> fn``; ``fn()`` is what is timed. ``fn`` may return a float
        to report instead of the elapsed time (then ``unit`` says what it is).
    unit : str
        ``"ms"`` or ``"s"`` (elapsed time) or the unit of a returned value.
    target : float or None
        Target for the median (in ``unit``); ``higher_is_better`` flips the comparison.
    baseline : str or None
        Name of the benchmark this one is compared with.
    repeat, quick_repeat, warmup : int
        Timed repetitions (full / quick) and untimed warm-up calls.
    description : str
        One line saying what is measured (shown in the tables).
    target_ratio : float or None
        Target for ``ratio = baseline median / median`` (at least this many times faster
        than the baseline), reported beside ``target``; needs ``baseline``.
    trace_memory : bool
        Run one extra untimed call under :mod:`tracemalloc` for ``peak_mem_mb`` (see the
        module docstring); False for rows too long to run twice.
    """

    name: str
    setup: Callable[[bool], Callable[[], float | None]]
    unit: str = "ms"
    target: float | None = None
    baseline: str | None = None
    higher_is_better: bool = False
    repeat: int = 20
    quick_repeat: int = 3
    warmup: int = 1
    description: str = ""
    target_ratio: float | None = None
    trace_memory: bool = True

    def __post_init__(self) -> None:
        if not isinstance(self.name, str) or not self.name.strip():
            raise InvalidConfigError(
                f"benchmark name must be a non-empty string, got {self.name!r}")
        if not callable(self.setup):
            raise InvalidConfigError(f"benchmark {self.name!r}: setup must be callable")
        for field_name, low in (("repeat", 1), ("quick_repeat", 1), ("warmup", 0)):
            v = getattr(self, field_name)
            if isinstance(v, bool) or not isinstance(v, int) or v < low:
                raise InvalidConfigError(
                    f"benchmark {self.name!r}: {field_name} must be an integer >= {low}, got {v!r}")
        if self.target is not None and not np.isfinite(self.target):
            raise InvalidConfigError(
                f"benchmark {self.name!r}: target must be a finite number or None, got "
                f"{self.target!r}")
        if self.target_ratio is not None and (self.baseline is None or not (
                np.isfinite(self.target_ratio) and self.target_ratio > 0)):
            raise InvalidConfigError(
                f"benchmark {self.name!r}: target_ratio needs a baseline and a finite positive "
                f"number, got target_ratio={self.target_ratio!r}, baseline={self.baseline!r}")


_BENCH: dict[str, Benchmark] = {}
_ERRORS: dict[str, str] = {}


def register_benchmark(b: Benchmark) -> Benchmark:
    """Add a benchmark to the registry."""
    _BENCH[b.name] = b
    return b


def _load_all() -> None:
    for mod in BENCH_MODULES:
        try:
            importlib.import_module(mod)
        except ModuleNotFoundError as err:
            if err.name != mod:  # a module that is not written yet is not an error
                _ERRORS[mod] = str(err)
        except Exception as err:  # noqa: BLE001 - reported; the other modules still run
            _ERRORS[mod] = f"{type(err).__name__}: {err}"


def machine_facts() -> dict:
    """CPU, cores, Python and library versions, BLAS."""
    cpu = platform.processor() or ""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                cpu = line.split(":", 1)[1].strip()
                break
    except OSError:
        pass
    facts = {"cpu": cpu, "cores": os.cpu_count(), "python": platform.python_version(),
             "platform": platform.platform(), "numpy": np.__version__}
    # versions of the installed distributions (no import: acados ships as comma-deps-acados)
    for key, dist in (("scipy", "scipy"), ("casadi", "casadi"), ("acados", "comma-deps-acados"),
                      ("distributed", "distributed")):
        try:
            facts[key] = importlib.metadata.version(dist)
        except importlib.metadata.PackageNotFoundError:
            facts[key] = None
    try:
        from threadpoolctl import threadpool_info

        facts["blas"] = [f"{i.get('internal_api')} {i.get('version')}" for i in threadpool_info()]
    except Exception:  # noqa: BLE001 - optional
        cfg = np.show_config(mode="dicts") if hasattr(np, "show_config") else {}
        try:
            blas = cfg["Build Dependencies"]["blas"]
            facts["blas"] = f"{blas.get('name')} {blas.get('version', '')}".strip()
        except Exception:  # noqa: BLE001
            facts["blas"] = None
    return facts


def rss_mb(field: str = "VmRSS") -> float:
    """Resident (``VmRSS``) or peak resident (``VmHWM``) memory of this process (MB).

    Off Linux both fall back to ``ru_maxrss`` (the peak since the process started).
    """
    try:
        for line in Path("/proc/self/status").read_text().splitlines():
            if line.startswith(field + ":"):
                return float(line.split()[1]) / 1024.0
    except OSError:
        pass
    import resource

    peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    return peak / (1024.0 * 1024.0 if platform.system() == "Darwin" else 1024.0)


def reset_peak_rss() -> bool:
    """Reset this process's peak resident size (``VmHWM``) to its current size.

    Returns False where that is not possible (then ``VmHWM`` is the peak since start).
    """
    try:
        Path("/proc/self/clear_refs").write_text("5")
        return True
    except OSError:
        return False


def _traced_peak_mb(fn: Callable[[], object]) -> float:
    """Peak of the Python-tracked allocations (MB) during one call of ``fn``."""
    was = tracemalloc.is_tracing()
    if not was:
        tracemalloc.start()
    try:
        tracemalloc.reset_peak()
        base = tracemalloc.get_traced_memory()[0]
        fn()
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        if not was:
            tracemalloc.stop()
    return max(peak - base, 0) / 1e6


def _measure(b: Benchmark, quick: bool) -> dict:
    fn = b.setup(quick)
    peak_rss = growth = 0.0
    exact = True
    traced = None
    try:
        for _ in range(b.warmup):
            fn()
        vals = []
        extra: dict = {}
        for _ in range(max(b.quick_repeat if quick else b.repeat, 1)):
            before = rss_mb()
            exact = reset_peak_rss() and exact
            t0 = time.perf_counter()
            r = fn()
            dt = time.perf_counter() - t0
            peak = rss_mb("VmHWM")
            peak_rss, growth = max(peak_rss, peak), max(growth, peak - before)
            if isinstance(r, dict):
                extra = {k: v for k, v in r.items() if k != "value"}
                r = r["value"]
            if r is not None:
                vals.append(float(r))
            else:
                vals.append(dt * (1e3 if b.unit == "ms" else 1.0))
        if b.trace_memory:
            traced = _traced_peak_mb(fn)
    finally:
        close = getattr(fn, "close", None)
        if callable(close):
            close()
    a = np.asarray(vals)
    out = {"name": b.name, "unit": b.unit, "median": float(np.median(a)),
           "p10": float(np.percentile(a, 10)), "p90": float(np.percentile(a, 90)),
           "max": float(a.max()), "samples": len(a), "description": b.description,
           "peak_mem_mb": traced, "peak_rss_mb": peak_rss, "rss_growth_mb": growth,
           "rss_peak_reset": exact}
    if extra:
        out["extra"] = extra
    return out


def meets(value: float | None, target: float | None, higher_is_better: bool) -> bool | None:
    """Whether ``value`` meets ``target`` (None when either is missing)."""
    if value is None or target is None:
        return None
    return bool(value >= target if higher_is_better else value <= target)


def run_benchmarks(only: list[str] | None = None, quick: bool = False,
                   log: Callable[[str], None] | None = None,
                   blas_threads: int | None = None,
                   on_row: Callable[[dict], None] | None = None) -> dict:
    """Run the registered benchmarks (all, or those in ``only`` plus their baselines).

    ``blas_threads`` runs every row with that many BLAS threads (restored afterwards; None:
    the libraries' default). On a machine whose cores are busy with other jobs, a BLAS pool
    of one thread per core makes small dense operations tens of times slower (threads
    spin-waiting on each other), so measurements under load are more comparable with 1; the
    report records the setting.

    ``on_row`` is called after every row with the report of the rows measured so far (its
    ``"complete"`` False; a ratio whose baseline row has not run yet is None), so a caller
    can save what finished before a later row crashes or is interrupted. The returned
    report has ``"complete"`` True.
    """
    if blas_threads is not None and (isinstance(blas_threads, bool) or not isinstance(
            blas_threads, int) or blas_threads < 1):
        raise InvalidConfigError(f"blas_threads must be an integer >= 1 or None, got "
                                 f"{blas_threads!r}")
    if blas_threads is not None:
        from hmas.campaign.blas import blas_threads as _pinned

        def row_done(rep: dict) -> None:
            on_row(dict(rep, blas_threads=blas_threads))

        with _pinned(blas_threads):
            rep = run_benchmarks(only, quick, log, on_row=row_done if on_row else None)
        rep["blas_threads"] = blas_threads
        return rep
    _load_all()
    names = list(_BENCH)
    if only:
        unknown = [n for n in only if n not in _BENCH]
        if unknown:
            raise InvalidConfigError(
                f"unknown benchmark(s) {unknown}; accepted: {', '.join(sorted(_BENCH))}"
            )
        want = set(only) | {_BENCH[n].baseline for n in only if _BENCH[n].baseline}
        names = [n for n in names if n in want]
    res: dict[str, dict] = {}
    for n in names:
        if log:
            log(f"bench {n} ...")
        try:
            res[n] = _measure(_BENCH[n], quick)
        except SkipBenchmark as why:
            res[n] = {"name": n, "unit": _BENCH[n].unit, "skipped": str(why)}
        except Exception as err:  # noqa: BLE001 - reported, then re-raised by the CLI
            res[n] = {"name": n, "unit": _BENCH[n].unit, "error": f"{type(err).__name__}: {err}"}
        if on_row is not None:
            on_row(_report([m for m in names if m in res], res, quick, complete=False))
    return _report(names, res, quick, complete=True)


def _report(names: list[str], res: dict[str, dict], quick: bool, complete: bool) -> dict:
    """The report of the measured rows ``res`` (in the order ``names``): baselines' ratios
    and the targets' verdicts added."""
    out = []
    for n in names:
        r = dict(res[n])
        b = _BENCH[n]
        base = res.get(b.baseline) if b.baseline else None
        r["baseline"] = b.baseline
        r["baseline_median"] = base.get("median") if base else None
        r["ratio"] = (base["median"] / r["median"]) if base and "median" in base and \
            r.get("median") else None
        r["target"] = b.target
        r["higher_is_better"] = b.higher_is_better
        r["meets_target"] = meets(r.get("median"), b.target, b.higher_is_better)
        r["target_ratio"] = b.target_ratio
        r["meets_target_ratio"] = meets(r["ratio"], b.target_ratio, True)
        out.append(r)
    date = time.strftime("%Y-%m-%d %H:%M", time.gmtime())
    return {"machine": machine_facts(), "quick": quick, "date_utc": date, "blas_threads": None,
            "complete": complete, "benchmarks": out, "import_errors": dict(_ERRORS)}


def format_table(report: dict) -> str:
    """Plain-text table of a :func:`run_benchmarks` report.

    ``pyMB`` is ``peak_mem_mb`` (tracemalloc peak of one call), ``rssMB`` is ``rss_growth_mb``
    (growth of the process's peak resident size during a timed call), both in MB.
    """
    hdr = f"{'name':34s} {'median':>10s} {'p10':>10s} {'p90':>10s} {'max':>10s} {'unit':>5s} " \
          f"{'baseline':>10s} {'ratio':>7s} {'target':>8s} {'pyMB':>7s} {'rssMB':>7s} status"
    lines = [hdr, "-" * len(hdr)]
    for mod, err in (report.get("import_errors") or {}).items():
        lines.append(f"{mod:34s} IMPORT ERROR {err}")
    for r in report["benchmarks"]:
        if "error" in r:
            lines.append(f"{r['name']:34s} ERROR {r['error']}")
            continue
        if "skipped" in r:
            lines.append(f"{r['name']:34s} skipped: {r['skipped']}")
            continue
        bm = r["baseline_median"]
        st = "" if r["meets_target"] is None else ("pass" if r["meets_target"] else "short")
        ratio = "" if r["ratio"] is None else f"{r['ratio']:7.2f}"
        target = "" if r["target"] is None else f"{r['target']:8.4g}"
        base = "" if bm is None else f"{bm:10.4g}"
        if r.get("target_ratio") is not None:
            ok = r.get("meets_target_ratio")
            st = (st + " " if st else "") + (
                f"ratio>={r['target_ratio']:g}:" + ("?" if ok is None else
                                                    ("pass" if ok else "short")))
        py = "" if r.get("peak_mem_mb") is None else f"{r['peak_mem_mb']:7.1f}"
        rss = "" if r.get("rss_growth_mb") is None else f"{r['rss_growth_mb']:7.1f}"
        extra = "".join(f" {k}={_fmt_extra(v)}" for k, v in (r.get("extra") or {}).items())
        lines.append(
            f"{r['name']:34s} {r['median']:10.4g} {r['p10']:10.4g} {r['p90']:10.4g} "
            f"{r['max']:10.4g} {r['unit']:>5s} {base:>10s} {ratio:>7s} {target:>8s} {py:>7s} "
            f"{rss:>7s} {st}"
            f"{extra}"
        )
    return "\n".join(lines)


def _fmt_extra(v) -> str:
    """An ``extra`` value for the text table: floats to 4 significant digits, also inside
    lists and dicts."""
    if isinstance(v, float):
        return f"{v:.4g}"
    if isinstance(v, (list, tuple)):
        return "[" + ", ".join(_fmt_extra(x) for x in v) + "]"
    if isinstance(v, dict):
        return "{" + ", ".join(f"{k}: {_fmt_extra(x)}" for k, x in v.items()) + "}"
    return str(v)


def write_json(report: dict, path: Path) -> None:
    """Write the report as JSON, atomically (a reader never sees a half-written file)."""
    from hmas.campaign.store import write_atomic

    write_atomic(Path(path), json.dumps(report, indent=2))
