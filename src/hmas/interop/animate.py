"""Animated views of runs, from arrays: GIF (matplotlib + Pillow) and MP4 when ffmpeg exists.

Three views, each a function taking the arrays a run stores and an output path:

* :func:`animate_formation`: agents' positions over time (top view, trails, sensing edges,
  desired positions);
* :func:`animate_localization`: moving sensing agents, the target and its estimate with the
  1-sigma ellipse of the covariance (top view);
* :func:`animate_landing`: UAV and platform, top view with trails, and the altitude over time.

:func:`save_animation` writes one figure animation to ``.gif`` (always available: Pillow is a
matplotlib dependency) or ``.mp4`` (needs ``ffmpeg`` on the PATH; otherwise
:class:`~hmas.errors.BackendUnavailableError`). The ``animate_*`` functions accept
``formats=("gif", "mp4")`` and write the MP4 only when ffmpeg is present, returning the paths
written. Frames are subsampled to at most ``max_frames``; nothing is shown on screen, and without a
display matplotlib uses its Agg backend by itself, so this runs headless.
"""

from __future__ import annotations

import shutil
from collections.abc import Callable, Sequence
from pathlib import Path

import numpy as np

from hmas.errors import BackendUnavailableError, InvalidInputError

__all__ = [
    "mp4_available",
    "frame_indices",
    "save_animation",
    "animate_formation",
    "animate_localization",
    "animate_landing",
]


def mp4_available() -> bool:
    """Whether an ``ffmpeg`` executable is available for MP4 output."""
    return shutil.which("ffmpeg") is not None


def frame_indices(T: int, max_frames: int) -> np.ndarray:
    """Indices of at most ``max_frames`` frames spread over ``T`` samples (last one included)."""
    if T < 1 or max_frames < 1:
        raise InvalidInputError(f"need T >= 1 and max_frames >= 1, got {T}, {max_frames}")
    if T <= max_frames:
        return np.arange(T)
    return np.unique(np.round(np.linspace(0, T - 1, max_frames)).astype(int))


def save_animation(fig, update: Callable[[int], None], n_frames: int, path, fps: float = 15.0,
                   dpi: int = 80) -> Path:
    """Render ``update(i)`` for ``i < n_frames`` into ``path`` (.gif or .mp4) and close ``fig``."""
    import matplotlib.pyplot as plt
    from matplotlib.animation import FFMpegWriter, FuncAnimation, PillowWriter

    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in (".gif", ".mp4"):
        raise InvalidInputError(f"animation format {suffix!r} unknown; accepted: .gif, .mp4")
    if suffix == ".mp4" and not mp4_available():
        plt.close(fig)
        raise BackendUnavailableError("MP4 output needs ffmpeg on the PATH (apt-get install "
                                      "ffmpeg); GIF works without it")
    path.parent.mkdir(parents=True, exist_ok=True)
    anim = FuncAnimation(fig, lambda i: update(i), frames=n_frames, blit=False, repeat=False)
    writer = PillowWriter(fps=fps) if suffix == ".gif" else FFMpegWriter(fps=fps)
    try:
        anim.save(str(path), writer=writer, dpi=dpi)
    finally:
        plt.close(fig)
    return path


def _outputs(path, formats: Sequence[str]) -> list[Path]:
    path = Path(path)
    stem = path.with_suffix("")
    outs = []
    for f in formats:
        f = f.lower().lstrip(".")
        if f not in ("gif", "mp4"):
            raise InvalidInputError(f"animation format {f!r} unknown; accepted: gif, mp4")
        if f == "mp4" and not mp4_available():
            continue
        outs.append(stem.with_suffix("." + f))
    return outs


def _times(t, T: int) -> np.ndarray:
    t = np.asarray(t, dtype=float).reshape(-1)
    if t.shape != (T,) or not np.all(np.isfinite(t)):
        raise InvalidInputError(f"t must be {T} finite times [s], got shape {t.shape}")
    return t


def _bounds(*arrays, pad: float = 0.5) -> tuple[float, float, float, float]:
    pts = np.concatenate([np.asarray(a, float).reshape(-1, np.asarray(a).shape[-1])[:, :2]
                          for a in arrays if a is not None])
    pts = pts[np.all(np.isfinite(pts), axis=1)]
    lo, hi = pts.min(axis=0) - pad, pts.max(axis=0) + pad
    span = max(hi - lo)
    c = (lo + hi) / 2
    return c[0] - span / 2, c[0] + span / 2, c[1] - span / 2, c[1] + span / 2


def _pyplot():
    """``matplotlib.pyplot`` on whatever backend the user selected (frames go to files; the
    library never selects a backend: headless, matplotlib falls back to Agg by itself)."""
    import matplotlib.pyplot as plt

    return plt


def _top_view(ax, box: tuple[float, float, float, float]) -> None:
    """Equal-aspect x-y axes over ``box = (xmin, xmax, ymin, ymax)`` [m]."""
    ax.set_xlim(box[0], box[1])
    ax.set_ylim(box[2], box[3])
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")


def _render(make: Callable[[], tuple], n: int, path, formats, fps, dpi) -> list[Path]:
    outs = _outputs(path, formats)
    for out in outs:
        fig, update = make()
        save_animation(fig, update, n, out, fps=fps, dpi=dpi)
    return outs


def animate_formation(path, t, positions, *, edges=None, references=None, max_frames: int = 60,
                      fps: float = 15.0, dpi: int = 80, formats: Sequence[str] = ("gif",),
                      title: str = "formation", colors: Sequence[str] | None = None
                      ) -> list[Path]:
    """Animate agents' positions ``(T, n, 2|3)`` [m] (top view) with trails and edges.

    ``edges``: pairs ``(i, j)`` drawn as lines at each frame; ``references``: desired
    positions ``(n, 2|3)`` drawn as crosses; ``colors``: one matplotlib colour per agent (dot
    and trail; default: one colour cycle for the trails, red dots). Returns the files written.
    """
    P = np.asarray(positions, dtype=float)
    if P.ndim != 3 or P.shape[2] not in (2, 3):
        raise InvalidInputError(f"positions must be (T, n, 2) or (T, n, 3), got {P.shape}")
    T, n = P.shape[:2]
    if colors is not None and len(colors) != n:
        raise InvalidInputError(f"colors must have one entry per agent ({n}), got {len(colors)}")
    tt = _times(t, T)
    E = [] if edges is None else [(int(i), int(j)) for i, j in edges]
    R = None if references is None else np.asarray(references, float).reshape(n, -1)
    idx = frame_indices(T, max_frames)
    box = _bounds(P, R)

    def make():
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(4.5, 4.5))
        _top_view(ax, box)
        if R is not None:
            ax.plot(R[:, 0], R[:, 1], "x", color="0.5", label="desired")
        cols = [None] * n if colors is None else list(colors)
        trails = [ax.plot([], [], "-", lw=0.8, alpha=0.6, color=c)[0] for c in cols]
        if colors is None:
            dots = [ax.plot([], [], "o", color="C3", ms=6)[0]]
            members = [np.arange(n)]
        else:
            uniq = list(dict.fromkeys(cols))
            members = [np.array([a for a in range(n) if cols[a] == c]) for c in uniq]
            dots = [ax.plot([], [], "o", color=c, ms=6, zorder=4)[0] for c in uniq]
        lines = [ax.plot([], [], "-", color="0.6", lw=0.6)[0] for _ in E]
        ttl = ax.set_title(title)

        def update(i):
            k = idx[i]
            for a in range(n):
                trails[a].set_data(P[: k + 1, a, 0], P[: k + 1, a, 1])
            for dot, mem in zip(dots, members):
                dot.set_data(P[k, mem, 0], P[k, mem, 1])
            for ln, (a, b) in zip(lines, E):
                ln.set_data([P[k, a, 0], P[k, b, 0]], [P[k, a, 1], P[k, b, 1]])
            ttl.set_text(f"{title}  t = {tt[k]:.1f} s")

        return fig, update

    return _render(make, len(idx), path, formats, fps, dpi)


def animate_localization(path, t, agents, target, *, estimates=None, covariances=None,
                         max_frames: int = 60, fps: float = 15.0, dpi: int = 80,
                         formats: Sequence[str] = ("gif",),
                         title: str = "localization") -> list[Path]:
    """Animate sensing agents ``(T, n, 2|3)``, the target ``(3,)`` or ``(T, 3)``, its estimate
    ``(T, 3)`` and the 1-sigma ellipse of the xy block of ``covariances (T, 3, 3)`` [m²]."""
    A = np.asarray(agents, dtype=float)
    if A.ndim != 3 or A.shape[2] not in (2, 3):
        raise InvalidInputError(f"agents must be (T, n, 2) or (T, n, 3), got {A.shape}")
    T, n = A.shape[:2]
    tt = _times(t, T)
    X = np.asarray(target, dtype=float)
    X = np.broadcast_to(X, (T, X.shape[-1])) if X.ndim == 1 else X
    if X.shape[0] != T:
        raise InvalidInputError(f"target must be (3,) or (T, 3), got {np.shape(target)}")
    Xh = None if estimates is None else np.asarray(estimates, float).reshape(T, -1)
    C = None if covariances is None else np.asarray(covariances, float).reshape(T, 3, 3)
    idx = frame_indices(T, max_frames)
    box = _bounds(A, X, None if Xh is None else Xh)
    circle = np.stack([np.cos(np.linspace(0, 2 * np.pi, 60)),
                       np.sin(np.linspace(0, 2 * np.pi, 60))])

    def make():
        plt = _pyplot()
        fig, ax = plt.subplots(figsize=(4.5, 4.5))
        _top_view(ax, box)
        trails = [ax.plot([], [], "-", lw=0.8, alpha=0.6)[0] for _ in range(n)]
        dots = ax.plot([], [], "^", color="C0", ms=7, label="agents")[0]
        tgt = ax.plot([], [], "*", color="k", ms=10, label="target")[0]
        est = ax.plot([], [], "o", color="C3", ms=5, label="estimate")[0]
        ell = ax.plot([], [], "-", color="C3", lw=1)[0]
        ax.legend(loc="upper right", fontsize=7)
        ttl = ax.set_title(title)

        def update(i):
            k = idx[i]
            for a in range(n):
                trails[a].set_data(A[: k + 1, a, 0], A[: k + 1, a, 1])
            dots.set_data(A[k, :, 0], A[k, :, 1])
            tgt.set_data([X[k, 0]], [X[k, 1]])
            if Xh is not None and np.all(np.isfinite(Xh[k, :2])):
                est.set_data([Xh[k, 0]], [Xh[k, 1]])
                if C is not None and np.all(np.isfinite(C[k])):
                    w, V = np.linalg.eigh(C[k, :2, :2])
                    pts = V @ (np.sqrt(np.maximum(w, 0.0))[:, None] * circle)
                    ell.set_data(Xh[k, 0] + pts[0], Xh[k, 1] + pts[1])
            ttl.set_text(f"{title}  t = {tt[k]:.1f} s")

        return fig, update

    return _render(make, len(idx), path, formats, fps, dpi)


def animate_landing(path, t, p_uav, p_target, *, phase: Sequence[str] | None = None,
                    max_frames: int = 80, fps: float = 15.0, dpi: int = 80,
                    formats: Sequence[str] = ("gif",), title: str = "landing") -> list[Path]:
    """Animate a landing run: top view of UAV ``(T, 3)`` and platform ``(T, 3)`` [m] with
    trails, and the UAV altitude over time with a cursor; ``phase`` labels the frames."""
    P = np.asarray(p_uav, dtype=float)
    PT = np.asarray(p_target, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3 or PT.shape != P.shape:
        raise InvalidInputError(
            f"p_uav and p_target must both be (T, 3), got {P.shape} and {PT.shape}")
    T = P.shape[0]
    tt = _times(t, T)
    if phase is not None and len(phase) != T:
        raise InvalidInputError(f"phase must have {T} entries, got {len(phase)}")
    idx = frame_indices(T, max_frames)
    box = _bounds(P, PT)

    def make():
        plt = _pyplot()
        fig, (ax, az) = plt.subplots(1, 2, figsize=(8, 4), gridspec_kw={"width_ratios": [1, 1.2]})
        _top_view(ax, box)
        tr_u = ax.plot([], [], "-", color="C0", lw=1, label="UAV")[0]
        tr_t = ax.plot([], [], "-", color="C1", lw=1, label="platform")[0]
        d_t = ax.plot([], [], "s", color="C1", ms=8)[0]
        d_u = ax.plot([], [], "o", color="C0", ms=6, zorder=4)[0]
        ax.legend(loc="upper right", fontsize=7)
        az.plot(tt, P[:, 2], color="C0", lw=1)
        az.set_xlabel("t [s]")
        az.set_ylabel("altitude [m]")
        cur = az.axvline(tt[0], color="k", lw=0.8)
        ttl = fig.suptitle(title)
        fig.tight_layout(rect=(0, 0, 1, 0.94))

        def update(i):
            k = idx[i]
            tr_u.set_data(P[: k + 1, 0], P[: k + 1, 1])
            tr_t.set_data(PT[: k + 1, 0], PT[: k + 1, 1])
            d_u.set_data([P[k, 0]], [P[k, 1]])
            d_t.set_data([PT[k, 0]], [PT[k, 1]])
            cur.set_xdata([tt[k], tt[k]])
            lab = f"  [{phase[k]}]" if phase is not None else ""
            ttl.set_text(f"{title}  t = {tt[k]:.1f} s{lab}")

        return fig, update

    return _render(make, len(idx), path, formats, fps, dpi)
