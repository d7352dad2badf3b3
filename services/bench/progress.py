"""A small stderr progress bar shared by the benchmarks (no dependency).

On a terminal it redraws one line (at most 10 times a second); when stderr is a file or a
pipe it prints a plain line at every 10 % instead, so logs stay readable.

    with Progress(total=40, label="planners") as bar:
        for q in queries:
            ...
            bar.advance(note="arena2 theta")
"""

from __future__ import annotations

import sys
import time
from typing import IO


class Progress:
    """Count ``total`` steps; show done/total, percent, elapsed time and a short note."""

    def __init__(
        self,
        total: int,
        label: str = "",
        stream: IO[str] | None = None,
        width: int = 28,
        enabled: bool = True,
        min_interval_s: float = 0.1,
    ) -> None:
        if total < 0:
            raise ValueError(f"progress total must be >= 0, got {total}")
        self.total = total
        self.done = 0
        self.label = label
        self.stream = stream if stream is not None else sys.stderr
        self.width = width
        self.enabled = enabled
        self.min_interval_s = min_interval_s
        self._tty = bool(getattr(self.stream, "isatty", lambda: False)())
        self._t0 = time.perf_counter()
        self._last_draw = -1.0
        self._last_decile = -1
        self._note = ""

    def __enter__(self) -> Progress:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def advance(self, n: int = 1, note: str = "") -> None:
        """Mark ``n`` more steps done; ``note`` says what is running now."""
        self.done = min(self.done + n, self.total) if self.total else self.done + n
        if note:
            self._note = note
        self._draw(force=False)

    def render(self) -> str:
        """The current line, without control characters."""
        frac = self.done / self.total if self.total else 1.0
        fill = int(round(frac * self.width))
        bar = "#" * fill + "-" * (self.width - fill)
        elapsed = time.perf_counter() - self._t0
        head = f"{self.label} " if self.label else ""
        tail = f" {self._note}" if self._note else ""
        return f"{head}[{bar}] {self.done}/{self.total} {frac * 100:3.0f}% {elapsed:6.1f}s{tail}"

    def _draw(self, force: bool) -> None:
        if not self.enabled:
            return
        now = time.perf_counter()
        if self._tty:
            if not force and now - self._last_draw < self.min_interval_s and self.done < self.total:
                return
            self.stream.write("\r\033[K" + self.render())
        else:
            decile = int(10 * self.done / self.total) if self.total else 10
            if not force and decile == self._last_decile:
                return
            self._last_decile = decile
            self.stream.write(self.render() + "\n")
        self._last_draw = now
        self.stream.flush()

    def close(self) -> None:
        """Draw the final state and end the line."""
        if not self.enabled:
            return
        if self._tty:
            self._draw(force=True)
            self.stream.write("\n")
            self.stream.flush()
        elif self._last_decile != (int(10 * self.done / self.total) if self.total else 10):
            self._draw(force=True)
        self.enabled = False
