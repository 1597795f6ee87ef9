"""Relative-state estimation for the landing problem (thesis §5.3.1): the position decoder
(5.8) and the relative Kalman filter (5.9) with the noise values of Table 5.1.

Relative state (5.7): ``p_r = p - p_t``, ``v_r = v - v_t`` (world frame). The target lies on
the ground plane, so ``p_r,z`` equals the UAV's altitude ``p_z``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from hmas.errors import InvalidConfigError, InvalidInputError, MeasurementError
from hmas.geometry import isotropic_cov, perturb_bearings, quat_to_rotation

__all__ = [
    "decode_relative_position",
    "try_decode",
    "RelativeKFParams",
    "RelativeKF",
    "DecodeResult",
    "decoder_case",
    "decoder_study",
    "decoder_covariance",
    "MEAS_MODELS",
]

MEAS_MODELS = ("constant", "decoder")
"""Measurement-noise models of :class:`RelativeKFParams` ``meas_model``."""


def _vec(x, n: int, name: str) -> np.ndarray:
    try:
        a = np.asarray(x, dtype=float).reshape(-1)
    except (TypeError, ValueError) as err:
        raise MeasurementError(f"{name} must be {n} numbers, got {x!r}") from err
    if a.shape != (n,):
        raise MeasurementError(f"{name} must have {n} components, got shape {a.shape}")
    if not np.all(np.isfinite(a)):
        raise MeasurementError(f"{name} contains NaN or inf; only finite values are accepted")
    return a


_E3 = np.array([0.0, 0.0, 1.0])
_E3.setflags(write=False)
_I3 = np.eye(3)
_I3.setflags(write=False)


def _drag(drag) -> np.ndarray:
    D = np.asarray(drag, float)
    if D.shape != (3, 3) or not np.all(np.isfinite(D)):
        raise InvalidInputError(f"KF drag must be a finite (3, 3) matrix [1/s], got shape "
                                f"{D.shape}")
    return D


def _frozen(a: np.ndarray) -> np.ndarray:
    a.setflags(write=False)
    return a


def decode_relative_position(b_body, p_z: float, q_hat, min_vertical: float = 0.05,
                             min_altitude: float = 1e-3) -> np.ndarray:
    """Decoder (5.8): ``p_r' = p_z R(q̂) b / (e3^T R(q̂) b)``.

    Parameters
    ----------
    b_body : array_like (3,)
        Bearing from the UAV to the target in the body frame (normalised here).
    p_z : float
        Measured altitude above the ground [m], must exceed ``min_altitude``.
    q_hat : array_like (4,)
        Attitude estimate ``[w, x, y, z]`` body->world.
    min_vertical : float
        Smallest accepted downward component ``-e3^T R b`` of the world bearing (the target
        must be at least ``asin(min_vertical)`` below the horizon; default about 2.9°).
    min_altitude : float
        Smallest accepted altitude [m].

    Returns
    -------
    ndarray (3,)
        Relative position ``p_r' = p - p_t`` [m], world frame.

    Raises
    ------
    MeasurementError
        NaN/inf or wrongly shaped inputs, a zero bearing, ``p_z <= min_altitude`` or a bearing
        too close to the horizon (or above it).
    """
    b = _vec(b_body, 3, "bearing")
    q = _vec(q_hat, 4, "attitude quaternion")
    try:
        z = float(p_z)
    except (TypeError, ValueError) as err:
        raise MeasurementError(f"altitude must be a number [m], got {p_z!r}") from err
    if not np.isfinite(z):
        raise MeasurementError("altitude is NaN or inf")
    if z <= min_altitude:
        raise MeasurementError(
            f"altitude p_z = {z:.4g} m must be > {min_altitude:g} m for the decoder (5.8)")
    nb = np.linalg.norm(b)
    nq = np.linalg.norm(q)
    if nb < 1e-9 or nq < 1e-9:
        raise MeasurementError("bearing and attitude quaternion must be non-zero")
    bw = quat_to_rotation(q / nq) @ (b / nb)
    if -bw[2] < min_vertical:
        raise MeasurementError(
            f"vertical bearing component e3^T R b = {bw[2]:.4g} is not below -{min_vertical:g}: "
            "the target is at or above the horizon and (5.8) is ill-conditioned")
    return z * bw / bw[2]


def decoder_covariance(b_world, p_z: float, bearing_sigma: float,
                       altitude_sigma: float) -> np.ndarray:
    """Covariance (3, 3) [m²] of the decoded relative position (5.8) from the sensor noise.

    First-order propagation through ``p = p_z w / w_z`` (``w`` the unit world-frame bearing,
    ``w_z = e3^T w < 0``): a bearing rotated by a small isotropic rotation of standard
    deviation ``σ_b`` per axis moves ``w`` by ``δw ~ N(0, σ_b² (I - w w^T))``, and the
    altitude error ``δz ~ N(0, σ_z²)`` scales the whole vector::

        J_w = p_z (I - w e3^T / w_z) / w_z,    J_z = w / w_z,
        C = σ_b² J_w J_w^T + σ_z² J_z J_z^T     (J_w w = 0, so the projector drops out).

    Under the vehicle (``w = -e3``) the horizontal standard deviation is ``p_z σ_b`` and the
    vertical one ``σ_z``; at a horizontal offset ``ρ`` it grows as ``(p_z² + ρ²) σ_b / p_z``
    along the offset and ``ρ σ_z / p_z`` from the altitude: near the ground (take-off) or far
    off (approach) the decoded position is much noisier than under the vehicle, and a filter
    that assumes the nadir value there trusts metres of noise (issue 14, the diverging take-off
    of seed 6299652978260562529).

    Parameters
    ----------
    b_world : array_like (3,)
        Bearing in the world frame (normalised here), pointing below the horizon.
    p_z : float
        Altitude [m], > 0.
    bearing_sigma : float
        Bearing noise [rad] per axis (the attitude estimate's noise adds to it).
    altitude_sigma : float
        Altitude noise [m].

    Returns
    -------
    ndarray (3, 3)
    """
    w = _vec(b_world, 3, "world bearing")
    nw = float(np.linalg.norm(w))
    if nw < 1e-9:
        raise MeasurementError("world bearing must be non-zero")
    w = w / nw
    if not (w[2] < -1e-6):
        raise MeasurementError(f"world bearing must point below the horizon, got e3^T w = "
                               f"{w[2]:.4g}")
    z = float(p_z)
    if not (np.isfinite(z) and z > 0):
        raise MeasurementError(f"altitude must be a finite number > 0 [m], got {p_z!r}")
    for k, v in (("bearing_sigma", bearing_sigma), ("altitude_sigma", altitude_sigma)):
        if not (np.isfinite(v) and v >= 0):
            raise InvalidInputError(f"{k} must be a finite number >= 0, got {v!r}")
    Jw = z * (_I3 - np.outer(w, _E3) / w[2]) / w[2]
    Jz = w / w[2]
    return bearing_sigma ** 2 * (Jw @ Jw.T) + altitude_sigma ** 2 * np.outer(Jz, Jz)


@dataclass(frozen=True)
class DecodeResult:
    """Flagged output of :func:`try_decode`: ``p_r`` is ``None`` when ``valid`` is False."""

    valid: bool
    p_r: np.ndarray | None
    reason: str = ""


def try_decode(b_body, p_z, q_hat, min_vertical: float = 0.05,
               min_altitude: float = 1e-3) -> DecodeResult:
    """Like :func:`decode_relative_position` but returns a flagged invalid sample instead of
    raising (``None`` inputs are treated as missing measurements)."""
    if b_body is None or p_z is None or q_hat is None:
        return DecodeResult(False, None, "missing measurement")
    try:
        return DecodeResult(True, decode_relative_position(b_body, p_z, q_hat, min_vertical,
                                                           min_altitude))
    except MeasurementError as err:
        return DecodeResult(False, None, str(err))


@dataclass(frozen=True)
class RelativeKFParams:
    """Noise values of the relative KF (Table 5.1).

    Attributes
    ----------
    Ts : float
        Nominal sample time [s] (Table 5.1: 30 ms); ``Q`` is per ``Ts`` step and is scaled by
        ``dt / Ts`` for other steps.
    q_pos : float
        Process noise, position term [m²] (0.01).
    q_vel : float
        Process noise, velocity term [m²/s²] (1; printed as m² in Table 5.1).
    r_meas : float
        Measurement noise of ``p_r'`` [m²] (1e-6).
    r_alt : float
        Measurement noise of an altitude-only update [m²] (not in the thesis; same as r_meas).
    p0_pos, p0_vel : float
        Initial covariance [m², m²/s²].
    gate_prob : float
        Innovation gate (not in the thesis): a measurement whose normalised innovation
        squared ``y^T S^-1 y`` exceeds the chi-square quantile of this probability (3 degrees
        of freedom for ``p_r'``, 1 for the altitude) is rejected as an outlier; 1.0 disables
        the gate. Default 0.9999: a correct sample is rejected once in 10 000.
    gate_max_rejects : int
        After this many consecutive rejections of one kind the next sample is accepted and
        re-initialises that part of the state (the estimate, not the sensor, was wrong); a
        restart of the position restarts the disturbance states too (``x[6:] = 0``,
        covariance ``p0_vel``).
    q_dist : float
        Process noise of the disturbance state (``disturbance=True`` only) [m²/s⁴ per Ts].
    q_dist_rate : float
        Process noise of the disturbance rate state (``disturbance_rate=True`` only)
        [m²/s⁶ per Ts].
    meas_model : str
        Noise of a decoded position: ``"constant"`` (the thesis: ``r_meas I``) or
        ``"decoder"`` (its covariance propagated from the sensor noise through the decoder,
        :func:`decoder_covariance` with ``bearing_sigma`` and ``altitude_sigma``, plus
        ``r_meas I`` as a floor; the caller passes it to :meth:`RelativeKF.update`).
    bearing_sigma : float
        Bearing noise [rad] of the ``"decoder"`` model.
    altitude_sigma : float
        Altitude noise [m] of the ``"decoder"`` model.
    gap_tau : float
        Time constant [s] of the slow disturbance estimate held through measurement gaps
        (disturbance state only; 0, the default: off). See :class:`RelativeKF`.
    gap_after : float
        An axis whose last accepted measurement is older than this [s] is in a gap (default
        0.1 s: two missed samples at 30 ms are not a gap, three are; set it above the period
        of the slowest sensor).
    """

    Ts: float = 0.03
    q_pos: float = 0.01
    q_vel: float = 1.0
    r_meas: float = 1e-6
    r_alt: float = 1e-6
    p0_pos: float = 1.0
    p0_vel: float = 1.0
    gate_prob: float = 0.9999
    gate_max_rejects: int = 10
    q_dist: float = 5e-3
    q_dist_rate: float = 1e-3
    meas_model: str = "constant"
    bearing_sigma: float = 0.0
    altitude_sigma: float = 0.0
    gap_tau: float = 0.0
    gap_after: float = 0.1

    def __post_init__(self) -> None:
        if self.meas_model not in MEAS_MODELS:
            raise InvalidConfigError(f"KF meas_model {self.meas_model!r}; accepted: "
                                     f"{', '.join(MEAS_MODELS)}")
        for k in ("bearing_sigma", "altitude_sigma", "gap_tau", "gap_after"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and np.isfinite(v) and v >= 0):
                raise InvalidConfigError(f"KF parameter {k} must be a finite number >= 0, "
                                         f"got {v!r}")
        for k in ("Ts", "q_pos", "q_vel", "r_meas", "r_alt", "p0_pos", "p0_vel", "q_dist",
                  "q_dist_rate"):
            v = getattr(self, k)
            if not (np.isfinite(v) and v > 0):
                raise InvalidConfigError(f"KF parameter {k} must be a finite number > 0, "
                                         f"got {v}")
        if not (np.isfinite(self.gate_prob) and 0.5 < self.gate_prob <= 1.0):
            raise InvalidConfigError(f"KF gate_prob must be in (0.5, 1] (1: no gate), got "
                                     f"{self.gate_prob}")
        if not (isinstance(self.gate_max_rejects, int) and self.gate_max_rejects >= 1):
            raise InvalidConfigError(f"KF gate_max_rejects must be an int >= 1, got "
                                     f"{self.gate_max_rejects!r}")


class RelativeKF:
    """Discrete-time double-integrator KF (5.9) on ``x = [p_r, v_r]`` (6,).

    The filter starts uninitialised; the first full measurement sets ``p_r`` (and ``v_r = 0``).
    An altitude-only update (``H = e3`` on the position) keeps ``p_r,z`` observed when the
    bearing is lost (an addition to the thesis, which always has both).

    With ``disturbance=True`` (issue 14) the state is ``[p_r, v_r, d]`` (9,): ``d`` [m/s²] is
    an unmodelled relative acceleration (drag, wind, minus the platform's acceleration), a
    random walk (``q_dist``), and :meth:`predict` takes the known commanded acceleration:
    ``v̇_r = a + d``. ``d`` is observable from the positions once ``a`` is given.

    With ``disturbance_rate=True`` as well the state is ``[p_r, v_r, d, ḋ]`` (12,): ``d``
    is integrated from its rate ``ḋ`` [m/s³], a random walk (``q_dist_rate``). A disturbance
    that changes at a steady rate (a platform accelerating along a circle: its acceleration
    turns at the angular speed of the circle) is then followed without a steady lag, and
    ``ḋ`` extrapolates ``d`` along the NMPC horizon (issue 14, circles).

    Measurement gaps (``gap_tau > 0``, disturbance state only). A fast ``d`` (a large
    ``q_dist``, as outdoors) follows the gusts but also the measurement noise: sample to sample
    it swings by metres per second squared. Through a gap nothing corrects it, and the value
    it had when the last sample arrived drives the dead reckoning: a frozen swing of
    1.8 m/s² drove a vehicle from 1.8 m into the deck within 1.3 s of a 2 s altitude
    dropout, and a frozen horizontal one put vehicles 10-28 m off after a 5 s bearing
    dropout (issue 14's fault cells, measured). So the filter keeps a slow estimate
    ``d_slow``, a first-order low pass of ``d`` with time constant ``gap_tau`` fed only from
    axes measured since the previous step, and

    * an axis (x, y: a decoded position; z: a position or an altitude), once measured, without
      an accepted measurement for longer than ``gap_after`` is *held*: its ``d`` is replaced
      by ``d_slow`` (its rate, if any, by 0) and, unmeasured, stays there, except that an
      axis still measured (the altitude in a bearing dropout) moves a held ``d`` and its
      rate a little through the cross terms of the decoded positions' covariance; x and y
      before the first decoded position are not in a gap;
    * the first accepted measurement of a held axis corrects position and velocity as usual,
      and its ``d`` is set back to ``d_slow``: the jump the dead-reckoning error makes in the
      innovation is not read as a disturbance (it put ``d`` at ±10 m/s² and the NMPC into its
      thrust bounds, measured).

    Without a gap nothing of this touches the state: the filter gives the same floats as
    with ``gap_tau = 0``. :attr:`gap_holds` counts the holds by axis.
    """

    def __init__(self, params: RelativeKFParams | None = None,
                 disturbance: bool = False, disturbance_rate: bool = False) -> None:
        self.p = params or RelativeKFParams()
        if disturbance_rate and not disturbance:
            raise InvalidConfigError("RelativeKF: disturbance_rate needs disturbance=True")
        self.n = 12 if disturbance_rate else 9 if disturbance else 6
        if self.p.gate_prob < 1.0:
            from scipy.stats import chi2

            self._gate = {3: float(chi2.ppf(self.p.gate_prob, 3)),
                          1: float(chi2.ppf(self.p.gate_prob, 1))}
        else:
            self._gate = {3: np.inf, 1: np.inf}
        # constant matrices of the hot path, built once (read-only): the same values the
        # per-call construction gave, so the same floats
        self._I = _frozen(np.eye(self.n))
        self._H3 = _frozen(np.hstack([np.eye(3), np.zeros((3, self.n - 3))]))
        H1 = np.zeros((1, self.n))
        H1[0, 2] = 1.0
        self._H1 = _frozen(H1)
        self._fq: tuple | None = None  # (params, dt, F, Q) of the last drag-free predict
        self.reset()

    def reset(self) -> None:
        self.x = np.zeros(self.n)
        self.P = np.diag([self.p.p0_pos] * 3 + [self.p.p0_vel] * 3 + [self.p.p0_vel] * (self.n - 6))
        self.initialized = False
        self.z_initialized = False
        self.rejected = {3: 0, 1: 0}  # rejected samples by kind (3: p_r', 1: altitude)
        self._run = {3: 0, 1: 0}
        self.restarts = {3: 0, 1: 0}  # restarts from a measurement after gate_max_rejects
        self._since = np.zeros(3)  # time since each axis' last accepted measurement [s]
        self._fresh = np.zeros(3, bool)  # axis measured since the previous predict
        self._held = np.zeros(3, bool)  # axis in a gap, its d held at d_slow
        self._d_slow: np.ndarray | None = None
        self.gap_holds = np.zeros(3, int)

    @property
    def _gaps(self) -> bool:
        return self.p.gap_tau > 0 and self.n >= 9

    def _gap_predict(self, dt: float) -> None:
        """The slow disturbance and the gap holds of one predict over ``dt`` (class doc)."""
        fresh = self._fresh
        if self._d_slow is None:
            if fresh.any():
                self._d_slow = self.x[6:9].copy()
        else:
            a = dt / (self.p.gap_tau + dt)
            self._d_slow[fresh] += a * (self.x[6:9][fresh] - self._d_slow[fresh])
        self._fresh = np.zeros(3, bool)
        self._since += dt
        # an axis never measured (x, y before the first decoded position) is not in a gap:
        # its d is still the initial 0, and holding it would only count a hold
        known = np.array([self.initialized, self.initialized, self.z_initialized])
        start = (self._since > self.p.gap_after) & ~self._held & known
        if self._d_slow is not None and start.any():
            idx = np.flatnonzero(start)
            self.x[6 + idx] = self._d_slow[idx]
            if self.n == 12:
                self.x[9 + idx] = 0.0
            self._held[idx] = True
            self.gap_holds[idx] += 1

    def _gap_measured(self, axes: list[int]) -> None:
        """Accepted measurement of ``axes``: end their gaps (class doc)."""
        if not self._gaps:
            return
        for a in axes:
            if self._held[a]:  # held only once d_slow exists
                self.x[6 + a] = self._d_slow[a]
            self._held[a] = False
            self._since[a] = 0.0
            self._fresh[a] = True

    def predict(self, dt: float, accel=None, drag=None) -> None:
        """Propagate over ``dt`` [s] (5.9); ``accel`` (3,) [m/s²], optional: a known relative
        acceleration over the step (used by the safe hover, which knows its own thrust);
        ``drag`` (3, 3) [1/s], optional: a linear drag ``v̇_r = ... - drag v_r`` (the change of
        the vehicle's drag with its velocity relative to the platform; the rest of the drag is
        in ``d``), integrated to first order in ``dt``."""
        if not (np.isfinite(dt) and dt >= 0):
            raise InvalidInputError(f"KF step dt must be finite and >= 0, got {dt}")
        if dt == 0:
            return
        if self._gaps:
            self._gap_predict(dt)
        fq = self._fq
        if fq is None or fq[0] is not self.p or fq[1] != dt:
            F, Q = self._transition(dt, None)
            fq = self._fq = (self.p, dt, _frozen(F), _frozen(Q))
        F, Q = fq[2], fq[3]
        if drag is not None:
            # the drag terms on a copy of the drag-free F: the blocks they touch hold
            # ``dt I`` and ``I`` there, as in :meth:`_transition`, so the same floats
            D = _drag(drag)
            F = F.copy()
            F[0:3, 3:6] -= 0.5 * dt * dt * D
            F[3:6, 3:6] -= dt * D
        self.x = F @ self.x
        if accel is not None:
            a = _vec(accel, 3, "KF acceleration input")
            self.x[0:3] += 0.5 * dt * dt * a
            self.x[3:6] += dt * a
        self.P = F @ self.P @ F.T + Q

    def _transition(self, dt: float, drag) -> tuple[np.ndarray, np.ndarray]:
        """``(F, Q)`` (n, n) of :meth:`predict` over ``dt`` [s] (``drag`` (3, 3) or None),
        built from scratch (the reference of the cached path)."""
        F = np.eye(self.n)
        F[0:3, 3:6] = dt * np.eye(3)
        if drag is not None:
            D = _drag(drag)
            F[0:3, 3:6] -= 0.5 * dt * dt * D
            F[3:6, 3:6] -= dt * D
        s = dt / self.p.Ts
        if self.n >= 9:
            F[0:3, 6:9] = 0.5 * dt * dt * np.eye(3)
            F[3:6, 6:9] = dt * np.eye(3)
            qd = [self.p.q_pos * s] * 3 + [self.p.q_vel * s] * 3 + [self.p.q_dist * s] * 3
            if self.n == 12:
                F[0:3, 9:12] = dt ** 3 / 6.0 * np.eye(3)
                F[3:6, 9:12] = 0.5 * dt * dt * np.eye(3)
                F[6:9, 9:12] = dt * np.eye(3)
                qd += [self.p.q_dist_rate * s] * 3
            Q = np.diag(qd)
        else:
            Q = np.diag([self.p.q_pos * s] * 3 + [self.p.q_vel * s] * 3)
        return F, Q

    def _update(self, H: np.ndarray, z: np.ndarray, R: np.ndarray) -> bool:
        y = z - H @ self.x
        S = H @ self.P @ H.T + R
        n = len(z)
        nis = float(y @ np.linalg.solve(S, y))
        if nis > self._gate[n] and self._run[n] < self.p.gate_max_rejects:
            self._run[n] += 1
            self.rejected[n] += 1
            return False
        if self._run[n] >= self.p.gate_max_rejects:
            # the estimate, not the sensor, drifted away: restart from the measurement
            self._run[n] = 0
            idx = [0, 1, 2] if n == 3 else [2]
            self.x[idx] = z
            self.x[[i + 3 for i in idx]] = 0.0
            for i in idx:
                self.P[i, :] = self.P[:, i] = 0.0
                self.P[i + 3, :] = self.P[:, i + 3] = 0.0
                self.P[i, i] = R[idx.index(i), idx.index(i)]
                self.P[i + 3, i + 3] = self.p.p0_vel
            if n == 3 and self.n > 6:
                # the disturbance (and its rate) was estimated along the wrong track: restart
                # it too, or the model pushes the vehicle with it after the restart
                self.x[6:] = 0.0
                self.P[6:, :] = 0.0
                self.P[:, 6:] = 0.0
                self.P[6:, 6:] = self.p.p0_vel * np.eye(self.n - 6)
            self.restarts[n] += 1
            if n == 3 and self._d_slow is not None:
                self._d_slow[:] = 0.0
            self._gap_measured(idx)
            return True
        self._run[n] = 0
        K = np.linalg.solve(S, H @ self.P).T
        self.x = self.x + K @ y
        I_KH = self._I - K @ H
        self.P = I_KH @ self.P @ I_KH.T + K @ R @ K.T
        self._gap_measured([0, 1, 2] if n == 3 else [2])
        return True

    def update(self, p_meas, cov=None) -> bool:
        """Update with a decoded relative position ``p_r'`` (3,) [m]; False when the
        innovation gate rejected it. ``cov`` (3, 3) [m²], optional: the measurement's own
        covariance (the ``"decoder"`` model, :func:`decoder_covariance`), used instead of
        ``r_meas I`` (``r_meas I`` is added to it as a floor)."""
        z = _vec(p_meas, 3, "relative position measurement")
        R = self.p.r_meas * np.eye(3)
        if cov is not None:
            C = np.asarray(cov, float)
            if C.shape != (3, 3) or not np.all(np.isfinite(C)):
                raise InvalidInputError(f"KF measurement covariance must be a finite (3, 3) "
                                        f"matrix [m²], got shape {C.shape}")
            R = 0.5 * (C + C.T) + R
        if not self.initialized:
            self.x[:3] = z
            self.x[3:6] = 0.0 if not self.z_initialized else np.array([0, 0, self.x[5]])
            self.x[6:] = 0.0
            P = np.diag([0.0] * 3 + [self.p.p0_vel] * 3 + [self.p.p0_vel] * (self.n - 6))
            P[:3, :3] = R
            self.P = P
            self.initialized = self.z_initialized = True
            self._gap_measured([0, 1, 2])
            return True
        return self._update(self._H3, z, R)

    def update_altitude(self, p_z: float) -> bool:
        """Update ``p_r,z`` alone from a measured altitude [m]; False when the innovation gate
        rejected it."""
        z = _vec([p_z], 1, "altitude")
        if not self.z_initialized:
            self.x[2] = z[0]
            self.z_initialized = True
            self._gap_measured([2])
            return True
        return self._update(self._H1, z, np.array([[self.p.r_alt]]))

    @property
    def p_r(self) -> np.ndarray:
        return self.x[:3].copy()

    @property
    def v_r(self) -> np.ndarray:
        return self.x[3:6].copy()

    @property
    def d(self) -> np.ndarray:
        """Disturbance estimate (3,) [m/s²]; zeros without the disturbance state."""
        return self.x[6:9].copy() if self.n >= 9 else np.zeros(3)

    @property
    def d_rate(self) -> np.ndarray:
        """Disturbance rate estimate (3,) [m/s³]; zeros without the rate state."""
        return self.x[9:12].copy() if self.n == 12 else np.zeros(3)


def decoder_case(p_x: float, p_z: float, sigma: float, n: int,
                 rng: np.random.Generator) -> dict:
    """The decoder's output distribution (thesis Fig. 5.3): decode ``p'_t = p - p'_r`` from
    ``n`` noisy bearings (exp-map noise, σ [rad]) of a target at the origin seen from ``p =
    (p_x, 0, p_z)`` [m], altitude and attitude exact.

    Returns
    -------
    dict
        Spread (``std_x``, ``std_y`` [m], ``spread_m = sqrt(trace cov)``), mean and median,
        normality measures of the x component (skewness, excess kurtosis, D'Agostino-Pearson
        K² and its p-value; K² and p of y too), ``n_invalid`` (samples flagged invalid) and up
        to 1000 decoded points ``(x, y)`` rounded to 0.1 mm.
    """
    from scipy import stats

    p = np.array([p_x, 0.0, p_z])
    b0 = -p / np.linalg.norm(p)
    q = np.array([1.0, 0.0, 0.0, 0.0])
    bs = perturb_bearings(np.tile(b0, (n, 1)), isotropic_cov(sigma), rng, model="exp")
    pts, invalid = [], 0
    for b in bs:
        d = try_decode(b, p_z, q)
        if d.valid:
            pts.append(p - d.p_r)
        else:
            invalid += 1
    P = np.asarray(pts)
    C = np.cov(P[:, :2].T)
    k2, pval = stats.normaltest(P[:, 0])
    k2y, pvaly = stats.normaltest(P[:, 1])
    return {
        "p_x": float(p_x), "p_z": float(p_z), "n": int(n), "n_invalid": int(invalid),
        "mean_x": float(P[:, 0].mean()), "mean_y": float(P[:, 1].mean()),
        "median_x": float(np.median(P[:, 0])),
        "std_x": float(P[:, 0].std(ddof=1)), "std_y": float(P[:, 1].std(ddof=1)),
        "iqr_x": float(np.subtract(*np.percentile(P[:, 0], [75, 25]))),
        "spread_m": float(np.sqrt(np.trace(C))),
        "skew_x": float(stats.skew(P[:, 0])), "kurtosis_x": float(stats.kurtosis(P[:, 0])),
        "normality_k2": float(k2), "normality_p": float(pval),
        "normality_k2_y": float(k2y), "normality_p_y": float(pvaly),
        "points": P[:1000, :2].round(4).tolist(),
    }


def decoder_study(cases: int, n: int, sigma_deg: float, seed: int,
                  altitude: float = 5.0) -> list[dict]:
    """Fig. 5.3: :func:`decoder_case` for the UAV at ``(2.5 k, 0, altitude)`` m, ``k = 0 ..
    cases - 1``, ``n`` bearings each with σ = ``sigma_deg`` [deg], generator
    ``numpy.random.default_rng([seed, k])`` per case."""
    return [decoder_case(2.5 * k, float(altitude), np.deg2rad(sigma_deg), n,
                         np.random.default_rng([seed, k])) for k in range(cases)]
