"""MCAP logs and animations from the *stored* results of ``hmas reproduce``.

``hmas media DIR`` (see :mod:`hmas.interop.cli`) walks a results folder, reads each
experiment's ``results.json`` and writes, next to its figures:

* landing: for every mission that stored a ``trace`` (``simulation``, ``experiment``,
  ``experiment_integral``, and a RotorPy mission if present), ``landing_<mission>.mcap``
  (UAV and platform poses, the estimated platform position, thrust and body-rate commands,
  phase transitions) and ``landing_<mission>.gif`` (+ ``.mp4`` with ffmpeg);
* tilting: the stored traces hold the horizontal path only, so ``tilting_<cell>.gif``
  animations of the xy path (no MCAP: attitude and references are not stored);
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

__all__ = ["landing_media", "tilting_media", "write_media", "LANDING_MISSIONS"]

LANDING_MISSIONS = ("simulation", "experiment", "experiment_integral", "rotorpy")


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
        name = rj.parent.name
        try:
            results = json.loads(rj.read_text())
        except (OSError, json.JSONDecodeError) as err:
            raise InvalidInputError(f"cannot read {rj}: {err}") from err
        if name == "landing" or any(k in results for k in ("simulation", "experiment")):
            written += landing_media(results, rj.parent, mcap=mcap, animation=animation,
                                     formats=formats)
        elif name == "tilting" and animation and (rj.parent / "traces.json").exists():
            traces = json.loads((rj.parent / "traces.json").read_text())
            keep = [k for k in sorted(traces) if k.startswith("table_4_4/NMPC/")][:2]
            written += tilting_media(traces, rj.parent, formats=formats, cells=keep)
    return written
