"""The feature registry: the names, symbols, definitions and named sets of phi(x, u), and the
name checks.

Every other part of :mod:`mothfit.features` picks features by the names registered here
(:data:`FEATURES`, in registry order :data:`FEATURE_NAMES`); :data:`FEATURE_SETS` names the
paper's Table 1 set ``"table1"`` (:data:`DEFAULT_FEATURES`, the published code's geometry) and
``"paper"`` (the same model on the paper's geometry). The private sets ``_THRESHOLD_OF``,
``_PAPER_THRESHOLD_OF`` and ``_NEEDS_*`` tell the assembly which geometry blocks a name needs.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Mapping, Sequence

import numpy as np

from ..core.errors import InputError
from ..mdp.grid import N_ACTIONS
from .visibility import OSD_THRESHOLDS

__all__ = [
    "FeatureSpec",
    "FEATURES",
    "FEATURE_NAMES",
    "DEFAULT_FEATURES",
    "FEATURE_SETS",
    "OSD_FAMILY",
    "OSD_SHIFT",
    "STRAIGHT_ACTION",
    "resolve_feature_names",
    "check_names",
]


@dataclass(frozen=True)
class FeatureSpec:
    """One entry of the feature registry.

    Attributes
    ----------
    name : str
        The name users pick features by.
    symbol : str
        The paper's symbol.
    definition : str
        One-line definition.
    raw_range : tuple of float
        Range of the raw (unstandardized) value.
    standardize : str
        ``"minus_half"`` (OSD family) or ``"zscore_nonzero"``.
    """

    name: str
    symbol: str
    definition: str
    raw_range: tuple[float, float]
    standardize: str


_SPECS = (
    FeatureSpec("OSD", "V(x,u)", "covered fraction of the log-spaced visual segment of action u",
                (0.0, 1.0), "minus_half"),
    FeatureSpec("OSD(0)", "V_0(x,u)", "[V(x,u) > 0]", (0.0, 1.0), "minus_half"),
    FeatureSpec("OSD(0.1)", "V_0.1(x,u)", "[V(x,u) > 0.1]", (0.0, 1.0), "minus_half"),
    FeatureSpec("OSD(0.5)", "V_0.5(x,u)", "[V(x,u) > 0.5]", (0.0, 1.0), "minus_half"),
    FeatureSpec("OF", "OF(x,u)",
                "expected L2 change of the 36-bin view to the next state under the kernel "
                "(published code)", (0.0, 6.0), "zscore_nonzero"),
    FeatureSpec("History", "|u - u_prev|", "absolute action-index difference to the previous "
                "action (q = 1)", (0.0, float(N_ACTIONS - 1)), "zscore_nonzero"),
    FeatureSpec("Energy(linear)", "E_1(u)", "mean over segment u of |a| / (pi/2)",
                (0.0, 1.0), "zscore_nonzero"),
    FeatureSpec("Energy(logistic)", "E_2(u)",
                "mean over segment u of 2 (1 / (1 + exp(-3|a| / (pi/2))) - 1/2)",
                (0.0, 1.0), "zscore_nonzero"),
    FeatureSpec("Energy", "E(u)", "mean over segment u of exp(-a^2 / (pi/3)^2)",
                (0.0, 1.0), "zscore_nonzero"),
    FeatureSpec("OF(Eq4)", "s(u)",
                "paper Eq. (4) on the paper's segments: (V(x,u) - V'(u)) / (V(x,u+1) - V(x,u)), "
                "V = OSD[paper], V' its expected value after one straight step",
                (-np.inf, np.inf), "zscore_nonzero"),
    FeatureSpec("OSD[paper]", "V(x,u)",
                "covered fraction of the equal visual segment of action u, 19 segments spanning "
                "the paper's pi/2-wide field of view", (0.0, 1.0), "minus_half"),
    FeatureSpec("OSD[paper](0)", "V_0(x,u)", "[V(x,u) > 0], V = OSD[paper]", (0.0, 1.0), "minus_half"),
    FeatureSpec("OSD[paper](0.1)", "V_0.1(x,u)", "[V(x,u) > 0.1], V = OSD[paper]", (0.0, 1.0),
                "minus_half"),
    FeatureSpec("OSD[paper](0.5)", "V_0.5(x,u)", "[V(x,u) > 0.5], V = OSD[paper]", (0.0, 1.0),
                "minus_half"),
)
#: The feature registry, by name (the 9 candidates of the published code, then Eq. 4, then
#: the obstacle density on the paper's geometry).
FEATURES: Mapping[str, FeatureSpec] = {s.name: s for s in _SPECS}
#: All registered names, in registry order.
FEATURE_NAMES: tuple[str, ...] = tuple(FEATURES)
#: The paper's Table 1 feature set (on the published code's geometry).
DEFAULT_FEATURES: tuple[str, ...] = ("OSD", "OSD(0)", "OSD(0.5)", "OF", "History", "Energy")
#: Named feature sets: ``"table1"``, the default (the code's geometry, behind Table 1), and
#: ``"paper"``, the same model as the paper's text defines it (pi/2-wide field of view, equal
#: segments, Eq. (4) optical flow).
FEATURE_SETS: Mapping[str, tuple[str, ...]] = {
    "table1": DEFAULT_FEATURES,
    "paper": ("OSD[paper]", "OSD[paper](0)", "OSD[paper](0.5)", "OF(Eq4)", "History", "Energy"),
}
#: Features standardized by subtracting 0.5.
OSD_FAMILY: tuple[str, ...] = tuple(s.name for s in _SPECS if s.standardize == "minus_half")
#: Shift of the OSD family in the published standardization.
OSD_SHIFT: float = 0.5
#: The middle action (|u| < 0.001): straight flight, whose next view Eq. (4) compares with.
STRAIGHT_ACTION: int = N_ACTIONS // 2
_THRESHOLD_OF = dict(zip(("OSD(0)", "OSD(0.1)", "OSD(0.5)"), OSD_THRESHOLDS))  # V_p, p = 0, 0.1, 0.5
_PAPER_THRESHOLD_OF = dict(zip(("OSD[paper](0)", "OSD[paper](0.1)", "OSD[paper](0.5)"), OSD_THRESHOLDS))
_NEEDS_OF = {"OF"}
_NEEDS_NEXT = {"OF(Eq4)"}
_NEEDS_PAPER = {"OSD[paper]", *_PAPER_THRESHOLD_OF, *_NEEDS_NEXT}  # Eq. (4) is on the paper's OSD


def resolve_feature_names(names: Sequence[str] | str | None) -> tuple[str, ...]:
    """Feature names with set names (:data:`FEATURE_SETS`) expanded, in order; not validated.

    ``None`` gives :data:`DEFAULT_FEATURES`; a string is split at commas; each entry is a
    feature name or a set name (``"table1"``, ``"paper"``).
    """
    if names is None:
        return DEFAULT_FEATURES
    if isinstance(names, str):
        names = [names]
    out: list[str] = []
    for entry in names:
        for n in (p.strip() for p in str(entry).split(",")):
            if n:
                out.extend(FEATURE_SETS.get(n, (n,)))
    return tuple(out)


def check_names(names: Sequence[str] | str | None) -> tuple[str, ...]:
    """Validate feature names (set names expanded, :func:`resolve_feature_names`); ``None``
    gives :data:`DEFAULT_FEATURES`.

    Raises
    ------
    InputError
        An unknown or repeated name (the message lists the valid names and the set names).
    """
    names = resolve_feature_names(names)
    bad = [n for n in names if n not in FEATURES]
    if bad:
        raise InputError(f"unknown feature name(s) {bad}; valid names: {', '.join(FEATURE_NAMES)}; "
                         f"feature sets: {', '.join(FEATURE_SETS)}")
    if len(set(names)) != len(names) or not names:
        raise InputError(f"feature names must be distinct and non-empty. Got {list(names)}.")
    return names
