"""theta.json: the fitted policy handed from the regression to the refiners.

Schema (version 1), one JSON object::

    {
      "schema_version": 1,
      "features": ["OSD", "OSD(0)", ...],       # names, in the order of theta
      "theta": [0.0, -0.08, ...],               # weights of paper Eq. (2), same order
      "lambda": 0.0053,                         # L1 weight (mean-NLL scale, Eq. 7); >= 0
      "standardization": {...},                 # the feature library's to_dict()
      "solver": "clarabel",                     # which solver produced theta ("fast": --check none)
      "certificates": {...},                    # check, kkt, gap, per-solver agreement, support, ...
      "data": {"dir": ..., "fingerprint": ...}, # the data set the fit used
      "mothfit_version": "0.1.0",
      "grid": {"cell_size": 0.23, "x_min": ..., "x_max": ..., "y_min": ..., "y_max": ...,
               "n_x": ..., "n_y": ...}           # the grid of the fit (optional)
    }

:func:`load_theta` validates every field and names the file and the field in a one-line
:class:`mothfit.core.errors.InputError`; :func:`save_theta` validates before writing (atomically).
``python -m mothfit.path`` writes in ``certificates`` the check it ran (``check``: ``all`` or
``none``), the kkt and gap of the reported theta, each solver's refit with its raw theta
(``solvers``), their agreement and, with ``--check all``, ``support``
(:func:`mothfit.fit.estimation.certified_support`): Clarabel's raw theta (``theta_raw``) and,
for each coordinate reported as an exact 0, its raw value.
``grid`` (:func:`grid_record`) is the grid the samples and features were built on; a file
without it (written before the grid options existed) was fitted on the default grid, the
published 0.23 m cells over its data's bounding box. :func:`check_grid` refuses to refine or
evaluate a theta on another grid.
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from .. import __version__
from ..core.errors import InputError
from ..core.files import json_default, write_json
from ..mdp.grid import CELL_SIDE, Grid
from ..policy.compiled import PolicyFeatures

__all__ = ["SCHEMA_VERSION", "STD_RTOL", "ThetaFile", "load_theta", "save_theta", "grid_record",
           "check_grid", "check_theta", "recorded_data_dir"]

#: Version of the theta.json layout written by :func:`save_theta`.
SCHEMA_VERSION = 1
_FIELDS = ("schema_version", "features", "theta", "lambda", "standardization", "solver",
           "certificates", "data", "mothfit_version")
_EXTENT = ("x_min", "x_max", "y_min", "y_max")


@dataclass(frozen=True)
class ThetaFile:
    """The content of a theta.json file (see the module docstring for the schema).

    ``lam`` is stored under the JSON key ``"lambda"``; ``grid`` (:func:`grid_record`) is
    written only when not empty (empty: the default grid).
    """

    features: tuple
    theta: tuple
    lam: float
    standardization: dict = field(default_factory=dict)
    solver: str = ""
    certificates: dict = field(default_factory=dict)
    data: dict = field(default_factory=dict)
    mothfit_version: str = __version__
    schema_version: int = SCHEMA_VERSION
    grid: dict = field(default_factory=dict)

    @property
    def theta_array(self) -> np.ndarray:
        """theta as a float64 array."""
        return np.asarray(self.theta, dtype=np.float64)

    def to_dict(self) -> dict:
        """The JSON object of the schema."""
        return {
            "schema_version": self.schema_version,
            "features": list(self.features),
            "theta": [float(t) for t in self.theta],
            "lambda": float(self.lam),
            "standardization": self.standardization,
            "solver": self.solver,
            "certificates": self.certificates,
            "data": self.data,
            "mothfit_version": self.mothfit_version,
            **({"grid": self.grid} if self.grid else {}),
        }


def _fail(src, name, expected, got):
    raise InputError(f"{src}: field '{name}' must be {expected}; got {got!r}")


def _validate(d, src) -> ThetaFile:
    if not isinstance(d, dict):
        raise InputError(f"{src}: expected a JSON object; got {type(d).__name__}")
    for name in _FIELDS:
        if name not in d:
            raise InputError(f"{src}: missing field '{name}'")
    sv = d["schema_version"]
    if not isinstance(sv, int) or isinstance(sv, bool) or sv != SCHEMA_VERSION:
        _fail(src, "schema_version", f"the integer {SCHEMA_VERSION}", sv)
    feats = d["features"]
    if (not isinstance(feats, (list, tuple)) or not feats
            or not all(isinstance(f, str) and f for f in feats) or len(set(feats)) != len(feats)):
        _fail(src, "features", "a non-empty list of distinct names", feats)
    th = d["theta"]
    if (not isinstance(th, (list, tuple)) or len(th) != len(feats)
            or not all(isinstance(t, (int, float)) and not isinstance(t, bool) and math.isfinite(t) for t in th)):
        _fail(src, "theta", f"a list of {len(feats)} finite numbers (one per feature)", th)
    lam = d["lambda"]
    if not isinstance(lam, (int, float)) or isinstance(lam, bool) or not math.isfinite(lam) or lam < 0:
        _fail(src, "lambda", "a finite number >= 0", lam)
    for name in ("standardization", "certificates", "data"):
        if not isinstance(d[name], dict):
            _fail(src, name, "a JSON object", d[name])
    for name in ("solver", "mothfit_version"):
        if not isinstance(d[name], str):
            _fail(src, name, "a string", d[name])
    grid = d.get("grid", {})
    _validate_grid(grid, src)
    return ThetaFile(features=tuple(feats), theta=tuple(float(t) for t in th), lam=float(lam),
                     standardization=d["standardization"], solver=d["solver"],
                     certificates=d["certificates"], data=d["data"],
                     mothfit_version=d["mothfit_version"], schema_version=sv, grid=grid)


def _number(v) -> bool:
    return isinstance(v, (int, float)) and not isinstance(v, bool) and math.isfinite(v)


def _validate_grid(g, src) -> None:
    if not isinstance(g, dict):
        _fail(src, "grid", "a JSON object", g)
    if not g:
        return
    c = g.get("cell_size")
    if not _number(c) or c <= 0:
        _fail(src, "grid.cell_size", "a finite number > 0 (metres)", c)
    for k in _EXTENT:
        if k in g and not _number(g[k]):
            _fail(src, f"grid.{k}", "a finite number (metres)", g[k])
    for k in ("n_x", "n_y"):
        if k in g and (not isinstance(g[k], int) or isinstance(g[k], bool) or g[k] < 1):
            _fail(src, f"grid.{k}", "an integer >= 1", g[k])


def grid_record(grid: Grid) -> dict:
    """The ``grid`` field of theta.json for a grid: its cell size, extent and cells."""
    return {"cell_size": float(grid.cell_size), **{k: float(getattr(grid, k)) for k in _EXTENT},
            "n_x": int(grid.n_x), "n_y": int(grid.n_y)}


def _describe(rec: dict) -> str:
    where = (f" ({rec['n_x']} x {rec['n_y']} over x [{rec['x_min']:.6g}, {rec['x_max']:.6g}], "
             f"y [{rec['y_min']:.6g}, {rec['y_max']:.6g}])") if "x_min" in rec and "n_x" in rec else ""
    return f"{rec['cell_size']:.10g} m cells{where}"


def check_grid(tf: ThetaFile, src: str, grid: Grid, fingerprint: str | None = None,
               data_dir: str | os.PathLike | None = None, hint: str | None = None) -> None:
    """Refuse to refine or evaluate ``tf`` on another grid than the one it was fitted on.

    Parameters
    ----------
    tf : ThetaFile
    src : str
        The theta file's name, for the message.
    grid : Grid
        The grid this run builds (``--cell-size``, ``--extent``).
    fingerprint : str, optional
        The fingerprint of ``grid``'s data set. When it is the one theta was fitted on, the
        whole grid must be the fit's (cell size, extent, cells); otherwise (another forest)
        only the cell size, which fixes what the features measure.
    data_dir : path, optional
        That data set's folder: for a theta.json without a grid record, the default grid
        over it is the fit's.
    hint : str, optional
        What to do, closing the message (default: the ``--cell-size`` or ``--extent`` to pass).

    Raises
    ------
    InputError
        One line naming both cell sizes (and grids).
    """
    rec = dict(tf.grid) if tf.grid else {"cell_size": CELL_SIDE}
    same_data = fingerprint is not None and str(tf.data.get("fingerprint", "")) == str(fingerprint)
    if same_data and not tf.grid and data_dir is not None:
        from ..data.dataset import load_dataset

        rec = grid_record(load_dataset(data_dir).grid)
    now = grid_record(grid)
    size_differs = not math.isclose(rec["cell_size"], now["cell_size"], rel_tol=1e-9)
    differ = size_differs
    if not differ and same_data and all(k in rec for k in (*_EXTENT, "n_x", "n_y")):
        differ = (any(not math.isclose(rec[k], now[k], rel_tol=1e-9, abs_tol=1e-9) for k in _EXTENT)
                  or (rec["n_x"], rec["n_y"]) != (now["n_x"], now["n_y"]))
    if differ:
        hint = hint or (f"pass --cell-size {rec['cell_size']:.10g}" if size_differs
                        else "pass the fit's --extent (none: the data's bounding box)")
        raise InputError(f"{src}: fitted on a grid of {_describe(rec)}, but this run builds "
                         f"{_describe(now)}; {hint}")


def load_theta(path: str | os.PathLike) -> ThetaFile:
    """Read and validate a theta.json file."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    try:
        d = json.loads(path.read_text())
    except (json.JSONDecodeError, UnicodeDecodeError) as exc:
        raise InputError(f"{path}: not valid JSON ({exc})") from None
    return _validate(d, path)


def save_theta(obj: ThetaFile, path: str | os.PathLike) -> Path:
    """Validate ``obj`` and write it to ``path`` atomically; returns the path."""
    if not isinstance(obj, ThetaFile):
        raise InputError(f"only a theta file object can be saved; got a {type(obj).__name__}")
    d = json.loads(json.dumps(obj.to_dict(), default=json_default))
    _validate(d, path)
    return write_json(d, path)


#: Relative tolerance when comparing a stored standardization with the recomputed one.
STD_RTOL: float = 1e-6


def check_theta(tf: ThetaFile, src: str, data_dir: Path | None = None, fingerprint: str | None = None,
                grid=None):
    """Refuse a theta the refiner cannot use; return its Standardization.

    ``grid`` (a :class:`mothfit.mdp.grid.GridSpec`, default the published grid) is the grid the
    standardization is recomputed on for the data set theta was fitted on.

    Raises
    ------
    InputError
        Unsupported feature names; a standardization that does not parse, names other
        features or (for the data set the theta was fitted on) differs from the one the
        feature library fits there.
    """
    from ..features import Standardization

    names = tuple(tf.features)
    PolicyFeatures.check_names(names, src)
    std = Standardization.from_dict(tf.standardization) if tf.standardization else None
    if std is None:
        raise InputError(f"{src}: field 'standardization' is empty; the refiner needs the fit's scales")
    if tuple(std.names) != names:
        raise InputError(f"{src}: standardization is for features {list(std.names)}, "
                         f"theta for {list(names)}")
    fitted_fp = str(tf.data.get("fingerprint", ""))
    if data_dir is not None and fingerprint is not None and fitted_fp == fingerprint:
        from ..fit.design import load_design

        ref = load_design(data_dir, names, grid=grid).standardization
        for n, s, c, s0, c0 in zip(names, std.shift, std.scale, ref.shift, ref.scale):
            if not (np.isclose(s, s0, rtol=STD_RTOL, atol=1e-12) and np.isclose(c, c0, rtol=STD_RTOL, atol=0)):
                raise InputError(
                    f"{src}: standardization of {n!r} (shift {s:.6g}, scale {c:.6g}) differs from "
                    f"the one the feature library fits on {data_dir} (shift {s0:.6g}, scale {c0:.6g})"
                )
    return std


def recorded_data_dir(tf: ThetaFile, src: Path) -> Path:
    """The data set theta was fitted on, as recorded in theta.json.

    A theta fitted on the embedded synthetic data set on another machine (or in another
    checkout) names a folder that is not here; its fingerprint still identifies it.
    """
    recorded = tf.data.get("dir")
    if not recorded:
        raise InputError(f"{src}: field 'data' names no data set; pass --data DIR")
    if Path(recorded).is_dir():
        return Path(recorded)
    from ..data.dataset import DEFAULT_DATA_DIR, fingerprint

    if tf.data.get("fingerprint") == fingerprint(DEFAULT_DATA_DIR):
        return DEFAULT_DATA_DIR
    raise InputError(f"{src}: the data folder it was fitted on ({recorded}) is not here; "
                     f"pass --data DIR")
