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

:func:`native_batch_function` puts the compiled functions of many worlds behind one
``ctypes`` call (:class:`NativeBatchFunction`, a small C loop built once): the inputs and
outputs are rows of 2-D arrays (e.g. the plant step of B tilting worlds on a (B, 41) state),
and each row goes through the very library the one-world call uses, so each world gets the
bits of its one-world call.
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

from hmas.errors import InvalidInputError

__all__ = ["NativeFunction", "NativeBatchFunction", "native_function", "native_batch_function",
           "build_library"]

_CFLAGS = ("-O1", "-fPIC", "-shared", "-ffp-contract=off", "-fno-fast-math")
_libs: dict[str, ctypes.CDLL] = {}
_loaded: dict[tuple, tuple] = {}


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


def _generated_source(fn) -> str:
    import casadi as ca

    name = fn.name()
    with tempfile.TemporaryDirectory() as tmp:
        cg = ca.CodeGenerator(f"{name}.c", {"with_header": False, "casadi_int": "long long int"})
        cg.add(fn)
        cg.generate(tmp + os.sep)
        return (Path(tmp) / f"{name}.c").read_text()


def _load(fn, cache_root: Path | str) -> tuple[ctypes.CDLL, tuple] | None:
    """The compiled library of ``fn`` and its input/output lengths, or None (see
    :func:`native_function`). Remembered per function object and cache root (the code
    generation of a large function takes a noticeable fraction of a second)."""
    if os.environ.get("HMAS_NO_NATIVE"):
        return None
    key = (id(fn), str(cache_root))
    hit = _loaded.get(key)
    if hit is not None and hit[0] is fn:
        return hit[1]
    got = _load_new(fn, cache_root)
    if got is not None:
        _loaded[key] = (fn, got)  # holds fn: its id is not reused while it is a key
    return got


def _load_new(fn, cache_root: Path | str) -> tuple[ctypes.CDLL, tuple] | None:
    shape = _dense_vectors(fn)
    if shape is None:
        return None
    lib = _library(_generated_source(fn), cache_root, fn.name())
    return None if lib is None else (lib, shape)


def _library(source: str, cache_root: Path | str, name: str) -> ctypes.CDLL | None:
    """C ``source`` compiled into ``<cache_root>/native/<name>-<hash>.so`` and loaded once
    per process, or None (no compiler, failed build)."""
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return None
    tag = hashlib.sha256((source + " ".join(_CFLAGS)).encode()).hexdigest()[:16]
    if tag not in _libs:
        try:
            _libs[tag] = ctypes.CDLL(str(build_library(source, Path(cache_root) / "native",
                                                       f"{name}-{tag}", _CFLAGS, cc)))
        except (OSError, subprocess.SubprocessError):
            return None
    return _libs[tag]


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
    got = _load(fn, cache_root)
    if got is None:
        return None
    try:
        return NativeFunction(got[0], fn.name(), *got[1])
    except AttributeError:
        return None


_ROWS_C = """
/* hmas: a compiled CasADi function (one per world) once per selected row */
typedef int (*hmas_fn)(const double**, double**, long long*, double*, int);

int hmas_rows(long long n, const long long* idx, void* const* fns, long long n_in,
              long long n_out, const double* const* base_in, const long long* stride_in,
              double* const* base_out, const long long* stride_out, long long* iw, double* w,
              const double** arg, double** res) {
  long long k, b, i;
  for (k = 0; k < n; ++k) {
    b = idx ? idx[k] : k;
    for (i = 0; i < n_in; ++i) arg[i] = base_in[i] + b * stride_in[i];
    for (i = 0; i < n_out; ++i) res[i] = base_out[i] + b * stride_out[i];
    if (((hmas_fn)fns[b])(arg, res, iw, w, 0)) return 1;
  }
  return 0;
}
"""


def _rows_library(cache_root: Path | str) -> ctypes.CDLL | None:
    """The small C loop of :class:`NativeBatchFunction` (built once into the cache)."""
    return _library(_ROWS_C, cache_root, "hmas_rows")


class NativeBatchFunction:
    """Compiled CasADi functions (one per world, or one for all) evaluated for many worlds
    in one ``ctypes`` call.

    Input ``i`` of world ``b`` is row ``b`` of a float64 array ``(B, n_in[i])`` whose rows
    are contiguous (a column slice of a wider array is fine: ``xs[:, :25]`` of a (B, 41)
    state), or a 1-D array ``(n_in[i],)`` shared by every world; output ``j`` of world ``b``
    is written to row ``b`` of an array ``(B, n_out[j])`` (same layout rules, one row per
    world). World ``b`` is evaluated by *its* function's compiled library, the very library
    :func:`native_function` loads for the one-world call, so each world gets its one-world
    bits. One object must not be called from two threads at once (shared work arrays).

    Parameters
    ----------
    rows_lib : ctypes.CDLL
        The compiled row loop.
    fn_ptrs : list of int
        Address of each world's compiled function.
    n_in, n_out : list of int
        Lengths of the inputs and outputs (the same for every world).
    sizes : tuple of int
        ``(sz_arg, sz_res, sz_iw, sz_w)``: the largest work sizes over the functions.
    """

    def __init__(self, rows_lib: ctypes.CDLL, fn_ptrs: list[int], n_in: list[int],
                 n_out: list[int], sizes: tuple[int, int, int, int]) -> None:
        self.n_in, self.n_out = list(n_in), list(n_out)
        self.B = len(fn_ptrs)
        self._fn = rows_lib.hmas_rows
        self._fn.argtypes = [c_longlong, c_void_p, c_void_p, c_longlong, c_longlong,
                             *[c_void_p] * 8]
        self._fn.restype = c_int
        self._fns = (c_void_p * self.B)(*fn_ptrs)
        self._pin = (c_void_p * max(len(n_in), 1))()
        self._pout = (c_void_p * max(len(n_out), 1))()
        self._sin = (c_longlong * max(len(n_in), 1))()
        self._sout = (c_longlong * max(len(n_out), 1))()
        self._arg = (c_void_p * max(sizes[0], len(n_in), 1))()
        self._res = (c_void_p * max(sizes[1], len(n_out), 1))()
        self._iw = np.zeros(max(sizes[2], 1), dtype=np.int64)
        self._w = np.zeros(max(sizes[3], 1))
        self._tail = (ctypes.addressof(self._fns), len(n_in), len(n_out),
                      ctypes.addressof(self._pin), ctypes.addressof(self._sin),
                      ctypes.addressof(self._pout), ctypes.addressof(self._sout),
                      self._iw.ctypes.data, self._w.ctypes.data, ctypes.addressof(self._arg),
                      ctypes.addressof(self._res))

    def _layout(self, a: np.ndarray, n: int, what: str, shared: bool) -> tuple[int, int]:
        if isinstance(a, np.ndarray) and a.dtype == np.float64:
            if shared and a.ndim == 1 and a.shape[0] == n and a.strides[0] == 8:
                return a.__array_interface__["data"][0], 0
            if (a.ndim == 2 and a.shape[0] == self.B and a.shape[1] == n and a.strides[1] == 8
                    and a.strides[0] % 8 == 0):
                return a.__array_interface__["data"][0], a.strides[0] // 8
        raise InvalidInputError(
            f"{what} must be a float64 array shaped ({self.B}, {n}) with contiguous rows"
            + (f" or ({n},) for all worlds" if shared else "") + f"; got "
            f"{getattr(a, 'dtype', type(a).__name__)} {getattr(a, 'shape', '')}")

    def __call__(self, rows: np.ndarray | None, inputs, outputs) -> None:
        """Evaluate world ``b``'s function on row ``b`` for every ``b`` of ``rows``.

        Parameters
        ----------
        rows : ndarray of int64, shape (k,), or None
            Distinct world indices in ``[0, B)``; None: every world.
        inputs, outputs : sequences of ndarray
            One array per input / output (layouts in the class docstring); outputs must not
            overlap inputs.

        Raises
        ------
        InvalidInputError
            On a wrong count, dtype, shape, row layout or row index.
        FloatingPointError
            When a compiled function reports an error.
        """
        if len(inputs) != len(self.n_in) or len(outputs) != len(self.n_out):
            raise InvalidInputError(f"need {len(self.n_in)} inputs and {len(self.n_out)} "
                                    f"outputs, got {len(inputs)} and {len(outputs)}")
        if rows is None:
            n, idx = self.B, None
        else:
            if not (isinstance(rows, np.ndarray) and rows.dtype == np.int64 and rows.ndim == 1
                    and rows.flags.c_contiguous):
                raise InvalidInputError("rows must be a contiguous 1-D int64 array or None")
            if rows.size and (rows.min() < 0 or rows.max() >= self.B):
                raise InvalidInputError(f"row indices must lie in [0, {self.B})")
            n, idx = rows.size, rows.__array_interface__["data"][0]
        for i, (a, m) in enumerate(zip(inputs, self.n_in)):
            self._pin[i], self._sin[i] = self._layout(a, m, f"input {i}", True)
        for j, (a, m) in enumerate(zip(outputs, self.n_out)):
            self._pout[j], self._sout[j] = self._layout(a, m, f"output {j}", False)
        if n and self._fn(n, idx, *self._tail):
            raise FloatingPointError("compiled CasADi function returned an error")


def native_batch_function(fns, cache_root: Path | str) -> NativeBatchFunction | None:
    """Compiled functions of ``B`` worlds behind one call (:class:`NativeBatchFunction`).

    Parameters
    ----------
    fns : sequence of casadi.Function
        World ``b``'s function (worlds may share one); all with the same input and output
        lengths, dense column vectors.
    cache_root : path
        The hmas cache root; libraries go to ``<cache_root>/native/``.

    Returns
    -------
    NativeBatchFunction or None
        ``None`` in the cases of :func:`native_function` (for any of the functions), or
        when the functions' input/output lengths differ.
    """
    fns = list(fns)
    if not fns:
        raise InvalidInputError("native_batch_function needs at least one function")
    rows_lib = _rows_library(cache_root)
    if rows_lib is None:
        return None
    loaded: dict[int, tuple] = {}
    ptrs, shape = [], None
    sizes = [0, 0, 0, 0]
    for fn in fns:
        key = id(fn)
        if key not in loaded:
            got = _load(fn, cache_root)
            if got is None or (shape is not None and got[1] != shape):
                return None
            lib, shape = got
            try:
                ptr = ctypes.cast(getattr(lib, fn.name()), c_void_p).value
            except AttributeError:
                return None
            loaded[key] = (ptr, fn)
            for i, v in enumerate((fn.sz_arg(), fn.sz_res(), fn.sz_iw(), fn.sz_w())):
                sizes[i] = max(sizes[i], int(v))
        ptrs.append(loaded[key][0])
    return NativeBatchFunction(rows_lib, ptrs, *shape, tuple(sizes))
