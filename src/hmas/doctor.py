"""``hmas doctor``: which optional backends work here, and a one-line fix for each failure.

Checks: CasADi and its plugins (ipopt, hpipm, qrqp; osqp informative), the slim-casadi
hazard of ``comma-deps-acados`` (its vendored ``casadi`` overwriting PyPI's), ``gcc`` and
``make``, the acados package (libraries loadable, renderer, Python interface), and finally
each NMPC backend end to end: build and solve a tiny OCP (double integrator, N = 5).
Exit code 0 when at least the ``casadi`` backend works, 1 otherwise.
"""

from __future__ import annotations

import base64
import hashlib
import importlib.metadata as md
import shutil
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path

__all__ = ["Check", "SLIM_EXPLANATION", "repair_command", "run_checks", "run_doctor",
           "slim_casadi_in_place"]

_REPAIR = "pip install --force-reinstall --no-deps casadi"

#: Printed when the slim casadi is detected (what happened, before the repair command).
SLIM_EXPLANATION = (
    "doctor: the casadi files in site-packages are the slim copy vendored by "
    "comma-deps-acados (it overwrites PyPI casadi when it is installed into an environment "
    "that already has casadi, e.g. `pip install \".[all]\"` over an older install; a fresh "
    "environment gets PyPI's files). One command repairs casadi, ipopt and acados:"
)


@dataclass
class Check:
    """One doctor line: ``ok`` (True/False, or None for information), text, fix, details."""

    name: str
    ok: bool | None
    text: str
    fix: str = ""
    detail: str = ""


def repair_command() -> str:
    """The command that puts PyPI casadi's files back over the slim copy.

    Pinned to the version the ``casadi`` distribution records (its metadata survives the
    overwrite), so the repair restores the same release instead of upgrading it.
    """
    v = _version("casadi")
    return f"{_REPAIR}=={v}" if v else _REPAIR


def _version(dist: str) -> str | None:
    try:
        return md.version(dist)
    except md.PackageNotFoundError:
        return None


def slim_casadi_in_place() -> bool | None:
    """Whether ``casadi/_casadi.so`` is not the file PyPI's ``casadi`` installed.

    Compares the file's sha256 with the ``casadi`` distribution's RECORD. ``None`` when it
    cannot be told (casadi not installed, no RECORD entry).
    """
    try:
        dist = md.distribution("casadi")
    except md.PackageNotFoundError:
        return None
    for f in dist.files or ():
        if f.name == "_casadi.so" and f.hash is not None and f.hash.mode == "sha256":
            path = Path(dist.locate_file(f))
            if not path.is_file():
                return True
            digest = base64.urlsafe_b64encode(hashlib.sha256(path.read_bytes()).digest())
            return digest.rstrip(b"=").decode() != f.hash.value
    return None


def _tool(name: str) -> Check:
    path = shutil.which(name)
    if path is None:
        return Check(name, False, f"{name} not found (acados compiles its generated solver)",
                     f"apt-get install {name}")
    try:
        out = subprocess.run([path, "--version"], capture_output=True, text=True, timeout=10)
        first = (out.stdout or out.stderr).splitlines()[0] if (out.stdout or out.stderr) else ""
    except (OSError, subprocess.SubprocessError):
        first = ""
    return Check(name, True, f"{name}: {first or path}", detail=path)


def _plugin_fix(needed: bool) -> str:
    return repair_command() if needed else "optional (pip install casadi ships it)"


def _casadi_checks() -> list[Check]:
    out: list[Check] = []
    try:
        import casadi as ca
    except Exception as exc:  # noqa: BLE001 - any import failure is reported
        return [Check("casadi", False, f"casadi does not import ({exc})",
                      "pip install 'hmas[nmpc]'  (or: pip install casadi)")]
    out.append(Check("casadi", True, f"casadi {ca.__version__}", detail=str(ca.__file__)))
    for kind, name, needed in (("nlpsol", "ipopt", True), ("conic", "hpipm", True),
                               ("conic", "qrqp", True), ("conic", "osqp", False)):
        try:
            ok = ca.has_nlpsol(name) if kind == "nlpsol" else ca.has_conic(name)
        except Exception:  # noqa: BLE001
            ok = False
        if ok:
            out.append(Check(f"plugin {name}", True, f"CasADi {kind} plugin '{name}' present"))
        else:
            out.append(Check(f"plugin {name}", False if needed else None,
                             f"CasADi {kind} plugin '{name}' missing",
                             _plugin_fix(needed)))
    acados_v = _version("comma-deps-acados")
    slim = slim_casadi_in_place()
    if slim:
        out.append(Check("slim casadi", False,
                         "casadi's files are not PyPI casadi's (the slim copy vendored by "
                         "comma-deps-acados overwrote them)", repair_command()))
    elif acados_v is not None:
        out.append(Check("slim casadi", True,
                         "PyPI casadi's files are in place despite comma-deps-acados "
                         "(note: uninstalling comma-deps-acados deletes casadi files; "
                         f"run '{repair_command()}' afterwards)"))
    return out


def _acados_checks() -> list[Check]:
    from hmas.control.nmpc.acados_backend import INSTALL_HINT, acados_available, acados_paths

    paths = acados_paths()
    if paths is None:
        return [Check("acados", None, "comma-deps-acados not installed (optional backend)",
                      INSTALL_HINT)]
    out = [Check("acados package", True, f"comma-deps-acados {_version('comma-deps-acados')}",
                 detail=str(paths["root"]))]
    ok, why = acados_available(refresh=True)
    if ok:
        out.append(Check("acados libraries", True,
                         "acados libraries load (RTLD_GLOBAL), t_renderer and acados_template "
                         "found", detail=str(paths["lib"])))
    else:
        text, _, fix = why.partition("; fix: ")
        if "slim copy" in text:
            fix = repair_command()
        out.append(Check("acados libraries", False, text, fix or INSTALL_HINT))
    return out


def _backend_checks(cache_dir: Path | None) -> list[Check]:
    import numpy as np

    from hmas.control.nmpc import build_solver
    from hmas.control.nmpc.examples import double_integrator

    out = []
    desc = double_integrator(N=5)
    x0, yref, yN = np.array([1.0, 0.0]), np.zeros((5, 3)), np.zeros(2)
    fixes = {"casadi": repair_command(), "ipopt": repair_command(),
             "acados": "see the acados lines above (docs/nmpc.md)"}
    u_ref = None
    for backend in ("casadi", "ipopt", "acados"):
        t0 = time.perf_counter()
        try:
            solver = build_solver(desc, backend, cache_dir=cache_dir)
            t1 = time.perf_counter()
            step = solver.step(x0, yref, yN)
        except Exception as exc:  # noqa: BLE001 - report, never crash
            level = None if backend == "acados" and "not installed" in str(exc) else False
            out.append(Check(f"backend {backend}", level, f"backend {backend}: {exc}",
                             fixes[backend]))
            continue
        if step.status != 0:
            out.append(Check(f"backend {backend}", False,
                             f"backend {backend} built but the solve failed: {step.message}",
                             fixes[backend]))
            continue
        agree = ""
        if getattr(solver, "c_loop", None) is not None:
            agree += (", one C call per step" if solver.c_loop
                      else ", per-stage Python calls (the C step loop did not compile)")
        if u_ref is None:
            u_ref = step.u0
        else:
            agree += f", u0 differs from casadi's by {float(np.abs(step.u0 - u_ref).max()):.1e}"
        out.append(Check(f"backend {backend}", True,
                         f"backend {backend}: built in {t1 - t0:.2f} s, solved in "
                         f"{1e3 * step.solve_time_s:.2f} ms{agree}"))
    return out


def run_checks(cache_dir: Path | None = None) -> list[Check]:
    """All doctor checks, in display order (no printing)."""
    checks = [Check("python", None, f"Python {sys.version.split()[0]}, numpy "
                    f"{_version('numpy')}, hmas {_version('hmas')}")]
    checks += _casadi_checks()
    checks += [_tool("gcc"), _tool("make")]
    try:
        checks += _acados_checks()
    except Exception as exc:  # noqa: BLE001
        checks.append(Check("acados", False, f"acados check failed: {exc}", "see docs/nmpc.md"))
    if any(c.name == "casadi" and c.ok for c in checks):
        checks += _backend_checks(cache_dir)
    try:
        from hmas.control.nmpc import available_backends

        auto = "acados" if available_backends().get("acados") == "ok" else "casadi"
        checks.append(Check("auto", None, f"backend 'auto' resolves to '{auto}'"))
    except Exception:  # noqa: BLE001
        pass
    return checks


def run_doctor(verbose: bool = False, cache_dir: Path | None = None) -> int:
    """Print the checks; return 0 when at least the casadi backend works, else 1."""
    checks = run_checks(cache_dir)
    for c in checks:
        tag = {True: " ok ", False: "FAIL", None: "info"}[c.ok]
        print(f"[{tag}] {c.text}")
        if c.fix and c.ok is not True:
            print(f"       fix: {c.fix}")
        if verbose and c.detail:
            print(f"       {c.detail}")
    works = any(c.name == "backend casadi" and c.ok for c in checks)
    fails = sum(1 for c in checks if c.ok is False)
    if any(c.name == "slim casadi" and c.ok is False for c in checks):
        print(SLIM_EXPLANATION)
        print(f"       repair: {repair_command()}")
    print(f"doctor: {'casadi backend works' if works else 'casadi backend does NOT work'}; "
          f"{fails} failure(s)")
    return 0 if works else 1
