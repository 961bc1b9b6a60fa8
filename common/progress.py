"""A job's progress on stderr: a bar redrawn in place on a terminal, a few plain lines otherwise."""

from __future__ import annotations

import sys
import time


class Progress:
    """Progress on stderr, shown once a job has taken more than a second; `update(k, label)` after
    item k of n. On a terminal a one-line bar redrawn in place ("\r"); into a file or a pipe (a
    redirected log) a plain line at each quarter, never a "\r" frame."""

    QUARTERS = (0.25, 0.5, 0.75)

    def __init__(self, n: int, enabled: bool = True, stream=None):
        self.stream = stream if stream is not None else sys.stderr
        self.n, self.enabled, self.start, self.shown = n, enabled and n > 0, time.perf_counter(), False
        self.next_check = 1
        isatty = getattr(self.stream, "isatty", None)
        self.terminal = bool(isatty and isatty())
        self.quarters = list(self.QUARTERS)           # the plain lines still to write

    def update(self, k: int, label: str = ""):
        if not self.enabled or k < self.next_check:
            return
        self.next_check = k + max(1, self.n // 200)
        elapsed = time.perf_counter() - self.start
        if elapsed < 1.0 and not self.shown:
            return
        frac = (k + 1) / self.n
        if not self.terminal:
            if not self.quarters or frac < self.quarters[0]:
                return
            while self.quarters and frac >= self.quarters[0]:
                self.quarters.pop(0)
            self.shown = True
            self.stream.write(f"{100 * frac:5.1f}%  {elapsed:5.1f} s  {label[:40]}".rstrip() + "\n")
            self.stream.flush()
            return
        self.shown = True
        bar = "#" * int(30 * frac)
        self.stream.write(f"\r[{bar:30s}] {100 * frac:5.1f}%  {elapsed:5.1f} s  {label[:40]:40s}")
        self.stream.flush()

    def close(self):
        if self.shown and self.terminal:
            self.stream.write("\r" + " " * 100 + "\r")
            self.stream.flush()
