"""Outputs written whole or not at all, and checked before the work.

Every output goes to a temporary name beside it and is renamed when complete
(:func:`atomic_path`, :func:`write_table`, :func:`write_json`); every command checks its output
folder or file (:func:`prepare_output_dir`, :func:`prepare_output_file`) before it loads data
or computes, so that a mistake costs a second, not a run.
"""

from __future__ import annotations

import json
import os
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np
import pandas as pd

from .errors import InputError

__all__ = ["atomic_path", "write_table", "read_table", "write_json", "json_default", "prepare_output_dir",
           "prepare_output_file"]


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


def json_default(obj):
    """``json.dumps``' ``default``: numpy arrays and scalars as plain numbers and lists, paths as text."""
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
        tmp.write_text(json.dumps(obj, indent=2, default=json_default) + "\n")
    return path


