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
"""

from __future__ import annotations

import ctypes
import os
import re
from collections.abc import Iterator
from contextlib import contextmanager, nullcontext
from pathlib import Path

__all__ = ["limit_blas_threads", "blas_threads", "BLAS_ENV_VARS"]

BLAS_ENV_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS",
                 "BLIS_NUM_THREADS", "VECLIB_MAXIMUM_THREADS", "NUMEXPR_NUM_THREADS")
_SETTERS = ("openblas_set_num_threads", "openblas_set_num_threads64_",
            "scipy_openblas_set_num_threads", "scipy_openblas_set_num_threads64_")
_KEEP: list = []  # threadpoolctl limiters stay alive for the life of the worker


def _openblas_libraries() -> list[str]:
    """Paths of the OpenBLAS shared libraries mapped into this process (Linux)."""
    try:
        maps = Path("/proc/self/maps").read_text()
    except OSError:
        return []
    return sorted(set(re.findall(r"(/\S*openblas\S*\.so\S*)", maps)))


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
    limiter = _threadpoolctl_limits(n)
    if limiter is not None:  # every pool threadpoolctl knows (OpenMP, MKL, BLIS, OpenBLAS)
        _KEEP.append(limiter)
    pools = _openblas_pools()  # and each mapped OpenBLAS directly (vendored copies too)
    for _, set_, _ in pools:
        set_(n)
    pinned = ["threadpoolctl"] if limiter is not None else []
    return pinned + [path for path, _, _ in pools]


def _threadpoolctl_limits(n: int):
    """``threadpoolctl.threadpool_limits(n)`` (applied now, restored on exit), or None
    without threadpoolctl."""
    try:
        from threadpoolctl import threadpool_limits
    except ImportError:
        return None
    return threadpool_limits(limits=n)


def _openblas_pools() -> list[tuple[str, object, object]]:
    """``(path, setter, getter)`` of every mapped OpenBLAS library that exports both."""
    pools = []
    for path in _openblas_libraries():
        try:
            lib = ctypes.CDLL(path)
        except OSError:
            continue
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
