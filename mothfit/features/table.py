"""The state-space table: OSD and OF of every cell, heading bin and action of a forest,
computed in two compiled passes, with its memory checked first.

The evaluation and the refinement of a policy read their features from this table
(:meth:`StateSpaceTable.features`); :func:`table_nbytes` is what :func:`state_space_table`
allocates at its peak, checked against the memory (``max_memory``) before anything is
allocated.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Sequence

import numpy as np
import pandas as pd

from ..core.errors import InputError
from ..core.memory import check_memory
from ..mdp.grid import FOG_SIM, N_ACTIONS, N_HEADINGS, Grid
from . import visibility as vis
from . import visibility_kernels as vk
from .assembly import _assemble, _entries, _int_array
from .registry import _NEEDS_PAPER, check_names

__all__ = ["StateSpaceTable", "table_nbytes", "state_space_table"]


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
                raise InputError(f"heading bins must lie in [0, 71]. Got [{k.min()}, {k.max()}].")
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
                             "(it holds the code's OSD and OF); compute them from the trees")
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


def table_nbytes(grid, n_headings: int = N_HEADINGS, dtype=np.float32, wrap: bool = True) -> int:
    """Bytes that state_space_table allocates at its peak: osd and of (n_x, n_y, n_headings, 19)
    of dtype, plus the float64 circle intermediate (n_x + 2*off, n_y + 2*off, N_CIRCLE_BINS).

    ``off`` is 0 with ``wrap`` and 1 without (the border of cells whose views the geometric
    neighbours of the edge cells need). The index arrays of the kernel entries (a few hundred
    kB at most) are left out.
    """
    off = 0 if wrap else 1
    table = int(grid.n_x) * int(grid.n_y) * int(n_headings) * N_ACTIONS * np.dtype(dtype).itemsize
    circle = ((int(grid.n_x) + 2 * off) * (int(grid.n_y) + 2 * off) * vis.N_CIRCLE_BINS
              * np.dtype(np.float64).itemsize)
    return 2 * table + circle


def state_space_table(
    forest: pd.DataFrame,
    grid: Grid,
    fog: float = FOG_SIM,
    headings: Sequence[int] | None = None,
    wrap: bool = True,
    *,
    dtype=np.float32,
    max_memory: int | str | None = None,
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
    max_memory : int or str, optional
        Largest allocation allowed, bytes or a size such as ``"4GB"`` (default: the memory
        available now); checked against :func:`table_nbytes` before anything is allocated.

    Returns
    -------
    StateSpaceTable

    Raises
    ------
    InputError
        A bad parameter, or the table would need more than ``max_memory``.
    """
    dtype = np.dtype(dtype)
    if dtype not in (np.dtype(np.float32), np.dtype(np.float64)):
        raise InputError(f"the state-space table's dtype must be float32 or float64. Got {dtype}.")
    if not (np.isfinite(fog) and fog > 0):
        raise InputError(f"the fog distance must be a float > 0. Got {fog!r} instead.")
    if headings is None:
        hk = np.arange(N_HEADINGS, dtype=np.int64)
    else:
        hk = np.asarray(headings, dtype=np.int64).ravel()
        if hk.size == 0 or hk.min() < 0 or hk.max() >= N_HEADINGS or np.unique(hk).size != hk.size:
            raise InputError(f"the table's headings must be distinct bins in 0..71. Got {list(headings)}.")
    check_memory(table_nbytes(grid, hk.size, dtype, wrap),
                 what=f"the state-space table ({grid.n_x} x {grid.n_y} cells, {hk.size} headings)",
                 hint="compute fewer headings (headings=...) or a smaller forest", max_memory=max_memory)
    idx = vis.TreeIndex.from_forest(forest)
    ent = _entries()
    off = 0 if wrap else 1
    nx, ny = grid.n_x, grid.n_y
    cx = np.asarray(grid.centre_x(np.arange(-off, nx + off)), dtype=float)
    cy = np.asarray(grid.centre_y(np.arange(-off, ny + off)), dtype=float)
    circle = np.empty((cx.size, cy.size, vis.N_CIRCLE_BINS))
    osd = np.empty((nx, ny, hk.size, N_ACTIONS), dtype=dtype)
    nudge = dtype == np.dtype(np.float32)
    vk.table_circle_osd(cx, cy, off, nx, ny, float(fog), *idx.args(), vis.osd_lower_edges(hk),
                        np.ascontiguousarray(vis.OSD_WIDTHS), nudge, circle, osd)
    # kernel entries of the selected headings, grouped by (heading, action) in the order
    # states_range adds them
    sel = [np.arange(ent.kstart[k], ent.kstart[k + 1]) for k in hk]
    take = np.concatenate(sel)
    h_of = np.repeat(np.arange(hk.size), [t.size for t in sel])
    group = h_of * N_ACTIONS + ent.j[take]  # non-decreasing: entries are sorted by (k, j)
    jstart = np.searchsorted(group, np.arange(hk.size * N_ACTIONS + 1)).astype(np.int64)
    of = np.empty_like(osd)
    vk.table_of(circle, off, nx, ny, bool(wrap), ent.pair_d, ent.pair_s, hk, jstart,
                ent.slot[take], ent.p[take], nudge, of)
    del circle
    return StateSpaceTable(osd, of, None if headings is None else hk, grid, float(fog), bool(wrap))
