"""CasADi real-time-iteration backend: Gauss-Newton SQP, one QP per sample, solved by HPIPM.

The NLP (see :mod:`hmas.control.nmpc.problem`) is linearised around the warm-started
trajectory ``(X, U)`` with ``X[0] = x̂``; the deviation ``δx_0`` is zero and is eliminated, so
the QP variables are ``w = [δu_0, δx_1, δu_1, ..., δu_{N-1}, δx_N]`` and its equality
constraints are the linearised multiple-shooting gaps

    B_0 δu_0 - δx_1 = x_1 - F(x_0, u_0),
    A_k δx_k + B_k δu_k - δx_{k+1} = x_{k+1} - F(x_k, u_k),   k = 1..N-1,

with ``F`` the RK4 map. The Gauss-Newton Hessian ``Jᵀ W J`` and gradient ``Jᵀ W r`` come from
the residual Jacobians. This ordering is the OCP structure CasADi's ``hpipm`` conic
interface expects (``[x0 u0 x1 u1 ...]`` with ``nx_0 = 0``), so HPIPM's Riccati recursion
solves the QP in ``O(N)``. The QP data (all stages at once) is one SX CasADi Function,
optionally compiled to C with the system compiler into a cache directory (``codegen``).

One :meth:`step` = one QP = one RTI iteration (no line search, full step), as in acados'
``SQP_RTI``. With ``shift`` (default) the guess is shifted by one interval before each step.
"""

from __future__ import annotations

import os
import shutil
import subprocess
from pathlib import Path

import numpy as np

from hmas.control.nmpc._base import NmpcSolver, SolveOutcome, check_options
from hmas.control.nmpc._symbolic import (
    description_hash,
    discrete_dynamics,
    import_casadi,
    require_plugin,
    stage_symbols,
)
from hmas.control.nmpc.barrier import CLEAR_MARGIN, MU0_CLEAR, ClearGuessRule
from hmas.control.nmpc.problem import OcpDescription
from hmas.errors import InvalidConfigError

__all__ = ["CasadiRtiSolver", "QP_SOLVERS", "HPIPM_DEFAULTS", "default_cache_dir"]

#: QP solvers accepted by the ``qp_solver`` option (hpipm exploits the OCP structure).
QP_SOLVERS = ("hpipm", "qrqp", "osqp")

_OPTIONS = {"shift", "qp_solver", "hpipm", "regularization", "codegen", "qp_options", "qp_inf",
            "qp_mu0_clear", "clear_margin"}

#: HPIPM defaults. ``speed_abs`` exits on the average complementarity only; CasADi's
#: interface boxes *every* QP variable (unbounded ones at ±``qp_inf``), and those fake
#: bounds dilute that average, so the exit tolerance is tightened to 1e-11 and ``qp_inf``
#: is 1e4 (with CasADi's default 1e8 the IPM stalls or stops 1e-4..1e-3 away from the QP
#: solution; measured on the toy problems of ``examples``, see docs/nmpc.md).
HPIPM_DEFAULTS = {"mode": "speed_abs", "res_m_max": 1e-11, "iter_max": 50}


#: Version of the QP-data function's signature, part of the codegen cache tag (a library
#: compiled for another signature is never loaded).
_DATA_LAYOUT = "-z1-cse"


def _is_diagonal(W: np.ndarray) -> bool:
    """Whether the square matrix ``W`` has no off-diagonal entry."""
    return not np.any(W - np.diag(np.diag(W)))


def _gauss_newton(J, W, r, diag: bool):
    """Gauss-Newton Hessian ``Jᵀ W J`` and gradient ``Jᵀ W r`` (SX).

    ``diag``: ``W`` is the vector of a diagonal weight; the products then keep the sparsity
    of ``J`` (a residual that selects states has a nearly diagonal Hessian), where a dense
    symbolic ``W`` makes every ``(nx+nu)²`` entry a sum over ``ny²`` terms.
    """
    ca = import_casadi()
    if diag:
        WJ = ca.diag(W) @ J
        return J.T @ WJ, WJ.T @ r
    return J.T @ W @ J, J.T @ (W @ r)


def default_cache_dir() -> Path:
    """``$HMAS_CACHE_DIR`` or ``~/.cache/hmas`` (generated code never goes to the source)."""
    env = os.environ.get("HMAS_CACHE_DIR")
    return Path(env) if env else Path.home() / ".cache" / "hmas"


class CasadiRtiSolver(NmpcSolver):
    """Gauss-Newton RTI with a structure-exploiting QP (CasADi ``conic``).

    Parameters
    ----------
    desc : OcpDescription
    cache_dir : path, optional
        Where compiled code goes when ``codegen`` is on (default
        ``~/.cache/hmas/casadi/<name>-<hash>``).
    options : dict, optional
        ``shift`` (bool, True): shift the warm start by one interval before each step;
        ``qp_solver`` ("hpipm" | "qrqp" | "osqp", default "hpipm");
        ``hpipm`` (dict): HPIPM options, merged into :data:`HPIPM_DEFAULTS`;
        ``qp_inf`` (float, 1e4): magnitude that stands for an infinite bound on a QP
        *deviation* variable (an RTI step larger than this is not representable);
        ``qp_options`` (dict): extra options of the CasADi conic;
        ``regularization`` (float, 0): added to the Hessian diagonal;
        ``codegen`` (bool, False): compile the QP-data function to C with ``gcc -O2`` into
        the cache (halves its cost; the first build of a problem takes seconds to tens of
        seconds, later builds load the cached library);
        ``qp_mu0_clear`` (float or None, default
        :data:`hmas.control.nmpc.barrier.MU0_CLEAR` = 1e-3; HPIPM only) and
        ``clear_margin`` (float, 0.01): the initial barrier of a QP whose warm start is
        clear of every bound, with one re-solve from the default ``mu0`` when it fails
        (see :class:`hmas.control.nmpc.barrier.ClearGuessRule`; None turns it off).
    """

    backend = "casadi"

    def __init__(self, desc: OcpDescription, cache_dir=None, options: dict | None = None):
        opts = check_options(options, _OPTIONS, "casadi")
        self._qp_solver = str(opts.get("qp_solver", "hpipm"))
        if self._qp_solver not in QP_SOLVERS:
            raise InvalidConfigError(
                f"qp_solver {self._qp_solver!r} unknown; accepted: {', '.join(QP_SOLVERS)}"
            )
        require_plugin("conic", self._qp_solver)
        self._reg = float(opts.get("regularization", 0.0))
        self._codegen = bool(opts.get("codegen", False))
        self._qp_inf = float(opts.get("qp_inf", 1e4))
        if not self._qp_inf > 0:
            raise InvalidConfigError(f"qp_inf must be > 0, got {self._qp_inf}")
        self._hpipm_opts = dict(HPIPM_DEFAULTS)
        self._hpipm_opts.update(opts.get("hpipm", {}))
        self._qp_extra = dict(opts.get("qp_options", {}))
        # the clear-guess barrier start exists for HPIPM only (the other QP solvers have no
        # mu0); an explicit hpipm mu0 is the default start of the other QPs
        self._rule = ClearGuessRule(
            opts.get("qp_mu0_clear", MU0_CLEAR) if self._qp_solver == "hpipm" else None,
            opts.get("clear_margin", CLEAR_MARGIN))
        self._cache_dir = Path(cache_dir) if cache_dir is not None else None
        super().__init__(desc, {"shift": opts.get("shift", True)})
        self._diag_weights = _is_diagonal(self.W) and _is_diagonal(self.W_terminal)
        self._build()

    def set_weights(self, W=None, W_terminal=None) -> None:  # noqa: D401 - same as base
        super().set_weights(W, W_terminal)
        if self._diag_weights and not (_is_diagonal(self.W) and _is_diagonal(self.W_terminal)):
            # built for diagonal weights: rebuild once with dense weight matrices
            self._diag_weights = False
            self._build()

    set_weights.__doc__ = NmpcSolver.set_weights.__doc__

    # ------------------------------------------------------------------ build
    def _build(self) -> None:
        ca = import_casadi()
        d = self.desc
        N, nx, nu, npar = d.N, d.nx, d.nu, d.n_params
        sym = stage_symbols(d)
        x, u, p = sym["x"], sym["u"], sym["p"]
        xn = discrete_dynamics(d, sym)
        yr = ca.SX.sym("yr", d.ny)
        diag = self._diag_weights
        W = ca.SX.sym("W", d.ny) if diag else ca.SX.sym("W", d.ny, d.ny)
        r = sym["y"] - yr
        J = ca.jacobian(sym["y"], ca.vertcat(x, u))
        Hk, gk = _gauss_newton(J, W, r, diag)
        # cse: one evaluation per distinct subexpression (the RK4 Jacobians repeat many);
        # the same values bit for bit, 16 % fewer VM instructions on the tilting OCP
        stage = ca.Function(
            "stage", [x, u, p, yr, W],
            [ca.jacobian(xn, x), ca.jacobian(xn, u), xn, Hk, gk], {"cse": True},
        )
        yrN = ca.SX.sym("yrN", d.ny_terminal)
        WN = (ca.SX.sym("WN", d.ny_terminal) if diag
              else ca.SX.sym("WN", d.ny_terminal, d.ny_terminal))
        JN = ca.jacobian(sym["yN"], x)
        term = ca.Function("term", [x, p, yrN, WN],
                           list(_gauss_newton(JN, WN, sym["yN"] - yrN, diag)), {"cse": True})

        # Whole-horizon QP data: an MX graph that calls the (SX) stage function N times
        # through a serial map, so the stage code exists once (small, quick to compile with
        # codegen) instead of N inlined copies; without codegen it is expanded to SX
        # (_maybe_compile).
        Xs = ca.MX.sym("X", nx, N + 1)
        Us = ca.MX.sym("U", nu, N)
        Ps = ca.MX.sym("P", npar, N + 1)
        YR = ca.MX.sym("YR", d.ny, N)
        Wm = ca.MX.sym("W", *W.shape)
        yrNm = ca.MX.sym("yrN", d.ny_terminal)
        WNm = ca.MX.sym("WN", *WN.shape)
        mapped = stage.map("stages", "serial", N, [4], [])
        A_all, B_all, F_all, H_all, g_all = mapped(Xs[:, :N], Us, Ps[:, :N], YR, Wm)
        As = ca.horzsplit(A_all, nx)
        Bs = ca.horzsplit(B_all, nu)
        Hs_ = ca.horzsplit(H_all, nx + nu)
        nw = N * (nx + nu)
        eye = ca.MX.eye(nx)
        Hblocks, gblocks, rows = [], [], []
        for k in range(N):
            if k == 0:
                Hblocks.append(Hs_[0][nx:, nx:])
                gblocks.append(g_all[nx:, 0])
                col0 = 0
                blocks = [Bs[0], -eye]
            else:
                Hblocks.append(Hs_[k])
                gblocks.append(g_all[:, k])
                col0 = k * (nx + nu) - nx
                blocks = [As[k], Bs[k], -eye]
            row = ca.horzcat(*blocks)
            parts = [row]
            if col0:
                parts.insert(0, ca.MX(nx, col0))
            if nw - col0 - row.size2():
                parts.append(ca.MX(nx, nw - col0 - row.size2()))
            rows.append(ca.horzcat(*parts))
        HN, gN = term(Xs[:, N], Ps[:, N], yrNm, WNm)
        Hblocks.append(HN)
        gblocks.append(gN)
        H = ca.diagcat(*Hblocks)
        if self._reg > 0:
            H = H + self._reg * ca.MX.eye(nw)
        g = ca.vertcat(*gblocks)
        A = ca.vertcat(*rows)
        b = ca.vec(Xs[:, 1:] - F_all)
        # bounds of the deviations: [lbu; lbx over all states] minus the guess, per stage
        LB, UB = ca.MX.sym("LB", nu + nx), ca.MX.sym("UB", nu + nx)
        guess = ca.vertcat(Us, Xs[:, 1:])
        lbw, ubw = ca.vec(ca.repmat(LB, 1, N) - guess), ca.vec(ca.repmat(UB, 1, N) - guess)
        # one flat numeric input (one conversion per step instead of one per argument);
        # layout of _pack: X, U, P, YR row by row (= the transposes column-major), W, WN, LB, UB
        ins = [Xs, Us, Ps, YR, yrNm, Wm, WNm, LB, UB]
        sizes = [v.numel() for v in ins]
        z = ca.MX.sym("z", sum(sizes))
        pieces = ca.vertsplit(z, list(np.cumsum([0] + sizes)))
        inner = ca.Function("qpdata_inner", ins, [H, g, A, b, lbw, ubw])
        outs = inner(*[ca.reshape(pc, *v.shape) for pc, v in zip(pieces, ins)])
        data = ca.Function("qpdata_" + d.name, [z], outs, ["z"],
                           ["H", "g", "A", "b", "lbw", "ubw"])
        self._data = self._maybe_compile(data)
        self._bounds_key = None
        qp_struct = {"h": H.sparsity(), "a": A.sparsity()}
        qp_opts = {"error_on_fail": False}
        if self._qp_solver == "hpipm":
            qp_opts.update({
                "N": N,
                "nx": [0] + [nx] * N,
                "nu": [nu] * N + [0],
                "ng": [0] * (N + 1),
                "inf": self._qp_inf,
                "hpipm": dict(self._hpipm_opts),
            })
        elif self._qp_solver == "qrqp":
            qp_opts.update({"print_iter": False, "print_header": False, "print_info": False})
        elif self._qp_solver == "osqp":
            qp_opts.update({"osqp": {"verbose": False, "eps_abs": 1e-8, "eps_rel": 1e-8,
                                     "polish": True}})
        qp_opts.update(self._qp_extra)
        self._qp = ca.conic("qp_" + d.name, self._qp_solver, qp_struct, qp_opts)
        self._qp_clear = None
        if self._rule.mu0_clear is not None:
            clear_opts = dict(qp_opts, hpipm={**qp_opts["hpipm"], "mu0": self._rule.mu0_clear})
            self._qp_clear = ca.conic("qpc_" + d.name, "hpipm", qp_struct, clear_opts)
        # index maps from the QP vector w into (U, X[1:])
        self._iu = np.array([[k * (nx + nu) + j for j in range(nu)] for k in range(N)])
        self._ix = np.array([[k * (nx + nu) - nx + j for j in range(nx)]
                             for k in range(1, N + 1)])
        self._w0 = ca.DM.zeros(nw)

    def _maybe_compile(self, fn):
        """Compile ``fn`` to a shared library in the cache when ``codegen`` is on; otherwise
        (or without a C compiler) expand it into one SX function for CasADi's virtual machine.

        The expanded function evaluates the same operations in the same order (the same
        bits, tested) without the MX graph's per-stage calls and block copies: x0.84 on the
        tilting OCP's QP data at N = 30 and 60, for 0.2-0.3 s more at build. The compiled
        path keeps the MX graph, whose stage code exists once (small C, quick to compile).
        """
        if not self._codegen:
            return fn.expand()
        ca = import_casadi()
        cc = shutil.which("gcc") or shutil.which("cc")
        if cc is None:
            return fn.expand()
        base = self._cache_dir or default_cache_dir() / "casadi"
        tag = description_hash(self.desc) + (f"-reg{self._reg:g}" if self._reg else "")
        tag += ("-diagW" if self._diag_weights else "") + _DATA_LAYOUT
        folder = base / f"{self.desc.name}-{tag}"
        folder.mkdir(parents=True, exist_ok=True)
        lib = folder / f"{fn.name()}.so"
        if not lib.exists():
            # per-process source and library names, then an atomic rename: parallel workers
            # building the same problem never read each other's half-written files
            src = f"{fn.name()}_{os.getpid()}.c"
            cg = ca.CodeGenerator(src, {"with_header": False})
            cg.add(fn)
            cg.generate(str(folder) + os.sep)
            tmp = folder / f"{fn.name()}.{os.getpid()}.so"
            try:
                subprocess.run(
                    [cc, "-O2", "-fPIC", "-shared", str(folder / src), "-o", str(tmp)],
                    check=True, capture_output=True,
                )
                os.replace(tmp, lib)
            finally:
                (folder / src).unlink(missing_ok=True)
        return ca.external(fn.name(), str(lib))

    # ------------------------------------------------------------------ solve
    def _bound_columns(self) -> tuple[np.ndarray, np.ndarray]:
        """``[lbu; lbx]`` and ``[ubu; ubx]`` over all states (±inf where unbounded), cached
        until :meth:`set_bounds` replaces the arrays."""
        key = (self.lbu, self.ubu, self.lbx, self.ubx)
        if self._bounds_key is None or any(a is not b for a, b in zip(key, self._bounds_key)):
            d = self.desc
            lb = np.concatenate([self.lbu, np.full(d.nx, -np.inf)])
            ub = np.concatenate([self.ubu, np.full(d.nx, np.inf)])
            lb[d.nu + d.idxbx] = self.lbx
            ub[d.nu + d.idxbx] = self.ubx
            self._bounds_key, self._bounds = key, (lb, ub)
        return self._bounds

    def _solve(self, x0, yref, yref_N, P) -> SolveOutcome:
        X, U = self.X, self.U
        if self._diag_weights:
            W, WN = np.diag(self.W), np.diag(self.W_terminal)
        else:
            W, WN = self.W.ravel(order="F"), self.W_terminal.ravel(order="F")
        lb, ub = self._bound_columns()
        z = np.concatenate([X.ravel(), U.ravel(), P.ravel(), yref.ravel(), yref_N, W, WN,
                            lb, ub])
        H, g, A, b, lbw, ubw = self._data(z)

        def solve(qp):
            sol = qp(h=H, g=g, a=A, lba=b, uba=b, lbx=lbw, ubx=ubw, x0=self._w0)
            st = qp.stats()
            return sol, st, bool(st.get("success", False)), int(st.get("iter_count", 0) or 0)

        if self._rule.mu0(self) is not None:  # None whenever there is no _qp_clear
            self._count("clear_qps")
            sol, st, ok, iters = solve(self._qp_clear)
            if not ok:  # the small barrier start failed: the same QP from the default one
                self._count("clear_retries")
                sol, st, ok, more = solve(self._qp)
                iters += more
        else:
            sol, st, ok, iters = solve(self._qp)
        w = sol["x"].full().reshape(-1)
        msg = str(st.get("return_status", ""))
        if not ok:
            return SolveOutcome(X, U, 1, f"QP failed ({self._qp_solver}: {msg})", iters)
        Xn = X.copy()
        Un = U + w[self._iu]
        Xn[1:] += w[self._ix]
        return SolveOutcome(Xn, Un, 0, f"success ({self._qp_solver} status {msg})", iters)
