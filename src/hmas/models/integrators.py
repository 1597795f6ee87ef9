"""The fixed-step integrators of hmas, for dynamics written as ``f(x, u, params) -> xdot``.

This is the only place where a Runge-Kutta or Euler step is written. The steps use nothing
but ``+``, ``*`` and calls of ``f``, so the same function integrates NumPy arrays (the plants
of :mod:`hmas.sim`) and CasADi expressions (the discretised prediction models of
:mod:`hmas.control.nmpc` and the tilting plant's code-generated step); :func:`on_lists`
traces a step once into straight Python code on lists of floats, for small states whose
dynamics are written on Python floats (a 13-state quadrotor: numpy's per-call overhead on
13-element arrays costs more than the arithmetic). It lives in the models
layer so that controllers and models may discretise without importing the simulation engine;
:mod:`hmas.sim` re-exports it.
"""

from __future__ import annotations

import re
from collections.abc import Callable

import numpy as np

__all__ = ["rk4_step", "euler_step", "on_lists"]

Dynamics = Callable[[np.ndarray, np.ndarray, object], np.ndarray]


def rk4_step(f: Dynamics, x: np.ndarray, u: np.ndarray, params: object, dt: float) -> np.ndarray:
    """One classical Runge-Kutta 4 step of ``ẋ = f(x, u, params)`` with ``u`` held constant.

    Parameters
    ----------
    f : callable
        ``f(x, u, params) -> xdot``, same shape as ``x``.
    x : ndarray or CasADi expression
        State at the start of the step.
    u : ndarray or CasADi expression
        Input held over the step (zero-order hold).
    params : object
        Passed through to ``f``.
    dt : float
        Step [s].
    """
    k1 = f(x, u, params)
    k2 = f(x + 0.5 * dt * k1, u, params)
    k3 = f(x + 0.5 * dt * k2, u, params)
    k4 = f(x + dt * k3, u, params)
    return x + (dt / 6.0) * (k1 + 2.0 * k2 + 2.0 * k3 + k4)


def euler_step(f: Dynamics, x: np.ndarray, u: np.ndarray, params: object, dt: float) -> np.ndarray:
    """One explicit Euler step of ``ẋ = f(x, u, params)``."""
    return x + dt * f(x, u, params)


# ---------------------------------------------------------------- the same step on float lists
class _Scalar:
    """A traced scalar (the step size and constants): Python code of its value."""

    def __init__(self, code: str) -> None:
        self.code = code

    @staticmethod
    def _c(o) -> str:
        return o.code if isinstance(o, _Scalar) else repr(float(o))

    def __mul__(self, o):
        if isinstance(o, _Vector):
            return o.__rmul__(self)
        return _Scalar(f"({self.code} * {self._c(o)})")

    def __rmul__(self, o):
        return _Scalar(f"({self._c(o)} * {self.code})")

    def __truediv__(self, o):
        return _Scalar(f"({self.code} / {self._c(o)})")

    def __rtruediv__(self, o):
        return _Scalar(f"({self._c(o)} / {self.code})")

    def __add__(self, o):
        return _Scalar(f"({self.code} + {self._c(o)})")

    __radd__ = __add__


class _Vector:
    """A traced state: an element-wise expression of named list variables."""

    def __init__(self, code: str, names: tuple, tracer: _Tracer) -> None:
        self.code, self.names, self.tracer = code, names, tracer

    def _join(self, o: _Vector) -> tuple:
        return self.names + tuple(n for n in o.names if n not in self.names)

    def __add__(self, o):
        return _Vector(f"({self.code} + {o.code})", self._join(o), self.tracer)

    def __sub__(self, o):
        return _Vector(f"({self.code} - {o.code})", self._join(o), self.tracer)

    def __rmul__(self, c):
        name = self.tracer.scalar(c)
        return _Vector(f"({name} * {self.code})", self.names, self.tracer)

    __mul__ = __rmul__


class _Tracer:
    """Records the calls of ``f`` and the element-wise combinations of one step."""

    def __init__(self) -> None:
        self.lines: list[str] = []
        self.n = 0

    def scalar(self, c) -> str:
        code = c.code if isinstance(c, _Scalar) else repr(float(c))
        self.n += 1
        self.lines.append(f"    c{self.n} = {code}")
        return f"c{self.n}"

    def materialise(self, v: _Vector) -> str:
        if v.code in v.names:  # a variable as it is
            return v.code
        self.n += 1
        loop = ", ".join(f"{n}_" for n in v.names)
        expr = v.code
        for nm in sorted(v.names, key=len, reverse=True):
            expr = re.sub(rf"\b{nm}\b", f"{nm}_", expr)
        self.lines.append(f"    s{self.n} = [{expr} for {loop} in zip({', '.join(v.names)})]"
                          if len(v.names) > 1 else
                          f"    s{self.n} = [{expr} for {loop} in {v.names[0]}]")
        return f"s{self.n}"

    def f(self, x: _Vector, u, params) -> _Vector:
        arg = self.materialise(x)
        self.n += 1
        k = f"k{self.n}"
        self.lines.append(f"    {k} = f({arg}, u, params)")
        return _Vector(k, (k,), self)


def on_lists(step: Callable) -> Callable:
    """``step`` (:func:`rk4_step`, :func:`euler_step`) as straight Python code on lists.

    The step is traced once with symbolic operands: each call of ``f`` and each
    element-wise combination of states is recorded and written out as a list comprehension,
    with the same operations in the same order, so the result is the same floats, bit for
    bit, as ``step`` on arrays of those floats.

    Parameters
    ----------
    step : callable
        ``step(f, x, u, params, dt)`` built from ``+``, ``-``, scalar ``*`` and calls of ``f``.

    Returns
    -------
    callable
        ``g(f, x, u, params, dt) -> list`` for ``x`` a list of floats and ``f(x, u, params)``
        returning a list of floats of the same length.
    """
    tr = _Tracer()
    out = step(tr.f, _Vector("x", ("x",), tr), None, None, _Scalar("dt"))
    res = tr.materialise(out)
    src = "def _step(f, x, u, params, dt):\n" + "\n".join(tr.lines) + f"\n    return {res}\n"
    ns: dict = {}
    exec(compile(src, f"<on_lists({getattr(step, '__name__', 'step')})>", "exec"), ns)
    fn = ns["_step"]
    fn.__doc__ = f"{getattr(step, '__name__', 'step')} on lists of floats:\n{src}"
    return fn
