"""Campaign runner benchmarks (issue 7).

* ``campaign_overhead_pool`` / ``campaign_overhead_dask``: per-run overhead of runner + store
  (ms/run) for near-empty runs, local process pool (2 workers) and a Dask ``LocalCluster``
  (2 worker processes, started outside the timing). Target < 5 ms/run for the pool.
* ``campaign_speedup_2w``: wall time with 1 worker / with 2 workers on CPU-bound runs
  (about 100 ms of pure Python each, 24 runs; quick: 8), pool start-up included, chunk sizes
  adapted by the runner; the workers run BLAS on one thread each and unpickle the run
  function and config once (issue 18). Target >= 1.9x. The load average before and after is
  in ``extra``: on a machine shared with other jobs (load above the core count) the ratio
  cannot reach 2 whatever the runner does. ``extra`` also holds a pure-CPU control measured
  in the same repetition (:func:`cpu_control`): the same runs split over 1 and over 2 bare
  forked processes (no runner, no store, no pool), ``control_ratio`` = t(1) / t(2), the
  speed-up the machine itself gives to two CPU-bound processes at that moment, and
  ``runner_efficiency`` = value / control_ratio. CPU seconds (this process and its threads
  plus the worker processes, ``getrusage``) of each of the four are in ``extra`` too
  (``cpu_*``): they change much less with the load than wall times, and
  ``runner_cpu_extra_s`` = CPU(2 workers) - CPU(2 bare processes) is what the runner and the
  store cost on top of the runs. A third control, ``pool_2w_s``, runs the same runs on a bare
  ``concurrent.futures.ProcessPoolExecutor`` of 2 workers (one task per run, 4 in flight):
  ``runner_vs_pool`` = t(2 workers) / ``pool_2w_s`` is what the runner and its store add on top
  of the standard library's pool. From the 2-worker campaign's own stored runs (duration and
  worker of each) the row also computes ``worker_run_mean_s`` (each worker's mean run time),
  ``busy_fraction_2w`` = (sum of the run times) / (2 t(2 workers)), the share of the two cores
  the runs got, and ``split_bound_2w``, the largest share a runner with no cost at all could
  give these runs on workers of these speeds (:func:`best_split_makespan`): runs cannot be
  split, so when one core runs them slower than the other the faster one waits at the end.
  ``extra`` comes from the last repetition; ``repetitions`` holds the value, the control
  ratio, ``runner_vs_pool``, ``busy_fraction_2w`` and ``split_bound_2w`` of every one (a list
  each, in order).
* ``campaign_10k_pool`` / ``campaign_10k_dask``: a campaign of 10 000 short runs (quick mode:
  2 000 / 1 000) with the driver's peak resident memory (``VmHWM``, reset before the run where
  Linux allows it) and its growth over the resident size before the run. Memory stays bounded
  because results are streamed to the store and at most ``2 x workers`` chunks are in flight;
  the final read-back of the metrics (one small dict per run) is included.
"""

from __future__ import annotations

import os
import shutil
import tempfile
import time
from pathlib import Path

from hmas.bench.harness import Benchmark, SkipBenchmark, register_benchmark, reset_peak_rss, rss_mb
from hmas.campaign import CampaignOptions, default_workers, run_campaign
from hmas.errors import InvalidInputError

__all__ = ["noop_run", "cpu_run", "cpu_control", "pool_control", "best_split_makespan",
           "rss_mb"]


def noop_run(config: dict, i: int, seed: int) -> dict:
    """A run that does (nearly) nothing: measures the runner's own cost."""
    return {"i": i, "seed_mod": seed % 1000}


def cpu_run(config: dict, i: int, seed: int) -> dict:
    """A CPU-bound run: ``config["n"]`` iterations of a pure-Python recurrence."""
    acc = seed % 1_000_003
    for k in range(int(config["n"])):
        acc = (acc * 31 + k) % 1_000_003
    return {"acc": acc}


def _cpu_slice(n: int, seeds: list[int]) -> None:
    for s in seeds:
        cpu_run({"n": n}, 0, s)


def cpu_control(n: int, runs: int, procs: int) -> float:
    """Wall time [s] of ``runs`` calls of :func:`cpu_run` (``n`` iterations each) split over
    ``procs`` bare processes (``fork`` where available, else ``spawn``; process start
    included): the machine's own parallel speed-up, without the campaign runner."""
    import multiprocessing as mp

    ctx = mp.get_context("fork" if "fork" in mp.get_all_start_methods() else "spawn")
    seeds = list(range(runs))
    t0 = time.perf_counter()
    ps = [ctx.Process(target=_cpu_slice, args=(n, seeds[k::procs])) for k in range(procs)]
    for p in ps:
        p.start()
    for p in ps:
        p.join()
    wall = time.perf_counter() - t0
    if any(p.exitcode != 0 for p in ps):
        raise RuntimeError(f"a control process failed: exit codes {[p.exitcode for p in ps]}")
    return wall


def _cpu_task(n: int, seed: int) -> dict:
    return cpu_run({"n": n}, 0, seed)


def pool_control(n: int, runs: int, workers: int) -> float:
    """Wall time [s] of ``runs`` calls of :func:`cpu_run` (``n`` iterations each) on a bare
    ``concurrent.futures.ProcessPoolExecutor`` of ``workers`` processes: one task per run, at
    most ``2 x workers`` in flight (as the runner), pool start-up and shutdown included."""
    from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait

    t0 = time.perf_counter()
    with ProcessPoolExecutor(max_workers=workers) as ex:
        todo, pending = iter(range(runs)), set()
        while True:
            while len(pending) < 2 * workers:
                s = next(todo, None)
                if s is None:
                    break
                pending.add(ex.submit(_cpu_task, n, s))
            if not pending:
                break
            done, pending = wait(pending, return_when=FIRST_COMPLETED)
            for f in done:
                f.result()  # a failed control raises here
    return time.perf_counter() - t0


def best_split_makespan(runs: int, run_s) -> float:
    """Shortest wall time [s] of ``runs`` equal, indivisible runs on workers that take
    ``run_s[w]`` seconds per run, with no other cost.

    Each run goes to the worker that would finish it first: for equal runs on workers of fixed
    speeds this greedy order is optimal. Two workers of 70 and 75 ms per run need
    ``max(12 x 70, 12 x 75) = 900`` ms for 24 runs, not the ``24 / (1/70 + 1/75) = 869`` ms of
    a perfectly divisible load.

    Parameters
    ----------
    runs : int
        Number of runs (>= 0).
    run_s : sequence of float, shape (workers,)
        Seconds per run on each worker (> 0).

    Returns
    -------
    float
        The makespan [s].
    """
    import heapq

    speeds = [float(x) for x in run_s]
    if not speeds or min(speeds) <= 0:
        raise InvalidInputError(
            f"run_s must hold one positive time per worker (s), got {run_s!r}")
    if isinstance(runs, bool) or not isinstance(runs, int) or runs < 0:
        raise InvalidInputError(f"runs must be an integer >= 0, got {runs!r}")
    heap = [(t, t) for t in speeds]  # (finish time if given one more run, seconds per run)
    heapq.heapify(heap)
    end = 0.0
    for _ in range(runs):
        finish, per = heapq.heappop(heap)
        end = max(end, finish)
        heapq.heappush(heap, (finish + per, per))
    return end


def _split_stats(res, t2: float) -> dict:
    """Per-worker run times of a 2-worker campaign (its stored rows) and the share of the
    cores the runs got, against the best share for runs on workers of those speeds."""
    from hmas.campaign import ResultStore

    with ResultStore(res.store_path) as st:
        rows = st.rows(res.name, res.config_hash)
    per: dict[str, list[float]] = {}
    for r in rows:
        per.setdefault(r["worker"], []).append(float(r["duration_s"]))
    means = [sum(v) / len(v) for v in per.values()]
    busy = sum(sum(v) for v in per.values())
    out = {"worker_runs": [len(v) for v in per.values()], "worker_run_mean_s": means,
           "busy_fraction_2w": busy / (2 * t2)}
    if len(means) == 2:
        out["split_bound_2w"] = busy / (2 * best_split_makespan(len(rows), means))
    return out


class _Job:
    """A benchmark body with a temporary folder (and optionally a Dask cluster) to close."""

    def __init__(self, runs: int, dask: bool, memory: bool) -> None:
        self.runs = runs
        self.tmp = Path(tempfile.mkdtemp(prefix="hmas-bench-campaign-"))
        self.k = 0
        self.memory = memory
        self.client = self.cluster = self.executor = None
        self.options = CampaignOptions(backend="process", workers=2, progress=False)
        if dask:
            try:
                from distributed import Client, LocalCluster
            except ImportError as err:
                shutil.rmtree(self.tmp, ignore_errors=True)
                raise SkipBenchmark("dask.distributed is not installed (hmas[cluster])") from err
            self.cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                        dashboard_address=None,
                                        scheduler_kwargs={"dashboard_address": ":0"})
            self.client = Client(self.cluster)
            self.executor = self.client.get_executor(pure=False)
            self.options = CampaignOptions(backend="dask", workers=2, progress=False)

    def __call__(self) -> dict:
        self.k += 1
        db = self.tmp / f"c{self.k}.db"
        before = rss_mb()
        exact = reset_peak_rss() if self.memory else False
        t0 = time.perf_counter()
        res = run_campaign("bench", noop_run, {}, self.runs, self.k, db, self.options,
                           executor=self.executor)
        wall = time.perf_counter() - t0
        if res.n_failed or res.n_ok != self.runs:
            raise RuntimeError(f"benchmark campaign lost runs: {res.summary()}")
        out = {"value": wall / self.runs * 1e3, "runs": self.runs, "wall_s": wall}
        if self.memory:
            peak = rss_mb("VmHWM")
            out.update(peak_rss_mb=peak, rss_growth_mb=peak - before,
                       peak_is_since_run_start=exact)
        return out

    def close(self) -> None:
        if self.client is not None:
            self.client.close()
            self.cluster.close()
        shutil.rmtree(self.tmp, ignore_errors=True)


def _overhead(dask: bool, full: int, quick_n: int, memory: bool = False):
    def setup(quick: bool):
        return _Job(quick_n if quick else full, dask, memory)
    return setup


_CPU_N = 1_000_000  # iterations of one CPU-bound run of campaign_speedup_2w (~0.1-0.2 s)


def _cpu_s() -> float:
    """CPU seconds (user + system) of this process (all threads) and its reaped children."""
    import resource  # POSIX

    me, kids = resource.getrusage(resource.RUSAGE_SELF), resource.getrusage(
        resource.RUSAGE_CHILDREN)
    return me.ru_utime + me.ru_stime + kids.ru_utime + kids.ru_stime


def _with_cpu(call) -> tuple[float, float]:
    """``(call(), CPU seconds it took)``: the worker processes are reaped when it returns."""
    c0 = _cpu_s()
    out = call()
    return out, _cpu_s() - c0


_REPETITION_KEYS = ("value", "control_ratio", "runner_vs_pool", "busy_fraction_2w",
                    "split_bound_2w")
"""The figures of ``campaign_speedup_2w`` kept for every repetition (``extra["repetitions"]``)."""


class _Speedup:
    def __init__(self, runs: int) -> None:
        self.runs = runs
        self.tmp = Path(tempfile.mkdtemp(prefix="hmas-bench-speedup-"))
        self.k = 0
        self.history: dict[str, list] = {}  # the key figures of every repetition so far

    def _time(self, workers: int):
        self.k += 1
        opts = CampaignOptions(backend="process", workers=workers, progress=False)
        t0 = time.perf_counter()
        res = run_campaign("speedup", cpu_run, {"n": _CPU_N}, self.runs, self.k,
                           self.tmp / f"s{self.k}.db", opts)
        wall = time.perf_counter() - t0
        if res.n_ok != self.runs:
            raise RuntimeError(res.summary())
        return wall, res

    def __call__(self) -> dict:
        load = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        c1, cpu_c1 = _with_cpu(lambda: cpu_control(_CPU_N, self.runs, 1))
        (t1, _), cpu_t1 = _with_cpu(lambda: self._time(1))
        (t2, res2), cpu_t2 = _with_cpu(lambda: self._time(2))
        c2, cpu_c2 = _with_cpu(lambda: cpu_control(_CPU_N, self.runs, 2))
        p2 = pool_control(_CPU_N, self.runs, 2)
        # the load average says how many cores other jobs were using: on a busy 2-core
        # machine the ratio cannot reach 2 whatever the runner does
        after = os.getloadavg()[0] if hasattr(os, "getloadavg") else None
        split = _split_stats(res2, t2)
        out = {"value": t1 / t2, "t_1worker_s": t1, "t_2workers_s": t2, "runs": self.runs,
                "control_1proc_s": c1, "control_2procs_s": c2, "control_ratio": c1 / c2,
                "runner_efficiency": (t1 / t2) / (c1 / c2),
                "cpu_1worker_s": cpu_t1, "cpu_2workers_s": cpu_t2,
                "cpu_control_1proc_s": cpu_c1, "cpu_control_2procs_s": cpu_c2,
                "runner_cpu_extra_s": cpu_t2 - cpu_c2,
                "pool_2w_s": p2, "runner_vs_pool": t2 / p2, **split,
                "cpus": default_workers(), "loadavg_1min_before": load,
                "loadavg_1min_after": after}
        for k in _REPETITION_KEYS:
            self.history.setdefault(k, []).append(out.get(k))
        out["repetitions"] = {k: list(v) for k, v in self.history.items()}
        return out

    def close(self) -> None:
        shutil.rmtree(self.tmp, ignore_errors=True)


register_benchmark(Benchmark(
    name="campaign_overhead_pool", setup=_overhead(False, 5000, 1000), unit="ms/run",
    target=5.0, repeat=3, quick_repeat=1, warmup=0, trace_memory=False,
    description="runner + SQLite store per near-empty run, process pool, 2 workers"))
register_benchmark(Benchmark(
    name="campaign_overhead_dask", setup=_overhead(True, 3000, 500), unit="ms/run",
    target=None, repeat=3, quick_repeat=1, warmup=0, trace_memory=False,
    description="runner + store per near-empty run, Dask LocalCluster (2 processes)"))
register_benchmark(Benchmark(
    name="campaign_speedup_2w", setup=lambda quick: _Speedup(8 if quick else 24),
    unit="x", target=1.9, higher_is_better=True, repeat=5, quick_repeat=1, warmup=0,
    trace_memory=False,
    description="t(1 worker) / t(2 workers), CPU-bound runs of ~100 ms, pool start included"))
register_benchmark(Benchmark(
    name="campaign_10k_pool", setup=_overhead(False, 10_000, 2000, memory=True),
    unit="ms/run", target=5.0, repeat=1, quick_repeat=1, warmup=0, trace_memory=False,
    description="10 000 short runs (quick: 2 000), process pool; extra: driver peak RSS"))
register_benchmark(Benchmark(
    name="campaign_10k_dask", setup=_overhead(True, 10_000, 1000, memory=True),
    unit="ms/run", target=None, repeat=1, quick_repeat=1, warmup=0, trace_memory=False,
    description="10 000 short runs (quick: 1 000), Dask LocalCluster; extra: driver peak RSS"))
