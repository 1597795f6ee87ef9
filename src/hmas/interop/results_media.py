"""MCAP logs and animations from the *stored* results of ``hmas reproduce``.

``hmas media DIR`` (see :mod:`hmas.cli.interop`) walks a results folder, reads each
experiment's ``results.json`` and writes, next to its figures:

* landing: for every mission that stored a ``trace`` (``simulation``, ``experiment``,
  ``experiment_integral``, and a RotorPy mission if present), ``landing_<mission>.mcap``
  (UAV and platform poses, the estimated platform position, thrust and body-rate commands,
  phase transitions) and ``landing_<mission>.gif`` (+ ``.mp4`` with ffmpeg);
* tilting: the stored traces hold the horizontal path only, so ``tilting_<cell>.gif``
  animations of the xy path (no MCAP: attitude and references are not stored);
* formation: the two recorded runs (SA and MA, run 0) of ``traces.json``:
  ``formation_SA.gif`` / ``formation_MA.gif`` and one ``formation.mcap`` with both
  (:func:`formation_media`);
* localization: the active-sensing run of ``traces.json``: ``localization_active.gif`` and
  ``localization_active.mcap`` (:func:`localization_media`);
* other experiments: nothing yet (their results hold metrics, not time series); the generic
  :class:`hmas.interop.mcap_log.McapLogger` / ``log_formation_run`` and
  :mod:`hmas.interop.animate` take arrays directly from a simulation.

Landing traces store no attitude: poses are written with identity attitude.
"""

from __future__ import annotations

import json
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from hmas.errors import InvalidInputError

__all__ = ["landing_media", "tilting_media", "formation_media", "localization_media",
           "write_media", "LANDING_MISSIONS"]

LANDING_MISSIONS = ("simulation", "experiment", "experiment_integral", "rotorpy")
"""Landing missions of a results folder that ``hmas media`` can animate."""


def _phase_names(phase) -> list[str]:
    try:
        from hmas.control.landing.supervisor import PHASES
    except ImportError:  # pragma: no cover - landing stack absent
        PHASES = ()
    out = []
    for ph in phase:
        if isinstance(ph, (int, np.integer)) and 0 <= int(ph) < len(PHASES):
            out.append(PHASES[int(ph)])
        else:
            out.append(str(ph))
    return out


def _read_json(path: Path) -> dict:
    """A stored JSON object; damaged, non-UTF-8 or non-object files are typed errors."""
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError) as err:  # JSONDecodeError, UnicodeDecodeError
        raise InvalidInputError(
            f"cannot read {path} ({type(err).__name__}: {err}); it is not a JSON file written "
            "by hmas reproduce (damaged? rerun the experiment)") from err
    if not isinstance(data, dict):
        raise InvalidInputError(
            f"{path} holds a JSON {type(data).__name__}, not the object hmas reproduce writes "
            "(damaged? rerun the experiment)")
    return data


def landing_media(results: dict, out_dir, *, mcap: bool = True, animation: bool = True,
                  formats: Sequence[str] = ("gif", "mp4"), max_frames: int = 80) -> list[Path]:
    """Write MCAP logs and animations of the landing missions that stored a trace."""
    from hmas.interop.animate import animate_landing
    from hmas.interop.mcap_log import log_landing_run

    out_dir = Path(out_dir)
    written: list[Path] = []
    for kind in LANDING_MISSIONS:
        m = results.get(kind)
        if not isinstance(m, dict) or not isinstance(m.get("trace"), dict):
            continue
        tr = m["trace"]
        try:
            t = np.asarray(tr["t"], float)
            p = np.asarray(tr["p"], float).reshape(-1, 3)
            pt = np.asarray(tr["p_t"], float).reshape(-1, 3)
        except (KeyError, ValueError) as err:
            raise InvalidInputError(f"landing trace of {kind!r} lacks t/p/p_t: {err}") from err
        phase = _phase_names(tr["phase"]) if "phase" in tr else None
        if mcap:
            est = None
            if "p_r_hat" in tr:  # p_r = p - p_t  ->  p_t_hat = p - p_r_hat
                est = p - np.asarray(tr["p_r_hat"], float).reshape(-1, 3)
            path = out_dir / f"landing_{kind}.mcap"
            log_landing_run(path, t, p, None, pt,
                            thrust_n=tr.get("f_z"), body_rates=tr.get("w_d"),
                            p_target_est=est, phase=phase)
            written.append(path)
        if animation:
            written += animate_landing(out_dir / f"landing_{kind}.gif", t, p, pt, phase=phase,
                                       formats=formats, max_frames=max_frames,
                                       title=f"landing ({kind})")
    return written


def tilting_media(traces: dict, out_dir, *, formats: Sequence[str] = ("gif", "mp4"),
                  max_frames: int = 60, cells: Sequence[str] | None = None) -> list[Path]:
    """Animate the stored xy paths of the tilting runs (``traces.json``: name -> trace)."""
    from hmas.interop.animate import animate_formation

    out_dir = Path(out_dir)
    written: list[Path] = []
    for name, tr in sorted(traces.items()):
        if cells is not None and name not in cells:
            continue
        if not isinstance(tr, dict) or "xy" not in tr or "t" not in tr:
            continue
        xy = np.asarray(tr["xy"], float).reshape(-1, 1, 2)
        safe = name.replace("/", "_")
        written += animate_formation(out_dir / f"tilting_{safe}.gif", tr["t"], xy,
                                     formats=formats, max_frames=max_frames,
                                     title=f"tilting {name}")
    return written


def _decimate(T: int, max_frames: int) -> np.ndarray:
    from hmas.interop.animate import frame_indices

    return frame_indices(T, max_frames)


def _aligned_reference(reference: np.ndarray, final: np.ndarray) -> np.ndarray:
    """The desired positions moved by the similarity (planar rotation about z, scale,
    horizontal translation: the trivial motions of the §2.5 formation) that best fits them,
    in least squares over x and y, onto ``final``; the scale also applies to z."""
    from hmas.control.formation.ma import planar_similarity

    s, psi, t = planar_similarity(reference, final)
    c, sn = np.cos(psi), np.sin(psi)
    Rz = np.array([[c, -sn, 0.0], [sn, c, 0.0], [0.0, 0.0, 1.0]])
    return s * reference @ Rz.T + t


def formation_media(traces: dict, out_dir, *, mcap: bool = True, animation: bool = True,
                    formats: Sequence[str] = ("gif", "mp4"), max_frames: int = 200,
                    gif_frames: int = 120) -> list[Path]:
    """Media of the two recorded runs (``SA``, ``MA``) of the ``formation`` experiment.

    ``traces`` is the experiment's ``traces.json``: per run ``t`` (T,) [s], ``positions``
    (T, n, 3) [m], ``quaternions`` (T, n, 4) wxyz, ``alpha_deg`` (T,), ``t_s``; and
    ``edges`` (sensing graph G), ``reference`` (n, 3) desired positions, ``kinds``.

    Writes ``formation_<run>.gif`` (+ ``.mp4``): top view, UAVs blue and UGVs black as in
    Fig. 2.6, the sensing edges, and crosses at the desired positions moved by the similarity
    that best fits the run's final positions (the formation converges to *a* similar copy of
    ``x*``); and one ``formation.mcap`` with both runs, topics ``/<run>/agent<i>/pose`` (+ a
    ``<run>_agent<i>`` frame on ``/tf``), ``/<run>/bearings`` (true world-frame bearings of the
    edges of G as arrows), ``/<run>/reference`` (aligned desired positions, spheres) and
    ``/<run>/alpha_deg`` (α (2.30) [deg]). At most ``max_frames`` samples per run in the
    MCAP and ``min(gif_frames, max_frames)`` frames per animation (about 1 MB per GIF).
    """
    from hmas.interop.animate import animate_formation

    out_dir = Path(out_dir)
    runs = {}
    for name in ("SA", "MA"):
        tr = traces.get(name)
        if not isinstance(tr, dict):
            continue
        try:
            t = np.asarray(tr["t"], float).reshape(-1)
            P = np.asarray(tr["positions"], float)
            Q = np.asarray(tr["quaternions"], float) if "quaternions" in tr else None
        except (KeyError, ValueError) as err:
            raise InvalidInputError(f"formation trace {name!r} lacks t/positions: {err}") from err
        if P.ndim != 3 or P.shape[0] != t.size or P.shape[2] != 3:
            raise InvalidInputError(
                f"formation trace {name!r}: positions must be (T, n, 3) with T = {t.size}, "
                f"got {P.shape}")
        idx = _decimate(t.size, max_frames)
        a = tr.get("alpha_deg")
        runs[name] = {"t": t[idx], "P": P[idx], "Q": None if Q is None else Q[idx],
                      "alpha": None if a is None else np.asarray(a, float)[idx],
                      "t_s": tr.get("t_s")}
    if not runs:
        return []
    n = next(iter(runs.values()))["P"].shape[1]
    edges = [(int(i), int(j)) for i, j in traces.get("edges", [])]
    ref = traces.get("reference")
    ref = None if ref is None else np.asarray(ref, float).reshape(n, 3)
    kinds = traces.get("kinds") or ["agent"] * n
    colors = ["tab:blue" if k.startswith("uav") else "black" for k in kinds]
    written: list[Path] = []
    for r in runs.values():
        r["ref"] = None if ref is None else _aligned_reference(ref, r["P"][-1])
    if animation:
        for name, r in runs.items():
            ts = "unsettled" if r["t_s"] is None else f"t_s = {r['t_s']:.1f} s"
            written += animate_formation(
                out_dir / f"formation_{name}.gif", r["t"], r["P"], edges=edges,
                references=r["ref"], colors=colors, formats=formats,
                max_frames=min(gif_frames, max_frames), title=f"{name} ({ts})")
    if mcap:
        from hmas.interop.mcap_log import McapLogger

        path = out_dir / "formation.mcap"
        with McapLogger(path) as log:
            for name, r in runs.items():
                low = name.lower()
                for k, tk in enumerate(r["t"]):
                    Pk = r["P"][k]
                    for i in range(n):
                        log.log_pose(f"/{low}/agent{i}/pose", tk, Pk[i],
                                     None if r["Q"] is None else r["Q"][k, i],
                                     child_frame_id=f"{low}_agent{i}")
                    if edges:
                        O = np.array([Pk[i] for i, _ in edges])
                        D = np.array([Pk[j] - Pk[i] for i, j in edges])
                        log.log_bearings(f"/{low}/bearings", tk, O, D, length=0.6)
                    if r["ref"] is not None:
                        log.log_points(f"/{low}/reference", tk, r["ref"], size=0.12,
                                       color=(0.1, 0.8, 0.2, 0.6))
                    if r["alpha"] is not None and np.isfinite(r["alpha"][k]):
                        log.log_scalar(f"/{low}/alpha_deg", tk, r["alpha"][k])
        written.append(path)
    return written


def localization_media(traces: dict, out_dir, *, mcap: bool = True, animation: bool = True,
                       formats: Sequence[str] = ("gif", "mp4"), max_frames: int = 200
                       ) -> list[Path]:
    """Media of the active-sensing run of the ``localization`` experiment (``traces.json``).

    Writes ``localization_active.gif`` (+ ``.mp4``): seekers with trails, the target, the
    estimate and the 1-σ ellipse of the xy block of (3.19) at the estimate (top view); and
    ``localization_active.mcap``: ``/seeker<i>/pose`` (position, identity attitude, frame
    ``seeker<i>`` on ``/tf``), ``/seekers/bearings`` (measured bearings, arrows from each
    seeker), ``/target`` and ``/estimate`` (spheres), ``/estimate/covariance`` (record with
    the 3x3 matrix [m²]), ``/reward/J_true``, ``/reward/J_estimate`` [1/m⁶] and
    ``/reward/cond_true``, ``/reward/cond_estimate``.
    """
    from hmas.interop.animate import animate_localization

    try:
        t = np.asarray(traces["t"], float).reshape(-1)
        S = np.asarray(traces["seekers"], float)
        E = np.asarray(traces["estimates"], float)
        target = np.asarray(traces.get("target", [0.0, 0.0, 0.0]), float).reshape(3)
    except (KeyError, ValueError) as err:
        raise InvalidInputError(f"localization traces lack t/seekers/estimates: {err}") from err
    T = t.size
    if S.ndim != 3 or S.shape[0] != T or S.shape[2] != 3 or E.shape != (T, 3):
        raise InvalidInputError(
            f"localization traces: seekers must be (T, n, 3) and estimates (T, 3) with T = {T}, "
            f"got {S.shape} and {E.shape}")
    cov = traces.get("covariance")
    C = None
    if cov is not None:
        C = np.array([np.full((3, 3), np.nan) if c is None else np.asarray(c, float)
                      for c in cov]).reshape(T, 3, 3)
    idx = _decimate(T, max_frames)
    out_dir = Path(out_dir)
    written: list[Path] = []
    if animation:
        written += animate_localization(
            out_dir / "localization_active.gif", t[idx], S[idx], target, estimates=E[idx],
            covariances=None if C is None else C[idx], formats=formats, max_frames=max_frames,
            title="active sensing")
    if mcap:
        from hmas.interop.mcap_log import McapLogger

        B = traces.get("bearings")
        B = None if B is None else np.asarray(B, float).reshape(S.shape)
        series = {k: np.asarray(traces[k], float).reshape(T) for k in
                  ("J_true", "J_estimate", "cond_true", "cond_estimate") if k in traces}
        path = out_dir / "localization_active.mcap"
        with McapLogger(path) as log:
            for k in idx:
                tk = t[k]
                for i in range(S.shape[1]):
                    log.log_pose(f"/seeker{i}/pose", tk, S[k, i], child_frame_id=f"seeker{i}")
                if B is not None:
                    log.log_bearings("/seekers/bearings", tk, S[k], B[k], length=2.0)
                log.log_points("/target", tk, target, size=0.5, color=(0.0, 0.0, 0.0, 1.0))
                if np.all(np.isfinite(E[k])):
                    log.log_points("/estimate", tk, E[k], size=0.3, color=(1.0, 0.1, 0.1, 0.8))
                if C is not None:
                    log.log_record("/estimate/covariance", tk, covariance=C[k])
                for key, v in series.items():
                    if np.isfinite(v[k]):
                        log.log_scalar(f"/reward/{key}", tk, v[k])
        written.append(path)
    return written


def _media_of(rj: Path, *, mcap: bool, animation: bool, formats: Sequence[str]) -> list[Path]:
    """The media of one experiment folder (``rj`` is its ``results.json``)."""
    name = rj.parent.name
    results = _read_json(rj)
    traces_file = rj.parent / "traces.json"
    if name == "landing" or any(k in results for k in ("simulation", "experiment")):
        return landing_media(results, rj.parent, mcap=mcap, animation=animation,
                             formats=formats)
    if name == "formation" and traces_file.exists():
        return formation_media(_read_json(traces_file), rj.parent, mcap=mcap,
                               animation=animation, formats=formats)
    if name == "localization" and traces_file.exists():
        return localization_media(_read_json(traces_file), rj.parent, mcap=mcap,
                                  animation=animation, formats=formats)
    if name == "tilting" and animation and traces_file.exists():
        traces = _read_json(traces_file)
        keep = [k for k in sorted(traces) if k.startswith("table_4_4/NMPC/")][:2]
        return tilting_media(traces, rj.parent, formats=formats, cells=keep)
    return []


def write_media(results_dir, *, mcap: bool = True, animation: bool = True,
                formats: Sequence[str] = ("gif", "mp4")) -> list[Path]:
    """Walk a ``hmas reproduce`` output folder and write the media of every experiment found.

    Looks at ``results_dir/results.json`` and ``results_dir/*/results.json``; the experiment
    is the folder name (``landing``, ``tilting``, ...). Returns the files written.
    """
    root = Path(results_dir)
    if not root.is_dir():
        raise InvalidInputError(f"{root} is not a folder written by hmas reproduce")
    found = [root / "results.json"] if (root / "results.json").exists() else []
    found += sorted(root.glob("*/results.json"))
    written: list[Path] = []
    for rj in found:
        try:
            written += _media_of(rj, mcap=mcap, animation=animation, formats=formats)
        except (KeyError, TypeError, ValueError, IndexError, AttributeError) as err:
            if isinstance(err, InvalidInputError):
                raise
            raise InvalidInputError(
                f"cannot make media from {rj.parent}: its stored results are damaged or not "
                f"written by hmas reproduce ({type(err).__name__}: {err})") from err
    return written
