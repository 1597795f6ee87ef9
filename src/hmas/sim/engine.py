"""The closed-loop engine: one multi-rate loop that every experiment and every plant runs through.

A closed loop is a :class:`Simulation` of parts that know nothing of each other:

* a **plant**: anything with a step ``dt`` [s] and ``step(x, u, t) -> x_next`` that advances the
  state by one step with the command ``u`` held (zero-order hold). :class:`OdePlant` wraps a
  pure ``f(x, u, params)`` and the one integrator of :mod:`hmas.models.integrators`; an
  adapter that steps an outside simulator (RotorPy, a MAVLink vehicle) has the same two
  members;
* **stages** run before the controllers at their own period: sensors (with their own
  ``numpy.random.Generator``) and estimators. A stage has a ``name``, a ``period`` [s] and
  ``measure(t, x, signals) -> value``; the value is stored as ``signals[name]``;
* **controllers** at their own period, outer to inner: ``step(t, signals) -> command`` stored
  as ``signals[name]``; the plant receives the command of the controller named by
  ``command`` (default: the last one) and holds it until that controller runs again;
* an optional **contact** rule ``apply(t, x, signals) -> x`` applied after every plant step
  (e.g. :class:`hmas.sim.contact.GroundContact`);
* **probes** at their own period: ``probe(t, x, signals) -> mapping`` whose values the
  :class:`Recorder` appends to its channels (the single source of the time series kept by
  results, logs and animations);
* **events**: ``check(t, x, signals) -> reason or None``. A triggered event is logged with its
  time; a terminal one stops the run, after ``delay`` seconds if given.

Order of one tick at ``t = t0 + k dt`` (``k`` counts plant steps)::

    stages due -> controllers due -> probes due -> "sample" events -> stop?
    -> plant.step -> contact -> "step" events -> stop?

Periods are whole multiples of the plant step (checked). The run ends at ``t_end`` (``timeout``),
at a terminal event, or when the plant state stops being finite (``divergence``, always on).
With ``final_sample=True`` one last sample is taken at the end time (stages, probes and sample
events, no controller), as in a discrete-time loop that stores ``K + 1`` samples.

The engine is shape-agnostic: a state may be one world's array or a batch ``(B, ...)`` of worlds
stepped by one vectorised plant function. :class:`BatchSimulation` (:func:`simulate_batch`) adds
what independent worlds need on top of a shape: per-world stop masks (a stopped world's state
freezes), per-world events and per-world record rows; each world follows the tick order above
on one common clock.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol, runtime_checkable

import numpy as np

from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.models.integrators import euler_step, rk4_step

__all__ = [
    "Plant",
    "Stage",
    "Controller",
    "OdePlant",
    "Probe",
    "Event",
    "Recorder",
    "SimResult",
    "Simulation",
    "simulate",
    "ticks_per_period",
    "BatchSimulation",
    "BatchResult",
    "simulate_batch",
    "WORLDS_KEY",
]

_INTEGRATORS: dict[str, Callable] = {"rk4": rk4_step, "euler": euler_step}


@runtime_checkable
class Plant(Protocol):
    """A stepping plant: ``dt`` [s] and ``step(x, u, t) -> x_next``."""

    dt: float

    def step(self, x: Any, u: Any, t: float) -> Any:  # pragma: no cover - protocol
        ...


@runtime_checkable
class Stage(Protocol):
    """A sensor or estimator: ``name``, ``period`` [s], ``measure(t, x, signals) -> value``."""

    name: str
    period: float

    def measure(self, t: float, x: Any, signals: dict) -> Any:  # pragma: no cover - protocol
        ...


@runtime_checkable
class Controller(Protocol):
    """A controller: ``name``, ``period`` [s], ``step(t, signals) -> command``."""

    name: str
    period: float

    def step(self, t: float, signals: dict) -> Any:  # pragma: no cover - protocol
        ...


@dataclass(frozen=True)
class OdePlant:
    """A plant given as pure dynamics ``f(x, u, params) -> xdot`` and a fixed-step integrator.

    Attributes
    ----------
    f : callable
        ``f(x, u, params) -> xdot``.
    params : object
        Passed through to ``f`` (a frozen parameter dataclass).
    dt : float
        Integration step [s].
    method : {"rk4", "euler"}
        Integrator of :mod:`hmas.models.integrators`.
    post : callable, optional
        ``post(x) -> x`` applied after each step (e.g. quaternion renormalisation).
    """

    f: Callable
    params: Any
    dt: float
    method: str = "rk4"
    post: Callable | None = None

    def __post_init__(self) -> None:
        if not callable(self.f):
            raise InvalidInputError("OdePlant.f must be callable f(x, u, params) -> xdot")
        if self.method not in _INTEGRATORS:
            raise InvalidConfigError(f"unknown integrator {self.method!r}; accepted: "
                                     f"{', '.join(_INTEGRATORS)}")
        _check_period("OdePlant.dt", self.dt)

    def step(self, x: Any, u: Any, t: float) -> Any:
        """Advance ``x`` by ``dt`` with ``u`` held."""
        xn = _INTEGRATORS[self.method](self.f, x, u, self.params, self.dt)
        return xn if self.post is None else self.post(xn)


@dataclass(frozen=True)
class Probe:
    """What to record, and how often.

    Attributes
    ----------
    fn : callable
        ``fn(t, x, signals) -> mapping channel -> value`` (or None to record nothing this time).
    period : float or None
        [s]; None: every plant step.
    """

    fn: Callable[[float, Any, dict], Mapping[str, Any] | None]
    period: float | None = None


@dataclass(frozen=True)
class Event:
    """A condition watched during the run.

    Attributes
    ----------
    name : str
        Logged name (``"touchdown"``, ``"settled"``, ``"diverged"``, ...).
    check : callable
        ``check(t, x, signals) -> reason or None``; a truthy value triggers the event (a
        string is kept as the reason).
    when : {"sample", "step"}
        Checked after the probes of a tick (``sample``) or after the plant step and the
        contact rule (``step``, with ``t`` the time after the step).
    terminal : bool
        Stop the run when triggered.
    delay : float
        With ``terminal``: stop at the first tick at least ``delay`` seconds later.
    once : bool
        Stop checking after the first trigger.
    """

    name: str
    check: Callable[[float, Any, dict], Any]
    when: str = "sample"
    terminal: bool = True
    delay: float = 0.0
    once: bool = True

    def __post_init__(self) -> None:
        if self.when not in ("sample", "step"):
            raise InvalidConfigError(f"Event.when must be 'sample' or 'step', got {self.when!r}")
        if not (math.isfinite(self.delay) and self.delay >= 0.0):
            raise InvalidConfigError(f"Event.delay must be a finite number >= 0, got {self.delay}")


class Recorder:
    """Time series kept as lists while running and returned as arrays.

    Channels are created on first use; each channel is a list of values appended in time
    order. :meth:`arrays` stacks every channel with ``numpy.asarray`` (ragged or non-numeric
    channels stay lists).
    """

    def __init__(self) -> None:
        self._ch: dict[str, list] = {}

    def append(self, name: str, value: Any) -> None:
        """Append ``value`` to channel ``name``."""
        ch = self._ch.get(name)
        if ch is None:
            ch = self._ch[name] = []
        ch.append(value)

    def extend(self, values: Mapping[str, Any]) -> None:
        """Append each ``values[name]`` to its channel."""
        for k, v in values.items():
            self.append(k, v)

    def channel(self, name: str) -> list:
        """The list of values of ``name`` (empty if never recorded)."""
        return self._ch.get(name, [])

    def __contains__(self, name: str) -> bool:
        return name in self._ch

    def names(self) -> list[str]:
        return list(self._ch)

    def arrays(self) -> dict[str, Any]:
        """Every channel as an array (lists where the values do not stack)."""
        out: dict[str, Any] = {}
        for k, v in self._ch.items():
            try:
                a = np.asarray(v)
                out[k] = a if a.dtype != object else v
            except ValueError:
                out[k] = v
        return out


@dataclass
class SimResult:
    """What a run returns.

    Attributes
    ----------
    t : float
        Time at the end [s].
    x : Any
        State at the end.
    steps : int
        Plant steps taken.
    stop_reason : str
        ``"timeout"``, ``"divergence"`` or the name of the terminal event.
    events : list of (float, str, str)
        ``(time, name, reason)`` of every triggered event, in order.
    records : dict
        The recorder's channels as arrays.
    signals : dict
        The last value of every signal (stage outputs, commands, contact flags).
    """

    t: float
    x: Any
    steps: int
    stop_reason: str
    events: list = field(default_factory=list)
    records: dict = field(default_factory=dict)
    signals: dict = field(default_factory=dict)

    def event_time(self, name: str) -> float | None:
        """Time of the first trigger of event ``name`` (None if it never triggered)."""
        for t, n, _ in self.events:
            if n == name:
                return t
        return None


def _time(what: str, t: Any) -> float:
    """``t`` as a float time [s]: any real number (NumPy scalars too) but a bool, finite."""
    if isinstance(t, (bool, np.bool_)) or not isinstance(t, (int, float, np.integer,
                                                            np.floating)) \
            or not math.isfinite(t):
        raise InvalidConfigError(f"{what} must be a finite time [s] (a real number), got {t!r}")
    return float(t)


def _check_period(what: str, period: float) -> None:
    if isinstance(period, bool) or not isinstance(period, (int, float)) \
            or not math.isfinite(period) or period <= 0:
        raise InvalidConfigError(f"{what} must be a finite number > 0 [s], got {period!r}")


def ticks_per_period(period: float, dt: float, what: str = "period") -> int:
    """Number of plant steps ``dt`` in ``period``; raises unless it is a whole number >= 1."""
    _check_period(what, period)
    m = int(round(period / dt))
    if m < 1 or abs(m * dt - period) > 1e-9 * max(1.0, period):
        raise InvalidConfigError(
            f"{what} {period} s must be a whole multiple of the plant step {dt} s")
    return m


def _finite(x: Any) -> bool:
    """Whether every entry of a float state is finite. Fast path: one sum (a NaN or inf
    entry makes it non-finite); only when the sum is not finite (a non-finite entry, or
    finite entries near the float limit whose sum overflows) are the entries checked one
    by one, so the answer is exact."""
    if isinstance(x, np.ndarray):
        k = x.dtype.kind
        if k == "f":
            return math.isfinite(np.add.reduce(x, axis=None)) or bool(np.isfinite(x).all())
        return bool(np.isfinite(x).all()) if k == "c" else True
    if isinstance(x, float):
        return math.isfinite(x)
    return True


def _events_by_when(events: Sequence[Event]) -> dict[str, list[tuple[int, Event]]]:
    """``{"sample": [(i, event)], "step": [...]}``: the events checked at each point of a
    tick with their index in ``events`` (shared by :class:`Simulation` and
    :class:`BatchSimulation`)."""
    return {w: [(i, ev) for i, ev in enumerate(events) if ev.when == w]
            for w in ("sample", "step")}


def _stages_and_controllers(sim: Any, t: float, with_controllers: bool) -> None:
    """The stages, then the controllers due at tick ``sim.k`` (shared by :class:`Simulation`
    and :class:`BatchSimulation`): outputs go to ``sim.signals``; the output of the controller
    named ``sim.command`` becomes the held plant input ``sim.u``."""
    k, x, sig = sim.k, sim.x, sim.signals
    for s, m in sim.stages:
        if k % m == 0:
            sig[s.name] = s.measure(t, x, sig)
    if with_controllers:
        for c, m in sim.controllers:
            if k % m == 0:
                out = c.step(t, sig)
                sig[c.name] = out
                if c.name == sim.command:
                    sim.u = out


class Simulation:
    """One closed loop, advanced tick by tick (:meth:`tick`) or to an end time (:meth:`run`).

    Parameters
    ----------
    plant : Plant
        ``dt`` and ``step(x, u, t)``.
    x0 : state
        Initial state (copied when it is an array).
    stages : sequence of Stage
        Sensors and estimators, in the order they run.
    controllers : sequence of Controller
        Outer to inner.
    probes : sequence of Probe
    events : sequence of Event
    contact : object with ``apply(t, x, signals) -> x``, optional
    command : str, optional
        Name of the controller whose output drives the plant (default: the last controller).
    u0 : command, optional
        Command held before the driving controller first runs (needed when the plant steps
        before it, never the case with the default periods).
    t0 : float
        Initial time [s].
    signals : dict, optional
        Initial signals (e.g. constant inputs a stage reads).
    check_finite : bool
        Stop with ``"divergence"`` when the plant state is not finite after a step.
    """

    def __init__(self, plant: Plant, x0: Any, *, stages: Sequence[Stage] = (),
                 controllers: Sequence[Controller] = (), probes: Sequence[Probe] = (),
                 events: Sequence[Event] = (), contact: Any = None, command: str | None = None,
                 u0: Any = None, t0: float = 0.0, signals: dict | None = None,
                 check_finite: bool = True) -> None:
        if not (hasattr(plant, "step") and hasattr(plant, "dt")):
            raise InvalidInputError("plant must have a step(x, u, t) method and a dt [s]")
        self.plant = plant
        self.dt = float(plant.dt)
        _check_period("plant dt", self.dt)
        self.x = x0.copy() if isinstance(x0, np.ndarray) else x0
        self.t0 = _time("t0", t0)
        self.k = 0
        self.signals: dict = dict(signals or {})
        self.recorder = Recorder()
        self.events_log: list = []
        self.stop_reason: str | None = None
        self._stop_at: float | None = None
        self._pending: str | None = None
        self.stages = [(s, ticks_per_period(s.period, self.dt, f"period of stage {s.name!r}"))
                       for s in stages]
        self.controllers = [(c, ticks_per_period(c.period, self.dt,
                                                 f"period of controller {c.name!r}"))
                            for c in controllers]
        names = [c.name for c, _ in self.controllers]
        if command is not None and command not in names:
            raise InvalidConfigError(f"command {command!r} names no controller; controllers: "
                                     f"{', '.join(names) or 'none'}")
        self.command = command if command is not None else (names[-1] if names else None)
        self.u = u0
        self.probes = [(p, 1 if p.period is None else
                        ticks_per_period(p.period, self.dt, "probe period")) for p in probes]
        self.events = list(events)
        self._by_when = _events_by_when(self.events)
        self._fired: set[int] = set()
        self.contact = contact
        self.check_finite = bool(check_finite)

    # ------------------------------------------------------------------ time
    @property
    def t(self) -> float:
        """Current time [s] (``t0 + k dt``)."""
        return self.t0 + self.k * self.dt

    @property
    def stopped(self) -> bool:
        return self.stop_reason is not None

    # ------------------------------------------------------------------ parts of a tick
    def _sample(self, t: float, with_controllers: bool) -> None:
        k, x, sig = self.k, self.x, self.signals
        _stages_and_controllers(self, t, with_controllers)
        for p, m in self.probes:
            if k % m == 0:
                vals = p.fn(t, x, sig)
                if vals:
                    self.recorder.extend(vals)
        self._check_events("sample", t)

    def _check_events(self, when: str, t: float) -> None:
        for i, ev in self._by_when[when]:
            if ev.once and i in self._fired:
                continue
            r = ev.check(t, self.x, self.signals)
            if r is None or not bool(r):
                continue
            self._fired.add(i)
            self.events_log.append((t, ev.name, r if isinstance(r, str) else ""))
            if ev.terminal and self._stop_at is None:
                self._stop_at, self._pending = t + ev.delay, ev.name
        if self._stop_at is not None and t >= self._stop_at - 1e-12:
            self.stop_reason = self._pending

    # ------------------------------------------------------------------ public stepping
    def tick(self) -> bool:
        """Sample (stages, controllers, probes, events) at ``t``, then one plant step.

        Returns False (and takes no step) once the run has stopped.
        """
        if self.stop_reason is not None:
            return False
        t = self.t0 + self.k * self.dt
        self._sample(t, True)
        if self.stop_reason is not None:
            return False
        if self.u is None and self.command is not None:
            raise InvalidConfigError("the plant must step before its controller has run: "
                                     "give u0 or a controller period that divides its start")
        x = self.plant.step(self.x, self.u, t)
        self.k += 1
        t = self.t0 + self.k * self.dt
        if self.contact is not None:
            x = self.contact.apply(t, x, self.signals)
        self.x = x
        if self.check_finite and not _finite(x):
            self.events_log.append((t, "divergence", "non-finite state"))
            self.stop_reason = "divergence"
            return False
        if self._by_when["step"] or self._stop_at is not None:
            self._check_events("step", t)
        return self.stop_reason is None

    def run(self, t_end: float, *, final_sample: bool = False) -> SimResult:
        """Tick until ``t_end`` [s] (``timeout``) or an earlier stop; see the module docstring."""
        t_end = _time("t_end", t_end)
        n_end = int(math.ceil((t_end - self.t0) / self.dt - 1e-9))
        while self.k < n_end and self.tick():
            pass
        if not self.stopped:
            if final_sample:
                self._sample(self.t, False)
            if not self.stopped:
                self.stop_reason = "timeout"
        return self.result()

    def result(self) -> SimResult:
        """The run so far as a :class:`SimResult`."""
        return SimResult(t=self.t, x=self.x, steps=self.k,
                         stop_reason=self.stop_reason or "running",
                         events=list(self.events_log), records=self.recorder.arrays(),
                         signals=dict(self.signals))


def simulate(plant: Plant, x0: Any, t_end: float, *, stages: Iterable[Stage] = (),
             controllers: Iterable[Controller] = (), probes: Iterable[Probe] = (),
             events: Iterable[Event] = (), contact: Any = None, command: str | None = None,
             u0: Any = None, t0: float = 0.0, signals: dict | None = None,
             final_sample: bool = False, check_finite: bool = True) -> SimResult:
    """Build a :class:`Simulation` and run it to ``t_end``; see the module docstring."""
    sim = Simulation(plant, x0, stages=list(stages), controllers=list(controllers),
                     probes=list(probes), events=list(events), contact=contact,
                     command=command, u0=u0, t0=t0, signals=signals, check_finite=check_finite)
    return sim.run(t_end, final_sample=final_sample)


# ---------------------------------------------------------------------------- batched worlds
WORLDS_KEY = "__worlds__"
"""Reserved key of a batched probe's mapping: a bool mask (B,) of the worlds whose values are
valid this time (default: every active world)."""


@dataclass
class BatchResult:
    """What a batched run returns (:class:`BatchSimulation`).

    Attributes
    ----------
    t : float
        Common clock at the end [s].
    x : Any
        States of all worlds at the end, shaped ``(B, ...)`` (a stopped world frozen at its
        stop).
    steps : ndarray of int, shape (B,)
        Plant steps taken by each world.
    stop_reason : list of str, length B
        Per world: ``"timeout"``, ``"divergence"`` or the name of its terminal event.
    stop_time : ndarray, shape (B,)
        Time [s] at which each world stopped.
    events : list of list of (float, str, str)
        Per world, ``(time, name, reason)`` of its triggered events in order.
    records : dict
        Channel -> array ``(S, B, ...)`` of the rows appended at each recording.
    masks : dict
        Channel -> bool ``(S, B)``: which worlds each row is valid for.
    signals : dict
        The last value of every signal (batched values).
    """

    t: float
    x: Any
    steps: np.ndarray
    stop_reason: list
    stop_time: np.ndarray
    events: list
    records: dict
    masks: dict
    signals: dict = field(default_factory=dict)

    @property
    def n_worlds(self) -> int:
        return len(self.stop_reason)

    def world(self, b: int) -> SimResult:
        """World ``b`` as the :class:`SimResult` of a one-world run (records sliced, time of
        its own stop, ``signals`` left batched)."""
        if not 0 <= int(b) < self.n_worlds:
            raise InvalidInputError(f"world {b} out of range 0..{self.n_worlds - 1}")
        b = int(b)
        rec = {k: v[self.masks[k][:, b], b] for k, v in self.records.items()}
        return SimResult(t=float(self.stop_time[b]), x=self.x[b], steps=int(self.steps[b]),
                         stop_reason=self.stop_reason[b], events=list(self.events[b]),
                         records=rec, signals=self.signals)


def _row_finite(x: np.ndarray) -> np.ndarray:
    if x.dtype.kind not in "fc":
        return np.ones(x.shape[0], dtype=bool)
    return np.isfinite(x.reshape(x.shape[0], -1)).all(axis=1)


class BatchSimulation:
    """``B`` independent closed loops of the same structure advanced in lock step.

    The state is an array ``x`` shaped ``(B, ...)``; the plant, stages, controllers, contact
    rule and probes are the batched (vectorised) versions of one world's parts and see the
    whole batch. The engine adds what a batch needs beyond a shape:

    * ``signals["active"]``: bool ``(B,)``, the worlds still running at this sample (a stage
      that draws noise draws only for them, so each world's generator sees the draws of the
      one-world run). It is one array object until a world stops (then a new one), so a part
      may cache what it derives from it by identity; parts must not modify it;
    * per-world stop: a world stops at its own terminal event, divergence or the end; its
      state then freezes (the plant output is discarded for it) and it is no longer sampled.
      While every world runs, the plant's output array becomes the state as it is (as in
      :class:`Simulation`), so a plant returns a new array, not a buffer it reuses;
    * per-world events: ``Event.check`` returns a per-world value (a bool array ``(B,)`` or a
      sequence of reasons / None), logged per world with the same ``once``/``delay`` rules as
      one world;
    * probes return ``channel -> (B, ...)`` arrays (optionally with :data:`WORLDS_KEY`); each
      world's series is the rows recorded while it was active (:meth:`BatchResult.world`).

    Tick order and end rules are those of :class:`Simulation` (module docstring), world by
    world, on one common clock. Parameters as :class:`Simulation`; ``x0`` must be an array
    with a leading world axis.
    """

    def __init__(self, plant: Plant, x0: np.ndarray, *, stages: Sequence[Stage] = (),
                 controllers: Sequence[Controller] = (), probes: Sequence[Probe] = (),
                 events: Sequence[Event] = (), contact: Any = None, command: str | None = None,
                 u0: Any = None, t0: float = 0.0, signals: dict | None = None,
                 check_finite: bool = True) -> None:
        if not isinstance(x0, np.ndarray) or x0.ndim < 1 or x0.shape[0] < 1:
            raise InvalidInputError("a batched state must be an array shaped (B, ...) with "
                                    "B >= 1 worlds")
        # reuse the one-world validation of periods, command and plant
        self._one = Simulation(plant, x0, stages=stages, controllers=controllers,
                               probes=probes, events=events, contact=contact, command=command,
                               u0=u0, t0=t0, signals=signals, check_finite=check_finite)
        o = self._one
        self.plant, self.dt, self.t0, self.x = o.plant, o.dt, o.t0, o.x
        self.stages, self.controllers, self.probes = o.stages, o.controllers, o.probes
        self.events, self.contact, self.command, self.u = o.events, o.contact, o.command, o.u
        self.check_finite = o.check_finite
        self.signals = o.signals
        B = x0.shape[0]
        self.B = B
        self.k = 0
        self.steps = np.zeros(B, dtype=np.int64)
        self.done = np.zeros(B, dtype=bool)
        self.reason: list = [None] * B
        self.stop_time = np.full(B, np.nan)
        self.log: list = [[] for _ in range(B)]
        self._fired = np.zeros((len(self.events), B), dtype=bool)
        self._by_when = _events_by_when(self.events)
        self._live_cache: list = [None] * len(self.events)
        self._stop_at = np.full(B, np.nan)
        self._pending: list = [None] * B
        self._n_pending = 0  # worlds with a terminal event waiting for its delay
        self._act = ~self.done  # running worlds (a new array at each change: callers keep it)
        self._n_act = B
        self._rows: dict[str, list] = {}
        self._masks: dict[str, list] = {}

    @property
    def t(self) -> float:
        """Common clock [s] (``t0 + k dt``)."""
        return self.t0 + self.k * self.dt

    def _stop(self, mask: np.ndarray, reason: Any, t: float) -> None:
        """Stop the running worlds of ``mask`` with ``reason`` (a string, or per world). A
        stopped world's pending delayed stop is dropped (whatever stopped it: the due stop
        itself, divergence, timeout), so ``_n_pending`` counts running worlds only."""
        new = np.flatnonzero(mask & ~self.done)
        for b in new:
            self.reason[b] = reason if isinstance(reason, str) else reason[b]
            self.stop_time[b] = t
        if len(new):
            self.done[new] = True
            self._act = ~self.done
            self._n_act -= len(new)
            if self._n_pending:
                pend = new[~np.isnan(self._stop_at[new])]
                self._n_pending -= len(pend)
                self._stop_at[pend] = np.nan

    def _sample(self, t: float, with_controllers: bool) -> None:
        act = self._act
        k, x, sig = self.k, self.x, self.signals
        sig["active"] = act
        _stages_and_controllers(self, t, with_controllers)
        for p, m in self.probes:
            if k % m == 0:
                vals = p.fn(t, x, sig)
                if vals:
                    w = vals.get(WORLDS_KEY)
                    valid = act if w is None or w is act else act & np.asarray(w, dtype=bool)
                    for name, v in vals.items():
                        if name != WORLDS_KEY:
                            self._rows.setdefault(name, []).append(v)
                            self._masks.setdefault(name, []).append(valid)
        self._check_events("sample", t, act)

    def _live(self, i: int, ev: Event, act: np.ndarray) -> tuple:
        """``(act, worlds event i is checked for, any)``, kept until ``act`` changes or the
        event fires."""
        c = self._live_cache[i]
        if c is None or c[0] is not act:
            live = act & ~self._fired[i] if ev.once else act
            c = self._live_cache[i] = (act, live, bool(live.any()))
        return c

    def _check_events(self, when: str, t: float, act: np.ndarray) -> None:
        for i, ev in self._by_when[when]:
            _, live, some = self._live(i, ev, act)
            if not some:
                continue
            r = ev.check(t, self.x, self.signals)
            if r is None:
                continue
            if isinstance(r, np.ndarray) and r.dtype == bool:
                hit = np.flatnonzero(r & live)
                reasons = None
            else:
                reasons = list(r)
                hit = [b for b in np.flatnonzero(live) if reasons[b] is not None
                       and bool(reasons[b])]
            if len(hit):
                self._live_cache[i] = None
            for b in hit:
                self._fired[i, b] = True
                rb = reasons[b] if reasons is not None else ""
                self.log[b].append((t, ev.name, rb if isinstance(rb, str) else ""))
                if ev.terminal and math.isnan(self._stop_at[b]):
                    self._stop_at[b], self._pending[b] = t + ev.delay, ev.name
                    self._n_pending += 1
        if self._n_pending:
            due = act & ~np.isnan(self._stop_at) & (t >= self._stop_at - 1e-12)
            if due.any():
                self._stop(due, self._pending, t)  # drops their pending stops

    def tick(self) -> bool:
        """One tick of every running world; False once every world has stopped."""
        if not self._n_act:
            return False
        self._sample(self.t, True)
        act = self._act
        if not self._n_act:
            return False
        if self.command is not None and self.u is None:
            raise InvalidConfigError("the plant must step before its controller has run: "
                                     "give u0 or a controller period that divides its start")
        with np.errstate(invalid="ignore", divide="ignore", over="ignore"):
            xn = self.plant.step(self.x, self.u, self.t)
        self.k += 1
        t = self.t
        if self.contact is not None:
            xn = self.contact.apply(t, xn, self.signals)
        every = self._n_act == self.B
        if every and xn is not self.x:
            x = xn  # as the one-world loop, the state is the plant's output
        else:
            x = self.x.copy()
            x[act] = xn[act]
        self.x = x
        if every:
            self.steps += 1
        else:
            self.steps[act] += 1
        if self.check_finite and not _finite(x):  # one sum; rows only when not finite
            bad = act & ~_row_finite(x)
            if bad.any():
                for b in np.flatnonzero(bad):
                    self.log[b].append((t, "divergence", "non-finite state"))
                self._stop(bad, "divergence", t)
        if self._by_when["step"] or self._n_pending:
            self._check_events("step", t, self._act)
        return self._n_act > 0

    def run(self, t_end: float, *, final_sample: bool = False) -> BatchResult:
        """Tick until ``t_end`` [s] or until every world has stopped (see the class doc)."""
        t_end = _time("t_end", t_end)
        n_end = int(math.ceil((t_end - self.t0) / self.dt - 1e-9))
        while self.k < n_end and self.tick():
            pass
        if self._n_act:
            if final_sample:
                self._sample(self.t, False)
            self._stop(~self.done, "timeout", self.t)
        return self.result()

    def result(self) -> BatchResult:
        """The batched run so far."""
        rec, masks = {}, {}
        for name, rows in self._rows.items():
            try:
                rec[name] = np.asarray(rows)
            except ValueError:
                rec[name] = np.asarray(rows, dtype=object)
            masks[name] = np.asarray(self._masks[name], dtype=bool).reshape(len(rows), self.B)
        stop_t = np.where(np.isnan(self.stop_time), self.t, self.stop_time)
        return BatchResult(t=self.t, x=self.x, steps=self.steps.copy(),
                           stop_reason=[r or "running" for r in self.reason],
                           stop_time=stop_t, events=[list(v) for v in self.log],
                           records=rec, masks=masks, signals=dict(self.signals))


def simulate_batch(plant: Plant, x0: np.ndarray, t_end: float, *,
                   stages: Iterable[Stage] = (), controllers: Iterable[Controller] = (),
                   probes: Iterable[Probe] = (), events: Iterable[Event] = (),
                   contact: Any = None, command: str | None = None, u0: Any = None,
                   t0: float = 0.0, signals: dict | None = None, final_sample: bool = False,
                   check_finite: bool = True) -> BatchResult:
    """Build a :class:`BatchSimulation` of ``B = len(x0)`` worlds and run it to ``t_end``."""
    sim = BatchSimulation(plant, x0, stages=list(stages), controllers=list(controllers),
                          probes=list(probes), events=list(events), contact=contact,
                          command=command, u0=u0, t0=t0, signals=signals,
                          check_finite=check_finite)
    return sim.run(t_end, final_sample=final_sample)
