"""theta.json: the fitted policy handed from the regression to the refiners.

Schema (version 1), one JSON object::

    {
      "schema_version": 1,
      "features": ["OSD", "OSD(0)", ...],       # names, in the order of theta
      "theta": [0.0, -0.08, ...],               # weights of paper Eq. (2), same order
      "lambda": 0.0053,                         # L1 weight (mean-NLL scale, Eq. 7); >= 0
      "standardization": {...},                 # the feature library's to_dict()
      "solver": "clarabel",                     # which solver produced theta
      "certificates": {...},                    # kkt, gap, per-solver agreement, ...
      "data": {"dir": ..., "fingerprint": ...}, # the data set the fit used
      "mothfit_version": "0.1.0"
    }

:func:`load_theta` validates every field and names the file and the field in a one-line
:class:`mothfit._io.InputError`; :func:`save_theta` validates before writing (atomically).
"""

from __future__ import annotations

import json
import math
import os
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from . import __version__
from ._io import InputError, _json_default, write_json

__all__ = ["SCHEMA_VERSION", "ThetaFile", "load_theta", "save_theta"]

#: Version of the theta.json layout written by :func:`save_theta`.
SCHEMA_VERSION = 1
_FIELDS = ("schema_version", "features", "theta", "lambda", "standardization", "solver",
           "certificates", "data", "mothfit_version")


@dataclass(frozen=True)
class ThetaFile:
    """The content of a theta.json file (see the module docstring for the schema).

    ``lam`` is stored under the JSON key ``"lambda"``.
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
    return ThetaFile(features=tuple(feats), theta=tuple(float(t) for t in th), lam=float(lam),
                     standardization=d["standardization"], solver=d["solver"],
                     certificates=d["certificates"], data=d["data"],
                     mothfit_version=d["mothfit_version"], schema_version=sv)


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
        raise InputError(f"save_theta expects a ThetaFile; got {type(obj).__name__}")
    d = json.loads(json.dumps(obj.to_dict(), default=_json_default))
    _validate(d, path)
    return write_json(d, path)



