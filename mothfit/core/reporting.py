"""Reporting long work: periodic progress lines on stderr (:func:`progress`), no dependency."""

from __future__ import annotations

import sys

__all__ = ["progress"]


def progress(iterable, total: int | None = None, desc: str = "", every: float = 2.0, file=None):
    """Yield from ``iterable``, printing ``desc: i/total`` lines on stderr at most every
    ``every`` seconds (and at the end). No dependency beyond the standard library."""
    import time

    out = sys.stderr if file is None else file
    if total is None:
        try:
            total = len(iterable)  # type: ignore[arg-type]
        except TypeError:
            total = None
    t0 = last = time.perf_counter()
    i = 0
    for i, item in enumerate(iterable, 1):
        yield item
        now = time.perf_counter()
        if now - last >= every:
            last = now
            tot = f"/{total}" if total else ""
            print(f"{desc}: {i}{tot} ({now - t0:.1f} s)", file=out, flush=True)
    tot = f"/{total}" if total else ""
    print(f"{desc}: {i}{tot} done ({time.perf_counter() - t0:.1f} s)", file=out, flush=True)
