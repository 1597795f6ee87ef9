"""Sensors of the landing problem (thesis §5.2.3): bearing (5.6) in the body frame with S²
exponential-map noise (3.7), altitude above the ground with Gaussian noise, each at its own
rate, with an optional camera field of view and dropouts.

A sensor's :meth:`measure` returns ``None`` when it produces no sample at that time (not due
yet, outside the field of view, or dropped out); otherwise the measurement.

Injected faults (issue 14), deterministic time windows that draw nothing from the generator
(so a faulted run shares its noise with the fault-free run of the same seed): ``dropouts``
(no sample), ``corrupt`` ``(t_start, t_end, value)`` (the sample is replaced: ``value`` for
the altitude, e.g. NaN bursts or a 1e6 m outlier; for the bearing a NaN vector when
``value`` is NaN, otherwise the true bearing rotated by ``value`` [rad] about the body x
axis, an outlier).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from hmas.errors import InvalidConfigError, InvalidInputError
from hmas.geometry import apply_bearing_noise, isotropic_cov, noise_factor, quat_to_rotation

__all__ = [
    "BearingSensorParams",
    "AltitudeSensorParams",
    "BearingSensor",
    "AltitudeSensor",
    "sensor_generators",
    "true_bearing_body",
]


def true_bearing_body(p: np.ndarray, q: np.ndarray, p_t: np.ndarray) -> np.ndarray:
    """(5.6): ``b = R(q)^T (p_t - p)/|p_t - p|`` (3,), body frame."""
    d = np.asarray(p_t, float) - np.asarray(p, float)
    n = np.linalg.norm(d)
    if n < 1e-9:
        raise InvalidInputError("UAV and target coincide: the bearing (5.6) is undefined")
    return quat_to_rotation(q).T @ (d / n)


def sensor_generators(seed: int) -> tuple[np.random.Generator, np.random.Generator,
                                          np.random.Generator]:
    """The independent generators ``(bearing, altitude, attitude)`` of one landing mission
    from its seed (the same streams whichever plant flies the mission)."""
    rng = np.random.default_rng(seed)
    r_b, r_a, r_q = (np.random.default_rng(s) for s in rng.integers(0, 2**63, 3))
    return r_b, r_a, r_q


def _check_rate(rate_hz: float, name: str) -> None:
    if not (np.isfinite(rate_hz) and rate_hz > 0):
        raise InvalidConfigError(f"{name} rate must be > 0 Hz, got {rate_hz}")


def _check_sigma(sigma: float, name: str, unit: str) -> None:
    if not (np.isfinite(sigma) and sigma >= 0):
        raise InvalidConfigError(f"{name} sigma must be finite and >= 0 [{unit}], got {sigma}")


def _check_dropouts(dropouts) -> None:
    for iv in dropouts:
        if len(iv) != 2 or not np.all(np.isfinite(iv)) or iv[1] < iv[0]:
            raise InvalidConfigError(
                f"dropout interval {iv!r} must be (t_start, t_end) [s] with t_start <= t_end")


@dataclass(frozen=True)
class BearingSensorParams:
    """Camera bearing sensor.

    Attributes
    ----------
    rate_hz : float
        Sample rate [Hz].
    sigma : float
        Standard deviation of the tangent-space noise [rad] (``Σ_v̄ = σ² I``, exp-map model).
    fov_half_angle : float or None
        Half-angle of the field of view around the camera axis [rad]; ``None``: no limit.
    camera_axis : tuple
        Optical axis in the body frame (default looking down, ``-e3``).
    dropouts : tuple of (t_start, t_end)
        Intervals [s] with no samples.
    dropout_prob : float
        Probability that a due sample is lost (independent per sample).
    corrupt : tuple of (t_start, t_end, value)
        Windows [s] whose samples are replaced (module docstring): NaN, or a rotation by
        ``value`` [rad].
    airborne_height : float
        Height [m] of the camera above the target (``(p - p_t)·e3``) above which a sample
        counts as airborne for the ``*_airborne`` field-of-view counters of
        :class:`BearingSensor` (not for the sample itself).
    """

    rate_hz: float = 30.0
    sigma: float = 0.0
    fov_half_angle: float | None = None
    camera_axis: tuple = (0.0, 0.0, -1.0)
    dropouts: tuple = ()
    dropout_prob: float = 0.0
    corrupt: tuple = ()
    airborne_height: float = 0.3

    def __post_init__(self) -> None:
        _check_corrupt(self.corrupt)
        _check_rate(self.rate_hz, "bearing sensor")
        _check_sigma(self.sigma, "bearing", "rad")
        if not 0 <= self.dropout_prob < 1:
            raise InvalidConfigError(
                f"dropout_prob must be a probability in [0, 1), got {self.dropout_prob}")
        if self.fov_half_angle is not None and not (0 < self.fov_half_angle <= np.pi):
            raise InvalidConfigError(
                f"fov_half_angle must be in (0, π] rad or None, got {self.fov_half_angle}")
        ax = np.asarray(self.camera_axis, dtype=float)
        if ax.shape != (3,) or not np.all(np.isfinite(ax)) or np.linalg.norm(ax) < 1e-9:
            raise InvalidConfigError(
                f"camera_axis must be a non-zero finite 3-vector (body frame), got "
                f"{self.camera_axis!r}")
        _check_dropouts(self.dropouts)
        if not (np.isfinite(self.airborne_height) and self.airborne_height >= 0):
            raise InvalidConfigError(f"airborne_height must be a finite height >= 0 [m], got "
                                     f"{self.airborne_height!r}")


@dataclass(frozen=True)
class AltitudeSensorParams:
    """Altitude sensor (range finder or barometer): ``p_z + n``, ``n ~ N(bias, σ²)``.

    Attributes
    ----------
    rate_hz : float
        Sample rate [Hz].
    sigma : float
        Noise standard deviation [m].
    bias : float
        Constant offset [m].
    dropouts : tuple of (t_start, t_end)
    corrupt : tuple of (t_start, t_end, value)
        Windows [s] whose samples are ``value`` [m] (NaN bursts, outliers).
    """

    rate_hz: float = 30.0
    sigma: float = 0.0
    bias: float = 0.0
    dropouts: tuple = field(default=())
    corrupt: tuple = field(default=())

    def __post_init__(self) -> None:
        _check_corrupt(self.corrupt)
        _check_rate(self.rate_hz, "altitude sensor")
        _check_sigma(self.sigma, "altitude", "m")
        if not np.isfinite(self.bias):
            raise InvalidConfigError(f"altitude bias must be finite [m], got {self.bias}")
        _check_dropouts(self.dropouts)


class _Sampler:
    def __init__(self, rate_hz: float) -> None:
        self.period = 1.0 / rate_hz
        self.next_t = 0.0

    def due(self, t: float) -> bool:
        if t + 1e-9 >= self.next_t:
            self.next_t += self.period * max(1, np.floor((t - self.next_t) / self.period) + 1)
            return True
        return False


def _in_dropout(t: float, intervals) -> bool:
    return any(a <= t < b for a, b in intervals)


def _check_corrupt(corrupt) -> None:
    for iv in corrupt:
        if (len(iv) != 3 or not np.all(np.isfinite(iv[:2])) or iv[1] < iv[0]
                or np.isinf(iv[2])):
            raise InvalidConfigError(
                f"corrupt window {iv!r} must be (t_start, t_end, value) with t_start <= t_end "
                "finite [s] and value a finite number or NaN")


def _corrupt_value(t: float, corrupt) -> float | None:
    for a, b, v in corrupt:
        if a <= t < b:
            return float(v)
    return None


class BearingSensor:
    """Bearing sensor (5.6) with the exp-map noise of (3.7); explicit RNG.

    Field-of-view statistics of the due samples (attributes, zeroed by :meth:`reset`):
    ``fov_exits`` / ``fov_recoveries`` (the target leaving / re-entering the view) and
    ``fov_samples_lost`` (due samples outside it) count every due sample, on the ground too
    (before the climb brings the target into the view, and on the deck after contact).
    ``fov_exits_airborne`` and ``fov_samples_lost_airborne`` count only samples after the
    first one inside the view, taken with the camera more than
    :attr:`BearingSensorParams.airborne_height` above the target: the losses in flight.
    """

    def __init__(self, params: BearingSensorParams, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError("rng must be a numpy.random.Generator")
        self.p = params
        self.rng = rng
        self._s = _Sampler(params.rate_hz)
        self._cov = isotropic_cov(params.sigma)
        # the noise factor of the constant covariance, once: ``perturb_bearings`` would
        # re-factor it (symmetry check + eigh) on every sample; the draw below is its draw
        self._L = noise_factor(self._cov)
        ax = np.asarray(params.camera_axis, float)
        self._axis = ax / np.linalg.norm(ax)
        self.n_lost = 0
        self._fov_reset()

    def _fov_reset(self) -> None:
        # field-of-view statistics (issue 14): exits from and returns into the view, and
        # due samples outside it
        self.fov_exits = 0
        self.fov_recoveries = 0
        self.fov_samples_lost = 0
        self._out = False
        self.fov_exits_airborne = 0
        self.fov_samples_lost_airborne = 0
        self._acquired = False  # a sample inside the view was seen
        self._out_air = False  # the last airborne sample after acquisition was outside

    def reset(self, t0: float = 0.0) -> None:
        self._s.next_t = t0
        self.n_lost = 0
        self._fov_reset()

    def in_fov(self, b_body: np.ndarray) -> bool:
        """Whether the body-frame bearing lies inside the camera's field of view."""
        if self.p.fov_half_angle is None:
            return True
        return float(np.dot(b_body, self._axis)) >= np.cos(self.p.fov_half_angle)

    def measure(self, t: float, p: np.ndarray, q: np.ndarray, p_t: np.ndarray):
        """Noisy body-frame bearing (3,) or ``None`` (no sample at ``t``)."""
        if not self._s.due(t):
            return None
        b = true_bearing_body(p, q, p_t)
        out = not self.in_fov(b)
        if out != self._out:
            self.fov_exits += int(out)
            self.fov_recoveries += int(not out)
            self._out = out
        self.fov_samples_lost += int(out)
        if self.p.fov_half_angle is not None:
            self._count_airborne(out, float(p[2]) - float(p_t[2]))
        lost = (_in_dropout(t, self.p.dropouts) or out
                or (self.p.dropout_prob > 0 and self.rng.uniform() < self.p.dropout_prob))
        if lost:
            self.n_lost += 1
            return None
        if self.p.sigma > 0:
            b = self._perturb(b)
        v = _corrupt_value(t, self.p.corrupt) if self.p.corrupt else None
        if v is not None:
            if np.isnan(v):
                return np.full(3, np.nan)
            c, s_ = np.cos(v), np.sin(v)
            b = np.array([b[0], c * b[1] - s_ * b[2], s_ * b[1] + c * b[2]])
        return b


    def _count_airborne(self, out: bool, height: float) -> None:
        if not out:
            self._acquired = True
        if not self._acquired or not height > self.p.airborne_height:
            return
        self.fov_exits_airborne += int(out and not self._out_air)
        self.fov_samples_lost_airborne += int(out)
        self._out_air = out

    def _perturb(self, b: np.ndarray) -> np.ndarray:
        """``perturb_bearings(b, σ² I, rng, "exp")`` (3,) with the factor cached: the same
        draw and the same floats."""
        if not np.all(np.isfinite(b)):
            raise InvalidInputError("b contains NaN or inf; only finite values are accepted")
        n = np.einsum("...ij,...j->...i", self._L, self.rng.standard_normal(3))
        return apply_bearing_noise(b, n, "exp")


class AltitudeSensor:
    """Altitude above the ground plane with Gaussian noise; explicit RNG."""

    def __init__(self, params: AltitudeSensorParams, rng: np.random.Generator) -> None:
        if not isinstance(rng, np.random.Generator):
            raise InvalidInputError("rng must be a numpy.random.Generator")
        self.p = params
        self.rng = rng
        self._s = _Sampler(params.rate_hz)

    def reset(self, t0: float = 0.0) -> None:
        self._s.next_t = t0

    def measure(self, t: float, p: np.ndarray):
        """Measured altitude [m] or ``None``."""
        if not self._s.due(t) or _in_dropout(t, self.p.dropouts):
            return None
        z = float(p[2]) + self.p.bias
        if self.p.sigma > 0:
            z += self.p.sigma * float(self.rng.standard_normal())
        v = _corrupt_value(t, self.p.corrupt) if self.p.corrupt else None
        return z if v is None else v
