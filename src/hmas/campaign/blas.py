"""Pin the BLAS thread pools of a worker process (one BLAS thread per worker).

Two worker processes on two cores that each let OpenBLAS start one thread per core run four
busy threads on two cores: small matrix products then spin-wait on each other (measured on
the build machine under load: a 300 x 144 SVD took 0.32 s with the default pool and 8 ms with
one thread). Campaign workers therefore run BLAS single-threaded.

Environment variables (``OMP_NUM_THREADS``, ``OPENBLAS_NUM_THREADS``, ``MKL_NUM_THREADS``)
only act on libraries loaded after they are set, and a forked worker has NumPy's OpenBLAS
loaded already, so :func:`limit_blas_threads` also changes the running pools: through
``threadpoolctl`` (a dependency of hmas) and by calling ``*openblas_set_num_threads*`` of
each OpenBLAS library mapped into the process (NumPy's and SciPy's wheels each bundle one).

Finding those pools is the slow part (importing ``threadpoolctl`` and its scan of the loaded
libraries, reading ``/proc/self/maps``, opening each OpenBLAS with ``ctypes``: 10-100 ms a
process on the build machine, more under load), and a campaign's pool workers each did it on
their first task, inside the campaign's wall time. :func:`prepare_blas_pinning`, called by the
campaign runner in the driver before it forks the workers, does it once per driver process
(again only when the set of loaded shared libraries changed); a forked worker inherits what it
found, and :func:`limit_blas_threads` then only calls the setters (well under a millisecond).
A worker started another way (``spawn``, a Dask worker) finds its pools itself, as before.
"""

from __future__ import annotations

import ctypes
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext

__all__ = ["limit_blas_threads", "blas_threads", "prepare_blas_pinning", "BLAS_ENV_VARS"]

BLAS_ENV_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                 "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")
_SETTERS = ("openblas_set_num_threads", "openblas_set_num_threads64_",
            "scipy_openblas_set_num_threads", "scipy_openblas_set_num_threads64_")
_KEEP: list = []  # threadpoolctl limiters stay alive for the life of the worker


def _openblas_libraries() -> list[str]:
    """Paths of the OpenBLAS shared libraries mapped into this process (Linux)."""
    try:
        with open("/proc/self/maps") as fh:  # ~700 lines: test each before the regex
            lines = [ln for ln in fh if "openblas" in ln]
    except OSError:
        return []
    return sorted({m for ln in lines for m in _OPENBLAS_PATH.findall(ln)})


_OPENBLAS_PATH = re.compile(r"(/\S*openblas\S*\.so\S*)")


class _PhdrInfo(ctypes.Structure):
    """The first two fields of glibc's ``struct dl_phdr_info``."""

    _fields_ = [("dlpi_addr", ctypes.c_void_p), ("dlpi_name", ctypes.c_char_p)]


_PHDR_CALLBACK = ctypes.CFUNCTYPE(ctypes.c_int, ctypes.POINTER(_PhdrInfo), ctypes.c_size_t,
                                  ctypes.c_void_p)
_ITERATE: list = []  # [dl_iterate_phdr or None], looked up once


def _loaded_objects() -> tuple[int, ...] | None:
    """Load addresses of the shared objects mapped into this process (``dl_iterate_phdr``,
    ~0.2 ms), or None where the C library does not offer it: the key under which
    :func:`_found_pools` caches what it found."""
    if not _ITERATE:
        try:
            _ITERATE.append(ctypes.CDLL(None).dl_iterate_phdr)
        except (OSError, AttributeError):  # pragma: no cover - not glibc/musl
            _ITERATE.append(None)
    iterate = _ITERATE[0]
    if iterate is None:  # pragma: no cover - not glibc/musl
        return None
    seen: list[int] = []

    def visit(info, size, data) -> int:
        seen.append(info.contents.dlpi_addr or 0)
        return 0

    iterate(_PHDR_CALLBACK(visit), None)
    return tuple(seen)


_FOUND: list = []  # [(loaded objects, threadpoolctl controller or None, OpenBLAS pools)]


def _found_pools() -> tuple[object | None, list[tuple[str, object, object]]]:
    """``(threadpoolctl controller or None, OpenBLAS pools)`` of this process: cached while
    the loaded shared objects stay the same (a forked child inherits the cache of its parent
    and the same libraries), found again otherwise."""
    key = _loaded_objects()
    if key is not None and _FOUND and _FOUND[0][0] == key:
        return _FOUND[0][1], _FOUND[0][2]
    try:
        from threadpoolctl import ThreadpoolController
    except ImportError:  # pragma: no cover - a dependency of hmas
        controller = None
    else:
        controller = ThreadpoolController()
    pools = _openblas_pools()
    if key is not None:
        _FOUND[:] = [(_loaded_objects(), controller, pools)]
    return controller, pools


def prepare_blas_pinning() -> None:
    """Find this process's BLAS pools now, so that worker processes forked from it pin them
    quickly.

    Called by the campaign runner in the driver before it starts a local process pool: a
    forked worker inherits what was found and its :func:`limit_blas_threads` only calls the
    setters. Cached while the loaded shared libraries stay the same (a library loaded later,
    in the driver or in the worker, is found by the next call). Changes no thread count.
    """
    _found_pools()


def limit_blas_threads(n: int = 1) -> list[str]:
    """Set ``n`` BLAS threads for this process, now and for libraries loaded later.

    Parameters
    ----------
    n : int
        Threads per BLAS pool (>= 1).

    Returns
    -------
    list of str
        What was pinned: ``"threadpoolctl"`` (when installed) and the paths of the OpenBLAS
        libraries whose setter was called (empty when only the environment could be set).
    """
    n = max(int(n), 1)
    for var in BLAS_ENV_VARS:
        os.environ[var] = str(n)
    controller, pools = _found_pools()
    done = set()
    for path, set_, get in pools:  # each mapped OpenBLAS directly (vendored copies too)
        _pin_openblas(_DLLS.get(path), set_, get, n)
        done.add(os.path.realpath(path))
    if controller is not None:  # every other pool threadpoolctl knows (OpenMP, MKL, BLIS)
        others = set()
        for lc in controller.lib_controllers:
            if lc.internal_api != "openblas":
                others.add(lc.internal_api)
            elif os.path.realpath(lc.filepath) not in done:  # e.g. a system libblas.so.3
                _pin_openblas(getattr(lc, "dynlib", None), lc.set_num_threads,
                              lc.get_num_threads, n)
        if others:
            _KEEP.append(controller.select(internal_api=sorted(others)).limit(limits=n))
    pinned = ["threadpoolctl"] if controller is not None else []
    return pinned + [path for path, _, _ in pools]


def _pin_openblas(dll: ctypes.CDLL | None, setter, getter, n: int) -> None:
    """Set one OpenBLAS library to ``n`` threads, without restarting a thread pool for it.

    After a ``fork`` the child's OpenBLAS thread pool is down, and
    ``openblas_set_num_threads`` first starts it again (one thread per extra core) before it
    stores the count. Those new threads spin-wait about 0.1 s (``OPENBLAS_THREAD_TIMEOUT``)
    on the cores the campaign's workers compute on: measured on the build machine, a 70 ms
    pure-Python run in each of two forked processes took about twice as long after that call.
    So nothing is done when the count is already ``n``; when it must go down and the pool is
    down (``blas_server_avail == 0``), the count is written where the setter stores it
    (``blas_cpu_number``: a pool that is down is only started again by a call that wants more
    than one thread) and read back through the getter; in every other case, or if a symbol
    is missing or the read-back differs, the library's own setter is called.
    """
    current = int(getter())
    if current == n:
        return
    if dll is not None and n < current:
        try:
            avail = ctypes.c_int.in_dll(dll, "blas_server_avail")
            count = ctypes.c_int.in_dll(dll, "blas_cpu_number")
        except (ValueError, TypeError):  # not exported by this build
            avail = count = None
        if avail is not None and count is not None and avail.value == 0:
            count.value = n
            if int(getter()) == n:
                return
    setter(n)


def _threadpoolctl_limits(n: int):
    """``threadpoolctl.threadpool_limits(n)`` (applied now, restored on exit), or None
    without threadpoolctl."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return None
    return threadpool_limits(limits=n)


_DLLS: dict[str, ctypes.CDLL] = {}  # path -> the library opened by _openblas_pools


def _openblas_pools() -> list[tuple[str, object, object]]:
    """``(path, setter, getter)`` of every mapped OpenBLAS library that exports both."""
    pools = []
    for path in _openblas_libraries():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
        _DLLS[path] = lib
        for name in _SETTERS:
            setter = getattr(lib, name, None)
            getter = getattr(lib, name.replace("set_num", "get_num"), None)
            if setter is not None and getter is not None:
                setter.argtypes = [ctypes.c_int]
                pools.append((path, setter, getter))
                break
    return pools


@contextmanager
def blas_threads(n: int = 1) -> Iterator[None]:
    """Run the block with ``n`` BLAS threads, then restore the previous counts (this process
    only; ``threadpoolctl`` when installed, the setters of each mapped OpenBLAS, and the
    environment variables for a BLAS library first loaded inside the block)."""
    n = max(int(n), 1)
    env = {var: os.environ.get(var) for var in BLAS_ENV_VARS}
    os.environ.update({var: str(n) for var in BLAS_ENV_VARS})  # libraries loaded inside
    pools = _openblas_pools()
    before = [int(get()) for _, _, get in pools]
    with _threadpoolctl_limits(n) or nullcontext():
        for _, set_, _ in pools:
            set_(n)
        try:
            yield
        finally:
            for (_, set_, _), k in zip(pools, before):
                set_(k)
            known = {path for path, _, _ in pools}
            for path, set_, _ in _openblas_pools():  # loaded inside: OpenBLAS's own default
                if path not in known and env["OPENBLAS_NUM_THREADS"] is None:
                    set_(os.cpu_count() or 1)
            for var, value in env.items():
                if value is None:
                    os.environ.pop(var, None)
                else:
                    os.environ[var] = value
