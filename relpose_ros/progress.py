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
