"""Mission supervisor of the landing task (thesis §5.4.3): take-off, approach, tracking,
landing with a trapezoidal relative-altitude profile, touchdown detection and motor cut, plus
a safe hover when the estimate is lost.

The supervisor is a small state machine fed with the relative-state estimate. It outputs the
phase and the relative references ``p_r^d(τ), v_r^d(τ)`` for any future time ``τ`` (so the
NMPC sees the whole profile over its horizon). Every transition is logged with its time.

Phases: ``takeoff`` -> ``approach`` -> ``tracking`` -> ``landing`` -> ``landed``; any flying
phase -> ``hover_safe`` when no valid relative measurement arrived for ``estimate_timeout``
seconds, and ``hover_safe`` -> ``approach`` once measurements are back. ``landing`` is entered
only from ``tracking`` and only while tracking has *converged* (horizontal error below
``converge_xy`` and altitude error below ``converge_z`` continuously for ``converge_dwell``
seconds) — never before.

The mission always ends (issue 14): two terminal phases, ``landed`` (motors cut) and
``aborted`` (the controller holds its safe hover at the last estimated altitude, level or,
with ``hover_hold_xy``, holding the horizontal relative position; the reason is
:attr:`MissionSupervisor.abort_reason`). Every phase has an exit on time:

=============  =====================================================================
phase          exit on time (``SupervisorConfig`` field) -> where
=============  =====================================================================
takeoff        ``takeoff_timeout`` -> aborted ("takeoff timeout")
approach       ``1.25 d0 / approach_speed + approach_timeout_margin`` -> aborted
tracking       ``converge_timeout`` after the landing is due without convergence, or
               ``tracking_timeout`` in total -> aborted
landing        ``landing_duration + landing_timeout_margin`` -> tracking (an attempt)
hover_safe     ``hover_safe_timeout`` without a valid measurement -> aborted; entered
               more than ``max_hover_safe`` times -> aborted (an estimate that keeps
               being lost and re-acquired is not trusted for a landing); entered
               because the NMPC kept failing (:meth:`MissionSupervisor.solver_lost`):
               held at least the given time before ``approach``
any            ``mission_timeout`` since :meth:`MissionSupervisor.reset` -> aborted
=============  =====================================================================

A landing that is aborted back to tracking (``abort_xy`` or its timeout) counts as an attempt;
after ``max_landing_attempts`` the mission is aborted. Touchdown (estimated altitude below
``touchdown_alt`` for ``touchdown_dwell`` seconds, moving by at most ``touchdown_vz`` times the
dwell over it; with no dwell, at ``|v_z| < touchdown_vz``; once the vehicle has been above
``airborne_alt``) is detected in every flying phase, not only in ``landing``.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass

import numpy as np

from hmas.errors import InvalidConfigError

__all__ = ["SupervisorConfig", "MissionSupervisor", "trapezoid_profile", "PHASES",
           "TERMINAL_PHASES", "sensor_derived", "touchdown_rule"]

PHASES = ("takeoff", "approach", "tracking", "landing", "landed", "hover_safe", "aborted")
#: Phases in which the mission is over.
TERMINAL_PHASES = ("landed", "aborted")


def trapezoid_profile(tau: float, z0: float, z1: float, duration: float,
                      accel_fraction: float = 0.25) -> tuple[float, float]:
    """Position and velocity of a trapezoidal-velocity move from ``z0`` to ``z1``.

    Parameters
    ----------
    tau : float
        Time since the start [s] (clamped to ``[0, duration]``).
    z0, z1 : float
        Start and end values [m].
    duration : float
        Total time [s] (thesis: 5 s).
    accel_fraction : float
        Fraction of ``duration`` spent accelerating (and the same decelerating), in (0, 0.5].

    Returns
    -------
    (z, ż) : floats [m], [m/s]
    """
    if duration <= 0 or not (0 < accel_fraction <= 0.5):
        raise InvalidConfigError("trapezoid needs duration > 0 and accel_fraction in (0, 0.5]")
    ta = accel_fraction * duration
    vmax = (z1 - z0) / (duration - ta)
    a = vmax / ta
    t = min(max(tau, 0.0), duration)
    if t < ta:
        return z0 + 0.5 * a * t * t, a * t
    if t <= duration - ta:
        return z0 + 0.5 * a * ta * ta + vmax * (t - ta), vmax
    td = duration - t
    return z1 - 0.5 * a * td * td, a * td


@dataclass(frozen=True)
class SupervisorConfig:
    """Mission parameters (§5.4.3; values not printed in the thesis are stated as ours).

    Attributes
    ----------
    z_track : float
        Tracking altitude above the target [m] (thesis: 2).
    takeoff_speed : float
        Climb rate of the take-off ramp [m/s] (ours).
    takeoff_tol : float
        Altitude tolerance ending the take-off [m] (ours).
    approach_speed : float
        Speed of the horizontal approach reference [m/s] (ours).
    approach_tol_xy : float
        Horizontal error ending the approach [m] (ours).
    converge_xy, converge_z : float
        Convergence thresholds of the tracking phase [m] (ours).
    converge_dwell : float
        Time the thresholds must hold [s] (ours).
    converge_rms : bool
        False (ours, the thesis presets): converged when every estimate over
        ``converge_dwell`` is within ``converge_xy``; True: when the RMS of the estimated
        horizontal error over the last ``converge_dwell`` s of tracking is (a vehicle
        swinging about the platform in gusts with an RMS inside the success radius
        converges; measured in the issue-14 study, ``docs/landing_outdoor.md``).
    tracking_duration : float
        Time in tracking before the landing command is issued automatically [s] (ours, a
        round 20 s: the thesis does not print why it landed when it did); ``inf``:
        only on :meth:`MissionSupervisor.request_landing`.
    landing_duration : float
        Duration of the trapezoidal descent [s] (thesis: 5).
    z_land_end : float
        Final relative altitude of the descent profile [m].
    touchdown_alt : float
        Altitude below which touchdown is declared and the motors are cut [m] (ours).
    touchdown_vz : float
        Largest vertical speed [m/s] for a touchdown declaration (ours). With
        ``touchdown_dwell`` > 0 the speed is the estimated altitude's displacement over the
        dwell divided by the dwell (not the instantaneous estimate ``v_z``, which a fast
        filter makes swing by ±0.2-0.36 m/s on the deck with 1-2 cm of altitude noise:
        the rule then did not fire for seconds, measured); with 0 the instantaneous ``v_z``.
    touchdown_dwell : float
        Time the estimated altitude must stay below ``touchdown_alt`` before the motors are
        cut [s] (ours: 0 here, an immediate cut; :func:`touchdown_rule`, used by the thesis
        presets and the outdoor configuration, waits 0.5 s, so that a vehicle still a few cm
        above the deck, read below ``touchdown_alt`` through the altitude noise, is not
        dropped from there). With a dwell, a touchdown in ``landing`` is declared no earlier
        than the end of the descent profile (``landing_duration``), which ends below the deck
        (measured without: IRIS, 4 m/s wind, run 16 of the study, the cut came 0.4 s before
        the profile's end with the vehicle 5 cm above the deck: contact at 0.88 m/s).
    abort_xy : float
        Horizontal error above which a landing is aborted back to tracking [m] (ours;
        ``inf`` disables aborts).
    estimate_timeout : float
        Time without a valid relative measurement before ``hover_safe`` [s] (ours: 1 s).
    airborne_alt : float
        Estimated altitude above which the vehicle counts as airborne; touchdown is detected
        only after that [m] (ours).
    takeoff_timeout : float
        Longest take-off [s] (ours: 15 s, four times the 3.3 s ramp to 2 m at 0.6 m/s).
    approach_timeout_margin : float
        Time allowed beyond the approach ramp ``1.25 d0 / approach_speed`` [s] (ours).
    converge_timeout : float
        Time tracking may wait for convergence once the landing is due [s] (ours).
    tracking_timeout : float
        Longest stay in tracking [s] (ours).
    landing_timeout_margin : float
        Time allowed beyond ``landing_duration`` before the descent is given up [s] (ours).
    max_landing_attempts : int
        Descents started before the mission is aborted (ours).
    hover_safe_timeout : float
        Longest safe hover without a valid measurement before the mission is aborted [s]
        (ours).
    max_hover_safe : int
        Entries into ``hover_safe`` allowed; the next one aborts the mission (ours: 10; a
        bounded number of ``approach`` <-> ``hover_safe`` cycles: measured before the
        decoder noise model of the outdoor KF, seed 6299652978260562529 cycled three times
        while the vehicle drifted 20 m off and then touched down in ``hover_safe``).
    mission_timeout : float
        Longest mission [s] (ours); every other timeout is finite too, so the supervisor
        always reaches ``landed`` or ``aborted``.
    """

    z_track: float = 2.0
    takeoff_speed: float = 0.6
    takeoff_tol: float = 0.1
    approach_speed: float = 0.8
    approach_tol_xy: float = 0.15
    converge_xy: float = 0.3
    converge_z: float = 0.2
    converge_dwell: float = 2.0
    converge_rms: bool = False
    tracking_duration: float = 20.0
    landing_duration: float = 5.0
    z_land_end: float = 0.0
    touchdown_alt: float = 0.015
    touchdown_vz: float = 0.6
    touchdown_dwell: float = 0.0
    abort_xy: float = 1.0
    estimate_timeout: float = 1.0
    airborne_alt: float = 0.3
    takeoff_timeout: float = 15.0
    approach_timeout_margin: float = 15.0
    converge_timeout: float = 20.0
    tracking_timeout: float = 120.0
    landing_timeout_margin: float = 5.0
    max_landing_attempts: int = 3
    hover_safe_timeout: float = 5.0
    max_hover_safe: int = 10
    mission_timeout: float = 300.0

    def __post_init__(self) -> None:
        finite_pos = ("z_track", "takeoff_speed", "approach_speed", "landing_duration",
                      "estimate_timeout", "touchdown_alt", "converge_xy", "converge_z",
                      "takeoff_tol", "approach_tol_xy", "touchdown_vz", "airborne_alt",
                      "takeoff_timeout", "approach_timeout_margin", "converge_timeout",
                      "tracking_timeout", "landing_timeout_margin", "hover_safe_timeout",
                      "mission_timeout")
        for k in finite_pos:
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and math.isfinite(v) and v > 0):
                raise InvalidConfigError(f"SupervisorConfig.{k} must be a finite number > 0, "
                                         f"got {v!r}")
        for k in ("converge_dwell", "tracking_duration", "touchdown_dwell"):
            v = getattr(self, k)
            if not (isinstance(v, (int, float)) and not math.isnan(v) and v >= 0):
                raise InvalidConfigError(f"SupervisorConfig.{k} must be >= 0 (inf allowed for "
                                         f"tracking_duration), got {v!r}")
        if math.isinf(self.converge_dwell) or math.isinf(self.touchdown_dwell):
            raise InvalidConfigError("SupervisorConfig.converge_dwell and touchdown_dwell must "
                                     "be finite")
        if not (isinstance(self.abort_xy, (int, float)) and not math.isnan(self.abort_xy)
                and self.abort_xy > 0):
            raise InvalidConfigError(f"SupervisorConfig.abort_xy must be > 0 (inf disables "
                                     f"aborts), got {self.abort_xy!r}")
        if not (isinstance(self.z_land_end, (int, float)) and math.isfinite(self.z_land_end)
                and -self.z_track < self.z_land_end < self.z_track):
            raise InvalidConfigError(f"SupervisorConfig.z_land_end must be in (-z_track, "
                                     f"z_track) [m], got {self.z_land_end!r}")
        if not isinstance(self.converge_rms, bool):
            raise InvalidConfigError(f"SupervisorConfig.converge_rms must be True or False, "
                                     f"got {self.converge_rms!r}")
        for k in ("max_landing_attempts", "max_hover_safe"):
            v = getattr(self, k)
            if not (isinstance(v, int) and not isinstance(v, bool) and v >= 1):
                raise InvalidConfigError(f"SupervisorConfig.{k} must be an int >= 1, got "
                                         f"{v!r}")


def touchdown_rule(altitude_sigma: float, dwell: float = 0.5) -> dict:
    """The touchdown rule that lands under thrust, from the altitude noise it must beat.

    * ``touchdown_alt = 3 σ_z``: a vehicle resting on the deck reads below it with 99.87 %
      probability per sample (one-sided normal); a threshold below the noise (the former
      1.5 cm with 1-2 cm of noise) is crossed by a noise sample while the vehicle is still
      2-3 cm above the deck;
    * ``z_land_end = -3 σ_z``: the descent profile ends that far *below* the deck, so the
      vehicle reaches the deck under thrust at the profile's final speed (a motor cut at
      ``h`` above the deck adds ``sqrt(2 g h)``: 0.63 m/s from 2 cm, 1.1 m/s from 6 cm);
    * ``touchdown_vz = 0.15``: the cut waits until the estimated vertical speed says the
      vehicle has stopped (on the deck) [m/s] (ours);
    * ``touchdown_dwell = dwell``: the condition must hold that long [s] before the cut
      (ours: 0.5 s), so that one noisy sample does not cut the motors.

    ``σ_z`` is floored at 5/3 mm (a 5 mm threshold) for near-perfect altimeters.

    Parameters
    ----------
    altitude_sigma : float
        Altitude noise σ_z [m], finite, >= 0.
    dwell : float
        [s], finite, >= 0.

    Returns
    -------
    dict
        The :class:`SupervisorConfig` fields ``touchdown_alt``, ``z_land_end``,
        ``touchdown_vz``, ``touchdown_dwell``.
    """
    for k, v in (("altitude_sigma", altitude_sigma), ("dwell", dwell)):
        if not (isinstance(v, (int, float)) and math.isfinite(v) and v >= 0):
            raise InvalidConfigError(f"{k} must be a finite number >= 0, got {v!r}")
    h = float(max(3.0 * altitude_sigma, 0.005))
    return {"touchdown_alt": h, "z_land_end": -h, "touchdown_vz": 0.15,
            "touchdown_dwell": float(dwell)}


def sensor_derived(altitude_sigma: float, bearing_sigma: float, z_track: float = 2.0,
                   success_xy: float = 0.25) -> dict:
    """Gates of the supervisor derived from the sensor noise they must beat (issue 14).

    ``σ_xy = z_track σ_b`` is the horizontal noise of the decoded position (5.8) under the
    vehicle at the tracking altitude (``σ_b`` [rad] the bearing noise).

    * ``touchdown_alt``, ``z_land_end``, ``touchdown_vz``: :func:`touchdown_rule` (3 σ_z,
      -3 σ_z, 0.15 m/s; the dwell is set by the caller);
    * ``converge_xy = approach_tol_xy = success_xy - 2 σ_xy``: converged means inside the success
      radius with a two-sigma margin of the measurement;
    * ``abort_xy = success_xy + 3 σ_xy``: a descent farther off than the noise explains is
      aborted (was 1 m, which let descents start 0.6-0.9 m off).

    Parameters
    ----------
    altitude_sigma : float
        [m].
    bearing_sigma : float
        [rad].
    z_track, success_xy : float
        [m].

    Returns
    -------
    dict
        The :class:`SupervisorConfig` fields above.
    """
    for k, v in (("altitude_sigma", altitude_sigma), ("bearing_sigma", bearing_sigma)):
        if not (math.isfinite(v) and v >= 0):
            raise InvalidConfigError(f"{k} must be a finite number >= 0, got {v}")
    s_xy = z_track * bearing_sigma
    conv = success_xy - 2.0 * s_xy
    if conv <= 0:
        raise InvalidConfigError(
            f"bearing noise {bearing_sigma:.3g} rad at {z_track:g} m ({s_xy:.3g} m) is too large "
            f"for a {success_xy:g} m success radius")
    out = {k: v for k, v in touchdown_rule(altitude_sigma).items() if k != "touchdown_dwell"}
    out.update(converge_xy=float(conv), approach_tol_xy=float(conv),
               abort_xy=float(success_xy + 3.0 * s_xy))
    return out


class MissionSupervisor:
    """State machine of the landing mission (see module docstring)."""

    def __init__(self, config: SupervisorConfig | None = None) -> None:
        self.c = config or SupervisorConfig()
        self.reset()

    def reset(self, t0: float = 0.0) -> None:
        self.phase = "takeoff"
        self.t_phase = t0
        self.transitions: list[tuple[float, str, str]] = []
        self.converged = False
        self._conv_since: float | None = None
        self._land_requested = False
        self._z0 = 0.0
        self._xy0 = np.zeros(2)
        self._last_valid = t0
        self.t_converged: float | None = None
        self.t0 = t0
        self.abort_reason: str | None = None
        self.airborne = False
        self.landing_attempts = 0
        self.hover_safe_entries = 0
        self._t_due: float | None = None
        self._td_since: float | None = None
        self._td_z: deque = deque()
        self._trk: deque = deque()
        self._hold_until = -math.inf

    # ---------------------------------------------------------------- events
    def request_landing(self) -> None:
        """Ask for the landing; it is issued once tracking has converged."""
        self._land_requested = True

    def solver_lost(self, t: float, p_r: np.ndarray, hold: float) -> str:
        """The NMPC failed for too long (the caller decides how long): from ``approach``,
        ``tracking`` or ``landing`` enter ``hover_safe`` for at least ``hold`` [s] (then back
        to ``approach`` once measurements arrive), counted as a ``hover_safe`` entry; the
        entry beyond ``max_hover_safe`` aborts. No effect in other phases."""
        if self.phase not in ("approach", "tracking", "landing"):
            return self.phase
        if self._enter_hover_safe(t, p_r, "NMPC failing, hover_safe entered") == "hover_safe":
            self._hold_until = float(t) + float(hold)
        return self.phase

    def _enter_hover_safe(self, t: float, p_r: np.ndarray, why: str) -> str:
        """Enter ``hover_safe``, counted; the entry beyond ``max_hover_safe`` aborts with
        ``"<why> N times (max_hover_safe M)"``."""
        c = self.c
        if self.hover_safe_entries >= c.max_hover_safe:
            return self.abort(t, f"{why} {self.hover_safe_entries + 1} times (max_hover_safe "
                              f"{c.max_hover_safe})", p_r)
        self.hover_safe_entries += 1
        self._go(t, "hover_safe", p_r)
        return self.phase

    def _go(self, t: float, phase: str, p_r: np.ndarray) -> None:
        self.transitions.append((float(t), self.phase, phase))
        self.phase = phase
        self.t_phase = t
        self._z0 = float(p_r[2])
        self._xy0 = np.array(p_r[:2], float)
        self._t_due = None
        self._trk.clear()
        if phase != "tracking":
            self.converged = False
            self._conv_since = None

    def transition_time(self, phase: str) -> float | None:
        """Time of the first transition into ``phase`` (None if never)."""
        for t, _, new in self.transitions:
            if new == phase:
                return t
        return None

    # ---------------------------------------------------------------- update
    def update(self, t: float, p_r: np.ndarray, v_r: np.ndarray, measured: bool,
               estimate_ok: bool = True) -> str:
        """Advance the state machine.

        Parameters
        ----------
        t : float
            Time [s].
        p_r, v_r : ndarray (3,)
            Relative-state estimate [m], [m/s].
        measured : bool
            A valid relative-position measurement arrived at this sample.
        estimate_ok : bool
            The estimator is initialised.

        Returns
        -------
        str
            The phase after the update.
        """
        c = self.c
        if measured:
            self._last_valid = t
        ph = self.phase
        if ph in TERMINAL_PHASES:
            return ph
        if estimate_ok and p_r[2] > c.airborne_alt:
            self.airborne = True
        if self._touchdown(t, p_r, v_r, estimate_ok):
            self._go(t, "landed", p_r)
            return self.phase
        if t - self.t0 > c.mission_timeout:
            return self.abort(t, f"mission time limit {c.mission_timeout:g} s", p_r)
        tau = t - self.t_phase
        lost = (t - self._last_valid) > c.estimate_timeout or not estimate_ok
        if ph in ("approach", "tracking", "landing") and lost:
            return self._enter_hover_safe(t, p_r, "estimate lost")
        if ph == "hover_safe":
            if not lost and measured and t >= self._hold_until:
                self._go(t, "approach", p_r)
            elif t - self._last_valid > c.hover_safe_timeout + c.estimate_timeout:
                self.abort(t, f"estimate lost for {t - self._last_valid:.1f} s", p_r)
            return self.phase
        if ph == "takeoff":
            if tau > c.takeoff_timeout:
                return self.abort(t, f"takeoff timeout {c.takeoff_timeout:g} s", p_r)
            if not estimate_ok:
                return ph
            if abs(p_r[2] - c.z_track) < c.takeoff_tol and abs(v_r[2]) < 0.2:
                self._go(t, "approach", p_r)
        elif ph == "approach":
            d0 = float(np.linalg.norm(self._xy0))
            ramp = 1.25 * d0 / c.approach_speed
            if tau > ramp + c.approach_timeout_margin:
                return self.abort(t, f"approach timeout {ramp + c.approach_timeout_margin:.1f} "
                                  f"s", p_r)
            if (tau >= ramp
                    and np.linalg.norm(p_r[:2]) < c.approach_tol_xy
                    and np.linalg.norm(v_r) < 0.3):
                self._go(t, "tracking", p_r)
        elif ph == "tracking":
            if c.converge_rms:
                self._conv_window(t, p_r)
            elif (np.linalg.norm(p_r[:2]) < c.converge_xy
                  and abs(p_r[2] - c.z_track) < c.converge_z):
                if self._conv_since is None:
                    self._conv_since = t
                self.converged = (t - self._conv_since) >= c.converge_dwell
                if self.converged and self.t_converged is None:
                    self.t_converged = t
            else:
                self._conv_since = None
                self.converged = False
            due = self._land_requested or tau >= c.tracking_duration
            if due and self._t_due is None:
                self._t_due = t
            if due and self.converged:
                self._land_requested = False
                self._t_due = None
                self.landing_attempts += 1
                self._go(t, "landing", p_r)
            elif self._t_due is not None and t - self._t_due > c.converge_timeout:
                self.abort(t, f"tracking did not converge within {c.converge_timeout:g} s", p_r)
            elif tau > c.tracking_timeout:
                self.abort(t, f"tracking timeout {c.tracking_timeout:g} s", p_r)
        elif ph == "landing":
            far = np.linalg.norm(p_r[:2]) > c.abort_xy and p_r[2] > 0.3
            late = tau > c.landing_duration + c.landing_timeout_margin
            if far or late:
                why = "off the platform" if far else "landing timeout"
                if self.landing_attempts >= c.max_landing_attempts:
                    self.abort(t, f"{why} after {self.landing_attempts} landing attempts", p_r)
                else:
                    self._land_requested = True
                    self._go(t, "tracking", p_r)
        return self.phase

    def _conv_window(self, t: float, p_r: np.ndarray) -> None:
        """The RMS convergence test (``converge_rms``): the RMS of the estimated horizontal
        error over the last ``converge_dwell`` s of tracking below ``converge_xy`` and the
        altitude error below ``converge_z`` now."""
        c = self.c
        self._trk.append((float(t), float(p_r[0] ** 2 + p_r[1] ** 2)))
        while self._trk and self._trk[0][0] < t - c.converge_dwell - 1e-9:
            self._trk.popleft()
        full = t - self.t_phase >= c.converge_dwell - 1e-9
        rms = math.sqrt(sum(e for _, e in self._trk) / len(self._trk))
        self.converged = bool(full and rms < c.converge_xy
                              and abs(p_r[2] - c.z_track) < c.converge_z)
        if self.converged and self.t_converged is None:
            self.t_converged = t

    def _touchdown(self, t: float, p_r: np.ndarray, v_r: np.ndarray, estimate_ok: bool
                   ) -> bool:
        """The touchdown rule (see :class:`SupervisorConfig` ``touchdown_*``)."""
        c = self.c
        low = self.airborne and estimate_ok and p_r[2] < c.touchdown_alt
        if c.touchdown_dwell <= 0.0:
            return bool(low and abs(v_r[2]) < c.touchdown_vz)
        if not low:
            self._td_since = None
            self._td_z.clear()
            return False
        if self._td_since is None:
            self._td_since = t
        self._td_z.append((float(t), float(p_r[2])))
        while len(self._td_z) > 1 and self._td_z[1][0] <= t - c.touchdown_dwell + 1e-9:
            self._td_z.popleft()
        if t - self._td_since < c.touchdown_dwell - 1e-9:
            return False
        if self.phase == "landing" and t - self.t_phase < c.landing_duration - 1e-9:
            return False  # the profile has not yet pressed the vehicle onto the deck
        t0, z0 = self._td_z[0]
        return abs(float(p_r[2]) - z0) <= c.touchdown_vz * max(t - t0, 1e-9)

    def abort(self, t: float, reason: str, p_r: np.ndarray | None = None) -> str:
        """End the mission in ``aborted`` with ``reason`` (no effect once it has ended)."""
        if self.phase not in TERMINAL_PHASES:
            self.abort_reason = str(reason)
            self._go(t, "aborted", np.zeros(3) if p_r is None else p_r)
        return self.phase

    # ---------------------------------------------------------------- references
    def reference(self, tau: float, p_r_now: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Relative references ``(p_r^d, v_r^d)`` (3,) at absolute time ``tau`` [s].

        ``p_r_now`` is the current estimate (used by the take-off, which holds the horizontal
        relative position where it is). One node of :meth:`references`.
        """
        P, V = self.references([tau], p_r_now)
        return P[0], V[0]

    def references(self, taus, p_r_now: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Relative references ``(P, V)`` (n, 3) [m], [m/s] at the absolute times ``taus``
        (n,) [s] (the NMPC's horizon nodes): the phase's profile decided once, then the same
        scalar formulas per node as :meth:`reference` had them (same floats).

        ``p_r_now`` is the current estimate (used by the take-off, which holds the horizontal
        relative position where it is).
        """
        c = self.c
        ss = [tau - self.t_phase for tau in taus]
        n = len(ss)
        P, V = np.zeros((n, 3)), np.zeros((n, 3))
        ph = self.phase
        if ph == "takeoff" or ph == "hover_safe":
            z0 = self._z0 if ph == "takeoff" else float(p_r_now[2])
            zt = c.z_track if ph == "takeoff" else max(float(p_r_now[2]), 0.0)
            P[:, 0], P[:, 1] = p_r_now[0], p_r_now[1]
            if ph == "takeoff" and zt != z0:
                dur = max(abs(zt - z0) / c.takeoff_speed, 1e-3)
                for i, s in enumerate(ss):
                    P[i, 2], V[i, 2] = trapezoid_profile(s, z0, zt, dur, 0.25)
            else:
                P[:, 2] = zt
        elif ph == "approach":
            P[:, 2] = c.z_track
            d0 = float(np.linalg.norm(self._xy0))
            if d0 >= 1e-9:
                dur = max(d0 / c.approach_speed * 1.25, 1e-3)
                u = self._xy0 / d0
                for i, s in enumerate(ss):
                    r, dr = trapezoid_profile(s, d0, 0.0, dur, 0.2)
                    P[i, 0:2], V[i, 0:2] = r * u, dr * u
        elif ph == "tracking":
            P[:, 2] = c.z_track
        elif ph == "landing":
            for i, s in enumerate(ss):
                P[i, 2], V[i, 2] = trapezoid_profile(s, self._z0, c.z_land_end,
                                                     c.landing_duration, 0.25)
        return P, V
