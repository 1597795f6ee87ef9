"""One C call per acados RTI step: the per-stage setters, the solve and the getters in a loop.

acados' C interface sets one stage at a time (``ocp_nlp_cost_model_set(..., stage, "yref",
...)``); from Python that is one ctypes call per stage and field, ~5 N calls per step (about
300 at N = 50, each a few microseconds: measured as a third of the landing step). This
module compiles a tiny generic C function (no acados headers needed: it receives the
acados entry points as function pointers) that does the whole sequence

    x0 -> lbx/ubx(0); yref(0..N-1), yref_e(N); parameters(0..N); guess x(0..N), u(0..N-1);
    solve; solution x(0..N), u(0..N-1); the QP iterations (``qp_iter``)

so a step is a single foreign call, with one argument block whose addresses are fixed when
the solver is built (no per-call argument conversion). The library is compiled once with the
system compiler into ``<cache>/acados/_hmas_rti_loop-<hash of the source>.so`` (a file lock
guards parallel builds) and loaded with ``ctypes``. :func:`load_rti_loop` returns ``None``
when it cannot be compiled; the caller then uses the per-stage Python path (same results,
slower).

The second library here, :func:`load_pcond_skip`, removes a copy inside acados' QP step.
hmas always solves the QP with ``PARTIAL_CONDENSING_HPIPM`` and ``qp_solver_cond_N = N``,
i.e. with partial condensing into blocks of one stage: acados 0.2.2 still runs HPIPM's
``d_part_cond_qp_cond`` on every step, which then only copies the (x0-reduced) QP stage by
stage into a second QP of the same dimensions, and ``d_part_cond_qp_expand_sol`` copies the
solution back (0.13-0.17 ms of the tilting N = 30 step). ``hmas_skip_pcond`` points the
solver's condensing hooks at two functions that keep the equality reduction
(``d_ocp_qp_reduce_eq_dof`` / ``d_ocp_qp_restore_eq_dof``, x0 eliminated exactly as before)
and hand HPIPM the reduced QP itself. HPIPM then solves the same numbers, so the iterates are
the same bits (``tests/test_nmpc_acados.py`` compares closed loops bitwise). It is compiled
against the installed acados headers (struct layouts of exactly that build) and only acts
when everything it relies on is as expected: ``SQP_RTI``, partial condensing with
``N2 = N``, the HPIPM OCP solver, the reduced and the condensed QP of identical dimensions;
otherwise it returns a negative code and leaves the solver untouched.
"""

from __future__ import annotations

import ctypes
import hashlib
import shutil
import subprocess
from ctypes import c_int, c_void_p
from pathlib import Path

from hmas.control.nmpc.native import build_library

__all__ = ["RTI_LOOP_SOURCE", "PCOND_SKIP_SOURCE", "VERIFIED_ACADOS", "load_rti_loop",
           "load_pcond_skip"]

#: The ``comma-deps-acados`` versions :data:`PCOND_SKIP_SOURCE` was checked against (the
#: bypass relies on what that acados' condensing functions do, not only on their names and
#: struct layouts, which the compile and the run-time checks cover). Any other version, or an
#: acados whose version cannot be read, keeps acados' own path: :func:`load_pcond_skip`
#: returns ``None``.
VERIFIED_ACADOS = ("0.2.2.post92",)

#: The C source of the loop (generic: every acados function arrives as a pointer).
RTI_LOOP_SOURCE = r"""
typedef int (*model_set_t)(void *, void *, void *, int, const char *, void *);
typedef void (*out_io_t)(void *, void *, void *, int, const char *, void *);
typedef int (*upd_p_t)(void *, int, double *, int);
typedef int (*solve_t)(void *);
typedef void (*nlp_get_t)(void *, void *, const char *, void *);

/* One argument block, filled once by the caller (every entry is fixed for a solver):
   fn:  cons_set, cost_set, out_set, out_get, update_params, solve, nlp_get
   ctx: config, dims, nlp_in, nlp_out, capsule, nlp_solver
   dim: N, nx, nu, ny, ny_e, np
   buf: x0, yref, yref_e, P, X, U (double *), qp_iter (int *, set on return)
   X (N+1)*nx and U N*nu are row-major: the guess on entry, the solution on return. */
int hmas_rti_step(void **fn, void **ctx, const int *dim, void **buf)
{
    model_set_t cons = (model_set_t) fn[0], cost = (model_set_t) fn[1];
    out_io_t oset = (out_io_t) fn[2], oget = (out_io_t) fn[3];
    upd_p_t upd = (upd_p_t) fn[4];
    solve_t solve = (solve_t) fn[5];
    nlp_get_t nget = (nlp_get_t) fn[6];
    void *cfg = ctx[0], *dims = ctx[1], *in = ctx[2], *out = ctx[3], *cap = ctx[4];
    int N = dim[0], nx = dim[1], nu = dim[2], ny = dim[3], np = dim[5];
    double *x0 = buf[0], *yref = buf[1], *yref_e = buf[2], *P = buf[3], *X = buf[4];
    double *U = buf[5];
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
    nget(cfg, ctx[5], "qp_iter", buf[6]);
    return status;
}
"""

_loaded: dict[tuple[str, str], object] = {}


def load_rti_loop(cache_root: Path):
    """The compiled ``hmas_rti_step`` (a ctypes function), or ``None`` if it cannot be built.

    Parameters
    ----------
    cache_root : Path
        The hmas cache root; the library goes to ``<cache_root>/acados/``.
    """
    return _load(RTI_LOOP_SOURCE, RTI_LOOP_SOURCE, Path(cache_root), "_hmas_rti_loop",
                 ("-O2", "-fPIC", "-shared"), "hmas_rti_step", 4)


def _load(source: str, key: str, cache_root: Path, stem: str, flags: tuple[str, ...],
          symbol: str, nargs: int):
    """Compile ``source`` once into ``<cache_root>/acados/<stem>-<hash of key>.so`` and return
    its function ``symbol`` (``nargs`` pointer arguments, ``int`` result), or ``None``."""
    tag = hashlib.sha256(key.encode()).hexdigest()[:12]
    if (tag, symbol) in _loaded:
        return _loaded[tag, symbol]
    cc = shutil.which("gcc") or shutil.which("cc")
    if cc is None:
        return None
    try:
        lib = build_library(source, cache_root / "acados", f"{stem}-{tag}", flags, cc)
        fn = getattr(ctypes.CDLL(str(lib)), symbol)
    except (OSError, subprocess.SubprocessError, AttributeError):
        return None
    fn.argtypes = [c_void_p] * nargs
    fn.restype = c_int
    _loaded[tag, symbol] = fn
    return fn


#: The C source of the partial-condensing bypass (needs the acados, BLASFEO and HPIPM
#: headers of the installed acados; compiled with the definitions acados was built with).
PCOND_SKIP_SOURCE = r"""
#include <stddef.h>
#include "acados/ocp_nlp/ocp_nlp_common.h"
#include "acados/ocp_nlp/ocp_nlp_sqp_rti.h"
#include "acados/ocp_qp/ocp_qp_xcond_solver.h"
#include "acados/ocp_qp/ocp_qp_partial_condensing.h"
#include "acados/ocp_qp/ocp_qp_hpipm.h"
#include "acados/utils/timing.h"
#include "acados_c/ocp_nlp_interface.h"
#include "hpipm_d_ocp_qp_red.h"

/* condensing hook: only the equality reduction (x0), into red_qp == the QP HPIPM solves */
static int hmas_reduce_only(void *qp_in, void *red_qp, void *opts_, void *mem_, void *work)
{
    ocp_qp_partial_condensing_opts *opts = opts_;
    ocp_qp_partial_condensing_memory *mem = mem_;
    acados_timer timer;
    (void) work;
    mem->ptr_qp_in = qp_in;
    mem->ptr_pcond_qp_in = red_qp;
    acados_tic(&timer);
    d_ocp_qp_reduce_eq_dof(qp_in, red_qp, opts->hpipm_red_opts, mem->hpipm_red_work);
    mem->time_qp_xcond = acados_toc(&timer);
    return 0;
}

/* expansion hook: restore x0 (and its multipliers) from HPIPM's solution of red_qp */
static int hmas_restore_only(void *red_sol, void *qp_out, void *opts_, void *mem_, void *work)
{
    ocp_qp_partial_condensing_opts *opts = opts_;
    ocp_qp_partial_condensing_memory *mem = mem_;
    acados_timer timer;
    (void) work;
    acados_tic(&timer);
    d_ocp_qp_restore_eq_dof(mem->ptr_qp_in, red_sol, qp_out, opts->hpipm_red_opts,
                            mem->hpipm_red_work);
    mem->time_qp_xcond += acados_toc(&timer);
    return 0;
}

static int same_dims(const struct d_ocp_qp_dim *a, const struct d_ocp_qp_dim *b)
{
    int k;
    if (a->N != b->N)
        return 0;
    for (k = 0; k <= a->N; k++)
        if (a->nx[k] != b->nx[k] || a->nu[k] != b->nu[k] || a->nb[k] != b->nb[k]
            || a->nbx[k] != b->nbx[k] || a->nbu[k] != b->nbu[k] || a->ng[k] != b->ng[k]
            || a->ns[k] != b->ns[k] || a->nsbx[k] != b->nsbx[k] || a->nsbu[k] != b->nsbu[k]
            || a->nsg[k] != b->nsg[k] || a->nbxe[k] != b->nbxe[k]
            || a->nbue[k] != b->nbue[k] || a->nge[k] != b->nge[k])
            return 0;
    return 1;
}

/* 1: installed (or already installed); < 0: a precondition failed, nothing changed */
int hmas_skip_pcond(void *solver_)
{
    ocp_nlp_solver *solver = solver_;
    ocp_nlp_config *config = solver->config;
    ocp_qp_xcond_solver_config *xs = config->qp_solver;
    ocp_qp_xcond_config *xc = xs->xcond;
    ocp_nlp_sqp_rti_memory *rm;
    ocp_nlp_sqp_rti_opts *ro;
    ocp_qp_xcond_solver_memory *xm;
    ocp_qp_partial_condensing_opts *po;
    ocp_qp_partial_condensing_memory *pm;
    if (xc->condensing == &hmas_reduce_only)
        return 1;
    if (config->evaluate != &ocp_nlp_sqp_rti)
        return -1;
    if (xc->condensing != &ocp_qp_partial_condensing || xc->expansion != &ocp_qp_partial_expansion)
        return -2;
    if (xs->qp_solver->evaluate != &ocp_qp_hpipm)
        return -3;
    rm = solver->mem;
    ro = solver->opts;
    xm = rm->nlp_mem->qp_solver_mem;
    po = ro->nlp_opts->qp_solver_opts->xcond_opts;
    pm = xm->xcond_memory;
    if (po->N2 != pm->red_qp->dim->N || po->N2 != po->N2_bkp)
        return -4;
    if (!same_dims(pm->red_qp->dim, pm->pcond_qp_in->dim))
        return -5;
    if (xm->xcond_qp_in != pm->pcond_qp_in || xm->xcond_qp_out != pm->pcond_qp_out
        || pm->red_sol->misc == NULL || pm->qp_out_info != pm->pcond_qp_out->misc)
        return -6;
    xm->xcond_qp_in = pm->red_qp;
    xm->xcond_qp_out = pm->red_sol;
    pm->qp_out_info = (qp_info *) pm->red_sol->misc;
    xc->condensing = &hmas_reduce_only;
    xc->expansion = &hmas_restore_only;
    return 1;
}
"""
#: acados' own compile definitions (``INTERFACE_COMPILE_DEFINITIONS`` of its CMake target):
#: ``MEASURE_TIMINGS`` changes the size of ``acados_timer``, so they must match the build
_ACADOS_DEFINES = ("-DACADOS_WITH_QPOASES", "-DUSE_ACADOS_TYPES", "-DMEASURE_TIMINGS")


def _acados_defines(install: Path) -> tuple[str, ...] | None:
    """The definitions of the installed acados build (``None`` if they cannot be read or
    differ from the three this bypass was written for)."""
    import re

    try:
        text = (install / "cmake" / "acadosTargets.cmake").read_text()
    except OSError:
        return None
    m = re.search(r'INTERFACE_COMPILE_DEFINITIONS "([^"]*)"', text)
    if m is None:
        return None
    found = tuple(sorted("-D" + d for d in m.group(1).split(";") if d))
    return found if found == tuple(sorted(_ACADOS_DEFINES)) else None


def load_pcond_skip(cache_root: Path, install: Path, version: str,
                    symbol: str = "hmas_skip_pcond"):
    """A function of the library compiled from :data:`PCOND_SKIP_SOURCE` against the
    installed acados (a ctypes function taking acados' ``nlp_solver`` pointer and returning
    1 when it acted), or ``None`` if it cannot be built for this acados.

    Parameters
    ----------
    cache_root : Path
        The hmas cache root; the library goes to ``<cache_root>/acados/``.
    install : Path
        acados' install folder (``include/`` and ``cmake/`` are read).
    version : str
        The installed acados version; part of the library's name. Only the versions in
        :data:`VERIFIED_ACADOS` get the library (``None`` for any other).
    symbol : str
        ``"hmas_skip_pcond"`` (the partial-condensing bypass).
    """
    if version not in VERIFIED_ACADOS:
        return None
    defines = _acados_defines(Path(install))
    if defines is None:
        return None
    inc = Path(install) / "include"
    key = PCOND_SKIP_SOURCE + version + str(inc) + " ".join(defines)
    flags = ("-O2", "-fPIC", "-shared", *defines, f"-I{inc}",
             f"-I{inc / 'blasfeo' / 'include'}", f"-I{inc / 'hpipm' / 'include'}")
    return _load(PCOND_SKIP_SOURCE, key, Path(cache_root), "_hmas_pcond_skip", flags,
                 symbol, 1)
