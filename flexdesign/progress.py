"""Progress of long work, on stderr: counts with an ETA, one line per update when stderr is not a terminal
(no carriage returns in a log), a live bar drawn by rich (done/total, failed, elapsed, remaining) when it is;
silent with ``quiet``."""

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
        self._bar = None  # rich's live bar, on a terminal

    def note(self, text: str):
        """A line of its own (what is being done now)."""
        if self.quiet:
            return
        line = f"{text} [{time.perf_counter() - self.t0:.0f} s]"
        if self._bar is not None:
            self._bar.console.print(line, markup=False, highlight=False)  # above the bar
            return
        self._end_line()
        print(line, file=self.stream, flush=True)

    def start(self, total: int, already: int = 0, unit: str | None = None):
        self.total, self.done, self.failed = total, already, 0
        self.unit = unit or self.what
        self._started, self._first = time.perf_counter(), already
        if self.tty and not self.quiet:
            self._start_bar(already)
        else:
            self._show()

    def _start_bar(self, already: int):
        from rich.console import Console
        from rich.progress import (BarColumn, MofNCompleteColumn, Progress as Bar, TextColumn, TimeElapsedColumn,
                                   TimeRemainingColumn)

        self.close()
        self._bar = Bar(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(),
                        TextColumn("{task.fields[failed]} failed"), TimeElapsedColumn(), TimeRemainingColumn(),
                        console=Console(file=self.stream), transient=False)
        self._bar.start()
        self._task = self._bar.add_task(self.unit, total=self.total, completed=already, failed=0)

    def advance(self, failed: bool = False, note: str = ""):
        self.done += 1
        self.failed += bool(failed)
        if self._bar is not None:
            self._bar.update(self._task, completed=self.done, failed=self.failed,
                             description=self.unit + (f" ({note})" if note else ""))
            return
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
        if self._bar is not None:
            self._bar.stop()
            self._bar = None
        self._end_line()
