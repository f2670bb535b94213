"""Small shared helpers: input errors, atomic file writes, tables by suffix, CLI wrapper."""

from __future__ import annotations

import json
import os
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
    "save_figure",
    "run_cli",
    "progress",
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


def save_figure(fig, path: str | os.PathLike, dpi: int = 130) -> Path:
    """Save a matplotlib figure atomically, in the format of ``path``'s suffix, and close it."""
    import matplotlib.pyplot as plt

    path = Path(path)
    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=dpi, format=path.suffix.lstrip(".") or "png")
    plt.close(fig)
    return path


def run_cli(main: Callable[[Sequence[str] | None], int | None], argv: Sequence[str] | None = None) -> int:
    """Run a command-line ``main``; an :class:`InputError` becomes one line and exit 2."""
    script = Path(sys.argv[0]) if sys.argv and sys.argv[0] else Path("mothfit")
    # ``python -m mothfit.path`` runs .../mothfit/path.py: name the module, not the file
    prog = f"mothfit.{script.stem}" if script.parent.name == "mothfit" else script.name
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
