"""Campaign runner: ``(config, run index) -> metrics`` over a ``concurrent.futures`` executor.

A run function has the signature ``fn(config: dict, run_index: int, seed: int) -> dict`` and
must be a module-level (picklable) function; it returns JSON-serialisable metrics, or a
:class:`RunOutput` when it also has large arrays to keep (written as ``.npz`` files next to the
database, see :class:`~hmas.campaign.store.ResultStore`).

How a campaign executes
-----------------------
* Per-run seeds are ``derive_seed(seed, i, stream)``, computed where the run executes (the
  worker, on the process and Dask backends) and stored with its result; a run's result
  depends only on ``(config, i, seed)``, never on the executor, the chunking or the order of
  completion, so every backend gives the same stored metrics bit for bit.
* Work is submitted in *chunks* of consecutive run indices (one executor task per chunk) so
  that short runs do not pay the per-task overhead of the executor. The chunk size adapts to the
  measured run time (about ``CHUNK_TARGET_S`` of work per chunk, never more than
  ``MAX_CHUNK`` runs, and small enough to keep every worker busy until the end) unless
  ``CampaignOptions.chunk_size`` fixes it.
* On the process and Dask backends the driver pickles ``(fn, config)`` once per campaign;
  each worker process unpickles it once (cached by its hash) and, on its first task, runs
  BLAS on one thread (:func:`hmas.campaign.blas.limit_blas_threads`: two workers on two cores
  with a BLAS pool each oversubscribe the cores). The driver finds the BLAS pools before it
  forks a local pool (:func:`hmas.campaign.blas.prepare_blas_pinning`), so a forked worker
  only calls their setters (finding them took each worker 10-100 ms of the campaign's wall).
* A fresh (not resumed) campaign on a local pool it creates starts the pool and submits its
  first chunks *before* it opens and clears the store, so the pool start-up and SQLite's
  fsyncs overlap the first runs; no result is written before the store is open and cleared.
* Memory is bounded: at most ``2 x workers`` chunks are in flight, the run indices are
  produced lazily, and the finished runs of a chunk are written to the store in one
  transaction as soon as the chunk arrives; the driver holds nothing else per run until the
  final read-back.
* A run that raises is stored with its message and traceback (status ``error``) and the
  campaign goes on. If a whole chunk fails outside the run function (a worker process died, a
  result could not be pickled, a Dask worker was lost), its runs are resubmitted one by one.
  A broken process pool (a worker killed, ``os._exit``, out of memory) is replaced by a new
  one (also the pool of a :func:`shared_executor` block) and the lost runs are retried one
  at a time, so the run that kills its worker is identified; it is retried
  :data:`WORKER_RETRIES` times, then recorded as failed while the others complete. An
  executor passed by the caller (``executor=``) cannot be replaced: when it breaks,
  :class:`~hmas.errors.BackendUnavailableError` says to use :func:`shared_executor`.
* ``resume=True`` keeps every run already in the store (ok or error) and computes only the
  missing ones; ``resume=False`` clears the stored runs of this exact campaign first.

Backends
--------
``process`` (default): a local ``ProcessPoolExecutor`` with ``workers`` processes (default:
the CPUs this process may use). ``serial``: in-process, for debugging (no pickling, so a
breakpoint in the run function works). ``dask``: ``distributed.Client(address)`` when an
address is given (``dask scheduler`` + ``dask worker tcp://HOST:8786`` on the cluster), else a
``LocalCluster`` of ``workers`` single-threaded processes; the run function and its config are
sent by reference, so every worker needs the same ``hmas`` (and scenario code) installed, but
no shared file system: only the driver writes the store. Inside :func:`shared_executor` (as in
``hmas reproduce``) all campaigns share one Dask client/cluster.
"""

from __future__ import annotations

import functools
import hashlib
import multiprocessing
import os
import pickle
import re
import socket
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterator, Mapping
from concurrent.futures import FIRST_COMPLETED, Executor, Future, ProcessPoolExecutor, wait
from concurrent.futures.process import BrokenProcessPool
from contextlib import contextmanager
from dataclasses import dataclass, field
from itertools import islice
from pathlib import Path
from typing import Any

import numpy as np

from hmas.campaign.progress import Progress
from hmas.campaign.seeds import derive_seed
from hmas.campaign.store import ResultStore, config_hash, to_jsonable
from hmas.errors import BackendUnavailableError, InvalidConfigError

__all__ = [
    "BACKENDS",
    "CHUNK_TARGET_S",
    "MAX_CHUNK",
    "WORKER_RETRIES",
    "CampaignOptions",
    "CampaignResult",
    "RunOutput",
    "default_workers",
    "max_local_workers",
    "make_executor",
    "record_campaigns",
    "run_campaign",
    "shared_executor",
]

BACKENDS = ("process", "serial", "dask")

CHUNK_TARGET_S = 0.1
"""Wanted run time of one chunk (s) when the chunk size adapts."""

MAX_CHUNK = 256
"""Largest number of runs in one chunk."""

WORKER_RETRIES = 2
"""How many times a run whose worker process died is retried (alone, on a new pool) before
it is recorded as failed (status ``error``) while the campaign goes on."""

CONNECT_TIMEOUT_S = 20.0
"""How long to try to reach a Dask scheduler given by ``address`` (s)."""

RunFn = Callable[[dict, int, int], Any]


def default_workers() -> int:
    """CPUs this process may use (``os.sched_getaffinity`` where available)."""
    try:
        return max(len(os.sched_getaffinity(0)), 1)
    except AttributeError:  # pragma: no cover - not Linux
        return os.cpu_count() or 1


def max_local_workers() -> int:
    """Largest accepted number of local worker processes: 8 x :func:`default_workers`."""
    return 8 * default_workers()


ADDRESS_SCHEMES = ("tcp", "tls", "ucx", "ws", "wss")
"""Dask scheduler address schemes accepted in ``CampaignOptions.address``."""

_ADDRESS = re.compile(r"^(?:(?P<scheme>[a-z]+)://)?(?P<host>\[[0-9A-Fa-f:.]+\]|[^\s:/\[\]]+)"
                      r":(?P<port>[0-9]+)$")


def check_scheduler_address(address: object) -> str:
    """``address`` if it reads as a Dask scheduler address ``[scheme://]host:port``, else
    :class:`~hmas.errors.InvalidConfigError` saying what is accepted (before any connection
    is tried: Dask's own parser raises an untyped ``ValueError``)."""
    m = _ADDRESS.match(address) if isinstance(address, str) else None
    ok = (m is not None and (m["scheme"] is None or m["scheme"] in ADDRESS_SCHEMES)
          and 1 <= int(m["port"]) <= 65535)
    if not ok:
        raise InvalidConfigError(
            f"Dask scheduler address {address!r} is not [scheme://]host:port; accepted: "
            f"e.g. tcp://10.0.0.5:8786 (schemes {', '.join(ADDRESS_SCHEMES)}; port 1-65535)")
    return address


@dataclass(frozen=True)
class CampaignOptions:
    """How to execute a campaign.

    Attributes
    ----------
    workers : int or None
        Worker processes (default: CPU count; at most :func:`max_local_workers` on this
        machine for the process pool and a Dask ``LocalCluster``). For Dask with ``address``,
        only used to size the number of chunks in flight (default 2 x the cluster's worker
        threads).
    backend : {"process", "serial", "dask"}
        Local process pool (default), in-process serial (debugging), or Dask distributed.
    address : str or None
        Dask scheduler address (``tcp://HOST:8786``); a ``LocalCluster`` when None.
    resume : bool
        Keep runs already in the store and compute only the missing ones.
    progress : bool
        Report progress on stderr (a bar on a terminal, periodic lines otherwise).
    chunk_size : int or None
        Runs per executor task; None adapts it to the measured run time. Never changes results.
    progress_interval : float
        Seconds between plain progress lines when stderr is not a terminal.
    retry_failed : bool
        With ``resume``, recompute the runs stored as failed too (e.g. after fixing a bug
        outside the run function's config); by default they are kept as they are.
    """

    workers: int | None = None
    backend: str = "process"
    address: str | None = None
    resume: bool = False
    progress: bool = True
    chunk_size: int | None = None
    progress_interval: float = 10.0
    retry_failed: bool = False

    def __post_init__(self) -> None:
        if self.backend not in BACKENDS:
            raise InvalidConfigError(
                f"unknown campaign backend {self.backend!r}; accepted: {', '.join(BACKENDS)}"
            )
        if self.workers is not None and (isinstance(self.workers, bool)
                                         or not isinstance(self.workers, int)
                                         or self.workers < 1):
            raise InvalidConfigError(f"workers must be an integer >= 1, got {self.workers!r}")
        local = self.backend == "process" or (self.backend == "dask" and self.address is None)
        if local and self.workers is not None and self.workers > max_local_workers():
            # each worker is a process on this machine: 99999 would fork until it falls over
            raise InvalidConfigError(
                f"workers = {self.workers} local processes is too many; accepted: 1 to "
                f"{max_local_workers()} (8 x the {default_workers()} CPUs here)")
        if self.retry_failed and not self.resume:
            raise InvalidConfigError("retry_failed (--retry-failed) needs resume (--resume)")
        if self.chunk_size is not None and (not isinstance(self.chunk_size, int)
                                            or self.chunk_size < 1):
            raise InvalidConfigError(
                f"chunk_size must be an integer >= 1 or None, got {self.chunk_size!r}")
        if self.address is not None and self.backend != "dask":
            raise InvalidConfigError(
                f"--address is only used with the dask backend (backend is {self.backend!r})")
        if self.address is not None:
            check_scheduler_address(self.address)


@dataclass(frozen=True)
class RunOutput:
    """What a run function returns when it has large arrays besides its metrics.

    Attributes
    ----------
    metrics : dict
        JSON-serialisable scalars/lists, stored in the database.
    arrays : mapping of str to ndarray
        Written to ``run_NNNNNN.npz`` next to the database (see
        :meth:`CampaignResult.load_arrays`).
    """

    metrics: dict
    arrays: Mapping[str, np.ndarray] = field(default_factory=dict)


@dataclass
class CampaignResult:
    """Outcome of a campaign, read back from the store (ordered by run index).

    Attributes
    ----------
    metrics : list of dict or None
        Per run index; None for a failed (or missing) run.
    seeds : list of int
        The per-run seeds ``derive_seed(seed, i, stream)``.
    errors : dict
        Run index -> ``"ExcType: message"`` of the runs that raised.
    wall_time_s : float
        Wall time of this call (s).
    computed : int
        Runs computed by this call (the others were resumed from the store).
    """

    name: str
    runs: int
    seed: int
    config_hash: str
    metrics: list[dict | None]
    seeds: list[int]
    errors: dict[int, str] = field(default_factory=dict)
    wall_time_s: float = 0.0
    computed: int = 0
    store_path: Path | None = None
    array_files: dict[int, str] = field(default_factory=dict)
    stream: int = 0

    @property
    def n_failed(self) -> int:
        """Number of runs that raised."""
        return len(self.errors)

    @property
    def n_ok(self) -> int:
        """Number of successful runs."""
        return sum(m is not None for m in self.metrics)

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

    def load_arrays(self, run_index: int) -> dict[str, np.ndarray]:
        """The arrays a run returned in its :class:`RunOutput` (KeyError if none)."""
        if run_index not in self.array_files or self.store_path is None:
            raise KeyError(f"run {run_index} of {self.name!r} stored no arrays")
        with ResultStore(self.store_path) as st:
            return st.load_arrays(self.array_files[run_index])

    def summary(self) -> str:
        """One line: runs, failures, computed vs resumed, wall time."""
        fail = f", {self.n_failed} FAILED" if self.n_failed else ""
        return (f"{self.name}: {self.runs} runs{fail} ({self.computed} computed, "
                f"{self.runs - self.computed} from the store), {self.wall_time_s:.1f} s")

    def to_dict(self) -> dict:
        """Summary as a JSON-serialisable dict (no per-run metrics)."""
        return {"name": self.name, "runs": self.runs, "seed": self.seed,
                "stream": self.stream, "config_hash": self.config_hash,
                "failed": self.n_failed, "computed": self.computed,
                "wall_time_s": self.wall_time_s,
                "store": None if self.store_path is None else str(self.store_path),
                "first_errors": {str(k): v for k, v in list(self.errors.items())[:5]}}


# --------------------------------------------------------------------------- campaign log

_LOGS: list[list[dict]] = []


@contextmanager
def record_campaigns() -> Iterator[list[dict]]:
    """Collect a summary (:meth:`CampaignResult.to_dict` plus backend) of every campaign run
    by :func:`run_campaign` inside the ``with`` block (used by ``hmas reproduce`` to count
    failed runs and to report per-campaign wall times, whatever the experiment returns)."""
    log: list[dict] = []
    _LOGS.append(log)
    try:
        yield log
    finally:
        _LOGS.remove(log)


# --------------------------------------------------------------------------- executors


class _Shared:
    """A lazily created executor shared by every campaign of a ``with shared_executor()``.

    A broken local process pool is replaced by :meth:`rebuild` (the runner calls it when a
    worker died), so every campaign of the block keeps running on a working pool.
    """

    def __init__(self, options: CampaignOptions) -> None:
        self.key = _executor_key(options)
        self.options = options
        self.ex: Executor | None = None
        self.close: Callable[[], None] = lambda: None
        self.rebuilds = 0

    def get(self) -> Executor:
        if self.ex is None:
            self.ex, self.close = make_executor(self.options)
        return self.ex

    def rebuild(self) -> Executor:
        """Drop the (broken) executor and start a new one."""
        old = self.ex
        self.ex = None
        if old is not None:
            try:
                old.shutdown(wait=False, cancel_futures=True)
            except Exception:  # noqa: BLE001 - already broken
                pass
        self.rebuilds += 1
        return self.get()


_SHARED: list[_Shared] = []


def _executor_key(options: CampaignOptions) -> tuple:
    return (options.backend, options.workers, options.address)


@contextmanager
def shared_executor(options: CampaignOptions) -> Iterator[None]:
    """Inside the block, every campaign run with ``options``' backend (process pool or Dask)
    shares one executor, created at the first campaign and shut down at the end.

    This is how an experiment should run several campaigns on one pool::

        with shared_executor(ctx.campaign):
            run_campaign(...)   # no executor= argument
            run_campaign(...)

    A local process pool whose worker dies (``BrokenProcessPool``) is replaced by a new one
    and the lost runs are retried (see :data:`WORKER_RETRIES`), for this and the following
    campaigns of the block. ``hmas reproduce`` wraps all experiments in it; a nested block
    with the same backend, workers and address reuses the outer executor. The serial backend
    is unaffected.
    """
    if options.backend == "serial":
        yield
        return
    if any(sh.key == _executor_key(options) for sh in _SHARED):
        yield  # an enclosing block already shares an executor for these options
        return
    if options.backend == "dask":
        try:
            import distributed  # noqa: F401
        except ImportError as err:
            raise BackendUnavailableError(
                "the dask backend needs the 'cluster' extra: pip install 'hmas[cluster]'"
            ) from err
    sh = _Shared(options)
    if options.address:
        sh.get()  # a wrong scheduler address fails here, before any experiment starts
    _SHARED.append(sh)
    try:
        yield
    finally:
        _SHARED.remove(sh)
        sh.close()


def _shared_for(options: CampaignOptions) -> _Shared | None:
    key = _executor_key(options)
    for sh in reversed(_SHARED):
        if sh.key == key:
            return sh
    return None


class _SerialExecutor(Executor):
    """Runs each submitted call immediately in this process."""

    def submit(self, fn, /, *args, **kwargs) -> Future:
        f: Future = Future()
        try:
            f.set_result(fn(*args, **kwargs))
        except BaseException as err:  # noqa: BLE001 - recorded, not swallowed
            f.set_exception(err)
        return f


def make_executor(options: CampaignOptions) -> tuple[Executor, Callable[[], None]]:
    """An executor for ``options`` and a function that shuts it (and any cluster) down."""
    if options.backend == "serial":
        return _SerialExecutor(), lambda: None
    if options.backend == "process":
        if multiprocessing.get_start_method() == "fork":
            # the workers inherit the BLAS pools found here: each pins them in microseconds
            # on its first task instead of 10-100 ms of discovery inside the campaign
            from hmas.campaign.blas import prepare_blas_pinning

            prepare_blas_pinning()
        ex = ProcessPoolExecutor(max_workers=options.workers or default_workers())
        return ex, lambda: ex.shutdown(wait=True, cancel_futures=True)
    try:
        from distributed import Client, LocalCluster
    except ImportError as err:
        raise BackendUnavailableError(
            "the dask backend needs the 'cluster' extra: pip install 'hmas[cluster]'"
        ) from err
    cluster = None
    if options.address:
        try:
            client = Client(options.address, timeout=float(CONNECT_TIMEOUT_S))
        except (OSError, ValueError, TypeError) as err:  # Dask's parser raises ValueError
            raise BackendUnavailableError(
                f"cannot reach the Dask scheduler at {options.address}: {err}") from err
    else:
        cluster = LocalCluster(n_workers=options.workers or default_workers(),
                               threads_per_worker=1, processes=True, dashboard_address=None,
                               scheduler_kwargs={"dashboard_address": ":0"})
        client = Client(cluster)
    ex = client.get_executor(pure=False)

    def close() -> None:
        client.close()
        if cluster is not None:
            cluster.close()

    return ex, close


def _executor_slots(options: CampaignOptions, ex: Executor) -> int:
    """How many tasks the executor runs at once (to size the in-flight window)."""
    if isinstance(ex, _SerialExecutor):
        return 1
    if isinstance(ex, ProcessPoolExecutor):
        return int(getattr(ex, "_max_workers", options.workers or default_workers()))
    client = getattr(ex, "_client", None)  # distributed.cfexecutor.ClientExecutor
    if client is not None and options.workers is None:
        try:
            n = sum(client.nthreads().values())
            if n > 0:
                return n
        except Exception:  # noqa: BLE001 - fall back to the option
            pass
    return options.workers or default_workers()


# --------------------------------------------------------------------------- worker side


def _worker_id() -> str:
    return f"{socket.gethostname()}:{os.getpid()}"


def _guarded(fn: RunFn, config: dict, index: int, seed: int) -> tuple:
    """Call ``fn`` in the worker and encode its outcome; errors are caught and returned.

    Returns ``(index, seed, status, metrics_json, arrays, error, traceback, t0, t1, worker)``.
    """
    t0 = time.time()
    try:
        out = fn(config, index, seed)
        arrays = None
        if isinstance(out, RunOutput):
            arrays = {str(k): np.asarray(v) for k, v in out.arrays.items()} or None
            out = out.metrics
        if not isinstance(out, Mapping):
            raise TypeError(f"a run function must return a dict (or RunOutput), "
                            f"got {type(out).__name__}")
        import json

        blob = json.dumps(to_jsonable(dict(out)), allow_nan=False)
        return index, seed, "ok", blob, arrays, None, None, t0, time.time(), _worker_id()
    except Exception as err:  # noqa: BLE001 - stored with traceback
        return (index, seed, "error", None, None, f"{type(err).__name__}: {err}",
                traceback.format_exc(), t0, time.time(), _worker_id())


def _run_chunk(fn: RunFn, config: dict, items: tuple[tuple[int, int], ...]) -> list[tuple]:
    """Executor task: run the ``(index, seed)`` items of one chunk in order.

    A run function may declare a batch entry point ``fn.batch(config, items) -> list of
    metrics`` (one per item, each what ``fn(config, i, seed)`` returns): the whole chunk then
    goes through it in one call, its wall time shared equally by the runs. If it raises, the
    chunk's runs are redone one by one with ``fn``, so each error is stored with its run.
    """
    batch = getattr(fn, "batch", None)
    if callable(batch):
        t0 = time.time()
        try:
            outs = list(batch(config, items))
            if len(outs) != len(items):
                raise ValueError(f"batch returned {len(outs)} results for {len(items)} runs")
        except Exception:  # noqa: BLE001 - redone run by run below, errors stored per run
            outs = None
        if outs is not None:
            step = (time.time() - t0) / max(len(items), 1)
            done = []
            for k, ((i, s), out) in enumerate(zip(items, outs)):
                r = _guarded(lambda c, i_, s_, out=out: out, config, i, s)
                done.append(r[:7] + (t0 + k * step, t0 + (k + 1) * step) + r[9:])
            return done
    return [_guarded(fn, config, i, s) for i, s in items]


_PAYLOADS: dict[str, tuple] = {}   # worker side: token -> (fn, config), unpickled once
_PAYLOADS_MAX = 4
_BLAS_PINNED = False


def _pin_blas_once(driver_pid: int) -> None:
    """In a worker process (not the driver ``driver_pid``), pin BLAS to one thread, once."""
    global _BLAS_PINNED
    if not _BLAS_PINNED and os.getpid() != driver_pid:
        from hmas.campaign.blas import limit_blas_threads

        limit_blas_threads(1)
        _BLAS_PINNED = True


def _run_chunk_payload(token: str, payload: bytes, indices: tuple[int, ...], seed: int,
                       stream: int, driver_pid: int) -> list[tuple]:
    """Executor task of the process and Dask backends: :func:`_run_chunk` on the ``(fn,
    config)`` pickled once by the driver (``payload``), unpickled once per worker process
    (cached under ``token``, the payload's hash), for the runs ``indices`` with their seeds
    ``derive_seed(seed, i, stream)`` derived here, in the worker (about 40 us each: on the
    driver they were a large part of its per-run cost); on its first task in a process other
    than the driver's, BLAS is pinned to one thread
    (:func:`hmas.campaign.blas.limit_blas_threads`).
    """
    _pin_blas_once(driver_pid)
    got = _PAYLOADS.get(token)
    if got is None:
        got = pickle.loads(payload)
        if len(_PAYLOADS) >= _PAYLOADS_MAX:
            _PAYLOADS.pop(next(iter(_PAYLOADS)))
        _PAYLOADS[token] = got
    fn, config = got
    return _run_chunk(fn, config, tuple((i, derive_seed(seed, i, stream)) for i in indices))


def _task_maker(ex: Executor, fn: RunFn, config: dict, seed: int,
                stream: int) -> Callable[[tuple[int, ...]], tuple]:
    """``run indices -> (task, *args)`` for ``ex.submit``: through :func:`_run_chunk_payload`
    (pickled once, seeds derived and BLAS pinned in the worker) unless the executor runs in
    this process or the run function only pickles with the executor's own serializer."""
    if not isinstance(ex, _SerialExecutor):
        try:
            payload = pickle.dumps((fn, config), protocol=pickle.HIGHEST_PROTOCOL)
        except Exception:  # noqa: BLE001 - e.g. a closure sent by Dask's cloudpickle
            payload = None
        if payload is not None:
            token = hashlib.sha1(payload).hexdigest()
            pid = os.getpid()
            return lambda idx: (_run_chunk_payload, token, payload, idx, seed, stream, pid)
    return lambda idx: (_run_chunk, fn, config,
                        tuple((i, derive_seed(seed, i, stream)) for i in idx))


# --------------------------------------------------------------------------- driver


class _Chunker:
    """Chunk sizes from the measured mean run time (EMA), or a fixed size."""

    def __init__(self, fixed: int | None, slots: int) -> None:
        self.fixed = fixed
        self.slots = max(slots, 1)
        self.mean: float | None = None

    def observe(self, duration: float) -> None:
        d = max(float(duration), 1e-6)
        self.mean = d if self.mean is None else 0.8 * self.mean + 0.2 * d

    def size(self, remaining: int) -> int:
        if self.fixed is not None:
            return self.fixed
        if self.mean is None:
            return 1
        k = int(CHUNK_TARGET_S / self.mean)
        # keep every worker busy until the end: at most 1/(2 slots) of what is left
        k = min(k, MAX_CHUNK, max(remaining // (2 * self.slots), 1))
        return max(k, 1)


def _check_picklable(fn: RunFn, config: dict, backend: str) -> None:
    if backend == "serial":
        return
    try:
        pickle.dumps(fn)
    except Exception as err:  # noqa: BLE001 - re-raised with advice
        raise InvalidConfigError(
            f"the run function {getattr(fn, '__qualname__', fn)!r} cannot be sent to worker "
            f"processes ({type(err).__name__}: {err}); define it at module level "
            "(no lambda or closure), or use the serial backend"
        ) from err
    try:
        pickle.dumps(config)
    except Exception as err:  # noqa: BLE001
        raise InvalidConfigError(f"the campaign config cannot be pickled: {err}") from err


def _fn_name(fn: RunFn) -> str:
    """A stable name of the run function (part of the campaign key)."""
    if isinstance(fn, functools.partial):
        return (f"{_fn_name(fn.func)}(*{to_jsonable(list(fn.args))!r}, "
                f"**{to_jsonable(dict(sorted(fn.keywords.items())))!r})")
    mod = getattr(fn, "__module__", None) or type(fn).__module__
    qual = getattr(fn, "__qualname__", None) or type(fn).__qualname__
    return f"{mod}.{qual}"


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
        Module-level run function ``fn(config, run_index, seed) -> dict | RunOutput``.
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
        Prefer ``with shared_executor(options):`` around the calls: a caller's executor
        cannot be rebuilt when a worker dies (see Raises).

    Returns
    -------
    CampaignResult
        Read back from the store, so a resumed campaign returns exactly what an
        uninterrupted one with the same seed returns.

    Raises
    ------
    BackendUnavailableError
        If the caller's ``executor`` breaks (a worker process died): the runs finished so far
        are stored, and the message says to use :func:`shared_executor` instead.

    Notes
    -----
    Stored runs are keyed by ``(name, hash of (config, seed, stream, run function name),
    run index)``; ``runs`` is not part of the key, so resuming with a larger ``runs``
    computes only the new indices.
    """
    options = options or CampaignOptions()
    if isinstance(runs, bool) or not isinstance(runs, (int, np.integer)) or runs < 0:
        raise InvalidConfigError(f"runs must be an integer >= 0, got {runs!r}")
    runs = int(runs)
    if isinstance(seed, bool) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InvalidConfigError(f"seed must be an integer >= 0, got {seed!r}")
    if not callable(fn):
        raise InvalidConfigError(f"the run function must be callable, got {type(fn).__name__}")
    if executor is None:
        _check_picklable(fn, config, options.backend)
    chash = config_hash({"config": config, "seed": int(seed), "stream": int(stream),
                         "fn": _fn_name(fn)})
    own = not isinstance(store, ResultStore)
    opened: list[ResultStore] = []

    def open_store() -> ResultStore:
        """Open the store, record the campaign, and clear it unless resuming."""
        st = ResultStore(store) if own else store
        opened.append(st)
        st.register_campaign(name, chash, config, seed, runs)
        if not options.resume:
            st.clear(name, chash)
        return st

    # a fresh local-pool campaign computes every run: the pool forks its workers and gets its
    # first chunks before the driver opens and clears the store (SQLite's fsyncs, 10-100 ms),
    # so both overlap; results are written only once the store is open and cleared
    early = (executor is None and options.backend == "process" and not options.resume
             and not (own and Path(store).is_dir()))  # a folder: the typed error, no fork
    source = None
    try:
        if early and runs:
            t0 = time.perf_counter()
            prog = Progress(name, runs, already=0, enabled=options.progress,
                            interval=options.progress_interval)
            source = _ExecutorSource(options, None)
            _drive(open_store, name, chash, fn, config, runs, seed, stream, set(), runs,
                   options, source, prog)
            st, n_todo = opened[0], runs
        else:
            st = open_store()
            done = st.done_indices(name, chash, ok_only=options.retry_failed)
            n_todo = sum(1 for i in range(runs) if i not in done)
            t0 = time.perf_counter()
            prog = Progress(name, runs, already=runs - n_todo, enabled=options.progress,
                            interval=options.progress_interval)
            if n_todo:
                source = _ExecutorSource(options, executor)
                _drive(lambda: st, name, chash, fn, config, runs, seed, stream, done, n_todo,
                       options, source, prog)
        wall = time.perf_counter() - t0
        prog.close(wall)
        res = _read_back(st, name, chash, runs, seed, stream, wall, n_todo)
    finally:
        if source is not None:
            source.close()
        if own:
            for st_ in opened:
                st_.close()
    summary = dict(res.to_dict(), backend=options.backend if executor is None else
                   type(executor).__name__, fn=_fn_name(fn))
    for log in _LOGS:
        log.append(summary)
    return res


def _read_back(st: ResultStore, name: str, chash: str, runs: int, seed: int, stream: int,
               wall: float, computed: int) -> CampaignResult:
    metrics: list[dict | None] = [None] * runs
    seeds: list[int | None] = [None] * runs
    errors: dict[int, str] = {}
    arrays: dict[int, str] = {}
    for r in st.iter_rows(name, chash):
        i = r["run_index"]
        if i >= runs:
            continue
        seeds[i] = r["seed"]  # written as derive_seed(seed, i, stream) (part of the key)
        if r["status"] == "ok":
            metrics[i] = r["metrics"]
            if r["arrays"]:
                arrays[i] = r["arrays"]
        else:
            errors[i] = r["error"]
    full = [derive_seed(seed, i, stream) if s is None else s for i, s in enumerate(seeds)]
    return CampaignResult(name, runs, int(seed), chash, metrics, full, errors, wall, computed,
                          st.path, arrays, int(stream))


class _ExecutorSource:
    """Where :func:`_drive` gets its executor, and how it replaces a broken one."""

    def __init__(self, options: CampaignOptions, executor: Executor | None) -> None:
        self.options = options
        self.given = executor
        self.shared = _shared_for(options) if executor is None else None
        self._close: Callable[[], None] = lambda: None
        if executor is not None:
            self.ex = executor
        elif self.shared is not None:
            self.ex = self.shared.get()
        else:
            self.ex, self._close = make_executor(options)

    def replace(self, err: BaseException) -> Executor:
        """A new executor after ``err`` broke the current one (typed error if impossible)."""
        if self.given is not None:
            raise BackendUnavailableError(
                f"the executor passed to run_campaign(executor=...) broke ({type(err).__name__}:"
                f" {err}); hmas cannot replace an executor it did not create, so the lost runs "
                "were not retried (the finished ones are stored: resume to continue). Run the "
                "campaigns inside `with shared_executor(options):` without executor= so that "
                "a dead worker is replaced and its runs retried") from err
        if self.options.backend != "process":
            raise BackendUnavailableError(
                f"the {self.options.backend} executor broke ({type(err).__name__}: {err}); "
                "finished runs are stored: resume to continue") from err
        if self.shared is not None:
            self.ex = self.shared.rebuild()
        else:
            try:
                self.ex.shutdown(wait=False, cancel_futures=True)
            except Exception:  # noqa: BLE001 - already broken
                pass
            self.ex, self._close = make_executor(self.options)
        return self.ex

    def close(self) -> None:
        """Shut down the executor if this source created it (idempotent)."""
        close, self._close = self._close, lambda: None
        close()


def _drive(open_store: Callable[[], ResultStore], name: str, chash: str, fn: RunFn,
           config: dict, runs: int, seed: int, stream: int, done: set[int], n_todo: int,
           options: CampaignOptions, source: _ExecutorSource, prog: Progress) -> None:
    """Submit the missing runs chunk by chunk and store each result as it arrives; the
    executor of ``source`` is closed at the end (if ``source`` created it).

    ``open_store`` is called once, after the first chunks are submitted and before the first
    result is written: the driver opens the store while the workers compute.
    """
    ex = source.ex
    st: ResultStore | None = None
    todo = (i for i in range(runs) if i not in done)
    remaining = n_todo
    retry: deque[int] = deque()     # runs to resubmit one by one
    isolate = False                 # after a broken pool: one retry at a time
    deaths: dict[int, int] = {}     # run index -> worker deaths while it ran alone
    pending: dict[Future, tuple[int, ...]] = {}
    slots = _executor_slots(options, ex)
    window = max(2 * slots, 2)
    chunker = _Chunker(options.chunk_size, slots)
    task = _task_maker(ex, fn, config, seed, stream)

    def store_error(i: int, msg: str, tb: str) -> None:
        now = time.time()
        st.write(name, chash, i, derive_seed(seed, i, stream), "error", None, msg, tb, now, now,
                 "")
        prog.update(failed=1)

    try:
        while True:
            broken: BaseException | None = None
            while len(pending) < window:
                if retry:
                    if isolate and pending:
                        break
                    idx: tuple[int, ...] = (retry.popleft(),)
                else:
                    idx = tuple(islice(todo, chunker.size(remaining)))
                    if not idx:
                        break
                    remaining -= len(idx)
                try:
                    pending[ex.submit(*task(idx))] = idx
                except BrokenProcessPool as err:  # the pool broke since the last wait
                    retry.extend(idx)
                    broken = err
                    break
            if st is None:
                st = open_store()
            if not pending and broken is None:
                break
            if broken is not None:  # the pool is dead: every pending future completes at once
                finished, _ = wait(pending)
            else:
                finished, _ = wait(pending, return_when=FIRST_COMPLETED)
            for f in finished:
                idx = pending.pop(f)
                try:
                    outs = f.result()
                except BrokenProcessPool as err:
                    broken = err
                    if len(idx) == 1 and isolate:  # alone on a fresh pool: the culprit
                        i = idx[0]
                        deaths[i] = deaths.get(i, 0) + 1
                        if deaths[i] > WORKER_RETRIES:
                            store_error(i, f"worker process died while running this run, "
                                        f"{deaths[i]} times ({type(err).__name__}: {err})",
                                        "".join(traceback.format_exception(err)))
                        else:
                            retry.append(i)
                    else:
                        retry.extend(idx)
                    continue
                except Exception as err:  # noqa: BLE001 - lost task: retry alone, then record
                    if len(idx) > 1:
                        retry.extend(idx)
                    else:
                        store_error(idx[0], f"task failed outside the run function "
                                    f"({type(err).__name__}: {err})",
                                    "".join(traceback.format_exception(err)))
                    continue
                rows = []
                try:
                    for o in outs:
                        i, s, status, blob, arrs, err_msg, tb, t_start, t_end, worker = o
                        rel = st.write_arrays(name, chash, i, arrs) if arrs else None
                        rows.append((i, s, status, blob, err_msg, tb, t_start, t_end, worker,
                                     rel))
                        chunker.observe(t_end - t_start)
                finally:  # the chunk's runs in one transaction (those before a failure too)
                    st.write_many(name, chash, rows)
                n_ok = sum(r[2] == "ok" for r in rows)
                prog.update(ok=n_ok, failed=len(rows) - n_ok)
            if broken is not None:
                if pending:  # not expected: a broken pool fails all its futures
                    finished, _ = wait(pending)
                    for f in finished:
                        retry.extend(pending.pop(f))
                ex = source.replace(broken)
                isolate = True  # retries one at a time, so the next break names its run
            elif isolate and not retry and not pending:
                isolate = False
    finally:
        source.close()
