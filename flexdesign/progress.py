"""Progress of long work, on stderr: counts with an ETA, one line per update when stderr is not a terminal
(no carriage returns in a log), updated in place when it is; silent with ``quiet``."""

from __future__ import annotations

import sys
import time


class Progress:
    def __init__(self, what: str = "points", quiet: bool = False, stream=None):
        self.what, self.quiet = what, quiet
        self.stream = stream or sys.stderr
        self.tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self.total = self.done = self.failed = 0
        self.t0 = time.perf_counter()
        self._open = False

    def note(self, text: str):
        """A line of its own (what is being done now)."""
        if not self.quiet:
            self._end_line()
            print(f"{text} [{time.perf_counter() - self.t0:.0f} s]", file=self.stream, flush=True)

    def start(self, total: int, already: int = 0, unit: str | None = None):
        self.total, self.done, self.failed = total, already, 0
        self.unit = unit or self.what
        self._started, self._first = time.perf_counter(), already
        self._show()

    def advance(self, failed: bool = False, note: str = ""):
        self.done += 1
        self.failed += bool(failed)
        self._show(note)

    def _eta(self) -> str:
        ran = self.done - self._first
        if ran <= 0:
            return "ETA after the first finishes"
        left = (time.perf_counter() - self._started) / ran * max(self.total - self.done, 0)
        return f"ETA {left:.0f} s"

    def _show(self, note: str = ""):
        if self.quiet:
            return
        text = (f"{self.unit} {self.done}/{self.total} done, {self.failed} failed, {self._eta()}, "
                f"{time.perf_counter() - self.t0:.0f} s" + (f" ({note})" if note else ""))
        if self.tty:
            print(f"\r{text}   ", end="", file=self.stream, flush=True)
            self._open = True
        else:
            print(text, file=self.stream, flush=True)

    def _end_line(self):
        if self._open:
            print(file=self.stream, flush=True)
            self._open = False

    def close(self):
        self._end_line()
