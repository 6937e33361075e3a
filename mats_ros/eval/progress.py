"""A minimal progress bar on stderr (no dependency); silent when stderr is not a terminal
unless ``force`` is set."""

from __future__ import annotations

import sys
import time


class ProgressBar:
    def __init__(self, total: int, label: str = "", force: bool = False, width: int = 30):
        self.total, self.label, self.width = max(1, total), label, width
        self.enabled = force or sys.stderr.isatty()
        self.t0 = time.perf_counter()
        self._last = 0.0

    def update(self, done: int, extra: str = "") -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if done < self.total and now - self._last < 0.2:
            return
        self._last = now
        frac = min(1.0, done / self.total)
        bar = "#" * int(frac * self.width) + "-" * (self.width - int(frac * self.width))
        rate = done / max(now - self.t0, 1e-9)
        eta = (self.total - done) / rate if rate > 0 else float("inf")
        sys.stderr.write(f"\r{self.label} [{bar}] {done}/{self.total} {rate:.1f}/s eta {eta:.0f}s {extra}   ")
        if done >= self.total:
            sys.stderr.write("\n")
        sys.stderr.flush()
