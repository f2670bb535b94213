"""Trajectories and obstacles as tables: the table format of a data folder, read and written.

A data folder may hold, instead of the published ``.mat`` files, two tables (csv or parquet,
one format per folder; ``docs/data.md`` gives the schema):

* ``trajectories.csv`` / ``.parquet``: one row per tracked sample, columns ``animal``,
  ``trial`` (integers), ``t`` (s), ``x``, ``y`` (m), the heading (``heading`` in rad,
  ``heading_deg`` in degrees, or ``head_x`` and ``head_y``), ``control`` (the yaw control, the
  published sign and units) and ``fog`` (the visibility distance F, m); optional ``torque``
  (default 0), ``fog_min`` (the lower edge of the fog band, default ``fog``) and ``segment``
  (an integer numbering the continuous recordings of one trial, default 0; time must
  increase within each);
* ``obstacles.csv`` / ``.parquet``: columns ``x``, ``y``, ``r`` (m), one row per tree.

:func:`read_tables` maps them onto the loader's rows frame exactly as the ``.mat`` loader
maps its fields (``fog`` -> ``fog_max``, ``control`` -> ``-control``, heading =
``atan2(head_y, head_x)``); rows holding NaN are kept here and dropped by the loader.
Values in another unit would pass every other check and change the fit, so two are refused
from the data themselves: a ``heading`` spanning more than the 2 pi of radians (degrees, or
unwrapped angles), and time steps whose median within a trial exceeds :data:`MAX_TIME_STEP`
(milliseconds: the published data step 1/60 s).
:func:`write_tables` writes a rows frame back (with ``source.json``, the provenance that
lets converted tables keep the fingerprint of their source, :func:`tables_fingerprint`).
Row numbers in messages count data rows from 1 (row 1 is line 2 of a csv).
"""

from __future__ import annotations

import hashlib
import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

from ..core.errors import InputError
from ..core.files import write_json, write_table

__all__ = [
    "ROW_COLUMNS", "TABLE_FORMATS", "TRAJECTORIES", "OBSTACLES", "SOURCE_FILE",
    "TRAJECTORY_COLUMNS", "Tables", "table_files", "read_tables", "read_trajectories", "read_obstacles",
    "write_tables", "HEADING_SLACK", "MAX_TIME_STEP",
    "content_fingerprint", "tables_fingerprint",
]

#: Columns of the loader's rows frame (``mothfit.data.dataset.Dataset.rows``), before NaN rows drop.
ROW_COLUMNS: tuple[str, ...] = (
    "moth", "trial", "fog_min", "fog_max", "t", "x", "y", "heading", "control", "torque",
)
#: Table formats, by suffix.
TABLE_FORMATS: tuple[str, ...] = ("csv", "parquet")
#: File stems of the two tables.
TRAJECTORIES, OBSTACLES = "trajectories", "obstacles"
#: Provenance of converted tables (source fingerprint, content hash).
SOURCE_FILE = "source.json"
#: Columns :func:`write_tables` writes, in order.
TRAJECTORY_COLUMNS: tuple[str, ...] = (
    "animal", "trial", "segment", "t", "x", "y", "heading", "control", "fog", "fog_min", "torque",
)
_REQUIRED = ("animal", "trial", "t", "x", "y", "control", "fog")
_INTEGER = ("animal", "trial", "segment")
#: Columns where NaN is allowed (the loader drops the row, or keeps it for fog_min).
_NAN_OK = ("x", "y", "heading", "head_x", "head_y", "control", "fog", "fog_min", "torque")
_FORMAT_TAG = "mothfit tables 1"
#: The columns that may give the heading: radians, degrees, or a direction vector.
_HEADING_FORMS = (("heading",), ("heading_deg",), ("head_x", "head_y"))
#: Slack (rad) on the 2 pi a heading in radians spans ((-pi, pi] or [0, 2 pi)), for rounding.
HEADING_SLACK: float = 0.01
#: Largest median time step (s) within a trial: the published data step 1/60 s, so a median
#: over 1 s is a time in milliseconds (16.7 at 60 Hz) rather than a tracker slower than 1 Hz.
MAX_TIME_STEP: float = 1.0


@dataclass(frozen=True)
class Tables:
    """Tables read into the loader's frames.

    Attributes
    ----------
    rows : DataFrame
        Every row (NaN rows included), columns :data:`ROW_COLUMNS`, trials in order of first
        appearance, rows of a trial in file order; ``trial`` is the global 0-based index.
    forest : DataFrame
        ``x``, ``y``, ``r``.
    files : tuple of Path
        The tables read.
    """

    rows: pd.DataFrame
    forest: pd.DataFrame
    files: tuple


def table_files(data_dir: str | Path) -> tuple[Path, Path] | None:
    """``(trajectories, obstacles)`` of a folder, or None when it holds neither table.

    Raises
    ------
    InputError
        One table without the other, or a table in two formats.
    """
    root = Path(data_dir)
    found = {}
    for stem in (TRAJECTORIES, OBSTACLES):
        paths = [root / f"{stem}.{fmt}" for fmt in TABLE_FORMATS if (root / f"{stem}.{fmt}").is_file()]
        if len(paths) > 1:
            raise InputError(f"{root}: holds both {paths[0].name} and {paths[1].name}; keep one format")
        found[stem] = paths[0] if paths else None
    if found[TRAJECTORIES] is None and found[OBSTACLES] is None:
        return None
    for stem, other in ((TRAJECTORIES, OBSTACLES), (OBSTACLES, TRAJECTORIES)):
        if found[stem] is None:
            raise InputError(f"{root}: holds {found[other].name} but no {stem}.csv or {stem}.parquet")
    return found[TRAJECTORIES], found[OBSTACLES]


def _read(path: Path) -> pd.DataFrame:
    try:
        if path.suffix == ".csv":
            kw = {} if int(pd.__version__.split(".")[0]) >= 3 else {"float_precision": "round_trip"}
            return pd.read_csv(path, **kw)
        return pd.read_parquet(path)
    except ImportError:
        raise InputError(f"{path}: reading parquet needs pyarrow, the optional extra 'parquet' "
                         "(pip install 'mothfit[parquet]')") from None
    except pd.errors.EmptyDataError:
        raise InputError(f"{path}: empty file (expected a header line of column names)") from None
    except Exception as exc:  # pandas and pyarrow raise many types for a malformed file
        msg = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"{path}: not a readable {path.suffix[1:]} table ({msg})") from None


def _where(path: Path, col: str, i: int) -> str:
    return f"{path.name}: column '{col}', row {i + 1}"


def _numeric(df: pd.DataFrame, col: str, path: Path, integer: bool = False) -> np.ndarray:
    """A column as float64 (or int64), with one-line errors naming the column and row."""
    s = df[col]
    is_bool = pd.api.types.is_bool_dtype(s.dtype)
    if is_bool or not pd.api.types.is_numeric_dtype(s):
        coerced = pd.to_numeric(s, errors="coerce")
        bad = np.flatnonzero(coerced.isna().to_numpy() & s.notna().to_numpy())
        if bad.size:
            raise InputError(f"{_where(path, col, bad[0])}: {s.iloc[bad[0]]!r} is not a number")
        if is_bool or not s.isna().all():
            raise InputError(f"{path.name}: column '{col}' must hold numbers (dtype {s.dtype})")
        s = coerced
    a = s.to_numpy(dtype=float, na_value=np.nan)
    inf = np.flatnonzero(np.isinf(a))
    if inf.size:
        raise InputError(f"{_where(path, col, inf[0])}: {float(a[inf[0]])} is not finite")
    nan = np.flatnonzero(np.isnan(a))
    if nan.size and (integer or col not in _NAN_OK):
        raise InputError(f"{_where(path, col, nan[0])}: missing value (NaN)")
    if integer:
        frac = np.flatnonzero(a != np.round(a))
        if frac.size:
            raise InputError(f"{_where(path, col, frac[0])}: {float(a[frac[0]])!r} is not an integer")
        if pd.api.types.is_integer_dtype(s):
            return s.to_numpy(dtype=np.int64)
        return a.astype(np.int64)
    return a


def _columns_check(df: pd.DataFrame, path: Path, required) -> None:
    missing = [c for c in required if c not in df.columns]
    if missing:
        raise InputError(f"{path.name}: missing column '{missing[0]}' (columns: "
                         f"{', '.join(map(str, df.columns)) or 'none'})")


def read_obstacles(path: str | Path) -> pd.DataFrame:
    """The obstacles table: ``x``, ``y``, ``r`` (m), every value finite, every radius > 0."""
    path = Path(path)
    df = _read(path)
    _columns_check(df, path, ("x", "y", "r"))
    cols = {c: _numeric(df, c, path) for c in ("x", "y", "r")}
    for c, v in cols.items():
        nan = np.flatnonzero(np.isnan(v))
        if nan.size:
            raise InputError(f"{_where(path, c, nan[0])}: missing value (NaN)")
    bad = np.flatnonzero(cols["r"] <= 0)
    if bad.size:
        raise InputError(f"{_where(path, 'r', bad[0])}: radius {float(cols['r'][bad[0]])!r} must be > 0")
    return pd.DataFrame(cols)


def _check_heading_unit(h: np.ndarray, path: Path, col: str) -> None:
    """Refuse a heading column whose values span more than one turn of its unit.

    An angle in radians lies in (-pi, pi] or [0, 2 pi), in degrees in (-180, 180] or
    [0, 360): ``heading`` holding degrees spans up to 360, far beyond 2 pi.
    """
    full, slack = (2 * np.pi, HEADING_SLACK) if col == "heading" else (360.0, float(np.rad2deg(HEADING_SLACK)))
    finite = h[np.isfinite(h)]
    if finite.size == 0:
        return
    lo, hi = float(finite.min()), float(finite.max())
    if lo >= -full - slack and hi <= full + slack and hi - lo <= full + slack:
        return
    if col == "heading":
        raise InputError(f"{path.name}: column 'heading' spans [{lo:.6g}, {hi:.6g}], more than the 2 pi of an "
                         "angle in radians ((-pi, pi] or [0, 2 pi)); degrees? name the column 'heading_deg'; "
                         "unwrapped radians? wrap them into (-pi, pi]")
    raise InputError(f"{path.name}: column '{col}' spans [{lo:.6g}, {hi:.6g}], more than the 360 of an angle in "
                     "degrees ((-180, 180] or [0, 360)); wrap them into (-180, 180]")


def read_trajectories(path: str | Path) -> pd.DataFrame:
    """The trajectories table mapped onto the rows frame (columns :data:`ROW_COLUMNS`)."""
    path = Path(path)
    df = _read(path)
    _columns_check(df, path, _REQUIRED)
    given = [form for form in _HEADING_FORMS if any(c in df.columns for c in form)]
    if len(given) > 1:
        raise InputError(f"{path.name}: give the heading one way ('heading' in rad, 'heading_deg' in degrees, or "
                         f"'head_x', 'head_y'), not both {' and '.join(repr(', '.join(f)) for f in given)}")
    form = given[0] if given else ("head_x", "head_y")
    _columns_check(df, path, form)
    if len(df) == 0:
        raise InputError(f"{path.name}: no rows")
    animal = _numeric(df, "animal", path, integer=True)
    label = _numeric(df, "trial", path, integer=True)
    segment = (_numeric(df, "segment", path, integer=True) if "segment" in df.columns
               else np.zeros(len(df), dtype=np.int64))
    t = _numeric(df, "t", path)
    if form == ("head_x", "head_y"):
        heading = np.arctan2(_numeric(df, "head_y", path), _numeric(df, "head_x", path))
    else:
        heading = _numeric(df, form[0], path)
        _check_heading_unit(heading, path, form[0])
        if form == ("heading_deg",):
            heading = np.deg2rad(heading)
    fog = _numeric(df, "fog", path)
    # trials in order of first appearance, each trial's rows in file order
    code, _ = pd.factorize(pd.MultiIndex.from_arrays([animal, label]))
    order = np.argsort(code, kind="stable")
    code = code[order]
    sizes = np.bincount(code)
    short = np.flatnonzero(sizes < 2)
    if short.size:
        i = order[np.searchsorted(code, short[0])]
        raise InputError(f"{_where(path, 'trial', i)}: trial {label[i]} of animal {animal[i]} has "
                         f"{sizes[short[0]]} row; a trial needs at least 2")
    same = (code[1:] == code[:-1]) & (segment[order][1:] == segment[order][:-1])
    back = np.flatnonzero(same & ~(t[order][1:] > t[order][:-1]))
    if back.size:
        i, j = order[back[0] + 1], order[back[0]]
        raise InputError(f"{_where(path, 't', i)}: time does not increase within trial {label[i]} of "
                         f"animal {animal[i]} ({float(t[i])!r} after {float(t[j])!r} at row {j + 1}); number the "
                         "separate recordings of a trial in a 'segment' column")
    step = (t[order][1:] - t[order][:-1])[same]
    if step.size and np.median(step) > MAX_TIME_STEP:
        med = float(np.median(step))
        raise InputError(f"{path.name}: column 't': the median time step within a trial is {med:.4g} s "
                         f"({1 / med:.3g} Hz); t is in seconds and a median step over {MAX_TIME_STEP:g} s (the "
                         "published data step 1/60 s) says milliseconds: divide t by 1000")
    cols = {
        "moth": animal, "trial": code.astype(np.int64),
        "fog_min": _numeric(df, "fog_min", path) if "fog_min" in df.columns else fog,
        "fog_max": fog, "t": t, "x": _numeric(df, "x", path), "y": _numeric(df, "y", path),
        "heading": heading, "control": -_numeric(df, "control", path),
        "torque": _numeric(df, "torque", path) if "torque" in df.columns else np.zeros(len(df)),
    }
    return pd.DataFrame({k: (v if k == "trial" else v[order]) for k, v in cols.items()})


def read_tables(data_dir: str | Path) -> Tables:
    """Read a folder's two tables (:func:`table_files`) into the loader's frames.

    Raises
    ------
    InputError
        A missing table or column, a wrongly typed or non-finite value, a trial of fewer than
        2 rows, time not increasing within a trial (and segment), a radius <= 0: one line
        naming the file, the column and the row; a heading whose range says degrees, a time
        whose steps say milliseconds: one line naming the file, the column and what was seen.
    """
    files = table_files(data_dir)
    if files is None:
        raise InputError(f"{data_dir}: no trajectories.csv or trajectories.parquet")
    traj, obst = files
    return Tables(read_trajectories(traj), read_obstacles(obst), files)


def _canonical(a: np.ndarray) -> bytes:
    a = np.asarray(a)
    if a.dtype.kind == "f":
        a = np.where(np.isnan(a), np.nan, a)  # one NaN bit pattern
        return np.ascontiguousarray(a, dtype="<f8").tobytes()
    return np.ascontiguousarray(a, dtype="<i8").tobytes()


def content_fingerprint(rows: pd.DataFrame, forest: pd.DataFrame) -> str:
    """SHA-256 (16 hex digits) of the parsed content: every row (NaN rows included) and tree.

    Depends on the values only (float64 and int64 bytes, little-endian, one NaN pattern),
    never on the file format that held them.
    """
    h = hashlib.sha256(_FORMAT_TAG.encode())
    for name, frame, cols in (("rows", rows, ROW_COLUMNS), ("forest", forest, ("x", "y", "r"))):
        h.update(f"{name}:{len(frame)}".encode())
        for c in cols:
            h.update(c.encode())
            h.update(_canonical(frame[c].to_numpy()))
    return h.hexdigest()[:16]


def tables_fingerprint(data_dir: str | Path, content: str) -> str:
    """The fingerprint of a tables folder whose parsed content hashes to ``content``.

    The source fingerprint recorded in ``source.json`` when its ``content`` matches (converted
    tables keep the fingerprint of the folder they came from), else ``content`` itself.
    """
    path = Path(data_dir) / SOURCE_FILE
    if not path.is_file():
        return content
    try:
        doc = json.loads(path.read_text())
        recorded, fp = str(doc["content"]), str(doc["fingerprint"])
    except (OSError, ValueError, KeyError, TypeError) as exc:
        warnings.warn(f"{path}: unreadable ({type(exc).__name__}); the fingerprint is the tables' content hash",
                      stacklevel=3)
        return content
    if recorded != content:
        warnings.warn(f"{path}: records content {recorded}, the tables hold {content} (edited since the "
                      f"conversion?); the fingerprint is the content hash, not the source's {fp}", stacklevel=3)
        return content
    return fp


def _segments(rows: pd.DataFrame) -> np.ndarray:
    """0, 1, ... within each trial: a new segment wherever time does not increase."""
    trial = rows["trial"].to_numpy()
    t = rows["t"].to_numpy(float)
    new = np.zeros(len(rows), dtype=bool)
    new[1:] = (trial[1:] == trial[:-1]) & ~(t[1:] > t[:-1])
    csum = np.cumsum(new)
    first = np.ones(len(rows), dtype=bool)
    first[1:] = trial[1:] != trial[:-1]
    return (csum - np.maximum.accumulate(np.where(first, csum, 0))).astype(np.int64)


def write_tables(rows: pd.DataFrame, forest: pd.DataFrame, out: str | Path, fmt: str = "csv",
                 source: dict | None = None) -> list[Path]:
    """Write a rows frame (every row, :data:`ROW_COLUMNS`) and a forest as the two tables.

    ``source`` (the source folder, its format and fingerprint) goes into ``source.json`` with
    the content hash, written last. Returns the paths written.
    """
    if fmt not in TABLE_FORMATS:
        raise InputError(f"--format must be one of {', '.join(TABLE_FORMATS)}. Got {fmt!r} instead.")
    out = Path(out)
    traj = pd.DataFrame({
        "animal": rows["moth"].to_numpy(np.int64), "trial": rows["trial"].to_numpy(np.int64),
        "segment": _segments(rows), "t": rows["t"].to_numpy(float), "x": rows["x"].to_numpy(float),
        "y": rows["y"].to_numpy(float), "heading": rows["heading"].to_numpy(float),
        "control": -rows["control"].to_numpy(float), "fog": rows["fog_max"].to_numpy(float),
        "fog_min": rows["fog_min"].to_numpy(float), "torque": rows["torque"].to_numpy(float),
    }, columns=list(TRAJECTORY_COLUMNS))
    obst = pd.DataFrame({c: forest[c].to_numpy(float) for c in ("x", "y", "r")})
    paths = [write_table(traj, out / f"{TRAJECTORIES}.{fmt}"), write_table(obst, out / f"{OBSTACLES}.{fmt}")]
    content = content_fingerprint(rows, forest)
    doc = {"format": _FORMAT_TAG, "fingerprint": (source or {}).get("fingerprint", content),
           "content": content, "source": source or {}}
    paths.append(write_json(doc, out / SOURCE_FILE))
    return paths
