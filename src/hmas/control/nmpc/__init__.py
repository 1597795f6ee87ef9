"""NMPC: a solver-independent problem description and backends that build solvers from it.

Usage::

    from hmas.control.nmpc import OcpDescription, NmpcStep, build_solver, available_backends
    solver = build_solver(desc, backend="auto", cache_dir=None, options=None)
    step = solver.step(x0, yref, yref_N, params=None)   # -> NmpcStep
    solver.set_weights(W=None, W_terminal=None)          # run time, no rebuild
    solver.set_bounds(lbu=None, ubu=None, lbx=None, ubx=None)
    solver.reset(X_guess=None, U_guess=None)
    solver.stats        # steps, fallbacks, solve_times_s, statuses, iterations,
                        # clear_qps, clear_retries (hmas.control.nmpc.barrier)
    solver.inject_fault(n=1)

Backends
--------
``casadi``
    Gauss-Newton real-time iteration (one QP per step), QP by HPIPM (``speed_abs``) through
    CasADi's ``conic`` interface; needs only PyPI ``casadi``.
``acados``
    acados ``SQP_RTI`` with ``PARTIAL_CONDENSING_HPIPM`` (optional extra ``hmas[acados]``;
    needs gcc and make; generated code goes to ``~/.cache/hmas/acados/<name>-<hash>``).
``ipopt``
    The same NLP solved to convergence (reference and benchmark baseline; not real time).
``auto``
    ``acados`` when it is importable and working here, else ``casadi``.

See ``docs/nmpc.md`` for installation and the packaging hazard of ``comma-deps-acados``.
"""

from __future__ import annotations

import warnings

from hmas.control.nmpc._base import NmpcSolver
from hmas.control.nmpc.problem import NmpcStep, OcpDescription
from hmas.errors import BackendUnavailableError, HmasError, InvalidConfigError, InvalidInputError

__all__ = [
    "NmpcStep",
    "OcpDescription",
    "NmpcSolver",
    "build_solver",
    "available_backends",
    "BACKENDS",
]

#: Names accepted by :func:`build_solver` (``auto`` resolves to one of the others).
BACKENDS = ("auto", "casadi", "acados", "ipopt")


def _acados_usable() -> tuple[bool, str]:
    try:
        from hmas.control.nmpc import acados_backend
    except ImportError as exc:  # pragma: no cover - module always present
        return False, str(exc)
    return acados_backend.acados_available()


def available_backends() -> dict[str, str]:
    """Which concrete backends can be built here.

    Returns
    -------
    dict
        ``{name: "ok"}`` or ``{name: "<why not, and how to fix>"}`` for ``casadi``,
        ``acados`` and ``ipopt`` (only cheap import/plugin checks; ``hmas doctor`` builds and
        solves a tiny problem with each).
    """
    from hmas.control.nmpc._symbolic import casadi_is_slim

    out: dict[str, str] = {}
    try:
        missing = casadi_is_slim()
    except BackendUnavailableError as exc:
        msg = str(exc)
        return {"casadi": msg, "acados": msg, "ipopt": msg}
    fix = "pip install --force-reinstall --no-deps casadi"
    out["casadi"] = "ok" if "hpipm" not in missing else f"casadi lacks hpipm; fix: {fix}"
    out["ipopt"] = "ok" if "ipopt" not in missing else f"casadi lacks ipopt; fix: {fix}"
    ok, why = _acados_usable()
    out["acados"] = "ok" if ok else why
    return out


def build_solver(desc: OcpDescription, backend: str = "auto", cache_dir=None,
                 options: dict | None = None) -> NmpcSolver:
    """Build a solver for ``desc`` with the chosen backend.

    Parameters
    ----------
    desc : OcpDescription
        The problem (validated here: callables are evaluated on symbols).
    backend : {"auto", "casadi", "acados", "ipopt"}
        ``auto`` picks ``acados`` when importable and working, else ``casadi`` (also when
        acados fails to build this problem: a ``RuntimeWarning`` says why).
    cache_dir : path, optional
        Folder for generated code (acados; casadi with ``codegen``). Default
        ``~/.cache/hmas/<backend>/<name>-<hash>`` (``$HMAS_CACHE_DIR`` overrides the root).
    options : dict, optional
        Backend options. Common: ``shift`` (bool, default True). See the backend classes
        (:class:`~hmas.control.nmpc.casadi_backend.CasadiRtiSolver`,
        :class:`~hmas.control.nmpc.ipopt_backend.IpoptSolver`,
        :class:`~hmas.control.nmpc.acados_backend.AcadosSolver`).

    Returns
    -------
    NmpcSolver
        With ``step``, ``set_weights``, ``set_bounds``, ``reset``, ``stats``, ``inject_fault``
        and ``backend`` (the concrete backend name).

    Raises
    ------
    InvalidConfigError
        Unknown backend or option, or an invalid description.
    BackendUnavailableError
        The backend (or a CasADi plugin it needs) is not installed or not usable here.
    """
    if not isinstance(backend, str) or backend not in BACKENDS:
        raise InvalidConfigError(
            f"unknown NMPC backend {backend!r}; accepted: {', '.join(BACKENDS)}"
        )
    if backend == "auto":
        ok, _ = _acados_usable()
        if ok:
            from hmas.control.nmpc.acados_backend import AcadosSolver

            try:
                return AcadosSolver(desc, cache_dir=cache_dir, options=options)
            except (InvalidConfigError, InvalidInputError):
                raise
            except Exception as exc:  # noqa: BLE001 - auto means "the best that works"
                warnings.warn(
                    f"acados backend failed to build ({exc}); using the casadi backend",
                    RuntimeWarning, stacklevel=2,
                )
        backend = "casadi"
    if backend == "casadi":
        from hmas.control.nmpc.casadi_backend import CasadiRtiSolver

        return CasadiRtiSolver(desc, cache_dir=cache_dir, options=options)
    if backend == "ipopt":
        from hmas.control.nmpc.ipopt_backend import IpoptSolver

        return IpoptSolver(desc, cache_dir=cache_dir, options=options)
    from hmas.control.nmpc.acados_backend import AcadosSolver, acados_available

    ok, why = acados_available()
    if not ok:
        raise BackendUnavailableError(f"acados backend unavailable: {why}")
    try:
        return AcadosSolver(desc, cache_dir=cache_dir, options=options)
    except HmasError:
        raise
    except Exception as exc:  # noqa: BLE001 - code generation/compilation failures
        raise BackendUnavailableError(
            f"acados could not generate or compile the solver for {desc.name!r}: {exc}"
        ) from exc
