"""Progress lines on stderr, so that no wait over a few seconds is silent (stdout stays for results)."""

from __future__ import annotations

import sys
import time


def note(message: str) -> None:
    """One line on stderr, flushed at once."""
    print(message, file=sys.stderr, flush=True)


class Ticker:
    """Calls `note` with a progress line at most every `every` seconds of wall time."""

    def __init__(self, label: str, every: float = 5.0) -> None:
        self.label, self.every = label, every
        self.start = self.last = time.perf_counter()

    def tick(self, done: float, total: float, unit: str = "") -> None:
        now = time.perf_counter()
        if now - self.last >= self.every:
            self.last = now
            note(f"{self.label}: {done:.1f}/{total:.1f}{unit} ({now - self.start:.0f} s)")
