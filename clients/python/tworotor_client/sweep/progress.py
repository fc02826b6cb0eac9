"""The progress of a sweep on stderr: tqdm when installed, else one status line at most once a
second."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, total: int, done: int, enabled: bool):
        self.total, self.done, self.enabled, self._bar, self._last = total, done, enabled, None, 0.0
        if not enabled:
            return
        try:
            from tqdm import tqdm
        except ImportError:
            self._line()
        else:
            self._bar = tqdm(total=total, initial=done, desc="sweep", unit="pt", file=sys.stderr)

    def _line(self) -> None:
        print(f"\rsweep: {self.done}/{self.total} points", end="", file=sys.stderr, flush=True)
        self._last = time.monotonic()

    def update(self, k: int) -> None:
        self.done += k
        if self._bar is not None:
            self._bar.update(k)
        elif self.enabled and (time.monotonic() - self._last >= 1.0 or self.done == self.total):
            self._line()

    def close(self) -> None:
        if self._bar is not None:
            self._bar.close()
        elif self.enabled:
            print(file=sys.stderr)
