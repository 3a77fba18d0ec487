"""The progress of a batch on the error stream: objects done and failed, objects per second and
the time left. On a terminal one line redrawn in place (as tqdm does); otherwise a plain line
now and then, which a log file or a cluster's job output keeps readable."""
from __future__ import annotations

import sys
import time

PLAIN_EVERY_S = 10.0  # seconds between two plain lines (and one at the end)
BAR_WIDTH = 24


def _duration(seconds):
    seconds = int(round(seconds))
    return f"{seconds // 3600}:{seconds // 60 % 60:02d}:{seconds % 60:02d}" if seconds >= 3600 else \
        f"{seconds // 60}:{seconds % 60:02d}"


class Meter:
    def __init__(self, total, stream=None, clock=time.monotonic):
        self.total, self.done, self.failed = total, 0, 0
        self.stream = stream or sys.stderr
        self.clock = clock
        self.start = clock()
        self.last_plain = self.start
        self.terminal = self.stream.isatty()

    def text(self, now):
        elapsed = now - self.start
        rate = self.done / elapsed if elapsed > 0 else 0.0
        left = (self.total - self.done) / rate if rate > 0 else None
        return (f"{self.done}/{self.total} objects, {self.failed} failed, {rate:.2f} objects/s, "
                f"{_duration(elapsed)} elapsed, {_duration(left) + ' left' if left is not None else 'time left ?'}")

    def update(self, failed):
        """One more object finished (`failed`: it has an error line)."""
        self.done += 1
        self.failed += bool(failed)
        now = self.clock()
        if self.terminal:
            filled = BAR_WIDTH * self.done // max(self.total, 1)
            self.stream.write(f"\r|{'#' * filled}{'.' * (BAR_WIDTH - filled)}| {self.text(now)}\x1b[K")
            self.stream.flush()
        elif now - self.last_plain >= PLAIN_EVERY_S or self.done == self.total:
            self.last_plain = now
            self.stream.write(f"handshape: {self.text(now)}\n")
            self.stream.flush()

    def close(self):
        if self.terminal and self.done:
            self.stream.write("\n")
            self.stream.flush()
