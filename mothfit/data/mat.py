"""The published moth flight files: ``forest.mat`` and ``moth-N-speed-2.mat``, read into frames.

``forest.mat`` holds a struct ``forest`` with fields ``x``, ``y``, ``r`` (tree centres and
radii, m); each ``moth-N-speed-2.mat`` a struct ``n_data`` with a cell array ``data`` of fog
trials, each a struct array with one element per 60 Hz sample (or a scalar struct whose
fields are column vectors, the compact layout of the synthetic data set; both read the
same). :func:`parse_mat` turns a folder of them into the rows and forest frames of
:mod:`mothfit.data.dataset`. Every malformed file is one :class:`InputError` naming the
file and the field.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.io

from ..core.errors import InputError

__all__ = ["TRIAL_FIELDS", "MOTH_FILE", "load_forest", "load_moth", "moth_files", "parse_mat"]


#: Fields each trial must carry (others, such as ``seq`` or ``datetime``, are ignored).
TRIAL_FIELDS: tuple[str, ...] = (
    "fog_min", "fog_max", "t", "pos_x", "pos_y", "head_x", "head_y", "yaw_torque", "yaw_control",
)


MOTH_FILE = re.compile(r"^moth-(\d+)-speed-2\.mat$")


def _loadmat(path: Path, var: str) -> np.ndarray:
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        mat = scipy.io.loadmat(path)
    except Exception as exc:  # scipy raises several types for a corrupt file
        raise InputError(f"{path}: not a readable MATLAB file ({exc})") from exc
    if var not in mat:
        found = ", ".join(k for k in mat if not k.startswith("__")) or "none"
        raise InputError(f"{path}: missing variable '{var}' (found: {found})")
    return mat[var]


def _struct_field(struct: np.ndarray, name: str, path: Path, where: str) -> np.ndarray:
    names = struct.dtype.names or ()
    if name not in names:
        raise InputError(f"{path}: {where} has no field '{name}' (fields: {', '.join(names) or 'none'})")
    return struct[name]


def _numeric(values, path: Path, where: str) -> np.ndarray:
    """Flatten a MATLAB field (matrix, or object array of 1x1 matrices) to float64."""
    a = np.asarray(values)
    if a.dtype == object:
        parts = [np.ravel(np.asarray(v)) for v in a.ravel()]
        sizes = {p.size for p in parts}
        if sizes - {1}:
            raise InputError(
                f"{path}: {where} must hold one number per sample; found elements of sizes "
                f"{sorted(sizes)}"
            )
        a = np.concatenate(parts) if parts else np.zeros(0)
    if not (np.issubdtype(a.dtype, np.number) or a.dtype == bool):
        raise InputError(f"{path}: {where} is not numeric (dtype {a.dtype})")
    return np.ravel(a).astype(float)


def load_forest(path: str | Path) -> pd.DataFrame:
    """Read ``forest.mat`` into a frame with columns ``x``, ``y``, ``r`` (m).

    Raises
    ------
    InputError
        The file is missing or unreadable, a field is missing or non-numeric, the fields
        differ in length, a value is not finite or a radius is not positive.
    """
    path = Path(path)
    forest = _loadmat(path, "forest")
    if forest.dtype.names is None or forest.size != 1:
        raise InputError(f"{path}: 'forest' must be a 1x1 struct with fields x, y, r")
    cols = {k: _numeric(_struct_field(forest, k, path, "forest")[0, 0] if forest.ndim == 2
                        else _struct_field(forest, k, path, "forest").item(), path, f"forest.{k}")
            for k in ("x", "y", "r")}
    n = {k: v.size for k, v in cols.items()}
    if len(set(n.values())) != 1:
        raise InputError(f"{path}: forest.x, forest.y, forest.r differ in length ({n})")
    for k, v in cols.items():
        if not np.isfinite(v).all():
            raise InputError(f"{path}: forest.{k} holds non-finite values")
    if (cols["r"] <= 0).any():
        raise InputError(f"{path}: forest.r must be > 0 (found {cols['r'].min()})")
    return pd.DataFrame(cols)


def _trial_columns(trial: np.ndarray, path: Path, where: str) -> dict[str, np.ndarray]:
    if trial.dtype.names is None:
        raise InputError(f"{path}: {where} is not a struct array")
    if trial.size == 1 and np.asarray(_struct_field(trial, "pos_x", path, where).item()).size > 1:
        # compact layout: a scalar struct whose fields are column vectors
        cols = {f: _numeric(_struct_field(trial, f, path, where).item(), path, f"{where}.{f}")
                for f in TRIAL_FIELDS}
    else:
        cols = {f: _numeric(_struct_field(trial, f, path, where), path, f"{where}.{f}")
                for f in TRIAL_FIELDS}
    n = {f: v.size for f, v in cols.items()}
    if len(set(n.values())) != 1:
        raise InputError(f"{path}: {where} fields differ in length ({n})")
    return cols


def load_moth(path: str | Path) -> tuple[int, list[dict[str, np.ndarray]]]:
    """Read one ``moth-N-speed-2.mat``: the moth id and a list of trials (dict of columns)."""
    path = Path(path)
    n_data = _loadmat(path, "n_data")
    if n_data.dtype.names is None or n_data.size != 1:
        raise InputError(f"{path}: 'n_data' must be a 1x1 struct")
    ids = _numeric(_struct_field(n_data, "id", path, "n_data").item(), path, "n_data.id")
    if ids.size != 1:
        raise InputError(f"{path}: n_data.id must be one number (found {ids.size})")
    data = _struct_field(n_data, "data", path, "n_data").item()
    if not isinstance(data, np.ndarray) or data.dtype != object:
        raise InputError(f"{path}: n_data.data must be a cell array of trials")
    trials = [_trial_columns(tr, path, f"n_data.data{{{k + 1}}}") for k, tr in enumerate(data.ravel())]
    if not trials:
        raise InputError(f"{path}: n_data.data holds no trials")
    return int(ids[0]), trials


def moth_files(data_dir: str | Path) -> list[Path]:
    """The ``moth-N-speed-2.mat`` files of a folder, by moth number."""
    data_dir = Path(data_dir)
    if not data_dir.is_dir():
        raise InputError(f"{data_dir}: no such data folder")
    files = [p for p in data_dir.iterdir() if MOTH_FILE.match(p.name)]
    if not files:
        raise InputError(f"{data_dir}: no moth-N-speed-2.mat files")
    return sorted(files, key=lambda p: int(MOTH_FILE.match(p.name).group(1)))


def parse_mat(root: Path) -> tuple[pd.DataFrame, pd.DataFrame]:
    forest = load_forest(root / "forest.mat")
    parts: list[pd.DataFrame] = []
    trial_index = 0
    for path in moth_files(root):
        moth, trials = load_moth(path)
        for cols in trials:
            n = cols["pos_x"].size
            parts.append(pd.DataFrame({
                "moth": np.full(n, moth, dtype=np.int64),
                "trial": np.full(n, trial_index, dtype=np.int64),
                "fog_min": cols["fog_min"],
                "fog_max": cols["fog_max"],
                "t": cols["t"],
                "x": cols["pos_x"],
                "y": cols["pos_y"],
                "heading": np.arctan2(cols["head_y"], cols["head_x"]),
                "control": -cols["yaw_control"],
                "torque": cols["yaw_torque"],
            }))
            trial_index += 1
    return pd.concat(parts, ignore_index=True), forest
