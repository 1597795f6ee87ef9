"""A CasADi function compiled to C and called through ``ctypes`` on preallocated buffers.

Calling a CasADi :class:`casadi.Function` from Python converts every numpy input to a ``DM``
and the result back (SWIG layers, tens of microseconds per call), and evaluates SX functions
in CasADi's virtual machine. For small functions called thousands of times per run (the
tilting plant interval, the FL model) the call overhead is most of the time. This module
generates C for the function (``casadi.CodeGenerator``), compiles it once with the system
compiler into ``<cache>/native/<name>-<hash of the C source>.so`` (a file lock guards parallel
builds) and calls the generated entry point directly on numpy buffers.

The generated code performs the operations of the expression graph in the same order as
CasADi's virtual machine, in IEEE double precision; it is compiled with ``-O1
-ffp-contract=off`` (no fused multiply-add, no fast-math), so the results are the same bits
(``tests/test_nmpc_native.py`` checks this on random inputs, the tilting golden test on whole
runs). :func:`native_function` returns ``None`` when no compiler is available, the build
fails, or an input or output is not a dense vector; callers then keep the CasADi function.
Set ``HMAS_NO_NATIVE=1`` to disable it.
"""

from __future__ import annotations

import ctypes
import fcntl
import hashlib
import os
import shutil
import subprocess
import tempfile
from ctypes import POINTER, c_double, c_int, c_longlong, c_void_p
from pathlib import Path

import numpy as np

__all__ = ["NativeFunction", "native_function", "build_library"]

_CFLAGS = ("-O1", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")
_libs: dict[str, ctypes.CDLL] = {}


class NativeFunction:
    """A compiled CasADi function with dense vector inputs and outputs.

    Calling it with one array per input (any shape with the right number of entries, copied
    into the input buffers) evaluates the function and returns the output buffers: arrays of
    shape ``(n_out[i],)`` that the next call of *this object* overwrites (copy what you keep).
    Each :func:`native_function` call returns a new object with its own buffers (the library
    is shared); one object must not be called from two threads at once.

    Parameters
    ----------
    lib : ctypes.CDLL
        The compiled library.
    name : str
        Name of the generated function.
    n_in, n_out : list of int
        Lengths of the inputs and outputs.
    """

    def __init__(self, lib: ctypes.CDLL, name: str, n_in: list[int], n_out: list[int]):
        self._lib = lib
        work = getattr(lib, f"{name}_work")
        work.argtypes = [POINTER(c_longlong)] * 4
        work.restype = c_int
        sz = [c_longlong() for _ in range(4)]
        work(*[ctypes.byref(s) for s in sz])
        self._fn = getattr(lib, name)
        self._fn.argtypes = [c_void_p, c_void_p, c_void_p, c_void_p, c_int]
        self._fn.restype = c_int
        self.inputs = [np.zeros(n) for n in n_in]
        self.outputs = [np.zeros(n) for n in n_out]
        n_arg, n_res = max(sz[0].value, len(n_in)), max(sz[1].value, len(n_out))
        self._arg = (c_void_p * n_arg)(*[a.ctypes.data for a in self.inputs])
        self._res = (c_void_p * n_res)(*[r.ctypes.data for r in self.outputs])
        self._iw = np.zeros(max(sz[2].value, 1), dtype=np.int64)
        self._w = np.zeros(max(sz[3].value, 1))
        self._ptrs = (ctypes.addressof(self._arg), ctypes.addressof(self._res),
                      self._iw.ctypes.data, self._w.ctypes.data)
        self._keep = (c_double, self._arg, self._res)

    def __call__(self, *args) -> list[np.ndarray]:
        for buf, a in zip(self.inputs, args):
            buf[:] = np.ravel(a)
        return self.call()

    def call(self) -> list[np.ndarray]:
        """Evaluate on the current contents of :attr:`inputs`; returns :attr:`outputs`."""
        if self._fn(*self._ptrs, 0):
            raise FloatingPointError("compiled CasADi function returned an error")
        return self.outputs


def _dense_vectors(fn) -> tuple[list[int], list[int]] | None:
    sp_in = [fn.sparsity_in(i) for i in range(fn.n_in())]
    sp_out = [fn.sparsity_out(i) for i in range(fn.n_out())]
    if not all(s.is_dense() and s.size2() == 1 for s in sp_in + sp_out):
        return None
    return [s.size1() for s in sp_in], [s.size1() for s in sp_out]


def build_library(source: str, folder: Path, stem: str, flags: tuple[str, ...],
                  cc: str) -> Path:
    """``<folder>/<stem>.so`` compiled from C ``source`` unless it exists (a file lock makes
    parallel builders wait for one build; an atomic rename publishes it).

    Raises
    ------
    OSError, subprocess.SubprocessError
        When the folder cannot be written or the compiler fails.
    """
    lib = folder / f"{stem}.so"
    folder.mkdir(parents=True, exist_ok=True)
    with open(folder / f"{stem}.lock", "w") as lock:
        fcntl.flock(lock, fcntl.LOCK_EX)
        try:
            if not lib.is_file():
                src = folder / f"{stem}.{os.getpid()}.c"
                src.write_text(source)
                out = folder / f"{stem}.{os.getpid()}.so"
                try:
                    subprocess.run([cc, *flags, str(src), "-o", str(out)], check=True,
                                   capture_output=True, timeout=600)
                    os.replace(out, lib)
                finally:
                    src.unlink(missing_ok=True)
        finally:
            fcntl.flock(lock, fcntl.LOCK_UN)
    return lib


def native_function(fn, cache_root: Path | str) -> NativeFunction | None:
    """``fn`` compiled to C and loaded (one library per distinct generated source).

    Parameters
    ----------
    fn : casadi.Function
        A function whose inputs and outputs are dense column vectors.
    cache_root : path
        The hmas cache root; libraries go to ``<cache_root>/native/``.

    Returns
    -------
    NativeFunction or None
        ``None`` when ``HMAS_NO_NATIVE`` is set, there is no C compiler, the function has a
        non-vector or sparse input/output, or the build fails.
    """
    if os.environ.get("HMAS_NO_NATIVE"):
        return None
    shape = _dense_vectors(fn)
    cc = shutil.which("gcc") or shutil.which("cc")
    if shape is None or cc is None:
        return None
    import casadi as ca

    name = fn.name()
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False, "casadi_int": "long long int"})
        cg.add(fn)
        cg.generate(tmp + os.sep)
        source = (Path(tmp) / f"{name}.c").read_text()
    tag = hashlib.sha256((source + " ".join(_CFLAGS)).encode()).hexdigest()[:16]
    if tag in _libs:
        return NativeFunction(_libs[tag], name, *shape)
    try:
        dll = ctypes.CDLL(str(build_library(source, Path(cache_root) / "native",
                                            f"{name}-{tag}", _CFLAGS, cc)))
        nf = NativeFunction(dll, name, *shape)
    except (OSError, subprocess.SubprocessError, AttributeError):
        return None
    _libs[tag] = dll
    return nf
