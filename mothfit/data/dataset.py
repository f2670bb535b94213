"""Reading a data folder: the published moth flight data (``.mat``) or the same as tables.

A data folder holds either the published files (or the synthetic data set in their
format) or two tables (:mod:`mothfit.data.tables`: ``trajectories.csv``/``.parquet`` and
``obstacles.csv``/``.parquet``), never both. The published files are ``forest.mat`` (struct
``forest`` with fields ``x``, ``y``, ``r``: tree centres and radii in metres) and one
``moth-N-speed-2.mat`` per moth (struct ``n_data`` with a cell array ``data`` of fog
trials, each a struct array with one element per 60 Hz sample; see ``docs/data.md``).  A
trial may also be stored as a scalar struct whose fields are column vectors (the compact
layout the synthetic data set uses); both read the same.

The frames returned here are plain pandas frames with documented columns.

``rows`` (one row per retained 60 Hz sample, file order):

=========  ====================================================================
moth       moth id (int)
trial      global trial index, 0-based, in file order (int)
fog_min    lower edge of the trial's fog band
fog_max    upper edge of the trial's fog band: the visibility distance F (m)
t          POSIX time stamp (s)
x, y       position in the forest (m)
heading    atan2(head_y, head_x) (rad, in (-pi, pi])
control    -yaw_control: the control u of the MDP (section 3)
torque     yaw_torque
=========  ====================================================================

``forest``: columns ``x``, ``y``, ``r`` (m), one row per tree.

The fingerprint of a ``.mat`` folder hashes its files' bytes; that of a tables folder its
parsed content, or the source's fingerprint that ``source.json`` records for that content
(:func:`convert` writes it), so converted tables keep the fingerprint of their source.
Parsed folders are kept in the on-disk cache of :mod:`mothfit.data.cache`, keyed by the files'
content hash. ``python -m mothfit.data convert --data DIR --out DIR2`` converts a folder.
"""

from __future__ import annotations

import atexit
import os
import time
import zlib
from contextlib import ExitStack
from dataclasses import dataclass, field
from functools import lru_cache
from importlib import resources
from pathlib import Path

import numpy as np
import pandas as pd

from ..core.errors import InputError
from ..mdp.grid import Grid, GridSpec
from . import cache
from .mat import MOTH_FILE, moth_files, parse_mat
from .tables import (
    ROW_COLUMNS,
    TABLE_FORMATS,
    content_fingerprint,
    read_tables,
    table_files,
    tables_fingerprint,
    write_tables,
)

__all__ = [
    "ROW_COLUMNS",
    "Dataset",
    "load_dataset",
    "load_raw",
    "RawData",
    "data_format",
    "convert",
    "fingerprint",
    "real_data_dir",
    "default_data_dir",
    "DEFAULT_DATA_DIR",
]

# ROW_COLUMNS, the columns of Dataset.rows, is mothfit.data.tables.ROW_COLUMNS (imported above).
#: Version of the parsed form kept in the cache (a change of the parsers bumps it).
PARSER_VERSION: int = 1
#: Columns whose NaN drops a row (section 3: position, heading, control, fog, torque).
_NAN_COLUMNS: tuple[str, ...] = ("x", "y", "heading", "control", "fog_max", "torque")



def default_data_dir() -> Path:
    """The embedded synthetic data set: the package data ``mothfit/data/synthetic``.

    Every tool's data folder when ``--data`` is not given (made by :mod:`mothfit.synthetic`).
    Found through :mod:`importlib.resources`, so that it is the installed package's own copy
    in a wheel install as in a checkout (``pyproject.toml`` declares it package data). pip
    installs a package as a folder of files, so this is that folder; a package imported from
    a zip has it extracted for the life of the process (``importlib.resources.as_file``, which
    extracts folders from Python 3.12 on).
    """
    folder = resources.files(__package__) / "synthetic"
    if isinstance(folder, Path):
        return folder.resolve()
    stack = ExitStack()
    atexit.register(stack.close)
    return stack.enter_context(resources.as_file(folder))


#: :func:`default_data_dir`, the embedded synthetic data set.
DEFAULT_DATA_DIR: Path = default_data_dir()


def real_data_dir() -> Path:
    """The folder of the published moth data, the default ``--data`` of ``analysis/``.

    ``$MOTHFIT_REAL_DATA`` when that environment variable is set and not empty; otherwise
    where the data sits beside a checkout, ``../shared/moth_navigation/raw`` relative to
    the repository's root.  The folder is not checked here (a reader refuses a missing one).
    """
    env = os.environ.get("MOTHFIT_REAL_DATA")
    if env:
        return Path(env).expanduser()
    return Path(__file__).resolve().parents[3] / "shared" / "moth_navigation" / "raw"










def data_format(data_dir: str | Path) -> str:
    """``"mat"`` (``forest.mat`` and ``moth-N-speed-2.mat``) or ``"tables"`` (:mod:`mothfit.data.tables`).

    Raises
    ------
    InputError
        No such folder, neither kind of file, or both.
    """
    root = Path(data_dir)
    if not root.is_dir():
        raise InputError(f"{root}: no such data folder")
    tables = table_files(root)
    mats = [p for p in root.iterdir() if MOTH_FILE.match(p.name)]
    if tables is not None and mats:
        raise InputError(f"{root}: holds both moth-N-speed-2.mat files and {tables[0].name}; "
                         "a data folder holds one or the other")
    if tables is not None:
        return "tables"
    if not mats:
        raise InputError(f"{root}: no moth-N-speed-2.mat files (nor trajectories.csv / .parquet "
                         "and obstacles.csv / .parquet)")
    return "mat"


def _input_files(root: Path, fmt: str) -> list[Path]:
    """The files whose bytes define a folder's content, in hashing order."""
    if fmt == "mat":
        forest = root / "forest.mat"
        if not forest.is_file():
            raise InputError(f"{forest}: no such file")
        return [forest, *moth_files(root)]
    files = list(table_files(root))
    source = root / "source.json"
    return files + ([source] if source.is_file() else [])


def fingerprint(data_dir: str | Path) -> str:
    """The data set's identity, 16 hex digits.

    A ``.mat`` folder: SHA-256 of its forest and moth files (names and bytes). A tables
    folder: the source fingerprint its ``source.json`` records for exactly this content, or
    else the SHA-256 of the parsed content (:func:`mothfit.data.tables.content_fingerprint`), the
    same from csv or parquet.
    """
    root = Path(data_dir).resolve()
    fmt = data_format(root)
    if fmt == "mat":
        return cache.file_digest(_input_files(root, fmt), "")[:16]
    return load_raw(root).fingerprint


@dataclass(frozen=True)
class RawData:
    """A folder as read, before NaN rows drop: ``rows`` (every row, :data:`ROW_COLUMNS`),
    ``forest``, ``fingerprint``, ``format`` (``"mat"`` or ``"tables"``), ``data_dir``,
    ``from_cache`` (read from the on-disk cache, not parsed) and ``seconds`` (to read it)."""

    rows: pd.DataFrame = field(repr=False)
    forest: pd.DataFrame = field(repr=False)
    fingerprint: str
    format: str
    data_dir: str
    from_cache: bool = False
    seconds: float = 0.0

    @property
    def content(self) -> str:
        """The content hash (:func:`mothfit.data.tables.content_fingerprint`)."""
        return content_fingerprint(self.rows, self.forest)


def _frames_of(arrays: dict) -> tuple[pd.DataFrame, pd.DataFrame]:
    rows = pd.DataFrame({c: arrays[f"rows.{c}"] for c in ROW_COLUMNS})
    forest = pd.DataFrame({c: arrays[f"forest.{c}"] for c in ("x", "y", "r")})
    if any(rows[c].dtype != np.int64 for c in ("moth", "trial")) or len(rows) == 0:
        raise ValueError("malformed entry")
    return rows, forest


def _read_raw(root: Path, fmt: str) -> RawData:
    t0 = time.perf_counter()
    digest = cache.file_digest(_input_files(root, fmt), "" if fmt == "mat" else "tables")
    key = cache.file_digest([], f"{fmt}/{PARSER_VERSION}/{digest}")
    hit, rows = cache.load("data", key), None
    if hit is not None:
        try:
            rows, forest = _frames_of(hit[0])
            content = str(hit[1]["content"])
        except (KeyError, ValueError):
            rows = None  # a malformed entry: parsed again and rewritten
    from_cache = rows is not None
    if rows is None:
        if fmt == "mat":
            rows, forest = parse_mat(root)
        else:
            tb = read_tables(root)
            rows, forest = tb.rows, tb.forest
        content = content_fingerprint(rows, forest)
        arrays = {f"rows.{c}": rows[c].to_numpy() for c in ROW_COLUMNS}
        arrays.update({f"forest.{c}": forest[c].to_numpy(float) for c in ("x", "y", "r")})
        cache.store("data", key, arrays, {"content": content, "format": fmt, "data_dir": str(root)})
    fp = digest[:16] if fmt == "mat" else tables_fingerprint(root, content)
    return RawData(rows, forest, fp, fmt, str(root), from_cache, time.perf_counter() - t0)


def _memo_key(root: Path) -> tuple:
    """The key of the in-process memo: the format and each input file's name, size and CRC-32.

    A checksum of the bytes, not the modification time: an edit that keeps a file's size and
    puts its time back (``os.utime``, a copy preserving times) still changes the key. CRC-32
    catches every change within 32 consecutive bits (any other but for one chance in 2^32) and
    reads the published files (15 MB) in about 15 ms; the on-disk cache is keyed by their
    SHA-256 (:func:`_read_raw`).
    """
    fmt = data_format(root)
    key = []
    for p in _input_files(root, fmt):
        data = p.read_bytes()
        key.append((p.name, len(data), zlib.crc32(data)))
    return fmt, tuple(key)


def load_raw(data_dir: str | Path) -> RawData:
    """Every row of a folder (NaN rows included) and its forest, as read; memoized per process
    (keyed by the files' bytes, :func:`_memo_key`)."""
    root = Path(data_dir).resolve()
    return _loaded(str(root), _memo_key(root))[0]


@lru_cache(maxsize=4)
def _loaded(data_dir: str, key: tuple) -> tuple[RawData, "Dataset"]:
    raw = _read_raw(Path(data_dir), key[0])
    allrows, grid = raw.rows, _grid_of(raw, GridSpec())
    keep = ~allrows[list(_NAN_COLUMNS)].isna().any(axis=1).to_numpy()
    rows = allrows.loc[keep].reset_index(drop=True)
    ds = Dataset(rows, raw.forest, grid, int(len(allrows)), int((~keep).sum()), data_dir, raw.fingerprint)
    return raw, ds


def _grid_of(raw: RawData, spec: GridSpec):
    """The grid of a folder: over every position (NaN rows included) and tree, or ``spec``'s extent."""
    x, y = raw.rows["x"].to_numpy(), raw.rows["y"].to_numpy()
    return spec.build([x, raw.forest["x"].to_numpy()], [y, raw.forest["y"].to_numpy()], inside=(x, y))


def convert(data_dir: str | Path, out: str | Path, fmt: str = "csv") -> tuple[RawData, list[Path]]:
    """Write a readable data folder as tables (:mod:`mothfit.data.tables`), read them back, check.

    The tables keep every row (NaN rows included); ``source.json`` records the source's
    fingerprint for their content, so the converted folder has the source's fingerprint,
    rows, samples and design. InputError: ``out`` is the source, or holds .mat files or
    tables of the other format; the source is unreadable; the read-back differs.
    """
    if fmt not in TABLE_FORMATS:
        raise InputError(f"--format must be one of {', '.join(TABLE_FORMATS)}. Got {fmt!r} instead.")
    src, dst = Path(data_dir).resolve(), Path(out).resolve()
    if src == dst:
        raise InputError(f"--out {out}: is the source folder; choose another")
    if dst.is_dir():
        clash = [p.name for p in dst.iterdir() if MOTH_FILE.match(p.name) or p.name == "forest.mat"
                 or (p.stem in ("trajectories", "obstacles") and p.suffix in (".csv", ".parquet")
                     and p.suffix != f".{fmt}")]
        if clash:
            raise InputError(f"--out {out}: already holds {sorted(clash)[0]}; choose an empty folder")
    raw = load_raw(src)
    paths = write_tables(raw.rows, raw.forest, dst, fmt,
                         {"dir": str(src), "format": raw.format, "fingerprint": raw.fingerprint})
    back = load_raw(dst)
    if back.fingerprint != raw.fingerprint or back.content != raw.content:
        raise InputError(f"--out {out}: the tables written read back differently (fingerprint "
                         f"{back.fingerprint}, source {raw.fingerprint})")
    return raw, paths


@dataclass(frozen=True)
class Dataset:
    """A data folder read into frames.

    Attributes
    ----------
    rows : DataFrame
        Retained 60 Hz rows, columns :data:`ROW_COLUMNS` (see the module docstring).
    forest : DataFrame
        Trees, columns ``x``, ``y``, ``r``.
    grid : Grid
        Over all trajectory positions (NaN rows included) and trees, or ``load_dataset``'s.
    n_raw : int
        Rows read before dropping.
    n_dropped : int
        Rows dropped for a NaN in position, heading, control, fog or torque.
    data_dir : str
    fingerprint : str
    """

    rows: pd.DataFrame = field(repr=False)
    forest: pd.DataFrame = field(repr=False)
    grid: Grid
    n_raw: int
    n_dropped: int
    data_dir: str
    fingerprint: str

    @property
    def n_trials(self) -> int:
        return int(self.rows["trial"].max()) + 1 if len(self.rows) else 0


def load_dataset(data_dir: str | Path, grid: GridSpec | None = None) -> Dataset:
    """Read a data folder (``.mat`` files or tables) into a :class:`Dataset`.

    ``grid``: cell size and extent (:class:`mothfit.mdp.grid.GridSpec`; default 0.23 m cells over
    the data). Memoized per folder and its files' bytes (:func:`_memo_key`), and kept
    across processes in the on-disk cache (:mod:`mothfit.data.cache`); the frames are copies.
    """
    root = Path(data_dir).resolve()
    raw, ds = _loaded(str(root), _memo_key(root))
    g = ds.grid if grid is None or grid.is_default else _grid_of(raw, grid)
    return Dataset(ds.rows.copy(), ds.forest.copy(), g, ds.n_raw, ds.n_dropped, ds.data_dir, ds.fingerprint)
