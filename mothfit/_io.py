"""Small shared helpers: input errors, atomic writes, checks made before the work, the CLI wrapper.

Every command-line tool checks its outputs (:func:`prepare_output_dir`,
:func:`prepare_output_file`) and the memory of its large arrays (:func:`check_memory`) before
it loads data or computes, so that a mistake costs a second, not a run.
"""

from __future__ import annotations

import json
import os
import re
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator, Sequence

import numpy as np
import pandas as pd

__all__ = [
    "InputError",
    "atomic_path",
    "write_table",
    "read_table",
    "write_json",
    "run_cli",
    "progress",
    "prepare_output_dir",
    "prepare_output_file",
    "parse_size",
    "format_size",
    "available_memory",
    "check_memory",
    "add_max_memory_option",
]


class InputError(ValueError):
    """Bad input from a user: a one-line message naming the file, field or value.

    Command-line tools turn it into that line on stderr and exit status 2.
    """


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    A failure leaves no half-written output: the temporary file is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix + ".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def prepare_output_dir(path: str | os.PathLike, option: str = "--out") -> Path:
    """Create the output folder ``path`` and prove it writable, before any work.

    Raises
    ------
    InputError
        One line naming ``option`` and the folder: it is a file, lies under a file, or
        cannot be created or written.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{option} {p}: exists and is not a folder")
    try:
        p.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(f"{option} {p}: cannot create the folder (a part of the path is a file)") from None
    except OSError as exc:
        raise InputError(f"{option} {p}: cannot create the folder ({exc.strerror or exc})") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".mothfit-write-check-", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"{option} {p}: the folder is not writable ({exc.strerror or exc})") from None
    return p


def prepare_output_file(path: str | os.PathLike, option: str = "--out",
                        suffixes: Sequence[str] | None = None) -> Path:
    """Check an output file's suffix and that its folder can be created and written.

    The file itself is not created (it is written atomically when the work is done).
    """
    p = Path(path)
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise InputError(f"{option} {p}: expected a {' or '.join(suffixes)} file name")
    if p.is_dir():
        raise InputError(f"{option} {p}: is a folder; expected a file name")
    prepare_output_dir(p.parent if str(p.parent) else Path("."), option=f"{option} {p}: folder")
    return p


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


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_TABLE_SUFFIXES = (".csv", ".parquet")


def write_table(df: pd.DataFrame, path: str | os.PathLike) -> Path:
    """Write a frame as csv or parquet, chosen by the file's suffix, atomically."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _TABLE_SUFFIXES:
        raise InputError(f"{path}: unknown table suffix {path.suffix!r}; expected .csv or .parquet")
    with atomic_path(path) as tmp:
        if suffix == ".csv":
            df.to_csv(tmp, index=False)
        else:
            try:
                df.to_parquet(tmp, index=False)
            except ImportError as exc:  # pyarrow is an optional extra
                raise InputError(
                    f"{path}: writing parquet needs pyarrow (pip install 'mothfit[parquet]')"
                ) from exc
    return path


def read_table(path: str | os.PathLike) -> pd.DataFrame:
    """Read a csv or parquet table written by :func:`write_table`."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return pd.read_csv(path)
    if suffix == ".parquet":
        return pd.read_parquet(path)
    raise InputError(f"{path}: unknown table suffix {path.suffix!r}; expected .csv or .parquet")


def _json_default(obj):
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def write_json(obj, path: str | os.PathLike) -> Path:
    """Write JSON atomically (numpy scalars and arrays become plain numbers and lists)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, default=_json_default) + "\n")
    return path


def run_cli(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Run a command-line ``main``; an :class:`InputError` becomes one line and exit 2."""
    script = Path(sys.argv[0]) if sys.argv and sys.argv[0] else Path("mothfit")
    # ``python -m mothfit.path`` runs .../mothfit/path.py and ``python -m mothfit.features``
    # .../mothfit/features/__main__.py: name the module, not the file
    if script.stem == "__main__" and script.parent.parent.name == "mothfit":
        prog = f"mothfit.{script.parent.name}"
    elif script.parent.name == "mothfit":
        prog = f"mothfit.{script.stem}"
    else:
        prog = script.name
    try:
        return int(main(argv) or 0)
    except InputError as exc:
        print(f"{prog}: error: {exc}", file=sys.stderr)
        return 2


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
