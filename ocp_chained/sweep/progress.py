"""Progress of a sweep on stderr: a tqdm bar on a terminal, plain lines otherwise, or nothing.

Plain lines look like ``sweep: 120/1000 points, 14.2 points/s, ETA 62 s``; one is printed
at most every :data:`LINE_SECONDS` seconds (and at the end).
"""
from __future__ import annotations

import sys
import time

__all__ = ["Progress", "LINE_SECONDS"]

LINE_SECONDS = 2.0


def check_mode(mode):
    """``mode`` if it is a progress mode of :class:`Progress`, else ``ValueError`` naming it."""
    if not (mode is None or mode is False or callable(mode) or (isinstance(mode, str) and mode in ("auto", "bar", "lines"))):
        raise ValueError(f"progress: expected None, 'auto', 'bar', 'lines' or a callable, got {mode!r}")
    return mode


class Progress:
    """Counts finished points and shows them.

    Parameters
    ----------
    total : int
        Points of the sweep.
    done : int
        Points already finished (a resumed sweep).
    mode : {None, False, "auto", "bar", "lines"} or callable
        ``None``/``False``: nothing; ``"auto"``: a bar when stderr is a terminal, lines
        otherwise; a callable is called as ``mode(done, total)`` after each chunk.
    stream : file, optional
        Default ``sys.stderr``.
    """

    def __init__(self, total, done=0, mode=None, stream=None):
        self.total, self.done, self._start_done = int(total), int(done), int(done)
        self.stream = stream or sys.stderr
        if mode == "auto":
            mode = "bar" if getattr(self.stream, "isatty", lambda: False)() else "lines"
        self.mode = check_mode(mode)
        self._start = self._last = time.perf_counter()
        self._bar = None
        if mode == "bar":
            from tqdm import tqdm
            self._bar = tqdm(total=self.total, initial=self.done, unit="point", desc="sweep",
                             file=self.stream, dynamic_ncols=True)

    def update(self, n):
        """``n`` more points finished."""
        self.done += int(n)
        if self._bar is not None:
            self._bar.update(int(n))
        elif callable(self.mode):
            self.mode(self.done, self.total)
        elif self.mode == "lines":
            now = time.perf_counter()
            if now - self._last >= LINE_SECONDS or self.done >= self.total:
                self._last = now
                print(self.line(), file=self.stream, flush=True)

    def line(self):
        """``sweep: DONE/TOTAL points, RATE points/s, ETA S s``."""
        elapsed = max(time.perf_counter() - self._start, 1e-9)
        rate = (self.done - self._start_done) / elapsed
        eta = (self.total - self.done) / rate if rate > 0 else float("inf")
        return (f"sweep: {self.done}/{self.total} points, {rate:.1f} points/s, "
                f"ETA {eta:.0f} s" if eta != float("inf") else
                f"sweep: {self.done}/{self.total} points, {rate:.1f} points/s")

    def close(self):
        if self._bar is not None:
            self._bar.close()
