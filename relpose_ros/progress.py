"""A dependency-free text progress bar on stderr."""
from __future__ import annotations

import sys


def progress(items, total: int | None = None, label: str = "", enabled: bool = True, width: int = 30):
    """Yield items while drawing `label [#####.....] k/n` on stderr (a no-op when disabled)."""
    items = list(items) if total is None else items
    total = len(items) if total is None else total
    if not enabled or total == 0:
        yield from items
        return
    for k, item in enumerate(items, 1):
        yield item
        done = int(width * k / total)
        sys.stderr.write(f"\r{label} [{'#' * done}{'.' * (width - done)}] {k}/{total}")
        sys.stderr.flush()
    sys.stderr.write("\n")


class RateProgress:
    """`label [#####.....] k/n  r items/s  ETA h:mm:ss` on stderr, redrawn at most every `every` s.

    The rate counts only the items of this run (update(n) after each finished batch of n items).
    """

    def __init__(self, total: int, label: str = "", unit: str = "pairs", enabled: bool = True,
                 width: int = 30, every: float = 0.5):
        import time

        self._clock = time.monotonic
        self.total, self.label, self.unit, self.enabled = int(total), label, unit, enabled
        self.width, self.every, self.done = width, every, 0
        self._t0 = self._last = self._clock()

    @property
    def rate(self) -> float:
        dt = self._clock() - self._t0
        return self.done / dt if dt > 0 else 0.0

    def eta_s(self) -> float | None:
        r = self.rate
        return (self.total - self.done) / r if r > 0 else None

    def update(self, n: int = 1) -> None:
        self.done += n
        now = self._clock()
        if self.enabled and (now - self._last >= self.every or self.done >= self.total):
            self._last = now
            self._draw()

    def close(self) -> None:
        if self.enabled and self.total:
            self._draw()
            sys.stderr.write("\n")
            sys.stderr.flush()

    def _draw(self) -> None:
        frac = min(1.0, self.done / self.total) if self.total else 1.0
        bar = "#" * int(self.width * frac)
        eta = self.eta_s()
        eta_txt = "--:--:--" if eta is None else _hms(eta)
        sys.stderr.write(f"\r{self.label} [{bar}{'.' * (self.width - len(bar))}] {self.done}/{self.total} "
                         f"{self.rate:.1f} {self.unit}/s ETA {eta_txt}")
        sys.stderr.flush()


def _hms(seconds: float) -> str:
    s = int(round(seconds))
    return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"
