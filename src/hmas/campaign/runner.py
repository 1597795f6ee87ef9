"""Campaign runner: ``(config, run index) -> metrics`` over a ``concurrent.futures`` executor.

A run function has the signature ``fn(config: dict, run_index: int, seed: int) -> dict`` and
must be a module-level (picklable) function; it returns JSON-serialisable metrics. Results
are written to the :class:`~hmas.campaign.store.ResultStore` by the driver as they arrive
(one transaction each), so an interrupted campaign resumes with ``resume=True`` without
recomputing finished runs. A run that raises is stored with its traceback and the campaign
goes on.
"""

from __future__ import annotations

import os
import sys
import time
import traceback
from collections.abc import Callable
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from hmas.campaign.seeds import derive_seed
from hmas.campaign.store import ResultStore, config_hash
from hmas.errors import BackendUnavailableError, InvalidConfigError

__all__ = ["CampaignOptions", "CampaignResult", "run_campaign", "BACKENDS", "make_executor"]

BACKENDS = ("process", "serial", "dask")

RunFn = Callable[[dict, int, int], dict]


@dataclass(frozen=True)
class CampaignOptions:
    """How to execute a campaign.

    Attributes
    ----------
    workers : int or None
        Worker processes (default: CPU count).
    backend : {"process", "serial", "dask"}
        Local process pool (default), in-process serial (debugging), or Dask distributed.
    address : str or None
        Dask scheduler address (``tcp://HOST:8786``); a ``LocalCluster`` when None.
    resume : bool
        Keep runs already in the store and compute only the missing ones.
    progress : bool
        Report progress on stderr.
    """

    workers: int | None = None
    backend: str = "process"
    address: str | None = None
    resume: bool = False
    progress: bool = True

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise InvalidConfigError(
                f"unknown campaign backend {self.backend!r}; accepted: {', '.join(BACKENDS)}"
            )
        if self.workers is not None and self.workers < 1:
            raise InvalidConfigError(f"workers must be >= 1, got {self.workers}")


@dataclass
class CampaignResult:
    """Outcome of a campaign, read back from the store (ordered by run index)."""

    name: str
    runs: int
    seed: int
    config_hash: str
    metrics: list[dict | None]
    seeds: list[int]
    errors: dict[int, str] = field(default_factory=dict)
    wall_time_s: float = 0.0
    computed: int = 0

    @property
    def n_failed(self) -> int:
        """Number of runs that raised."""
        return len(self.errors)

    def ok(self) -> list[dict]:
        """Metrics of the successful runs."""
        return [m for m in self.metrics if m is not None]

    def column(self, key: str) -> np.ndarray:
        """``metrics[key]`` of the successful runs as a float array (NaN where missing)."""
        vals = []
        for m in self.ok():
            v = m.get(key)
            vals.append(np.nan if v is None else v)
        return np.asarray(vals, dtype=float)


class _SerialExecutor(Executor):
    """Runs each submitted call immediately in this process."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        f: Future = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as err:  # noqa: BLE001 - recorded, not swallowed
            f.set_exception(err)
        return f


def _guarded(fn: RunFn, config: dict, index: int, seed: int) -> tuple:
    """Call ``fn`` in the worker, catching its error so the driver can record it."""
    t0 = time.time()
    try:
        out = fn(config, index, seed)
        return index, seed, "ok", out, None, None, t0, time.time(), os.getpid()
    except Exception as err:  # noqa: BLE001 - stored with traceback
        return (index, seed, "error", None, f"{type(err).__name__}: {err}",
                traceback.format_exc(), t0, time.time(), os.getpid())


def make_executor(options: CampaignOptions) -> tuple[Executor, Callable[[], None]]:
    """An executor for ``options`` and a function that shuts it (and any cluster) down."""
    if options.backend == "serial":
        ex = _SerialExecutor()
        return ex, lambda: None
    if options.backend == "process":
        ex = ProcessPoolExecutor(max_workers=options.workers or os.cpu_count() or 1)
        return ex, lambda: ex.shutdown(wait=True, cancel_futures=True)
    try:
        from distributed import Client, LocalCluster
    except ImportError as err:
        raise BackendUnavailableError(
            "the dask backend needs the 'cluster' extra: pip install 'hmas[cluster]'"
        ) from err
    cluster = None
    if options.address:
        client = Client(options.address)
    else:
        cluster = LocalCluster(n_workers=options.workers or os.cpu_count() or 1,
                               threads_per_worker=1, processes=True, dashboard_address=None)
        client = Client(cluster)
    ex = client.get_executor()

    def close() -> None:
        client.close()
        if cluster is not None:
            cluster.close()

    return ex, close


def run_campaign(
    name: str,
    fn: RunFn,
    config: dict,
    runs: int,
    seed: int,
    store: str | Path | ResultStore,
    options: CampaignOptions | None = None,
    stream: int = 0,
    executor: Executor | None = None,
) -> CampaignResult:
    """Run ``fn(config, i, derive_seed(seed, i, stream))`` for ``i in range(runs)``.

    Parameters
    ----------
    name : str
        Campaign name (a key in the store, e.g. ``"formation/same_effort/SA"``).
    fn : callable
        Module-level run function ``fn(config, run_index, seed) -> dict``.
    config : dict
        JSON-serialisable configuration, passed to every run and hashed.
    runs : int
        Number of runs.
    seed : int
        Campaign seed.
    store : path or ResultStore
        SQLite database (created if missing).
    options : CampaignOptions
    stream : int
        Seed stream (see :func:`derive_seed`).
    executor : Executor, optional
        Use this executor (not shut down here) instead of creating one from ``options``.
    """
    options = options or CampaignOptions()
    if runs < 0:
        raise InvalidConfigError(f"runs must be >= 0, got {runs}")
    own = not isinstance(store, ResultStore)
    st = ResultStore(store) if own else store
    chash = config_hash({"config": config, "seed": int(seed), "stream": int(stream),
                         "fn": f"{fn.__module__}.{fn.__qualname__}"})
    st.register_campaign(name, chash, config, seed, runs)
    if not options.resume:
        st.clear(name, chash)
    done = st.done_indices(name, chash)
    todo = [i for i in range(runs) if i not in done]
    t0 = time.time()
    close = lambda: None  # noqa: E731
    if todo:
        ex = executor
        if ex is None:
            ex, close = make_executor(options)
        try:
            pending: set[Future] = set()
            it = iter(todo)
            window = max(4 * (options.workers or os.cpu_count() or 1), 8)
            finished = 0
            last = time.time()
            for i in it:
                pending.add(ex.submit(_guarded, fn, config, i, derive_seed(seed, i, stream)))
                if len(pending) >= window:
                    finished += _drain(st, name, chash, pending, block=True)
                    last = _progress(options, name, finished, len(todo), t0, last)
            while pending:
                finished += _drain(st, name, chash, pending, block=True)
                last = _progress(options, name, finished, len(todo), t0, last)
        finally:
            close()
    rows = st.rows(name, chash)
    if own:
        st.close()
    metrics: list[dict | None] = [None] * runs
    seeds = [derive_seed(seed, i, stream) for i in range(runs)]
    errors = {}
    for r in rows:
        if r["run_index"] >= runs:
            continue
        if r["status"] == "ok":
            metrics[r["run_index"]] = r["metrics"]
        else:
            errors[r["run_index"]] = r["error"]
    return CampaignResult(name, runs, int(seed), chash, metrics, seeds, errors,
                          time.time() - t0, len(todo))


def _drain(st: ResultStore, name: str, chash: str, pending: set, block: bool) -> int:
    done, _ = wait(pending, return_when=FIRST_COMPLETED if block else FIRST_COMPLETED)
    for f in done:
        pending.discard(f)
        idx, seed, status, out, err, tb, t0, t1, pid = f.result()
        st.write(name, chash, idx, seed, status, out, err, tb, t0, t1, str(pid))
    return len(done)


def _progress(options: CampaignOptions, name: str, done: int, total: int, t0: float,
              last: float) -> float:
    if not options.progress:
        return last
    now = time.time()
    if now - last < 2.0 and done < total:
        return last
    rate = done / max(now - t0, 1e-9)
    eta = (total - done) / rate if rate > 0 else float("inf")
    print(f"[{name}] {done}/{total} runs, {now - t0:.1f} s, eta {eta:.0f} s", file=sys.stderr,
          flush=True)
    return now
