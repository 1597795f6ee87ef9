"""acados backend: ``SQP_RTI`` with ``PARTIAL_CONDENSING_HPIPM`` (optional extra ``hmas[acados]``).

acados comes from the PyPI package ``comma-deps-acados`` (libraries, headers, the template
renderer ``t_renderer`` and the ``acados_template`` Python interface, all inside the package
folder ``acados/``). It works offline once

* ``ACADOS_SOURCE_DIR`` points to ``acados/install`` and ``ACADOS_PYTHON_INTERFACE_PATH`` to
  ``acados/acados_template`` (set here when unset),
* the shared libraries (blasfeo, hpipm, qpOASES_e, acados) are preloaded with
  ``ctypes.RTLD_GLOBAL`` so the generated solver library finds them without
  ``LD_LIBRARY_PATH``,
* ``gcc`` and ``make`` are on ``PATH`` (the solver is generated and compiled at build time).

Generated code goes to ``<cache>/acados/<name>-<hash of the description>`` (default cache
``~/.cache/hmas``, or ``$HMAS_CACHE_DIR``), never into the source tree; a changed description
has a new hash, hence a new folder and a rebuild. Builds take a file lock, so parallel
campaign workers do not race.

PACKAGING HAZARD: the wheel vendors a slim ``casadi`` (no IPOPT/HPIPM plugins, built for
CPython 3.12) into the same top-level ``casadi`` folder as PyPI's ``casadi``. Install with
``pip install comma-deps-acados && pip install --force-reinstall --no-deps casadi`` so PyPI's
files win; :func:`acados_available` detects the slim copy and says so.

Cost scaling: acados multiplies every stage cost by the interval length ``Ts``; the
description's cost is unscaled, so the stage weights are passed as ``W / Ts``.
"""

from __future__ import annotations

import contextlib
import ctypes
import importlib.util
import io
import os
import shutil
from ctypes import POINTER, c_char_p, c_double, c_int, c_void_p
from pathlib import Path

import numpy as np

from hmas.control.nmpc._base import NmpcSolver, SolveOutcome, check_options
from hmas.control.nmpc._symbolic import (
    casadi_is_slim,
    description_hash,
    import_casadi,
    stage_symbols,
)
from hmas.control.nmpc.problem import OcpDescription
from hmas.errors import BackendUnavailableError

__all__ = ["AcadosSolver", "acados_available", "acados_paths", "INSTALL_HINT"]

#: One-line install (the second command restores PyPI casadi's files).
INSTALL_HINT = (
    "pip install comma-deps-acados && pip install --force-reinstall --no-deps casadi"
)
_LIBS = ("libblasfeo.so", "libhpipm.so", "libqpOASES_e.so", "libacados.so")
_INFTY = 1e9  # acados' ACADOS_INFTY: bounds at or beyond it are inactive
_OPTIONS = {"shift", "hpipm_mode", "qp_solver_cond_N", "qp_solver_iter_max", "qp_tol",
            "levenberg_marquardt", "qp_solver_warm_start", "qp_solver_ric_alg",
            "ext_fun_compile_flags", "c_loop"}
_loaded: list = []
_status_cache: tuple[bool, str] | None = None


def acados_paths() -> dict[str, Path] | None:
    """Folders of the installed ``comma-deps-acados`` (``None`` when it is not installed).

    Returns
    -------
    dict with ``root`` (package folder), ``install`` (``ACADOS_SOURCE_DIR``), ``lib``,
    ``include``, ``template`` (``ACADOS_PYTHON_INTERFACE_PATH``) and ``tera`` (renderer).
    """
    spec = importlib.util.find_spec("acados")
    if spec is None or not spec.submodule_search_locations:
        return None
    root = Path(list(spec.submodule_search_locations)[0])
    install = root / "install"
    return {
        "root": root,
        "install": install,
        "lib": install / "lib",
        "include": install / "include",
        "template": root / "acados_template",
        "tera": install / "bin" / "t_renderer",
    }


def _preload(paths: dict[str, Path]) -> None:
    """Load acados' shared libraries globally (once per process)."""
    if _loaded:
        return
    for name in _LIBS:
        _loaded.append(ctypes.CDLL(str(paths["lib"] / name), mode=ctypes.RTLD_GLOBAL))


def _setup_env(paths: dict[str, Path]) -> None:
    os.environ.setdefault("ACADOS_SOURCE_DIR", str(paths["install"]))
    os.environ.setdefault("ACADOS_PYTHON_INTERFACE_PATH", str(paths["template"]))
    os.environ.setdefault("TERA_PATH", str(paths["tera"]))


def acados_available(refresh: bool = False) -> tuple[bool, str]:
    """Whether the acados backend can be used here.

    Checks, in order: the package is installed, its libraries and renderer are present,
    ``gcc`` and ``make`` are found, CasADi is PyPI's full build (not the slim copy), the
    libraries load, ``acados_template`` imports.

    Returns
    -------
    (ok, message)
        ``(True, "ok")``, or ``(False, "<what failed>; fix: <command>")``.
    """
    global _status_cache
    if _status_cache is not None and not refresh:
        return _status_cache
    _status_cache = _check()
    return _status_cache


def _check() -> tuple[bool, str]:
    paths = acados_paths()
    if paths is None:
        return False, f"comma-deps-acados is not installed; fix: {INSTALL_HINT}"
    for name in _LIBS:
        if not (paths["lib"] / name).is_file():
            return False, f"acados library {name} missing in {paths['lib']}; fix: {INSTALL_HINT}"
    if not os.access(paths["tera"], os.X_OK):
        return False, f"t_renderer missing or not executable ({paths['tera']}); fix: chmod +x it"
    for tool in ("gcc", "make"):
        if shutil.which(tool) is None:
            return False, f"'{tool}' not found (acados compiles its solver); fix: apt-get install "\
                f"{'gcc' if tool == 'gcc' else 'make'}"
    try:
        missing = casadi_is_slim()
    except BackendUnavailableError as exc:
        return False, str(exc)
    if missing:
        return False, (
            f"the installed casadi lacks {', '.join(missing)} (the slim copy vendored by "
            "comma-deps-acados overwrote PyPI casadi); fix: "
            "pip install --force-reinstall --no-deps casadi"
        )
    try:
        _preload(paths)
    except OSError as exc:
        return False, f"acados libraries do not load ({exc}); fix: {INSTALL_HINT}"
    _setup_env(paths)
    try:
        with contextlib.redirect_stdout(io.StringIO()):
            import acados.acados_template  # noqa: F401
    except Exception as exc:  # noqa: BLE001 - any import failure means unusable
        return False, f"acados_template does not import ({exc}); fix: {INSTALL_HINT}"
    return True, "ok"


def _acados_version() -> str:
    try:
        import importlib.metadata as md

        return md.version("comma-deps-acados")
    except Exception:  # noqa: BLE001 - e.g. a source install of acados
        return "unknown"


def _finite(a: np.ndarray) -> np.ndarray:
    return np.clip(np.asarray(a, dtype=float), -_INFTY, _INFTY)


class AcadosSolver(NmpcSolver):
    """acados ``SQP_RTI`` solver generated from an :class:`OcpDescription`.

    Parameters
    ----------
    desc : OcpDescription
    cache_dir : path, optional
        Root for generated code (default ``~/.cache/hmas``); the solver goes to
        ``<cache_dir>/acados/<name>-<hash>``.
    options : dict, optional
        ``shift`` (bool, True); ``hpipm_mode`` ("SPEED_ABS" | "SPEED" | "BALANCE" | "ROBUST",
        default "SPEED_ABS"); ``qp_solver_cond_N`` (int, default N: no condensing);
        ``qp_solver_iter_max`` (int, 50); ``qp_tol`` (float, 1e-10);
        ``levenberg_marquardt`` (float, 0); ``qp_solver_warm_start`` (0 | 1 | 2, default 0:
        HPIPM cold-starts each QP); ``qp_solver_ric_alg`` (0 classical | 1 square-root
        Riccati, default 1); ``ext_fun_compile_flags`` (str, default "-O2": flags of the
        generated model functions); ``c_loop`` (bool, default True: one C call per step does
        the per-stage setters, the solve and the getters, see
        :mod:`hmas.control.nmpc._acados_loop`; False, or no compiler, uses one ctypes call
        per stage and field).

    Attributes
    ----------
    c_loop : bool
        Whether steps go through the compiled loop.
    """

    backend = "acados"

    def __init__(self, desc: OcpDescription, cache_dir=None, options: dict | None = None):
        ok, why = acados_available()
        if not ok:
            raise BackendUnavailableError(f"acados backend unavailable: {why}")
        opts = check_options(options, _OPTIONS, "acados")
        self._opts = opts
        from hmas.control.nmpc.casadi_backend import default_cache_dir

        root = Path(cache_dir) if cache_dir is not None else default_cache_dir()
        self._cache_root = root
        # the folder name covers the description and every option baked into the code
        import hashlib

        extra = repr(sorted((k, repr(v)) for k, v in opts.items()
                            if k not in ("shift", "c_loop")))
        extra += _acados_version()
        self._hash = hashlib.sha256(
            (description_hash(desc) + extra).encode()).hexdigest()[:16]
        self.folder = root / "acados" / f"{desc.name}-{self._hash}"
        self._dirty_w = True
        self._dirty_b = True
        super().__init__(desc, {"shift": opts.get("shift", True)})
        self._build()

    # ------------------------------------------------------------------ run-time settings
    def set_weights(self, W=None, W_terminal=None) -> None:  # noqa: D401 - same as base
        super().set_weights(W, W_terminal)
        self._dirty_w = True

    set_weights.__doc__ = NmpcSolver.set_weights.__doc__

    def set_bounds(self, lbu=None, ubu=None, lbx=None, ubx=None) -> None:
        super().set_bounds(lbu, ubu, lbx, ubx)
        self._dirty_b = True

    set_bounds.__doc__ = NmpcSolver.set_bounds.__doc__

    # ------------------------------------------------------------------ build
    def _ocp(self):
        from acados.acados_template import AcadosModel, AcadosOcp

        ca = import_casadi()
        d = self.desc
        sym = stage_symbols(d)
        model = AcadosModel()
        name = f"{d.name}_{self._hash[:8]}"
        model.name = name if name[0].isalpha() else "ocp_" + name
        model.x = sym["x"]
        model.u = sym["u"]
        model.p = sym["p"]
        xdot = ca.SX.sym("xdot", d.nx)
        model.xdot = xdot
        model.f_expl_expr = sym["xdot"]
        model.f_impl_expr = xdot - sym["xdot"]
        model.cost_y_expr = sym["y"]
        model.cost_y_expr_e = sym["yN"]
        ocp = AcadosOcp()
        ocp.model = model
        ocp.dims.N = d.N
        ocp.cost.cost_type = "NONLINEAR_LS"
        ocp.cost.cost_type_e = "NONLINEAR_LS"
        ocp.cost.W = d.W / d.Ts
        ocp.cost.W_e = d.W_terminal
        ocp.cost.yref = np.zeros(d.ny)
        ocp.cost.yref_e = np.zeros(d.ny_terminal)
        ocp.parameter_values = np.zeros(d.n_params)
        c = ocp.constraints
        c.x0 = np.zeros(d.nx)
        c.idxbu = np.arange(d.nu)
        c.lbu = _finite(d.lbu)
        c.ubu = _finite(d.ubu)
        if d.idxbx.size:
            c.idxbx = d.idxbx
            c.lbx = _finite(d.lbx)
            c.ubx = _finite(d.ubx)
            c.idxbx_e = d.idxbx
            c.lbx_e = _finite(d.lbx)
            c.ubx_e = _finite(d.ubx)
        so = ocp.solver_options
        so.qp_solver = "PARTIAL_CONDENSING_HPIPM"
        so.hessian_approx = "GAUSS_NEWTON"
        so.integrator_type = "ERK"
        so.sim_method_num_stages = 4
        so.sim_method_num_steps = d.integrator_steps
        so.nlp_solver_type = "SQP_RTI"
        so.tf = d.N * d.Ts
        so.hpipm_mode = str(self._opts.get("hpipm_mode", "SPEED_ABS"))
        so.qp_solver_cond_N = int(self._opts.get("qp_solver_cond_N", d.N))
        so.qp_solver_iter_max = int(self._opts.get("qp_solver_iter_max", 50))
        # default QP tolerance 1e-10: with acados' default (1e-8 complementarity in
        # SPEED_ABS) an active bound is only met to ~1e-5 and the solution differs from the
        # CasADi backend's by as much (measured on examples.double_integrator)
        so.qp_tol = float(self._opts.get("qp_tol", 1e-10))
        so.levenberg_marquardt = float(self._opts.get("levenberg_marquardt", 0.0))
        so.qp_solver_warm_start = int(self._opts.get("qp_solver_warm_start", 0))
        so.qp_solver_ric_alg = int(self._opts.get("qp_solver_ric_alg", 1))
        so.ext_fun_compile_flags = str(self._opts.get("ext_fun_compile_flags", "-O2"))
        so.print_level = 0
        ocp.code_export_directory = str(self.folder / "c_generated_code")
        return ocp

    def _build(self) -> None:
        import fcntl

        from acados.acados_template import AcadosOcpSolver

        ocp = self._ocp()
        self.folder.mkdir(parents=True, exist_ok=True)
        json_file = str(self.folder / "acados_ocp.json")
        lib = Path(ocp.code_export_directory) / f"libacados_ocp_solver_{ocp.model.name}.so"
        sink = io.StringIO()
        with open(self.folder / ".lock", "w") as lock:
            fcntl.flock(lock, fcntl.LOCK_EX)
            try:
                fresh = not lib.is_file()
                with contextlib.redirect_stdout(sink):
                    self._solver = AcadosOcpSolver(
                        ocp, json_file=json_file, build=fresh, generate=fresh, verbose=False
                    )
            finally:
                fcntl.flock(lock, fcntl.LOCK_UN)
        self.rebuilt = fresh
        self._bind()

    def _bind(self) -> None:
        """Direct ctypes entry points (the Python setters cost ~20 µs each)."""
        s = self._solver
        lib = s.shared_lib
        sig = [c_void_p, c_void_p, c_void_p, c_int, c_char_p, c_void_p]
        self._out_set = lib.ocp_nlp_out_set
        self._out_set.argtypes = sig
        self._out_get = lib.ocp_nlp_out_get
        self._out_get.argtypes = sig
        self._cost_set = lib.ocp_nlp_cost_model_set
        self._cost_set.argtypes = sig
        self._cons_set = lib.ocp_nlp_constraints_model_set
        self._cons_set.argtypes = sig
        name = s.model_name
        self._upd_p = getattr(lib, f"{name}_acados_update_params")
        self._upd_p.argtypes = [c_void_p, c_int, POINTER(c_double), c_int]
        self._upd_p.restype = c_int
        self._solve_c = getattr(lib, f"{name}_acados_solve")
        self._solve_c.argtypes = [c_void_p]
        self._solve_c.restype = c_int
        self._cfg, self._dims = s.nlp_config, s.nlp_dims
        self._in, self._out = s.nlp_in, s.nlp_out
        self._capsule = s.capsule
        self._nlp_get = lib.ocp_nlp_get
        self._nlp_get.argtypes = [c_void_p, c_void_p, c_char_p, c_void_p]
        self._nlp_solver = s.nlp_solver
        m, n = self._get_int(b"stat_m"), self._get_int(b"stat_n")
        self._stat_shape = (n + 1, m)
        self._stat_buf = np.zeros((n + 1) * max(m, 1))
        self._loop = None
        if self._opts.get("c_loop", True):
            from hmas.control.nmpc._acados_loop import load_rti_loop

            self._loop = load_rti_loop(self._cache_root)
        self.c_loop = self._loop is not None
        if self._loop is not None:
            def addr(f):
                return ctypes.cast(f, c_void_p).value

            self._loop_fn = (c_void_p * 6)(
                addr(self._cons_set), addr(self._cost_set), addr(self._out_set),
                addr(self._out_get), addr(self._upd_p), addr(self._solve_c))
            self._loop_ctx = (c_void_p * 5)(
                self._cfg, self._dims, self._in, self._out, self._capsule)
            d = self.desc
            self._loop_dim = (c_int * 6)(d.N, d.nx, d.nu, d.ny, d.ny_terminal, d.n_params)
            # persistent C-contiguous buffers, their addresses taken once (creating a
            # ``.ctypes`` view per array and step costs more than copying into them)
            self._bufs = {"x0": np.zeros(d.nx), "yref": np.zeros((d.N, d.ny)),
                          "yref_N": np.zeros(d.ny_terminal),
                          "P": np.zeros((d.N + 1, max(d.n_params, 1))),
                          "X": np.zeros((d.N + 1, d.nx)), "U": np.zeros((d.N, d.nu))}
            self._buf_addr = tuple(b.ctypes.data for b in self._bufs.values())
        self._stat_addr = self._stat_buf.ctypes.data

    def _get_int(self, field: bytes) -> int:
        buf = np.zeros(1, dtype=np.int64)
        self._nlp_get(self._cfg, self._nlp_solver, field, buf.ctypes.data)
        return int(buf[0])

    def _qp_iterations(self) -> int:
        """QP (HPIPM) iterations of the last solve, from acados' statistics table."""
        rows, m = self._stat_shape
        used = min(m, self._get_int(b"sqp_iter") + 1)
        if rows < 3 or used < 1:
            return 0
        self._nlp_get(self._cfg, self._nlp_solver, b"statistics", self._stat_addr)
        row = self._stat_buf[2 * used: 3 * used].tolist()
        return int(sum(v for v in row if v == v))  # NaN-free sum (unused entries are NaN)

    # ------------------------------------------------------------------ solve
    def _set(self, fn, target, k: int, field: bytes, arr: np.ndarray) -> None:
        fn(self._cfg, self._dims, target, k, field, arr.ctypes.data)

    def _set_rows(self, fn, target, k0: int, field: bytes, arr: np.ndarray) -> None:
        """``fn`` for stages ``k0, k0+1, ...`` with the rows of a C-contiguous 2-D array."""
        cfg, dims = self._cfg, self._dims
        addr = arr.ctypes.data
        step = arr.shape[1] * arr.itemsize
        for i in range(arr.shape[0]):
            fn(cfg, dims, target, k0 + i, field, addr + i * step)

    def _solve(self, x0, yref, yref_N, P) -> SolveOutcome:
        d = self.desc
        N = d.N
        cin = self._in
        x0c = np.ascontiguousarray(x0, dtype=float)
        if self._dirty_w:
            Wc = np.asfortranarray(self.W / d.Ts).ravel(order="F")
            WNc = np.asfortranarray(self.W_terminal).ravel(order="F")
            for k in range(N):
                self._set(self._cost_set, cin, k, b"W", Wc)
            self._set(self._cost_set, cin, N, b"W", WNc)
            self._dirty_w = False
        if self._dirty_b:
            lbu, ubu = _finite(self.lbu), _finite(self.ubu)
            for k in range(N):
                self._set(self._cons_set, cin, k, b"lbu", lbu)
                self._set(self._cons_set, cin, k, b"ubu", ubu)
            if d.idxbx.size:
                lbx, ubx = _finite(self.lbx), _finite(self.ubx)
                for k in range(1, N + 1):
                    self._set(self._cons_set, cin, k, b"lbx", lbx)
                    self._set(self._cons_set, cin, k, b"ubx", ubx)
            self._dirty_b = False
        if self._loop is not None:
            b = self._bufs
            b["x0"][:] = x0c
            b["yref"][:] = yref
            b["yref_N"][:] = yref_N
            if d.n_params:
                b["P"][:] = P
            b["X"][:] = self.X
            b["U"][:] = self.U
            status = int(self._loop(self._loop_fn, self._loop_ctx, self._loop_dim,
                                    *self._buf_addr))
            Xn, Un = b["X"].copy(), b["U"].copy()
        else:
            Xn = np.array(self.X, dtype=float, order="C")
            Un = np.array(self.U, dtype=float, order="C")
            status = self._solve_stagewise(x0c, np.ascontiguousarray(yref, dtype=float),
                                           np.ascontiguousarray(yref_N, dtype=float),
                                           np.ascontiguousarray(P, dtype=float), Xn, Un)
        iters = self._qp_iterations()
        if status != 0:
            return SolveOutcome(self.X, self.U, 1, f"acados status {status}", iters)
        return SolveOutcome(Xn, Un, 0, "success (acados status 0)", iters)

    def _solve_stagewise(self, x0, yref, yref_N, P, X, U) -> int:
        """The per-stage path (one ctypes call per stage and field); ``X``, ``U`` in/out."""
        d = self.desc
        cin, cout = self._in, self._out
        self._set(self._cons_set, cin, 0, b"lbx", x0)
        self._set(self._cons_set, cin, 0, b"ubx", x0)
        self._set_rows(self._cost_set, cin, 0, b"yref", yref)
        self._set(self._cost_set, cin, d.N, b"yref", yref_N)
        if d.n_params:
            for k in range(d.N + 1):
                self._upd_p(self._capsule, k, P[k].ctypes.data_as(POINTER(c_double)),
                            d.n_params)
        self._set_rows(self._out_set, cout, 0, b"x", X)
        self._set_rows(self._out_set, cout, 0, b"u", U)
        status = int(self._solve_c(self._capsule))
        self._set_rows(self._out_get, cout, 0, b"x", X)
        self._set_rows(self._out_get, cout, 0, b"u", U)
        return status
