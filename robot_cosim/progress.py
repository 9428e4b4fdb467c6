"""Progress of long commands on stderr."""

from __future__ import annotations

import sys
import time
from typing import TextIO


class Progress:
    """A one-line progress bar on stderr (a line per quarter when stderr is not a terminal).

    Call it as ``progress(k, n)`` (the master's progress callback) and :meth:`done` at the end.

    Parameters
    ----------
    label : str
        Shown in front of the bar.
    stream : text stream
        Where to write (default: ``sys.stderr``).
    """

    def __init__(self, label: str, stream: TextIO | None = None) -> None:
        self.label = label
        self.stream = sys.stderr if stream is None else stream
        self.tty = self.stream.isatty()
        self.start = time.perf_counter()
        self.last_quarter = -1

    def __call__(self, k: int, n: int) -> None:
        """Show that ``k`` of ``n`` steps are done."""
        frac = k / n if n else 1.0
        elapsed = time.perf_counter() - self.start
        if self.tty:
            bar = "#" * int(30 * frac) + "-" * (30 - int(30 * frac))
            self.stream.write(f"\r  {self.label:<8} [{bar}] {100 * frac:5.1f}%  {elapsed:6.1f} s")
            self.stream.flush()
        elif int(4 * frac) > self.last_quarter:
            self.last_quarter = int(4 * frac)
            self.stream.write(f"  {self.label:<8} {100 * frac:5.1f}%  {elapsed:6.1f} s\n")

    def end_line(self) -> None:
        """End the bar's line on a terminal (nothing otherwise)."""
        if self.tty:
            self.stream.write("\n")

    def done(self, simulated: float) -> float:
        """Finish the bar with the real-time factor of ``simulated`` seconds; returns the wall time."""
        wall = time.perf_counter() - self.start
        self.end_line()
        self.stream.write(f"  {self.label:<8} done: {simulated:.2f} s simulated in {wall:.2f} s "
                          f"(real-time factor {simulated / wall:.0f})\n")
        return wall
