"""The feature library phi(x, u): obstacle density, optical flow, history, energy.

Every feature is a function of a state x = (cell centre, heading-bin centre w, previous
action u_prev) and an action u, evaluated for all 19 actions at once; a feature array has
shape (n_states, 19, n_features) (the layout of :mod:`mothfit.policy`). Definitions follow
the published code (``reference-conventions.md`` section 5); the geometry is in
:mod:`mothfit.visibility`.

=================  =========  ==========================================================
name               symbol     definition (raw range)
=================  =========  ==========================================================
OSD                V(x,u)     covered fraction of visual segment u ([0, 1])
OSD(0)             V_0        [V > 0] ({0, 1})
OSD(0.1)           V_0.1      [V > 0.1] ({0, 1})
OSD(0.5)           V_0.5      [V > 0.5] ({0, 1})
OF                 OF(x,u)    sum_x' P(x'|x,u) ||view(x') - view(x)||_2 ([0, 6])
OF(Eq4)            s(u)       the paper's Eq. (4) ratio on the paper's segments (unbounded)
History            h(u)       |u - u_prev| in action-index units, q = 1 ([0, 18])
Energy(linear)     E_1(u)     mean over segment u of |a| / (pi/2) ([0, 1])
Energy(logistic)   E_2(u)     mean of 2 (1 / (1 + exp(-3|a| / (pi/2))) - 1/2) ([0, 1))
Energy             E(u)       mean of exp(-a^2 / (pi/3)^2) ((0, 1])
OSD[paper]         V(x,u)     covered fraction of equal segment u of the paper's pi/2-wide
                              field of view ([0, 1])
OSD[paper](p)      V_p        [V[paper] > p], p = 0, 0.1, 0.5 ({0, 1})
=================  =========  ==========================================================

The default set is the paper's Table 1 set :data:`DEFAULT_FEATURES` on the published code's
geometry (pi-wide field of view, log-spaced segments); :data:`FEATURE_SETS` names it
``"table1"`` beside ``"paper"``, the same model on the paper's geometry (pi/2-wide field of
view, equal segments). A set name may stand wherever feature names are accepted
(:func:`resolve_feature_names`).

Three entry points share one numba core: :func:`states_features` (any states, e.g. one step
of a simulation; :func:`state_features` for a single one), :func:`sample_features` (the data
samples, each at its trial's fog) and :func:`state_space_table` (every state of a forest).

Standardization (:class:`Standardization`) is the published rule: the OSD family minus
0.5; every other feature z-scored with the mean and the standard deviation (ddof = 1) of its
NONZERO values over all samples and actions (zeros are still transformed).
"""

from __future__ import annotations

import argparse
import sys
from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Mapping, Sequence

import numpy as np
import pandas as pd
from scipy.special import erf

from . import visibility as vis
from ._io import InputError, atomic_path, run_cli, save_figure, write_table
from .grid import FOG_SIM, N_ACTIONS, N_HEADINGS, Grid
from .kernel import MOVE_DX, MOVE_DY, transition_kernel

__all__ = [
    "FeatureSpec",
    "FEATURES",
    "FEATURE_NAMES",
    "DEFAULT_FEATURES",
    "FEATURE_SETS",
    "OSD_FAMILY",
    "STRAIGHT_ACTION",
    "EQ4_EPS",
    "resolve_feature_names",
    "check_names",
    "energy_profiles",
    "states_features",
    "state_features",
    "sample_features",
    "Standardization",
    "StateSpaceTable",
    "state_space_table",
    "main",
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
#: Eq. (4): a density difference V(u+1) - V(u) below this counts as no gradient (s = 0);
#: coverage fractions carry rounding of about 1e-13, so smaller differences are noise.
EQ4_EPS: float = 1e-9
#: Energy(logistic): slope c of 1 / (1 + exp(-c |a|)), c = 3 / (pi/2).
ENERGY_LOGISTIC_SLOPE: float = 3.0 / (np.pi / 2)
#: Energy: width sigma of the Gaussian profile exp(-a^2 / sigma^2), sigma = pi/3.
ENERGY_GAUSS_WIDTH: float = np.pi / 3
_SERIAL_MAX: int = 64
_THRESHOLD_OF = dict(zip(("OSD(0)", "OSD(0.1)", "OSD(0.5)"), vis.OSD_THRESHOLDS))  # V_p, p = 0, 0.1, 0.5
_PAPER_THRESHOLD_OF = dict(zip(("OSD[paper](0)", "OSD[paper](0.1)", "OSD[paper](0.5)"), vis.OSD_THRESHOLDS))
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


# --------------------------------------------------------------------------- energy
def _mean_abs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mean of |x| over [a, b]."""
    return (np.sign(b) * b * b - np.sign(a) * a * a) / 2 / (b - a)


def _mean_logistic(a: np.ndarray, b: np.ndarray, c: float) -> np.ndarray:
    """Mean over [a, b] of 2 (sigmoid(c |x|) - 1/2), from its antiderivative."""
    def H(t):  # antiderivative of sigmoid(c|x|) - 1/2, odd in t
        at = np.abs(t)
        return np.sign(t) * ((np.logaddexp(0.0, c * at) - np.log(2.0)) / c - at / 2)
    return 2 * (H(b) - H(a)) / (b - a)


def _mean_gauss(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """Mean over [a, b] of exp(-x^2 / s^2)."""
    return s * np.sqrt(np.pi) / 2 * (erf(b / s) - erf(a / s)) / (b - a)


@lru_cache(maxsize=1)
def _energy_cached() -> dict[str, np.ndarray]:
    a, b = vis.OSD_EDGES[:-1], vis.OSD_EDGES[1:]
    out = {
        "Energy(linear)": _mean_abs(a, b) / (np.pi / 2),
        "Energy(logistic)": _mean_logistic(a, b, ENERGY_LOGISTIC_SLOPE),
        "Energy": _mean_gauss(a, b, ENERGY_GAUSS_WIDTH),
    }
    for v in out.values():
        v.setflags(write=False)
    return out


def energy_profiles() -> dict[str, np.ndarray]:
    """The three energy features of the 19 actions (exact segment means), name -> (19,).

    They depend on the action only: the mean over OSD segment u (relative angles
    ``OSD_EDGES[u]..OSD_EDGES[u+1]``) of the profiles |a| / (pi/2),
    2 (1 / (1 + exp(-3|a| / (pi/2))) - 1/2) and exp(-a^2 / (pi/3)^2).
    """
    return dict(_energy_cached())


# --------------------------------------------------------------------------- kernel entries
@dataclass(frozen=True)
class _Entries:
    kstart: np.ndarray  # (73,) entries of heading k: kstart[k]:kstart[k+1]
    j: np.ndarray
    d: np.ndarray
    kp: np.ndarray
    p: np.ndarray
    slot: np.ndarray  # index into (pair_d, pair_s)
    pair_d: np.ndarray
    pair_s: np.ndarray


@lru_cache(maxsize=1)
def _entries() -> _Entries:
    """The nonzero entries of the transition kernel, ordered by (k, j, d, k')."""
    P = transition_kernel()
    k, j, d, kp = np.nonzero(P > 0)  # C order: sorted by k, then j, d, k'
    p = np.ascontiguousarray(P[k, j, d, kp])
    kstart = np.searchsorted(k, np.arange(N_HEADINGS + 1)).astype(np.int64)
    s = (kp - k) % N_HEADINGS
    code = d * N_HEADINGS + s
    uniq, slot = np.unique(code, return_inverse=True)
    return _Entries(kstart, j.astype(np.int64), d.astype(np.int64), kp.astype(np.int64), p,
                    slot.astype(np.int64), (uniq // N_HEADINGS).astype(np.int64),
                    (uniq % N_HEADINGS).astype(np.int64))


# --------------------------------------------------------------------------- per-state features
def _int_array(v, n: int, what: str, lo: int, hi: int) -> np.ndarray:
    a = np.asarray(v)
    if a.ndim == 0:
        a = np.full(n, a)
    if a.shape != (n,):
        raise InputError(f"{what} must have shape ({n},). Got {a.shape}.")
    if a.size and not np.issubdtype(a.dtype, np.integer):
        if not np.all(np.isfinite(a)) or not np.all(a == np.round(a)):
            raise InputError(f"{what} must hold integers")
    a = a.astype(np.int64)
    if a.size and (a.min() < lo or a.max() > hi):
        raise InputError(f"{what} must lie in [{lo}, {hi}]. Got values in [{a.min()}, {a.max()}].")
    return a


def _assemble(names, osd, of, osdp, nxt, prev_action) -> np.ndarray:
    """Stack the requested features from the OSD / OF / paper OSD / next paper OSD blocks,
    (n, 19, p)."""
    n = osd.shape[0]
    out = np.empty((n, N_ACTIONS, len(names)))
    energy = _energy_cached()
    actions = np.arange(N_ACTIONS)
    for p, name in enumerate(names):
        if name == "OSD":
            out[:, :, p] = osd
        elif name in _THRESHOLD_OF:
            out[:, :, p] = (osd > _THRESHOLD_OF[name]).astype(float)
        elif name == "OF":
            out[:, :, p] = of
        elif name == "OSD[paper]":
            out[:, :, p] = osdp
        elif name in _PAPER_THRESHOLD_OF:
            out[:, :, p] = (osdp > _PAPER_THRESHOLD_OF[name]).astype(float)
        elif name == "OF(Eq4)":
            out[:, :, p] = _eq4(osdp, nxt)
        elif name == "History":
            h = np.abs(actions[None, :] - prev_action[:, None]).astype(float)
            h[prev_action < 0] = np.nan
            out[:, :, p] = h
        else:
            out[:, :, p] = energy[name][None, :]
    return out


def _eq4(v: np.ndarray, v_next: np.ndarray) -> np.ndarray:
    """Paper Eq. (4) with a first-order difference: s(u) = (V(u) - V'(u)) / (V(u+1) - V(u)).

    ``v`` is the paper OSD (equal segments, ``OSD[paper]``) of the current state, ``v_next``
    its expected value after one straight step; s(19) = s(18) (1-based; the derivative of the last segment is missing). Where
    ``|V(u+1) - V(u)| <= EQ4_EPS`` the density has no gradient and s(u) = 0.
    """
    den = v[:, 1:] - v[:, :-1]
    num = v[:, :-1] - v_next[:, :-1]
    ok = np.abs(den) > EQ4_EPS
    s = np.where(ok, num / np.where(ok, den, 1.0), 0.0)
    return np.concatenate([s, s[:, -1:]], axis=1)


def states_features(
    forest: pd.DataFrame,
    grid: Grid,
    cell_x: np.ndarray,
    cell_y: np.ndarray,
    heading_bin: np.ndarray,
    prev_action: np.ndarray,
    fog: float | np.ndarray = FOG_SIM,
    names: Sequence[str] | None = None,
) -> np.ndarray:
    """Raw features of states for all 19 actions, shape (n, 19, p), float64.

    The state's position is its cell centre and its heading the heading-bin centre
    (section 5). Optical flow's next states are the geometric neighbour cells (their centres
    may lie outside the grid); no wrap-around (use :func:`state_space_table` with
    ``wrap=True`` for the periodic simulations).

    Parameters
    ----------
    forest : DataFrame
        Trees, columns x, y, r (m).
    grid : Grid
        The grid the cell indices refer to.
    cell_x, cell_y, heading_bin : array_like of int, shape (n,)
        0-based cells and heading bins (0..71).
    prev_action : array_like of int, shape (n,)
        Previous actions (0..18); -1 for none (History is then NaN).
    fog : float or array_like of shape (n,)
        Fog distance F (m); 6.6 in simulations, the trial's fog_max for data samples.
    names : sequence of str, optional
        Feature names (:data:`FEATURE_NAMES`); default :data:`DEFAULT_FEATURES`.

    Returns
    -------
    ndarray of shape (n, 19, len(names))
    """
    names = check_names(names)
    cx = np.atleast_1d(np.asarray(cell_x))
    n = cx.shape[0]
    cx = _int_array(cx, n, "cell_x", 0, grid.n_x - 1)
    cy = _int_array(cell_y, n, "cell_y", 0, grid.n_y - 1)
    hk = _int_array(heading_bin, n, "heading_bin", 0, N_HEADINGS - 1)
    prev = _int_array(prev_action, n, "prev_action", -1, N_ACTIONS - 1)
    fog = np.asarray(fog, dtype=float)
    fog = np.full(n, float(fog)) if fog.ndim == 0 else fog
    if fog.shape != (n,) or not np.all(fog > 0):
        raise InputError(f"fog must be > 0 with shape ({n},). Got shape {fog.shape}.")
    want_of = any(nm in _NEEDS_OF for nm in names)
    want_next = any(nm in _NEEDS_NEXT for nm in names)
    want_paper = any(nm in _NEEDS_PAPER for nm in names)
    osd, of, osdp, nxt = _geometry(forest, grid, cx, cy, hk, fog, want_of, want_paper, want_next)
    return _assemble(names, osd, of, osdp, nxt, prev)


def _geometry(forest, grid, cx, cy, hk, fog, want_of, want_paper, want_next):
    idx = vis.TreeIndex.from_forest(forest)
    ent = _entries()
    n = cx.shape[0]
    px = np.asarray(grid.centre_x(cx), dtype=float)
    py = np.asarray(grid.centre_y(cy), dtype=float)
    nbx = np.ascontiguousarray(grid.centre_x(cx[:, None] + MOVE_DX[None, :]), dtype=float)
    nby = np.ascontiguousarray(grid.centre_y(cy[:, None] + MOVE_DY[None, :]), dtype=float)
    a_rows = vis.osd_lower_edges(np.arange(N_HEADINGS))
    a_rows_p = vis.osd_lower_edges(np.arange(N_HEADINGS), vis.PAPER_OSD_EDGES)
    want_paper = bool(want_paper or want_next)
    osd = np.zeros((n, N_ACTIONS))
    of = np.zeros((n, N_ACTIONS))
    osdp = np.zeros((n, N_ACTIONS))
    nxt = np.zeros((n, N_ACTIONS))
    args = (px, py, nbx, nby, np.ascontiguousarray(fog), hk, *idx.args(), a_rows,
            np.ascontiguousarray(vis.OSD_WIDTHS), a_rows_p, np.ascontiguousarray(vis.PAPER_OSD_WIDTHS),
            ent.kstart, ent.j, ent.d, ent.kp, ent.p, STRAIGHT_ACTION, bool(want_of), want_paper,
            bool(want_next), osd, of, osdp, nxt)
    if n > _SERIAL_MAX:  # thread start-up costs more than a few states
        vis.states_kernel(*args)
    elif n:
        vis.states_range(0, n, *args)
    return osd, of, osdp, nxt


def state_features(
    forest: pd.DataFrame,
    grid: Grid,
    cell_x: int,
    cell_y: int,
    heading_bin: int,
    prev_action: int,
    fog: float = FOG_SIM,
    names: Sequence[str] | None = None,
) -> np.ndarray:
    """Raw features of one state for all 19 actions, shape (19, p) (see :func:`states_features`)."""
    return states_features(forest, grid, [cell_x], [cell_y], [heading_bin], [prev_action], fog,
                           names)[0]


def sample_features(
    samples: pd.DataFrame,
    forest: pd.DataFrame,
    names: Sequence[str] | None = None,
    grid: Grid | None = None,
) -> np.ndarray:
    """Raw features of data samples (a :mod:`mothfit.samples` table), shape (n, 19, p).

    Each sample is the state (cell, heading bin, previous action) at its trial's fog
    (column ``fog``). Rows without a previous action (``prev_action == -1``) get NaN for
    History; :func:`mothfit.design.load_design` drops them.

    Raises
    ------
    InputError
        A required column is missing, or ``grid`` is not given.
    """
    if grid is None:
        raise InputError("sample_features needs the grid the samples were quantized on")
    need = ("cell_x", "cell_y", "heading_bin", "prev_action", "fog")
    missing = [c for c in need if c not in samples.columns]
    if missing:
        raise InputError(f"samples lack columns {missing}")
    return states_features(forest, grid, samples["cell_x"].to_numpy(), samples["cell_y"].to_numpy(),
                           samples["heading_bin"].to_numpy(), samples["prev_action"].to_numpy(),
                           samples["fog"].to_numpy(dtype=float), names)


# --------------------------------------------------------------------------- standardization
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
            raise InputError("Standardization: names, shift and scale differ in length")
        for nm, s, c in zip(names, self.shift, self.scale):
            if not (np.isfinite(s) and np.isfinite(c) and c > 0):
                raise InputError(f"Standardization: feature {nm!r} needs a finite shift and a "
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
            raise InputError(f"Standardization.fit: raw has {raw.shape[-1]} features, names {len(names)}")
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
                raise InputError(f"Standardization.fit: feature {nm!r} has {v.size} nonzero values "
                                 "and no spread; cannot z-score it")
            shift.append(float(np.mean(v)))
            scale.append(sd)
        return cls(names, tuple(shift), tuple(scale))

    def apply(self, raw: np.ndarray) -> np.ndarray:
        """Standardize raw features (last axis = ``names``), float64."""
        raw = np.asarray(raw, dtype=float)
        if raw.shape[-1] != len(self.names):
            raise InputError(f"Standardization.apply: raw has {raw.shape[-1]} features; expected "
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


# --------------------------------------------------------------------------- state-space table
@dataclass(frozen=True)
class StateSpaceTable:
    """OSD and OF of every (cell, heading bin, action) of a forest.

    Attributes
    ----------
    osd : ndarray of float32 (or float64), shape (n_x, n_y, n_headings_computed, 19)
        V(x, u). Stored so that ``float64(osd) > p`` equals the float64 ``V > p`` for the
        thresholds p = 0, 0.1, 0.5 (a value is nudged by one ulp where rounding would flip it).
    of : ndarray, same shape
        OF(x, u) (float32 keeps 7 significant digits, far below the scatter of the data).
    headings : ndarray of int64 or None
        The heading bins computed (None = all 72, in order).
    grid : Grid
    fog : float
    wrap : bool
        Optical flow's next states wrap around the grid edges.
    """

    osd: np.ndarray = field(repr=False)
    of: np.ndarray = field(repr=False)
    headings: np.ndarray | None
    grid: Grid
    fog: float
    wrap: bool = True

    def heading_index(self, heading_bin: np.ndarray) -> np.ndarray:
        """Position of heading bins in the table's heading axis (InputError if not computed)."""
        k = np.asarray(heading_bin, dtype=np.int64)
        if self.headings is None:
            if k.size and (k.min() < 0 or k.max() >= N_HEADINGS):
                raise InputError(f"heading_bin must lie in [0, 71]. Got [{k.min()}, {k.max()}].")
            return k
        lut = np.full(N_HEADINGS, -1, dtype=np.int64)
        lut[self.headings] = np.arange(self.headings.size)
        bad = (k < 0) | (k >= N_HEADINGS)
        h = np.where(bad, -1, lut[np.clip(k, 0, N_HEADINGS - 1)])
        if (h < 0).any():
            raise InputError(f"heading bin(s) {np.unique(k[h < 0])[:5].tolist()} not in the table "
                             f"(computed: {self.headings.tolist()})")
        return h

    def features(self, names: Sequence[str] | None, cell_x: np.ndarray, cell_y: np.ndarray,
                 heading_bin: np.ndarray, prev_action: np.ndarray) -> np.ndarray:
        """Raw features (n, 19, p) float64 of states read from the table.

        OSD(0)/OSD(0.1)/OSD(0.5) threshold the stored OSD, History = |u - u_prev|, the energy
        profiles depend on the action only. OF(Eq4) and the paper-geometry OSD features
        (``OSD[paper]...``) are not tabulated (use :func:`states_features`).
        """
        names = check_names(names)
        untab = [nm for nm in names if nm in _NEEDS_PAPER]
        if untab:
            raise InputError(f"{', '.join(untab)} not available from the state-space table "
                             "(it holds the code's OSD and OF); use states_features")
        cx = np.asarray(cell_x, dtype=np.int64).ravel()
        n = cx.size
        cx = _int_array(cx, n, "cell_x", 0, self.grid.n_x - 1)
        cy = _int_array(np.ravel(cell_y), n, "cell_y", 0, self.grid.n_y - 1)
        h = self.heading_index(np.ravel(heading_bin))
        prev = _int_array(np.ravel(prev_action), n, "prev_action", -1, N_ACTIONS - 1)
        osd = self.osd[cx, cy, h].astype(np.float64)
        of = self.of[cx, cy, h].astype(np.float64) if "OF" in names else None
        return _assemble(names, osd, of, None, None, prev)

    @property
    def nbytes(self) -> int:
        return int(self.osd.nbytes + self.of.nbytes)


def state_space_table(
    forest: pd.DataFrame,
    grid: Grid,
    fog: float = FOG_SIM,
    headings: Sequence[int] | None = None,
    wrap: bool = True,
    *,
    dtype=np.float32,
) -> StateSpaceTable:
    """OSD and OF of every cell, heading bin and action of a forest.

    Two numba passes: (1) per cell, the union of seen intervals, its 72 absolute 5-degree
    bin coverages and the OSD of every heading (the union depends on the cell only; the
    heading shifts the segments); (2) per cell, the squared view distances to the four
    neighbours for every heading shift the kernel uses (each neighbour view is shared by all
    headings and actions), then OF = sum P(x'|x,u) ||view(x') - view(x)|| (section 5).

    Parameters
    ----------
    forest : DataFrame
        Trees (x, y, r). For a periodic artificial forest pass the replicated trees.
    grid : Grid
    fog : float
        Fog distance F (m), 6.6 for simulations.
    headings : sequence of int, optional
        Heading bins to compute (default all 72).
    wrap : bool
        Next states of optical flow wrap around the grid edges (periodic simulations);
        otherwise they are the geometric neighbours, off-grid at the border.
    dtype : {numpy.float32, numpy.float64}
        Storage precision; float64 gives the values of :func:`states_features` bit for bit.

    Returns
    -------
    StateSpaceTable
    """
    dtype = np.dtype(dtype)
    if dtype not in (np.dtype(np.float32), np.dtype(np.float64)):
        raise InputError(f"The 'dtype' parameter of state_space_table must be float32 or float64. Got {dtype}.")
    if not (np.isfinite(fog) and fog > 0):
        raise InputError(f"The 'fog' parameter of state_space_table must be a float > 0. Got {fog!r} instead.")
    if headings is None:
        hk = np.arange(N_HEADINGS, dtype=np.int64)
    else:
        hk = np.asarray(headings, dtype=np.int64).ravel()
        if hk.size == 0 or hk.min() < 0 or hk.max() >= N_HEADINGS or np.unique(hk).size != hk.size:
            raise InputError(f"The 'headings' parameter of state_space_table must hold distinct bins "
                             f"in 0..71. Got {list(headings)}.")
    idx = vis.TreeIndex.from_forest(forest)
    ent = _entries()
    off = 0 if wrap else 1
    nx, ny = grid.n_x, grid.n_y
    cx = np.asarray(grid.centre_x(np.arange(-off, nx + off)), dtype=float)
    cy = np.asarray(grid.centre_y(np.arange(-off, ny + off)), dtype=float)
    circle = np.empty((cx.size, cy.size, vis.N_CIRCLE_BINS))
    osd = np.empty((nx, ny, hk.size, N_ACTIONS), dtype=dtype)
    nudge = dtype == np.dtype(np.float32)
    vis.table_circle_osd(cx, cy, off, nx, ny, float(fog), *idx.args(), vis.osd_lower_edges(hk),
                         np.ascontiguousarray(vis.OSD_WIDTHS), nudge, circle, osd)
    # kernel entries of the selected headings, grouped by (heading, action) in the order
    # states_range adds them
    sel = [np.arange(ent.kstart[k], ent.kstart[k + 1]) for k in hk]
    take = np.concatenate(sel)
    h_of = np.repeat(np.arange(hk.size), [t.size for t in sel])
    group = h_of * N_ACTIONS + ent.j[take]  # non-decreasing: entries are sorted by (k, j)
    jstart = np.searchsorted(group, np.arange(hk.size * N_ACTIONS + 1)).astype(np.int64)
    of = np.empty_like(osd)
    vis.table_of(circle, off, nx, ny, bool(wrap), ent.pair_d, ent.pair_s, hk, jstart,
                 ent.slot[take], ent.p[take], nudge, of)
    del circle
    return StateSpaceTable(osd, of, None if headings is None else hk, grid, float(fog), bool(wrap))


# --------------------------------------------------------------------------- audit CLI
def audit_table(raw: np.ndarray, y: np.ndarray, names: Sequence[str],
                standardization: Standardization | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per-feature audit of raw features (n, 19, p) with chosen actions y (n,).

    Returns
    -------
    (table, correlation) : DataFrames
        ``table``: one row per feature with its symbol, raw min / max, mean, std, share of
        zeros, mean at the chosen action, the correlation over all (sample, action) pairs
        of the feature with the indicator "this action was chosen", and the
        standardization's shift and scale; ``correlation``: the features' correlation
        matrix over all (sample, action) pairs.
    """
    n, m, p = raw.shape
    flat = raw.reshape(n * m, p)
    chosen = np.zeros((n, m))
    chosen[np.arange(n), y] = 1.0
    chosen = chosen.ravel()
    rows = []
    for i, name in enumerate(names):
        v = flat[:, i]
        ok = np.isfinite(v)
        sd = v[ok].std()
        corr = float(np.corrcoef(v[ok], chosen[ok])[0, 1]) if sd > 0 else float("nan")
        rows.append({
            "feature": name, "symbol": FEATURES[name].symbol,
            "min": float(v[ok].min()), "max": float(v[ok].max()),
            "mean": float(v[ok].mean()), "std": float(sd), "share_zero": float((v[ok] == 0).mean()),
            "mean_at_chosen": float(raw[np.arange(n), y, i].mean()),
            "corr_with_chosen": corr,
            "shift": standardization.shift[i] if standardization else float("nan"),
            "scale": standardization.scale[i] if standardization else float("nan"),
        })
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.corrcoef(flat[np.isfinite(flat).all(axis=1)], rowvar=False)
    corr = pd.DataFrame(np.atleast_2d(c), index=list(names), columns=list(names))
    return pd.DataFrame(rows), corr


def _audit_figures(raw: np.ndarray, y: np.ndarray, names: Sequence[str], out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    p = len(names)
    ncol = min(p, 4)
    nrow = int(np.ceil(p / ncol))
    paths = []
    fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 2.6 * nrow), squeeze=False)
    for i, name in enumerate(names):
        ax = axes.flat[i]
        v = raw[..., i].ravel()
        v = v[np.isfinite(v)]
        if name == "OF(Eq4)":  # heavy tails: show the central 98 %
            lo, hi = np.percentile(v, [1, 99])
            v = v[(v >= lo) & (v <= hi)]
        ax.hist(v, bins=50, color="0.35")
        ax.set_yscale("log")
        ax.set_title(name, fontsize=9)
    for ax in list(axes.flat)[p:]:
        ax.set_visible(False)
    fig.suptitle("Raw feature values over all (sample, action) pairs", fontsize=10)
    fig.tight_layout()
    paths.append(save_figure(fig, out_dir / "features_distribution.png", dpi=110))

    fig, axes = plt.subplots(nrow, ncol, figsize=(3.2 * ncol, 2.6 * nrow), squeeze=False)
    a = np.arange(N_ACTIONS)
    for i, name in enumerate(names):
        ax = axes.flat[i]
        v = raw[..., i]
        if name == "OF(Eq4)":
            ax.plot(a, np.nanmedian(v, axis=0), "k.-", label="median over samples")
        else:
            ax.plot(a, np.nanmean(v, axis=0), "k.-", label="mean over samples")
        ax.set_title(name, fontsize=9)
        ax.set_xticks([0, 9, 18])
        ax.set_xlabel("action", fontsize=8)
    for ax in list(axes.flat)[p:]:
        ax.set_visible(False)
    axes.flat[0].legend(fontsize=7)
    fig.suptitle("Feature over the 19 actions (0 = hardest negative turn)", fontsize=10)
    fig.tight_layout()
    paths.append(save_figure(fig, out_dir / "features_by_action.png", dpi=110))
    return paths


def long_table(raw: np.ndarray, sample: np.ndarray, names: Sequence[str]) -> pd.DataFrame:
    """One row per (sample, action): columns ``sample``, ``action`` and one per feature."""
    n = raw.shape[0]
    cols = {"sample": np.repeat(np.asarray(sample, dtype=np.int64), N_ACTIONS),
            "action": np.tile(np.arange(N_ACTIONS, dtype=np.int64), n)}
    for i, name in enumerate(names):
        cols[name] = raw[..., i].ravel()
    return pd.DataFrame(cols)


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mothfit.features --data DIR (--audit OUTDIR | --out FILE)``."""
    ap = argparse.ArgumentParser(
        prog="python -m mothfit.features",
        description="Audit the features of a data set, or write the raw features of its samples.")
    ap.add_argument("--data", type=Path, default=None,
                    help="data folder with forest.mat and moth-N-speed-2.mat "
                         "(default: the embedded synthetic data set)")
    ap.add_argument("--audit", type=Path, default=None, metavar="OUTDIR",
                    help="write features_audit.csv, features_correlation.csv and two figures here")
    ap.add_argument("--out", type=Path, default=None, metavar="FILE",
                    help="write the raw features, one row per (sample, action), .csv or .parquet")
    ap.add_argument("--features", default=",".join(FEATURE_NAMES),
                    help="comma-separated feature names or set names (table1, paper); "
                         "default: all registered")
    ap.add_argument("--per-trial", action="store_true",
                    help="do not chain samples across trial boundaries")
    args = ap.parse_args(argv)
    if args.audit is None and args.out is None:
        raise InputError("give --audit OUTDIR and/or --out FILE")
    if args.out is not None and args.out.suffix.lower() not in (".csv", ".parquet"):
        raise InputError(f"--out {args.out}: expected a .csv or .parquet file name")
    if args.audit is not None and args.audit.exists() and not args.audit.is_dir():
        raise InputError(f"--audit {args.audit}: not a folder")
    names = check_names(args.features)
    from .design import load_design

    d = load_design(args.data, names, cross_trials=not args.per_trial)
    print(f"data: {d.data_dir}")
    print(f"samples with features: {d.n_samples} (of {d.n_samples_total}; sample 0 has no previous action)")
    if args.out is not None:
        write_table(long_table(d.raw, d.samples["sample"].to_numpy(), names), args.out)
        print(f"written: {args.out} ({d.n_samples * N_ACTIONS} rows)")
    if args.audit is not None:
        args.audit.mkdir(parents=True, exist_ok=True)
        table, corr = audit_table(d.raw, d.y, names, d.standardization)
        write_table(table, args.audit / "features_audit.csv")
        with atomic_path(args.audit / "features_correlation.csv") as tmp:
            corr.to_csv(tmp, float_format="%.4f")
        figs = _audit_figures(d.raw, d.y, names, args.audit)
        with pd.option_context("display.width", 160, "display.max_columns", 20):
            print(table.drop(columns=["symbol"]).to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        print(f"written: {args.audit / 'features_audit.csv'}, {args.audit / 'features_correlation.csv'}, "
              + ", ".join(str(f) for f in figs))
    return 0


if __name__ == "__main__":
    sys.exit(run_cli(main))
