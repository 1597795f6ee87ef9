"""Metrics of one landing mission (thesis §5.4), computed from its recorded controller-rate
trace. One pure function serves every plant (this library's model in
:mod:`hmas.scenarios.landing` and RotorPy in :mod:`hmas.interop.rotorpy_adapter`), so the
numbers of the two are defined identically.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

__all__ = ["FLYING_PHASES", "OUTCOMES", "mission_metrics", "mission_outcome"]

#: Phases in which the NMPC is solved; solve-time statistics use only these samples.
FLYING_PHASES = ("takeoff", "approach", "tracking", "landing")

#: The kinds of mission outcome (issue 14): every mission ends in exactly one.
OUTCOMES = ("landed", "aborted", "crashed", "timeout")


def mission_outcome(phase: str, abort_reason: str | None, touchdown: dict | None,
                    crash_vz: float = 1.0, success_xy: float = 0.25,
                    success_vz: float = 0.5) -> dict:
    """The typed outcome of one mission.

    Parameters
    ----------
    phase : str
        The supervisor's phase at the end of the run.
    abort_reason : str or None
        The supervisor's reason when ``phase == "aborted"``.
    touchdown : dict or None
        The contact rule's first ground contact after take-off (``xy_error`` [m], ``vz``
        [m/s]).
    crash_vz : float
        A ground contact faster than this [m/s] is a crash (issue 14: 1 m/s).
    success_xy, success_vz : float
        A success is a ``landed`` outcome within ``success_xy`` [m] of the platform centre at
        ``|v_z| <= success_vz`` [m/s] (issue 14: 0.25 m, 0.5 m/s).

    Returns
    -------
    dict
        ``outcome`` (``"landed"``, ``"aborted: <reason>"``, ``"crashed"`` or ``"timeout"``),
        ``outcome_kind`` (one of :data:`OUTCOMES`), ``success`` (bool), ``abort_reason``.

    Rules, in order: a contact faster than ``crash_vz`` is ``crashed``; the supervisor's
    ``landed`` (motors cut) is ``landed``; a contact the supervisor did not declare is
    ``crashed``; ``aborted`` is ``aborted: <reason>``; otherwise the time limit ended the run
    (``timeout``).
    """
    fast = touchdown is not None and abs(float(touchdown["vz"])) > crash_vz
    if fast:
        kind = "crashed"
    elif phase == "landed":
        kind = "landed"
    elif touchdown is not None:
        kind = "crashed"
    elif phase == "aborted":
        kind = "aborted"
    else:
        kind = "timeout"
    text = f"aborted: {abort_reason}" if kind == "aborted" else kind
    success = bool(kind == "landed" and touchdown is not None
                   and float(touchdown["xy_error"]) <= success_xy
                   and abs(float(touchdown["vz"])) <= success_vz)
    return {"outcome": text, "outcome_kind": kind, "success": success,
            "abort_reason": abort_reason if kind == "aborted" else None}


def _first(transitions: Sequence[Sequence], phase: str) -> float | None:
    for t, _, new in transitions:
        if new == phase:
            return float(t)
    return None


def mission_metrics(
    t: np.ndarray,
    p: np.ndarray,
    p_t: np.ndarray,
    f_z: np.ndarray,
    solve_ms: np.ndarray,
    phases: Sequence[str],
    transitions: Sequence[tuple[float, str, str]],
    t_converged: float | None,
    touchdown: dict | None,
    weight_n: float,
) -> dict:
    """Timing, tracking, touchdown, hover and solver metrics of one mission.

    Parameters
    ----------
    t : (K,) array
        Controller sample times [s].
    p, p_t : (K, 3) arrays
        True vehicle and target positions at those samples [m] (world frame).
    f_z : (K,) array
        Commanded collective thrust [N].
    solve_ms : (K,) array
        NMPC solve time of each sample [ms] (0 where no solve happened).
    phases : sequence of K str
        Supervisor phase of each sample (names from
        :data:`hmas.control.landing.supervisor.PHASES`).
    transitions : sequence of (t [s], from, to)
        The supervisor's phase transitions.
    t_converged : float or None
        First time the tracking error was declared converged [s].
    touchdown : dict or None
        First ground contact after take-off: keys ``t`` [s], ``xy_error`` [m], ``vz`` [m/s],
        ``phase`` (supervisor phase at contact).
    weight_n : float
        Nominal vehicle weight ``m g`` [N] (``thrust_over_nominal`` divides by it).

    Returns
    -------
    dict
        JSON-serialisable: ``landed`` (contact while landing or landed), ``t_track``,
        ``t_converged``, ``t_land_cmd``, ``t_landed``, ``t_touchdown``, ``landing_duration_s``
        [s]; ``max_xy_error_tracking_m`` (from convergence to touchdown) and
        ``max_xy_error_tracking_after_start_m`` (from the start of tracking) [m];
        ``touchdown_error_m`` [m], ``contact_vz_mps`` [m/s]; ``hover_altitude_m`` (median
        height above the target between convergence and the landing command) [m];
        ``thrust_over_nominal`` (median thrust in that window over ``m g``); solve-time median
        and 99th percentile [ms] over the flying phases; ``transitions``. Values that the
        mission never reached are None.
    """
    tt = np.asarray(t, dtype=float).reshape(-1)
    P = np.asarray(p, dtype=float).reshape(-1, 3)
    PT = np.asarray(p_t, dtype=float).reshape(-1, 3)
    fz = np.asarray(f_z, dtype=float).reshape(-1)
    st = np.asarray(solve_ms, dtype=float).reshape(-1)
    ph = np.asarray(list(phases), dtype=object)
    t_track = _first(transitions, "tracking")
    t_land = _first(transitions, "landing")
    t_landed = _first(transitions, "landed")
    PR = P - PT
    exy = np.linalg.norm(PR[:, :2], axis=1)
    t_end = touchdown["t"] if touchdown else (tt[-1] if tt.size else 0.0)

    def _max(t0: float | None) -> float | None:
        if t0 is None or not tt.size:
            return None
        sel = (tt >= t0) & (tt <= t_end)
        return float(exy[sel].max()) if np.any(sel) else None

    win = None
    if t_converged is not None and tt.size:
        t1 = t_land if t_land is not None else tt[-1]
        win = (tt >= t_converged) & (tt < t1)
    has_win = win is not None and bool(win.any())
    flying = np.isin(ph, FLYING_PHASES) if ph.size else np.zeros(0, dtype=bool)
    st = st[flying] if st.size else st
    st = st[st > 0]
    return {
        "landed": bool(touchdown is not None and touchdown["phase"] in ("landing", "landed")),
        "t_track": t_track,
        "t_converged": t_converged,
        "t_land_cmd": t_land,
        "t_landed": t_landed,
        "t_touchdown": touchdown["t"] if touchdown else None,
        "landing_duration_s": (t_landed - t_land)
        if (t_landed is not None and t_land is not None) else None,
        "max_xy_error_tracking_m": _max(t_converged),
        "max_xy_error_tracking_after_start_m": _max(t_track),
        "touchdown_error_m": touchdown["xy_error"] if touchdown else None,
        "contact_vz_mps": touchdown["vz"] if touchdown else None,
        "hover_altitude_m": float(np.median(PR[win, 2])) if has_win else None,
        "thrust_over_nominal": float(np.median(fz[win]) / weight_n) if has_win else None,
        "solve_ms_median": float(np.median(st)) if st.size else None,
        "solve_ms_p99": float(np.percentile(st, 99)) if st.size else None,
        "transitions": [[float(a), b, c] for a, b, c in transitions],
    }
