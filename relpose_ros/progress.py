"""The one text progress bar (stderr): `label [#####.....] k/n  r unit/s  eta h:mm:ss  note`.

On a terminal it redraws one line at most every `every` seconds; into a log file it writes a plain
line per 10 % or per minute. progress() wraps an iterable with it.
"""
from __future__ import annotations

import sys
import time


class Progress:
    """Progress(total, label).update(n, note) after each finished batch of n items; close() at the end
    (also drawn automatically when done reaches total). The rate counts only this run's items."""

    def __init__(self, total: int, label: str = "", unit: str = "items", enabled: bool = True,
                 width: int = 30, every: float = 0.2, stream=None):
        self.total, self.label, self.unit, self.enabled = max(int(total), 0), label, unit, enabled
        self.width, self.every, self.done = width, every, 0
        self.stream = stream or sys.stderr
        self._tty = hasattr(self.stream, "isatty") and self.stream.isatty()
        self._t0 = self._last = time.monotonic()
        self._last_pct, self._closed = -1, False

    @property
    def rate(self) -> float:
        dt = time.monotonic() - self._t0
        return self.done / dt if dt > 0 else 0.0

    def eta_s(self) -> float | None:
        r = self.rate
        return (self.total - self.done) / r if r > 0 else None

    def update(self, n: int = 1, note: str = "") -> None:
        self.done += n
        if not self.enabled or not self.total:
            return
        now, final = time.monotonic(), self.done >= self.total
        pct = int(100 * min(1.0, self.done / self.total))
        if not final:
            if self._tty and now - self._last < self.every:
                return
            if not self._tty and pct // 10 == self._last_pct // 10 and now - self._last < 60:
                return
        self._last, self._last_pct = now, pct
        self._draw(note, final)

    def close(self) -> None:
        if self.enabled and self.total and not self._closed:
            self._draw("", True)

    def _draw(self, note: str, final: bool) -> None:
        frac = min(1.0, self.done / self.total)
        bar = "#" * int(self.width * frac)
        eta = 0.0 if final else self.eta_s()
        line = (f"{self.label} [{bar}{'.' * (self.width - len(bar))}] {self.done}/{self.total} "
                f"{self.rate:.1f} {self.unit}/s eta {'--:--:--' if eta is None else _hms(eta)}  {note}")
        if self._tty:
            self.stream.write("\r" + line[:150].ljust(150) + ("\n" if final else ""))
        else:
            self.stream.write(line.rstrip() + "\n")
        self.stream.flush()
        self._closed = final


def progress(items, total: int | None = None, label: str = "", enabled: bool = True, width: int = 30):
    """Yield items while drawing a Progress bar for them (a no-op when disabled)."""
    items = list(items) if total is None else items
    bar = Progress(len(items) if total is None else total, label, enabled=enabled, width=width)
    for item in items:
        yield item
        bar.update(1)
    bar.close()


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"
