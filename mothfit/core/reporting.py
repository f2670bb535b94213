"""Reporting long work on stderr: periodic progress lines (:func:`progress`) and the one line
that says numba is compiling (:func:`announce_compiling`). No dependency at import."""

from __future__ import annotations

import os
import sys

__all__ = ["progress", "announce_compiling"]

#: The line :func:`announce_compiling` prints when numba compiles a mothfit kernel.
COMPILE_NOTICE: str = ("mothfit: compiling the numba kernels, once per install (a minute or so; later runs load "
                       "them from numba's cache) ...")
#: Set in the environment once the compile notice is shown: worker processes started afterwards keep quiet.
COMPILE_NOTICE_SHOWN: str = "MOTHFIT_COMPILE_NOTICE_SHOWN"
_listening = False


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


def announce_compiling() -> None:
    """Say once on stderr when numba compiles one of mothfit's kernels: the first run after an install.

    numba compiles each kernel at its first call and keeps it in its on-disk cache
    (``cache=True``: ``__pycache__`` beside the source, or ``$NUMBA_CACHE_DIR``), so the first
    run after an install compiles them (about a minute of the first main job on 2 cores) and
    later runs load them. This registers a listener on numba's
    ``numba:compile`` event, which numba fires only on a cache miss: the first time a mothfit
    kernel compiles, one line goes to stderr; never again in this process, nor in the worker
    processes it starts afterwards (:data:`COMPILE_NOTICE_SHOWN`). Called by the modules that
    define kernels, after they import numba; registering is cheap and happens once.
    """
    global _listening
    if _listening:
        return
    _listening = True
    from numba.core import event

    class _Notice(event.Listener):
        def on_start(self, ev) -> None:
            func = getattr(ev.data.get("dispatcher"), "py_func", None)
            if os.environ.get(COMPILE_NOTICE_SHOWN) or not getattr(func, "__module__", "").startswith("mothfit."):
                return
            os.environ[COMPILE_NOTICE_SHOWN] = "1"
            print(COMPILE_NOTICE, file=sys.stderr, flush=True)

        def on_end(self, ev) -> None:
            pass

    event.register("numba:compile", _Notice())
