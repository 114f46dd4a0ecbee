"""One status line for long commands (``live``, ``replay``, ``calibrate``).

On a terminal it is a ``rich`` progress line redrawn in place (a bar when the end is
known, e.g. ``--duration``); anywhere else (a log file, a service manager's journal) it
is a plain line every ``plain_every_s`` seconds. Messages printed through it (device
events, empty sets) appear above the line and are never overwritten.
"""

from __future__ import annotations

import re
import time
from typing import TextIO

from rich.console import Console
from rich.progress import BarColumn, Progress, SpinnerColumn, TaskProgressColumn, TextColumn, TimeElapsedColumn


class StatusLine:
    """``update(completed, text)`` as often as convenient; ``message(line)`` for events."""

    def __init__(self, out: TextIO | None, label: str, total: float | None = None, unit: str = "",
                 plain_every_s: float = 5.0, clock=time.monotonic) -> None:  # fmt: skip
        self.out = out
        self.label = label
        self.total = total
        self.unit = unit
        self.plain_every_s = plain_every_s
        self.clock = clock
        self._last_plain = clock()
        self._printed = ""
        self._progress: Progress | None = None
        self._text = ""
        self._completed = 0.0
        if out is not None and out.isatty():
            console = Console(file=out)
            bar = [BarColumn(bar_width=24), TaskProgressColumn()] if total else [SpinnerColumn()]
            self._progress = Progress(TextColumn("[bold]{task.fields[label]}"), *bar, TimeElapsedColumn(),
                                      TextColumn("{task.description}"), console=console, transient=False,
                                      refresh_per_second=4)  # fmt: skip
            self._task = self._progress.add_task("", total=total, label=label)
            self._progress.start()

    def update(self, completed: float, text: str) -> None:
        self._completed, self._text = min(completed, self.total) if self.total else completed, text
        if self._progress is not None:
            self._progress.update(self._task, completed=self._completed, description=text)
        elif self.out is not None and self.clock() - self._last_plain >= self.plain_every_s:
            self._last_plain = self.clock()
            self._write_plain()

    def _plain(self) -> str:
        if self.total:
            return f"{self.label} {self._completed:.0f}/{self.total:.0f}{self.unit}: {self._text}"
        return f"{self.label} {self._completed:.0f}{self.unit}: {self._text}"

    def message(self, line: str) -> None:
        if self._progress is not None:
            self._progress.console.print(line, markup=False, highlight=False)
        elif self.out is not None:
            self.out.write(line + "\n")
            self.out.flush()

    def close(self) -> None:
        """Leave the last state on screen (or print it once more as a plain line)."""
        if self._progress is not None:
            self._progress.update(self._task, completed=self._completed, description=self._text)
            self._progress.stop()
        elif self.out is not None and self._text and self._plain() != self._printed:
            self._write_plain()

    def _write_plain(self) -> None:
        self._printed = self._plain()
        self.out.write(self._printed + "\n")
        self.out.flush()


def name_lidars(text: str, lidar_ids: tuple[str, ...]) -> str:
    """The estimator's "sensor 2" as the lab calls it ("lidar3"), for people to read."""

    def lidar(match: re.Match) -> str:
        k = int(match.group(1))
        return lidar_ids[k] if k < len(lidar_ids) else match.group(0)

    return re.sub(r"\bsensor (\d+)", lidar, text)
