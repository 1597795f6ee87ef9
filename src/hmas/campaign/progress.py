"""Campaign progress on stderr: a redrawn bar on a terminal, plain periodic lines otherwise."""

from __future__ import annotations

import sys
import time
from typing import TextIO

__all__ = ["Progress", "format_duration"]


def format_duration(seconds: float) -> str:
    """``75.2`` -> ``"1:15"``, ``3725`` -> ``"1:02:05"``; ``"?"`` for unknown/infinite."""
    if seconds is None or not seconds < float("inf") or seconds != seconds:
        return "?"
    s = int(round(max(seconds, 0.0)))
    h, rem = divmod(s, 3600)
    m, sec = divmod(rem, 60)
    return f"{h}:{m:02d}:{sec:02d}" if h else f"{m}:{sec:02d}"


class Progress:
    """Progress of one campaign: runs done, failures, elapsed time and ETA.

    On a TTY the line is redrawn in place (at most every ``tty_interval`` seconds) as a bar;
    otherwise one plain line is printed every ``interval`` seconds. A final summary line is
    always printed when enabled.

    Parameters
    ----------
    name : str
        Campaign name shown in brackets.
    total : int
        Runs of the campaign (including those already stored when resuming).
    already : int
        Runs found in the store at the start (resumed, not recomputed).
    enabled : bool
        Print nothing at all when False.
    stream : file, optional
        Defaults to ``sys.stderr``.
    interval : float
        Seconds between plain lines (non-TTY).
    """

    def __init__(self, name: str, total: int, already: int = 0, enabled: bool = True,
                 stream: TextIO | None = None, interval: float = 10.0,
                 tty_interval: float = 0.1) -> None:
        self.name = name
        self.total = int(total)
        self.already = int(already)
        self.enabled = enabled
        self.stream = stream if stream is not None else sys.stderr
        self.interval = float(interval)
        self.tty_interval = float(tty_interval)
        try:
            self.tty = bool(self.stream.isatty())
        except (AttributeError, ValueError):
            self.tty = False
        self.done = 0
        self.failed = 0
        self.t0 = time.perf_counter()
        self._last = self.t0
        self._drawn = False

    @property
    def todo(self) -> int:
        """Runs to compute in this session."""
        return self.total - self.already

    def eta(self) -> float:
        """Estimated seconds left from the rate of this session (inf before the first run)."""
        el = time.perf_counter() - self.t0
        if self.done == 0 or el <= 0:
            return float("inf")
        return (self.todo - self.done) * el / self.done

    def line(self) -> str:
        """The current status line (without bar)."""
        el = time.perf_counter() - self.t0
        n = self.already + self.done
        fail = f", {self.failed} failed" if self.failed else ""
        res = f", {self.already} resumed" if self.already else ""
        return (f"[{self.name}] {n}/{self.total} runs{fail}{res}, elapsed "
                f"{format_duration(el)}, eta {format_duration(self.eta())}")

    def update(self, ok: int = 0, failed: int = 0) -> None:
        """Count ``ok`` successful and ``failed`` failed runs just stored."""
        self.done += ok + failed
        self.failed += failed
        if not self.enabled:
            return
        now = time.perf_counter()
        if self.tty:
            if now - self._last >= self.tty_interval:
                self._draw()
                self._last = now
        elif now - self._last >= self.interval:
            print(self.line(), file=self.stream, flush=True)
            self._last = now

    def _draw(self) -> None:
        width = 24
        frac = (self.already + self.done) / self.total if self.total else 1.0
        k = int(round(width * frac))
        bar = "#" * k + "-" * (width - k)
        self.stream.write(f"\r{bar} {100 * frac:5.1f}% {self.line()}\x1b[K")
        self.stream.flush()
        self._drawn = True

    def close(self, wall_time_s: float | None = None) -> None:
        """Print the final summary line."""
        if not self.enabled:
            return
        if self.tty:
            self._draw()
            self.stream.write("\n")
        el = time.perf_counter() - self.t0 if wall_time_s is None else wall_time_s
        fail = f", {self.failed} failed" if self.failed else ""
        res = f" ({self.already} resumed from the store)" if self.already else ""
        print(f"[{self.name}] done: {self.done} runs computed{fail}{res} in "
              f"{el:.1f} s", file=self.stream, flush=True)
