"""IPOPT reference backend: the same multiple-shooting NLP solved to convergence.

Used as the baseline of benchmarks and as the reference of consistency tests (RTI iterated
on a fixed ``x0`` converges to this solution). Warm-started from the shifted previous
solution (primal and multipliers). Slow: not meant for real time.
"""

from __future__ import annotations

import numpy as np

from hmas.control.nmpc._base import NmpcSolver, SolveOutcome, check_options
from hmas.control.nmpc._symbolic import (
    discrete_dynamics,
    import_casadi,
    require_plugin,
    stage_symbols,
)
from hmas.control.nmpc.problem import OcpDescription
from hmas.errors import InvalidConfigError

__all__ = ["IpoptSolver"]

_OPTIONS = {"shift", "tol", "max_iter", "ipopt", "hessian"}


class IpoptSolver(NmpcSolver):
    """The OCP solved to convergence by IPOPT (via CasADi ``nlpsol``).

    Parameters
    ----------
    desc : OcpDescription
    options : dict, optional
        ``shift`` (bool, True); ``tol`` (float, 1e-10): IPOPT ``tol``; ``max_iter`` (int, 500);
        ``hessian`` ("exact" | "limited-memory", default "exact"); ``ipopt`` (dict): extra IPOPT
        options.
    """

    backend = "ipopt"

    def __init__(self, desc: OcpDescription, cache_dir=None, options: dict | None = None):
        opts = check_options(options, _OPTIONS, "ipopt")
        require_plugin("nlpsol", "ipopt")
        self._tol = float(opts.get("tol", 1e-10))
        self._max_iter = int(opts.get("max_iter", 500))
        self._hessian = str(opts.get("hessian", "exact"))
        if self._hessian not in ("exact", "limited-memory"):
            raise InvalidConfigError(
                f"hessian must be 'exact' or 'limited-memory', got {self._hessian!r}"
            )
        self._ipopt_extra = dict(opts.get("ipopt", {}))
        self._lam_g = None
        self._lam_x = None
        super().__init__(desc, {"shift": opts.get("shift", True)})
        self._build()

    def _reset_backend(self) -> None:
        self._lam_g = None
        self._lam_x = None

    def _build(self) -> None:
        ca = import_casadi()
        d = self.desc
        N, nx, nu, npar = d.N, d.nx, d.nu, d.n_params
        sym = stage_symbols(d)
        x, u, p = sym["x"], sym["u"], sym["p"]
        F = ca.Function("F", [x, u, p], [discrete_dynamics(d, sym)])
        yfun = ca.Function("y", [x, u, p], [sym["y"]])
        yNfun = ca.Function("yN", [x, p], [sym["yN"]])

        X = ca.SX.sym("X", nx, N + 1)
        U = ca.SX.sym("U", nu, N)
        P = ca.SX.sym("P", npar, N + 1)
        YR = ca.SX.sym("YR", d.ny, N)
        YRN = ca.SX.sym("YRN", d.ny_terminal)
        W = ca.SX.sym("W", d.ny, d.ny)
        WN = ca.SX.sym("WN", d.ny_terminal, d.ny_terminal)
        cost = 0
        gaps = []
        for k in range(N):
            r = yfun(X[:, k], U[:, k], P[:, k]) - YR[:, k]
            cost = cost + r.T @ W @ r
            gaps.append(F(X[:, k], U[:, k], P[:, k]) - X[:, k + 1])
        rN = yNfun(X[:, N], P[:, N]) - YRN
        cost = cost + rN.T @ WN @ rN
        # decision vector: [vec(X); vec(U)] (column-major: stage after stage)
        z = ca.vertcat(ca.vec(X), ca.vec(U))
        par = ca.vertcat(ca.vec(P), ca.vec(YR), YRN, ca.vec(W), ca.vec(WN))
        nlp = {"x": z, "f": 0.5 * cost, "g": ca.vertcat(*gaps), "p": par}
        ipopt = {"tol": self._tol, "max_iter": self._max_iter, "print_level": 0, "sb": "yes",
                 "warm_start_init_point": "yes", "mu_strategy": "adaptive"}
        if self._hessian == "limited-memory":
            ipopt["hessian_approximation"] = "limited-memory"
        ipopt.update(self._ipopt_extra)
        self._nlp = ca.nlpsol("nlp_" + d.name, "ipopt", nlp,
                              {"ipopt": ipopt, "print_time": False, "error_on_fail": False})
        self._ng = N * nx
        self._nz = (N + 1) * nx + N * nu

    def _solve(self, x0, yref, yref_N, P) -> SolveOutcome:
        d = self.desc
        N, nx, nu = d.N, d.nx, d.nu
        X, U = self.X, self.U
        z0 = np.concatenate([X.reshape(-1), U.reshape(-1)])
        lbX = np.full((N + 1, nx), -np.inf)
        ubX = np.full((N + 1, nx), np.inf)
        if d.idxbx.size:
            lbX[1:, d.idxbx] = self.lbx
            ubX[1:, d.idxbx] = self.ubx
        lbX[0] = x0
        ubX[0] = x0
        lbU = np.tile(self.lbu, (N, 1))
        ubU = np.tile(self.ubu, (N, 1))
        lbz = np.concatenate([lbX.reshape(-1), lbU.reshape(-1)])
        ubz = np.concatenate([ubX.reshape(-1), ubU.reshape(-1)])
        # column-major vec of W equals row-major of W.T; W is symmetric
        par = np.concatenate([P.reshape(-1), yref.reshape(-1), yref_N,
                              self.W.reshape(-1), self.W_terminal.reshape(-1)])
        args = {"x0": z0, "p": par, "lbx": lbz, "ubx": ubz, "lbg": 0.0, "ubg": 0.0}
        if self._lam_g is not None:
            lam_g, lam_x = self._lam_g, self._lam_x
            if self.shift:  # shift the multipliers like the primal guess
                nX = (N + 1) * nx
                lam_g = np.concatenate([lam_g[nx:], lam_g[-nx:]])
                lx, lu = lam_x[:nX], lam_x[nX:]
                lam_x = np.concatenate([lx[nx:], lx[-nx:], lu[nu:], lu[-nu:]])
            args["lam_g0"] = lam_g
            args["lam_x0"] = lam_x
        sol = self._nlp(**args)
        st = self._nlp.stats()
        z = np.asarray(sol["x"]).reshape(-1)
        ok = bool(st.get("success", False))
        msg = str(st.get("return_status", ""))
        iters = int(st.get("iter_count", 0) or 0)
        if not ok:
            return SolveOutcome(X, U, 1, f"IPOPT failed: {msg}", iters)
        self._lam_g = np.asarray(sol["lam_g"]).reshape(-1)
        self._lam_x = np.asarray(sol["lam_x"]).reshape(-1)
        Xn = z[: (N + 1) * nx].reshape(N + 1, nx)
        # IPOPT relaxes bounds by ~1e-8 (bound_relax_factor): clip back into them
        Un = np.clip(z[(N + 1) * nx:].reshape(N, nu), self.lbu, self.ubu)
        return SolveOutcome(Xn, Un, 0, msg, iters)
