"""The sweep's progress line on stderr: runs done, failed, the rate and the projected end.

On a terminal the line is redrawn in place; otherwise (a log, a pipe) one line is
printed every ``every`` seconds and at the end.
"""

from __future__ import annotations

import sys
import time
from typing import TextIO


def duration(seconds: float) -> str:
    """``1 h 02 min``, ``3 min 04 s``, ``12 s``."""
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600} h {s % 3600 // 60:02d} min"
    if s >= 60:
        return f"{s // 60} min {s % 60:02d} s"
    return f"{s} s"


class Progress:
    """``sweep NAME: 120/600 runs (3 failed, 80 earlier), 2.1 runs/s, end ~20:31 (3 min 48 s)``."""

    def __init__(
        self, name: str, total: int, earlier: int, stream: TextIO | None = None, every: float = 5.0
    ) -> None:
        self.name, self.total, self.earlier = name, total, earlier
        self.stream = stream or sys.stderr
        self.tty = self.stream.isatty()
        self.every = every
        self.done = self.failed = 0
        self.t0 = time.monotonic()
        self.last = 0.0

    def line(self) -> str:
        elapsed = time.monotonic() - self.t0
        rate = self.done / elapsed if elapsed > 0 and self.done else 0.0
        left = self.total - self.earlier - self.done
        parts = [f"{self.failed} failed"]
        if self.earlier:
            parts.append(f"{self.earlier} earlier")
        text = (
            f"sweep {self.name}: {self.earlier + self.done}/{self.total} runs ({', '.join(parts)})"
        )
        if rate > 0:
            eta = left / rate
            end = time.strftime("%H:%M:%S", time.localtime(time.time() + eta))
            text += f", {rate:.2f} runs/s, end ~{end} ({duration(eta)} left)"
        return text

    def update(self, ok: int = 0, failed: int = 0) -> None:
        self.done += ok + failed
        self.failed += failed
        now = time.monotonic()
        if self.tty:
            self.stream.write("\r" + self.line() + "\x1b[K")
            self.stream.flush()
        elif now - self.last >= self.every:
            self.last = now
            print(self.line(), file=self.stream, flush=True)

    def close(self) -> None:
        if self.tty:
            self.stream.write("\r" + self.line() + "\x1b[K\n")
        else:
            print(self.line(), file=self.stream)
        self.stream.flush()
