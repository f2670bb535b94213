"""Standardization of the raw features: the published rule, fitted on the samples, stored
with theta and re-applied in simulation.

The OSD family minus 0.5; every other feature z-scored with the mean and the standard
deviation (ddof = 1) of its NONZERO values over all samples and actions (zeros are still
transformed).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from ..core.errors import InputError
from .registry import FEATURES, OSD_SHIFT, check_names

__all__ = ["Standardization"]


@dataclass(frozen=True)
class Standardization:
    """Per-feature shift and scale: ``standardized = (raw - shift) / scale``.

    The published rule (:meth:`fit`): the OSD family minus 0.5 (scale 1); every other feature
    z-scored with the mean and standard deviation (ddof = 1) of its NONZERO values over all
    samples and actions. A shift common to all actions cancels in the softmax (Eq. 2); only
    the scale changes what theta means, which is why the fitted model stores it
    (``theta.json``) and simulation re-applies it.

    Attributes
    ----------
    names : tuple of str
    shift, scale : tuple of float
        One per name.
    """

    names: tuple[str, ...]
    shift: tuple[float, ...]
    scale: tuple[float, ...]

    def __post_init__(self) -> None:
        names = tuple(self.names)
        object.__setattr__(self, "names", names)
        object.__setattr__(self, "shift", tuple(float(v) for v in self.shift))
        object.__setattr__(self, "scale", tuple(float(v) for v in self.scale))
        if not (len(names) == len(self.shift) == len(self.scale)):
            raise InputError("the standardization's names, shift and scale differ in length")
        for nm, s, c in zip(names, self.shift, self.scale):
            if not (np.isfinite(s) and np.isfinite(c) and c > 0):
                raise InputError(f"the standardization of feature {nm!r} needs a finite shift and a "
                                 f"scale > 0. Got shift {s}, scale {c}.")

    @classmethod
    def fit(cls, raw: np.ndarray, names: Sequence[str]) -> "Standardization":
        """Fit the published rule on raw features of shape (n, 19, p) (or (..., p)).

        Raises
        ------
        InputError
            A z-scored feature has fewer than two distinct nonzero values.
        """
        names = check_names(names)
        raw = np.asarray(raw, dtype=float)
        if raw.shape[-1] != len(names):
            raise InputError(f"the raw features have {raw.shape[-1]} columns but {len(names)} names")
        shift, scale = [], []
        for p, nm in enumerate(names):
            if FEATURES[nm].standardize == "minus_half":
                shift.append(OSD_SHIFT)
                scale.append(1.0)
                continue
            v = raw[..., p].ravel()
            v = v[np.isfinite(v) & (v != 0)]
            sd = float(np.std(v, ddof=1)) if v.size >= 2 else 0.0
            if not sd > 0:
                raise InputError(f"feature {nm!r} has {v.size} nonzero values "
                                 "and no spread; it cannot be z-scored")
            shift.append(float(np.mean(v)))
            scale.append(sd)
        return cls(names, tuple(shift), tuple(scale))

    def apply(self, raw: np.ndarray) -> np.ndarray:
        """Standardize raw features (last axis = ``names``), float64."""
        raw = np.asarray(raw, dtype=float)
        if raw.shape[-1] != len(self.names):
            raise InputError(f"the raw features have {raw.shape[-1]} columns; expected "
                             f"{len(self.names)} ({', '.join(self.names)})")
        return (raw - np.asarray(self.shift)) / np.asarray(self.scale)

    def invert(self, standardized: np.ndarray) -> np.ndarray:
        """Raw features back from standardized ones."""
        return np.asarray(standardized, dtype=float) * np.asarray(self.scale) + np.asarray(self.shift)

    def select(self, names: Sequence[str]) -> "Standardization":
        """The standardization of a subset (or reordering) of the features."""
        pos = {n: i for i, n in enumerate(self.names)}
        missing = [n for n in names if n not in pos]
        if missing:
            raise InputError(f"Standardization has no feature(s) {missing} (has {list(self.names)})")
        return Standardization(tuple(names), tuple(self.shift[pos[n]] for n in names),
                               tuple(self.scale[pos[n]] for n in names))

    def to_dict(self) -> dict:
        """JSON-ready dict: ``{"rule": ..., "features": {name: {"shift", "scale"}}}``."""
        return {
            "rule": "OSD family: raw - 0.5; others: (raw - mean) / std (ddof=1) of nonzero values",
            "features": {n: {"shift": s, "scale": c} for n, s, c in zip(self.names, self.shift, self.scale)},
        }

    @classmethod
    def from_dict(cls, d: Mapping) -> "Standardization":
        """Inverse of :meth:`to_dict` (feature order preserved)."""
        try:
            feats = d["features"]
            names = tuple(feats)
            return cls(names, tuple(float(feats[n]["shift"]) for n in names),
                       tuple(float(feats[n]["scale"]) for n in names))
        except (KeyError, TypeError, ValueError) as exc:
            raise InputError(f"standardization: expected {{'features': {{name: {{'shift', 'scale'}}}}}} "
                             f"({exc})") from exc
