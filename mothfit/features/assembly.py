"""Assembly of the raw features phi(x, u) of any states: the numba core called per state,
its blocks stacked into the (n, 19, p) array.

:func:`states_features` (any states, e.g. one step of a simulation; :func:`state_features`
for a single one) and :func:`sample_features` (the data samples, each at its trial's fog)
run the batched kernel of :mod:`mothfit.features.visibility_kernels` for the geometry blocks the
requested names need (the code's OSD, OF, the paper's OSD, its expected value after one
straight step) and stack the features from them (:func:`_assemble`, shared with the
state-space table); :func:`_eq4` is the paper's Eq. (4). ``_entries`` lists the nonzero
entries of the transition kernel in the order the kernels add them.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache
from typing import Sequence

import numpy as np
import pandas as pd

from ..core.errors import InputError
from ..mdp.grid import FOG_SIM, N_ACTIONS, N_HEADINGS, Grid
from ..mdp.kernel import MOVE_DX, MOVE_DY, transition_kernel
from . import visibility as vis
from . import visibility_kernels as vk
from .energy import _energy_cached
from .registry import (
    _NEEDS_NEXT,
    _NEEDS_OF,
    _NEEDS_PAPER,
    _PAPER_THRESHOLD_OF,
    _THRESHOLD_OF,
    STRAIGHT_ACTION,
    check_names,
)

__all__ = ["EQ4_EPS", "states_features", "state_features", "sample_features"]

#: Eq. (4): a density difference V(u+1) - V(u) below this counts as no gradient (s = 0);
#: coverage fractions carry rounding of about 1e-13, so smaller differences are noise.
EQ4_EPS: float = 1e-9
#: Up to this many states run serially (thread start-up costs more than a few states).
_SERIAL_MAX: int = 64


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
    its expected value after one straight step; s(19) = s(18) (1-based; the derivative of the
    last segment is missing). Where ``|V(u+1) - V(u)| <= EQ4_EPS`` the density has no
    gradient and s(u) = 0.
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
        vk.states_kernel(*args)
    elif n:
        vk.states_range(0, n, *args)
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
    History; :func:`mothfit.fit.design.load_design` drops them.

    Raises
    ------
    InputError
        A required column is missing, or ``grid`` is not given.
    """
    if grid is None:
        raise InputError("the samples' features need the grid the samples were quantized on (grid=)")
    need = ("cell_x", "cell_y", "heading_bin", "prev_action", "fog")
    missing = [c for c in need if c not in samples.columns]
    if missing:
        raise InputError(f"samples lack columns {missing}")
    return states_features(forest, grid, samples["cell_x"].to_numpy(), samples["cell_y"].to_numpy(),
                           samples["heading_bin"].to_numpy(), samples["prev_action"].to_numpy(),
                           samples["fog"].to_numpy(dtype=float), names)
