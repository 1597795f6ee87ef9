"""Symbolic building blocks shared by the CasADi-based backends (RK4 map, residuals).

The RK4 map is :func:`hmas.models.integrators.rk4_step`, the one integrator of hmas.

Everything here is CasADi ``SX``; functions return CasADi ``Function`` objects.
"""

from __future__ import annotations

import hashlib

import numpy as np

from hmas.control.nmpc.problem import OcpDescription
from hmas.errors import BackendUnavailableError, InvalidConfigError
from hmas.models.integrators import rk4_step

__all__ = [
    "import_casadi",
    "casadi_is_slim",
    "discrete_dynamics",
    "stage_symbols",
    "description_hash",
]

_SLIM_FIX = (
    "the installed 'casadi' package lacks the {what} plugin: it is probably the slim copy "
    "vendored by comma-deps-acados, which overwrote PyPI casadi's files. Repair with: "
    "pip install --force-reinstall --no-deps casadi"
)


def import_casadi():
    """Import CasADi or raise :class:`BackendUnavailableError` with the install command."""
    try:
        import casadi
    except ImportError as exc:  # pragma: no cover - casadi is a test dependency
        raise BackendUnavailableError(
            "CasADi is not installed; install it with: pip install 'hmas[nmpc]' "
            "(or pip install casadi)"
        ) from exc
    return casadi


def casadi_is_slim() -> list[str]:
    """Names of the CasADi plugins hmas needs that are missing (empty when all present).

    The slim ``casadi`` vendored by ``comma-deps-acados`` lacks ``ipopt`` and ``hpipm``.
    """
    ca = import_casadi()
    missing = []
    for kind, name in (("nlpsol", "ipopt"), ("conic", "hpipm"), ("conic", "qrqp")):
        try:
            ok = ca.has_nlpsol(name) if kind == "nlpsol" else ca.has_conic(name)
        except Exception:  # noqa: BLE001 - very old casadi versions lack has_*
            ok = False
        if not ok:
            missing.append(name)
    return missing


def require_plugin(kind: str, name: str) -> None:
    """Raise :class:`BackendUnavailableError` when a CasADi plugin is missing."""
    ca = import_casadi()
    ok = ca.has_nlpsol(name) if kind == "nlpsol" else ca.has_conic(name)
    if not ok:
        raise BackendUnavailableError(_SLIM_FIX.format(what=f"{kind} '{name}'"))


def stage_symbols(desc: OcpDescription):
    """Symbols and expressions of one stage.

    Returns
    -------
    dict with keys ``x, u, p`` (SX symbols) and ``xdot, y, yN`` (SX expressions, column
    vectors); raises :class:`InvalidConfigError` when a callable returns the wrong size.
    """
    ca = import_casadi()
    x = ca.SX.sym("x", desc.nx)
    u = ca.SX.sym("u", desc.nu)
    p = ca.SX.sym("p", desc.n_params)
    try:
        xdot = ca.vec(ca.SX(desc.dynamics(x, u, p)))
        y = ca.vec(ca.SX(desc.residual(x, u, p)))
        yN = ca.vec(ca.SX(desc.residual_terminal(x, p)))
    except Exception as exc:  # noqa: BLE001 - user callables: report which one failed
        raise InvalidConfigError(
            f"OCP {desc.name!r}: dynamics/residual callables must accept CasADi SX symbols "
            f"(x, u, p) and (x, p) and return SX expressions: {exc}"
        ) from exc
    for name, expr, n in (("dynamics", xdot, desc.nx), ("residual", y, desc.ny),
                          ("residual_terminal", yN, desc.ny_terminal)):
        if expr.numel() != n:
            raise InvalidConfigError(
                f"OCP {desc.name!r}: {name} returned {expr.numel()} entries, expected {n}"
            )
    return {"x": x, "u": u, "p": p, "xdot": xdot, "y": y, "yN": yN}


def discrete_dynamics(desc: OcpDescription, sym: dict):
    """RK4 over one interval ``Ts`` with ``desc.integrator_steps`` sub-steps (SX expression),
    each a :func:`hmas.models.integrators.rk4_step`.

    Returns
    -------
    SX expression ``x_{k+1}(x, u, p)`` of shape (nx, 1).
    """
    ca = import_casadi()
    f = ca.Function("f", [sym["x"], sym["u"], sym["p"]], [sym["xdot"]])
    h = desc.Ts / desc.integrator_steps
    x = sym["x"]
    u, p = sym["u"], sym["p"]
    for _ in range(desc.integrator_steps):
        x = rk4_step(f, x, u, p, h)
    return x


def description_hash(desc: OcpDescription) -> str:
    """A short hash of everything that changes generated code (dimensions and expressions)."""
    sym = stage_symbols(desc)
    h = hashlib.sha256()
    for key in ("nx", "nu", "n_params", "ny", "ny_terminal", "N", "integrator_steps"):
        h.update(f"{key}={getattr(desc, key)};".encode())
    h.update(f"Ts={desc.Ts!r};".encode())
    h.update(np.asarray(desc.idxbx).tobytes())
    for key in ("xdot", "y", "yN"):
        h.update(str(sym[key]).encode())
    return h.hexdigest()[:16]
