"""One line per step of a long command on stderr, so that minutes of work are never silent.

    steps = Steps("report", total=12)
    steps("paper-fig5")          # report [1/12] paper-fig5 (0 s so far)
"""
from __future__ import annotations

import sys
import time


class Steps:
    """Announces steps ``[k/total] label`` with the time elapsed since the first; ``enabled=False``
    prints nothing (library use)."""

    def __init__(self, what: str, total: int, enabled: bool = True, stream=None):
        self.what, self.total, self.enabled = what, total, enabled
        self.stream = stream
        self.k = 0
        self.t0 = time.perf_counter()

    def __call__(self, label: str) -> None:
        self.k += 1
        if self.enabled:
            out = self.stream if self.stream is not None else sys.stderr
            print(f"{self.what} [{self.k}/{self.total}] {label} ({time.perf_counter() - self.t0:.0f} s so far)",
                  file=out, flush=True)

    def done(self, label: str = "done") -> None:
        if self.enabled:
            out = self.stream if self.stream is not None else sys.stderr
            print(f"{self.what}: {label} in {time.perf_counter() - self.t0:.0f} s", file=out, flush=True)
