"""Numbered, timed stage lines: what ``simgen demo`` and ``simgen experiment`` print as they
go (``[3/17 0:42] train ...``)."""

from __future__ import annotations

import time


class Stages:
    """Numbered, timed stage lines on stdout (``[3/17 0:42] train ...``); the libraries'
    progress bars go to stderr."""

    def __init__(self, total: int, quiet: bool = False) -> None:
        self.total, self.done, self.quiet = total, 0, quiet
        self.t0 = time.perf_counter()

    def elapsed(self) -> float:
        return time.perf_counter() - self.t0

    def clock(self) -> str:
        s = int(self.elapsed())
        return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}" if s >= 3600 else \
            f"{s // 60}:{s % 60:02d}"

    def begin(self, text: str) -> None:
        self.done += 1
        self.say(f"[{self.done}/{self.total} {self.clock()}] {text}")

    def say(self, text: str) -> None:
        if not self.quiet:
            print(text, flush=True)
