"""Memory checks made before the work: sizes as users write them, and the refusal of an array
that would not fit (:func:`check_memory`, the tools' ``--max-memory SIZE``)."""

from __future__ import annotations

import os
import re

import numpy as np

from .errors import InputError

__all__ = ["parse_size", "format_size", "available_memory", "check_memory", "add_max_memory_option"]


_SIZE = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([kKmMgGtT]?)(i?)([bB]?)\s*$")


_SIZE_POWER = {"": 0, "k": 1, "m": 2, "g": 3, "t": 4}


def parse_size(text: str | int | float) -> int:
    """Bytes of a size written ``4GB``, ``512MiB``, ``1.5G``, ``2e9`` or a plain number.

    Decimal prefixes (kB, MB, GB, TB) are powers of 1000, binary ones (KiB, MiB, GiB, TiB)
    powers of 1024; a bare ``G`` is read as GB.
    """
    if isinstance(text, (int, float)) and not isinstance(text, bool):
        value = float(text)
        if not (value > 0 and np.isfinite(value)):
            raise InputError(f"a memory size must be > 0. Got {text!r} instead.")
        return int(value)
    m = _SIZE.match(str(text))
    if not m or (m.group(3) and not m.group(2)):
        raise InputError(f"a memory size is written like 4GB, 512MiB or 2e9 (bytes). Got {text!r} instead.")
    number, prefix, binary, _ = m.groups()
    base = 1024 if binary else 1000
    value = float(number) * base ** _SIZE_POWER[prefix.lower()]
    if not value > 0:
        raise InputError(f"a memory size must be > 0. Got {text!r} instead.")
    return int(value)


def format_size(nbytes: float) -> str:
    """``3.71 GB`` (decimal units, as :func:`parse_size` reads them)."""
    for unit, power in (("TB", 4), ("GB", 3), ("MB", 2), ("kB", 1)):
        if nbytes >= 1000 ** power:
            return f"{nbytes / 1000 ** power:.3g} {unit}"
    return f"{int(nbytes)} B"


def available_memory() -> int | None:
    """Memory available to a new allocation (``MemAvailable`` of /proc/meminfo), or None."""
    try:
        with open("/proc/meminfo") as fh:
            for line in fh:
                if line.startswith("MemAvailable:"):
                    return int(line.split()[1]) * 1024
    except (OSError, ValueError, IndexError):
        pass
    try:
        return int(os.sysconf("SC_AVPHYS_PAGES") * os.sysconf("SC_PAGE_SIZE"))
    except (ValueError, OSError, AttributeError):
        return None


def check_memory(nbytes: float, what: str, hint: str, max_memory: int | str | None = None) -> None:
    """Refuse, before allocating, an array of ``nbytes`` that would not fit.

    Parameters
    ----------
    nbytes : float
        Estimated size of what is about to be allocated.
    what : str
        What it is, e.g. ``"the state-space table (605 x 599 cells, 72 headings)"``.
    hint : str
        What reduces it, e.g. ``"compute fewer headings or a smaller forest"``.
    max_memory : int or str, optional
        The limit (``--max-memory``); default the memory available now.

    Raises
    ------
    InputError
        ``<what> needs 3.71 GB, more than --max-memory (1 GB); <hint>, or raise --max-memory``.
    """
    if max_memory is not None:
        limit, name = parse_size(max_memory), "--max-memory"
    else:
        limit, name = available_memory(), "the memory available"
        if limit is None:
            return
    if nbytes > limit:
        raise InputError(f"{what} needs {format_size(nbytes)}, more than {name} ({format_size(limit)}); "
                         f"{hint}, or raise --max-memory")


def _size_argument(text: str) -> int:
    import argparse

    try:
        return parse_size(text)
    except InputError as exc:
        raise argparse.ArgumentTypeError(str(exc)) from None


def add_max_memory_option(parser) -> None:
    """Add ``--max-memory SIZE`` to an argparse parser (stored as bytes, or None)."""
    parser.add_argument("--max-memory", type=_size_argument, default=None, metavar="SIZE",
                        help="largest array this run may allocate, e.g. 4GB or 512MiB "
                             "(default: the memory available); checked before the work")
