"""Moving landing platform (thesis §5.2.2, (5.5)): a point on the ground plane with bounded,
unknown acceleration, and the paths it drives.

Every path is a pure function of time ``state(t) -> (p (3,), v (3,), a (3,))`` in the world
frame [m, m/s, m/s²] with ``z = 0``. Before ``t_start`` the platform stands still at its start
point (the thesis's target waits until the drone tracks it, §5.4.3). Speeds ramp up over
``ramp_s`` seconds so the acceleration stays bounded.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from hmas.errors import InvalidConfigError, InvalidInputError

__all__ = [
    "target_dynamics",
    "TargetPath",
    "StillPath",
    "StraightPath",
    "RoundedRectanglePath",
    "CirclePath",
    "FigureEightPath",
    "RandomAccelerationPath",
    "SpikedPath",
    "spike_offset",
    "make_path",
    "PATH_KINDS",
    "TARGET_MOTIONS",
    "cv_transition",
    "cv_process_noise",
    "MovingTarget3D",
]


def target_dynamics(x: np.ndarray, a: np.ndarray, params: object = None) -> np.ndarray:
    """(5.5): ``ṗ_t = v_t, v̇_t = a_t``; ``x = [p_t, v_t]`` (6,), ``a = [a_x, a_y, 0]``."""
    return np.concatenate([x[3:6], np.asarray(a, float)])


def _speed_profile(tau: float, v: float, ramp: float) -> tuple[float, float, float]:
    """Arc length, speed and tangential acceleration at time ``tau`` after the start for a
    linear ramp to ``v`` over ``ramp`` seconds."""
    if tau <= 0:
        return 0.0, 0.0, 0.0
    if ramp <= 0:
        return v * tau, v, 0.0
    if tau < ramp:
        acc = v / ramp
        return 0.5 * acc * tau * tau, acc * tau, acc
    return 0.5 * v * ramp + v * (tau - ramp), v, 0.0


@dataclass(frozen=True)
class TargetPath:
    """Base class: subclasses implement :meth:`geometry` (point, tangent, curvature at arc
    length ``s``) and :meth:`length`; speed follows :func:`_speed_profile`."""

    speed: float = 1.2  # cruise speed [m/s]
    t_start: float = 0.0  # time the platform starts moving [s]
    ramp_s: float = 2.0  # speed ramp duration [s]
    origin: tuple = (0.0, 0.0)  # start point [m]

    def __post_init__(self) -> None:
        if not (np.isfinite(self.speed) and self.speed >= 0):
            raise InvalidConfigError(f"path speed must be finite and >= 0 [m/s], got {self.speed}")
        if not (np.isfinite(self.ramp_s) and self.ramp_s >= 0):
            raise InvalidConfigError(f"path ramp_s must be finite and >= 0 [s], got {self.ramp_s}")
        if not np.isfinite(self.t_start):
            raise InvalidConfigError(f"path t_start must be finite [s], got {self.t_start}")
        o = np.asarray(self.origin, dtype=float)
        if o.shape != (2,) or not np.all(np.isfinite(o)):
            raise InvalidConfigError(
                f"path origin must be 2 finite numbers [m], got {self.origin!r}")
        for name in ("radius", "amplitude"):  # the size of the circle / figure-eight paths
            v = getattr(self, name, None)
            if v is not None and not (np.isfinite(v) and v > 0):
                raise InvalidConfigError(f"path {name} must be finite and > 0 [m], got {v}")

    def geometry(self, s: float) -> tuple[np.ndarray, np.ndarray, float]:
        raise NotImplementedError

    def with_start(self, t_start: float) -> TargetPath:
        """A copy starting at ``t_start``."""
        from dataclasses import replace

        return replace(self, t_start=float(t_start))

    def state(self, t: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(p, v, a)`` at time ``t`` [s] (finite ``t`` only)."""
        if not math.isfinite(t):
            raise InvalidInputError(f"path time must be finite [s], got {t}")
        s, sp, acc_t = _speed_profile(t - self.t_start, self.speed, self.ramp_s)
        pt, tg, kappa = self.geometry(s)
        n = np.array([-tg[1], tg[0]])
        p = np.array([pt[0] + self.origin[0], pt[1] + self.origin[1], 0.0])
        v = np.array([*(sp * tg), 0.0])
        a = np.array([*(acc_t * tg + kappa * sp * sp * n), 0.0])
        return p, v, a

    @property
    def max_acceleration(self) -> float:
        """Bound on |a| over the path [m/s²] (sampled)."""
        ts = self.t_start + np.linspace(0, 120.0, 6001)
        return float(max(np.linalg.norm(self.state(t)[2]) for t in ts))


@dataclass(frozen=True)
class StillPath(TargetPath):
    """A platform that never moves."""

    speed: float = 0.0

    def geometry(self, s):
        return np.zeros(2), np.array([1.0, 0.0]), 0.0


@dataclass(frozen=True)
class StraightPath(TargetPath):
    """Straight line along ``heading`` [rad]."""

    heading: float = 0.0

    def geometry(self, s):
        tg = np.array([np.cos(self.heading), np.sin(self.heading)])
        return s * tg, tg, 0.0


@dataclass(frozen=True)
class RoundedRectanglePath(TargetPath):
    """Rounded rectangle (§5.4.3, Fig. 5.4): straight sides of ``length_x`` × ``length_y``
    metres joined by quarter circles of radius ``corner_radius``; counter-clockwise, starting
    at the beginning of the first x side. Corner acceleration ``speed² / corner_radius``."""

    length_x: float = 6.0
    length_y: float = 3.0
    corner_radius: float = 1.0

    def __post_init__(self) -> None:
        super().__post_init__()
        sizes = (self.length_x, self.length_y, self.corner_radius)
        if not (np.all(np.isfinite(sizes)) and min(self.length_x, self.length_y) >= 0
                and self.corner_radius > 0):
            raise InvalidConfigError(
                "rounded rectangle needs finite sides >= 0 and a radius > 0 [m], got "
                f"length_x={self.length_x}, length_y={self.length_y}, "
                f"corner_radius={self.corner_radius}")

    def geometry(self, s):
        r = self.corner_radius
        arc = 0.5 * np.pi * r
        segs = [self.length_x, arc, self.length_y, arc, self.length_x, arc, self.length_y, arc]
        total = sum(segs)
        s = s % total
        pos = np.zeros(2)
        heading = 0.0
        for k, L in enumerate(segs):
            tg = np.array([np.cos(heading), np.sin(heading)])
            if k % 2 == 0:
                if s <= L:
                    return pos + s * tg, tg, 0.0
                pos = pos + L * tg
            else:
                nrm = np.array([-tg[1], tg[0]])
                centre = pos + r * nrm
                if s <= L:
                    ang = s / r
                    h = heading + ang
                    p = centre + r * np.array([np.sin(h), -np.cos(h)])
                    return p, np.array([np.cos(h), np.sin(h)]), 1.0 / r
                heading += 0.5 * np.pi
                pos = centre + r * np.array([np.sin(heading), -np.cos(heading)])
            s -= L
        return pos, np.array([np.cos(heading), np.sin(heading)]), 0.0


@dataclass(frozen=True)
class CirclePath(TargetPath):
    """Circle of ``radius`` starting at the origin point heading +x (centre at +y)."""

    radius: float = 2.0

    def geometry(self, s):
        h = s / self.radius
        p = self.radius * np.array([np.sin(h), 1.0 - np.cos(h)])
        return p, np.array([np.cos(h), np.sin(h)]), 1.0 / self.radius


@dataclass(frozen=True)
class FigureEightPath(TargetPath):
    """Figure eight (lemniscate of Gerono ``x = A sin θ, y = A sin θ cos θ``) traversed at
    constant speed (arc length tabulated)."""

    amplitude: float = 3.0

    def _table(self):
        th = np.linspace(0, 2 * np.pi, 4001)
        dx = self.amplitude * np.cos(th)
        dy = self.amplitude * np.cos(2 * th)
        ds = np.hypot(dx, dy)
        s = np.concatenate([[0.0], np.cumsum(0.5 * (ds[1:] + ds[:-1]) * np.diff(th))])
        return th, s

    def geometry(self, s):
        th, stab = self._table()
        total = stab[-1]
        t = float(np.interp(s % total, stab, th))
        A = self.amplitude
        d1 = np.array([A * np.cos(t), A * np.cos(2 * t)])
        d2 = np.array([-A * np.sin(t), -2 * A * np.sin(2 * t)])
        nd = np.linalg.norm(d1)
        kappa = (d1[0] * d2[1] - d1[1] * d2[0]) / nd**3
        return np.array([A * np.sin(t), 0.5 * A * np.sin(2 * t)]), d1 / nd, float(kappa)


@dataclass(frozen=True)
class RandomAccelerationPath(TargetPath):
    """Random bounded acceleration: a piecewise-constant acceleration redrawn every
    ``hold_s`` seconds, uniformly in the disc of radius ``a_max``, with the speed kept below
    ``speed`` by a braking term. Pre-integrated on a 10 ms grid from ``seed`` (deterministic).
    """

    a_max: float = 1.0  # [m/s^2]
    hold_s: float = 1.0
    duration_s: float = 120.0
    seed: int = 0
    _grid: tuple = field(default=(), compare=False, repr=False)

    def __post_init__(self) -> None:
        super().__post_init__()
        vals = (self.a_max, self.hold_s, self.duration_s)
        if not (np.all(np.isfinite(vals)) and min(vals) > 0):
            raise InvalidConfigError(
                "random path needs finite a_max > 0 [m/s²], hold_s > 0 [s] and duration_s > 0 "
                f"[s], got {vals}")
        rng = np.random.default_rng(self.seed)
        dt = 0.01
        n = int(self.duration_s / dt) + 1
        p = np.zeros((n, 2))
        v = np.zeros((n, 2))
        a = np.zeros((n, 2))
        cur = np.zeros(2)
        for k in range(n - 1):
            if k % max(1, int(round(self.hold_s / dt))) == 0:
                r = self.a_max * np.sqrt(rng.uniform())
                th = rng.uniform(0, 2 * np.pi)
                cur = r * np.array([np.cos(th), np.sin(th)])
            acc = cur.copy()
            sp = np.linalg.norm(v[k])
            if sp > 0.9 * self.speed and self.speed > 0:
                acc = acc - np.dot(acc, v[k]) / sp * v[k] / sp * (np.dot(acc, v[k]) > 0)
                acc = acc - 0.5 * self.a_max * v[k] / sp
            nrm = np.linalg.norm(acc)
            if nrm > self.a_max:
                acc *= self.a_max / nrm
            a[k] = acc
            v[k + 1] = v[k] + dt * acc
            p[k + 1] = p[k] + dt * v[k] + 0.5 * dt * dt * acc
        object.__setattr__(self, "_grid", (dt, p, v, a))

    def geometry(self, s):  # pragma: no cover - not arc-length parameterised
        raise NotImplementedError

    def state(self, t):
        dt, p, v, a = self._grid
        tau = t - self.t_start
        if tau <= 0:
            return np.array([*self.origin, 0.0]), np.zeros(3), np.zeros(3)
        k = min(int(tau / dt), len(p) - 1)
        r = tau - k * dt
        pk = p[k] + r * v[k] + 0.5 * r * r * a[k]
        vk = v[k] + r * a[k]
        return (np.array([pk[0] + self.origin[0], pk[1] + self.origin[1], 0.0]),
                np.array([*vk, 0.0]), np.array([*a[k], 0.0]))


def spike_offset(tau: float, spikes: tuple) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Added ``(Δp, Δv, Δa)`` (3,) of acceleration spikes ``tau`` [s] after the path start.

    Each spike ``(t_s, duration_s, a_x, a_y)`` [s, s, m/s², m/s²] is a doublet: the platform
    accelerates by ``(a_x, a_y)`` for ``duration_s`` from ``t_s``, then by the opposite for
    as long, so its speed comes back to the path's (peak change ``|a| duration_s``) and it ends
    ``a duration_s²`` off the path.
    """
    dp, dv, da = np.zeros(3), np.zeros(3), np.zeros(3)
    for t_s, d, ax, ay in spikes:
        a = np.array([ax, ay, 0.0])
        u = tau - t_s
        if u <= 0:
            continue
        if u <= d:
            dp += 0.5 * a * u * u
            dv += a * u
            da += a
        elif u <= 2 * d:
            w = u - d
            dp += a * (0.5 * d * d + d * w - 0.5 * w * w)
            dv += a * (d - w)
            da -= a
        else:
            dp += a * d * d
    return dp, dv, da


def _check_spikes(spikes) -> tuple:
    out = []
    for sp in spikes:
        try:
            vals = tuple(float(x) for x in sp)
        except (TypeError, ValueError):
            vals = ()
        if len(vals) != 4 or not all(math.isfinite(x) for x in vals) or vals[0] < 0 \
                or vals[1] <= 0:
            raise InvalidConfigError(
                f"acceleration spike {sp!r} must be (t_s >= 0 [s], duration_s > 0 [s], a_x, "
                "a_y [m/s²]), all finite")
        out.append(vals)
    return tuple(out)


@dataclass(frozen=True)
class SpikedPath(TargetPath):
    """A path with platform acceleration spikes (issue 14's fault): ``base`` plus the doublets
    of :func:`spike_offset`, timed from the moment the platform starts moving.

    Attributes
    ----------
    base : TargetPath
        The path without spikes; its ``speed``, ``t_start``, ``ramp_s`` and ``origin`` are
        this path's (the fields of the same name given here are ignored).
    spikes : tuple of (t_s, duration_s, a_x, a_y)
        [s] after the start, [s], [m/s²] (world frame).
    """

    base: TargetPath | None = None
    spikes: tuple = ()

    def __post_init__(self) -> None:
        if not isinstance(self.base, TargetPath):
            raise InvalidConfigError(f"SpikedPath.base must be a TargetPath, got {self.base!r}")
        object.__setattr__(self, "spikes", _check_spikes(self.spikes))
        for k in ("speed", "t_start", "ramp_s", "origin"):
            object.__setattr__(self, k, getattr(self.base, k))
        super().__post_init__()

    def with_start(self, t_start: float) -> SpikedPath:
        """A copy whose base path (and the spikes) start at ``t_start``."""
        return SpikedPath(base=self.base.with_start(t_start), spikes=self.spikes)

    def geometry(self, s):  # pragma: no cover - the state is the base's plus the spikes
        raise NotImplementedError

    def state(self, t):
        """``(p, v, a)`` of the base path plus the spikes at ``t`` [s]."""
        p, v, a = self.base.state(t)
        dp, dv, da = spike_offset(t - self.t_start, self.spikes)
        return p + dp, v + dv, a + da


PATH_KINDS = {
    "still": StillPath,
    "straight": StraightPath,
    "rounded_rectangle": RoundedRectanglePath,
    "circle": CirclePath,
    "figure_eight": FigureEightPath,
    "random": RandomAccelerationPath,
}


def make_path(kind: str, spikes: tuple = (), **kwargs) -> TargetPath:
    """Build a path by name (one of :data:`PATH_KINDS`); ``spikes`` (optional, see
    :class:`SpikedPath`) adds platform acceleration spikes."""
    if kind not in PATH_KINDS:
        raise InvalidConfigError(f"unknown target path {kind!r}; accepted: {', '.join(PATH_KINDS)}")
    try:
        path = PATH_KINDS[kind](**kwargs)
    except TypeError as err:
        raise InvalidInputError(f"bad parameters for path {kind!r}: {err}") from err
    return SpikedPath(base=path, spikes=tuple(spikes)) if spikes else path


# ---------------------------------------------------------------------------------------------
# free-flying target for bearing-only tracking (issue 17): constant velocity, bounded manoeuvres
# ---------------------------------------------------------------------------------------------

TARGET_MOTIONS = ("constant_velocity", "maneuvering")
"""Motions of :class:`MovingTarget3D`."""


def cv_transition(dt: float) -> np.ndarray:
    """Constant-velocity transition ``F`` (6, 6) of ``x = [p, v]`` over ``dt`` [s]."""
    F = np.eye(6)
    F[:3, 3:] = dt * np.eye(3)
    return F


def cv_process_noise(dt: float, q: float) -> np.ndarray:
    """Discretised white-noise-acceleration covariance ``Q`` (6, 6) over ``dt`` [s] for the
    acceleration noise intensity ``q`` [m²/s³] (per axis): blocks ``q dt³/3``, ``q dt²/2``,
    ``q dt``."""
    I3 = np.eye(3)
    return q * np.block([[dt**3 / 3 * I3, dt**2 / 2 * I3], [dt**2 / 2 * I3, dt * I3]])


@dataclass(frozen=True)
class MovingTarget3D:
    """A point target in 3D with state ``x = [p (3), v (3), a (3)]`` [m, m/s, m/s²].

    Attributes
    ----------
    motion : {"constant_velocity", "maneuvering"}
        ``constant_velocity``: ``x_{k+1} = F x_k + w_k``, ``w_k ~ N(0, Q(dt, q))`` (the
        nearly-constant-velocity model; ``q = 0`` is an exact straight line);
        ``maneuvering``: a piecewise-constant acceleration, redrawn every ``hold_s`` seconds
        uniformly in the ball of radius ``a_max`` (bounded manoeuvres), integrated exactly.
    q : float
        Acceleration noise intensity [m²/s³] of ``constant_velocity``.
    a_max : float
        Acceleration bound [m/s²] of ``maneuvering``.
    hold_s : float
        Time between acceleration draws [s] of ``maneuvering``.
    """

    motion: str = "constant_velocity"
    q: float = 0.0
    a_max: float = 1.0
    hold_s: float = 2.0

    def __post_init__(self) -> None:
        if self.motion not in TARGET_MOTIONS:
            raise InvalidConfigError(f"unknown target motion {self.motion!r}; accepted: "
                                     f"{', '.join(TARGET_MOTIONS)}")
        for name, low in (("q", 0.0), ("a_max", 0.0), ("hold_s", 0.0)):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= low) or (name == "hold_s" and v <= 0):
                raise InvalidConfigError(f"MovingTarget3D.{name} must be finite and "
                                         f"{'> 0' if name == 'hold_s' else '>= 0'}, got {v!r}")

    def initial_state(self, p0, v0) -> np.ndarray:
        """``[p0, v0, 0]`` (9,) from a position [m] and a velocity [m/s]."""
        return np.concatenate([np.asarray(p0, float), np.asarray(v0, float), np.zeros(3)])

    def step(self, x: np.ndarray, t: float, dt: float, rng: np.random.Generator) -> np.ndarray:
        """State after ``dt`` [s] from ``x`` (9,) at time ``t`` [s], drawing with ``rng``."""
        x = np.asarray(x, dtype=float)
        p, v, a = x[:3], x[3:6], x[6:9]
        if self.motion == "constant_velocity":
            pv = cv_transition(dt) @ x[:6]
            if self.q > 0:
                pv = pv + np.linalg.cholesky(cv_process_noise(dt, self.q)) @ rng.standard_normal(6)
            return np.concatenate([pv, np.zeros(3)])
        k_now = int(math.floor(t / self.hold_s + 1e-9))
        k_prev = int(math.floor((t - dt) / self.hold_s + 1e-9)) if t > 0 else -1
        if k_now != k_prev:  # a new manoeuvre: uniform in the ball of radius a_max
            u = rng.normal(size=3)
            a = self.a_max * rng.uniform() ** (1 / 3) * u / np.linalg.norm(u)
        return np.concatenate([p + dt * v + 0.5 * dt * dt * a, v + dt * a, a])
