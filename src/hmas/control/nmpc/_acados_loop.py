"""One C call per acados RTI step: the per-stage setters, the solve and the getters in a loop.

acados' C interface sets one stage at a time (``ocp_nlp_cost_model_set(..., stage, "yref",
...)``); from Python that is one ctypes call per stage and field, ~5 N calls per step (about
300 at N = 50, each a few microseconds: measured as a third of the landing step). This
module compiles a tiny generic C function (no acados headers needed: it receives the
acados entry points as function pointers) that does the whole sequence

    x0 -> lbx/ubx(0); yref(0..N-1), yref_e(N); parameters(0..N); guess x(0..N), u(0..N-1);
    solve; solution x(0..N), u(0..N-1)

so a step is a single foreign call. The library is compiled once with the system compiler
into ``<cache>/acados/_hmas_rti_loop-<hash of the source>.so`` (a file lock guards parallel
builds) and loaded with ``ctypes``. :func:`load_rti_loop` returns ``None`` when it cannot be
compiled; the caller then uses the per-stage Python path (same results, slower).
"""

from __future__ import annotations

import ctypes
import hashlib
import shutil
import subprocess
from ctypes import c_int, c_void_p
from pathlib import Path

from hmas.control.nmpc.native import build_library

__all__ = ["RTI_LOOP_SOURCE", "load_rti_loop"]

#: The C source of the loop (generic: every acados function arrives as a pointer).
RTI_LOOP_SOURCE = r"""
typedef int (*model_set_t)(void *, void *, void *, int, const char *, void *);
typedef void (*out_io_t)(void *, void *, void *, int, const char *, void *);
typedef int (*upd_p_t)(void *, int, double *, int);
typedef int (*solve_t)(void *);

/* fn: cons_set, cost_set, out_set, out_get, update_params, solve
   ctx: config, dims, nlp_in, nlp_out, capsule
   dim: N, nx, nu, ny, ny_e, np
   X (N+1)*nx and U N*nu are row-major: the guess on entry, the solution on return. */
int hmas_rti_step(void **fn, void **ctx, const int *dim, double *x0, double *yref,
                  double *yref_e, double *P, double *X, double *U)
{
    model_set_t cons = (model_set_t) fn[0], cost = (model_set_t) fn[1];
    out_io_t oset = (out_io_t) fn[2], oget = (out_io_t) fn[3];
    upd_p_t upd = (upd_p_t) fn[4];
    solve_t solve = (solve_t) fn[5];
    void *cfg = ctx[0], *dims = ctx[1], *in = ctx[2], *out = ctx[3], *cap = ctx[4];
    int N = dim[0], nx = dim[1], nu = dim[2], ny = dim[3], np = dim[5];
    int k, status;
    (void) dim[4];
    cons(cfg, dims, in, 0, "lbx", x0);
    cons(cfg, dims, in, 0, "ubx", x0);
    for (k = 0; k < N; k++)
        cost(cfg, dims, in, k, "yref", yref + k * ny);
    cost(cfg, dims, in, N, "yref", yref_e);
    if (np > 0)
        for (k = 0; k <= N; k++)
            upd(cap, k, P + k * np, np);
    for (k = 0; k <= N; k++)
        oset(cfg, dims, out, k, "x", X + k * nx);
    for (k = 0; k < N; k++)
        oset(cfg, dims, out, k, "u", U + k * nu);
    status = solve(cap);
    for (k = 0; k <= N; k++)
        oget(cfg, dims, out, k, "x", X + k * nx);
    for (k = 0; k < N; k++)
        oget(cfg, dims, out, k, "u", U + k * nu);
    return status;
}
"""

_loaded: dict[str, object] = {}


def load_rti_loop(cache_root: Path):
    """The compiled ``hmas_rti_step`` (a ctypes function), or ``None`` if it cannot be built.

    Parameters
    ----------
    cache_root : Path
        The hmas cache root; the library goes to ``<cache_root>/acados/``.
    """
    tag = hashlib.sha256(RTI_LOOP_SOURCE.encode()).hexdigest()[:12]
    if tag in _loaded:
        return _loaded[tag]
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return None
    try:
        lib = build_library(RTI_LOOP_SOURCE, Path(cache_root) / "acados",
                            f"_hmas_rti_loop-{tag}", ("-O2", "-fPIC", "-shared"), cc)
        fn = ctypes.CDLL(str(lib)).hmas_rti_step
    except (OSError, subprocess.SubprocessError, AttributeError):
        return None
    fn.argtypes = [c_void_p] * 9
    fn.restype = c_int
    _loaded[tag] = fn
    return fn
