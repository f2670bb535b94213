"""Visibility geometry: which trees a state sees and how much of the view they cover.

For a state x = (cell centre p, heading-bin centre w) and a fog distance F (paper, "Obstacle
spatial density"; ``reference-conventions.md`` section 5):

* a tree (centre c, radius r) at distance d = |c - p| is *seen* when d < F, d < r / sin(dw / 20)
  (the angular-resolution rule, dw = 5 degrees: trees subtending under 2 x 0.25 degrees are
  dropped) and its angular interval ``[b - asin(r / d), b + asin(r / d)]`` (b = bearing)
  meets the field of view ``[w - pi/2, w + pi/2]`` (the code's field of view is pi wide;
  the paper says pi/2, the paper OSD below);
* the seen intervals are merged into their union;
* if some tree with d < F has d <= r the point is *inside a tree* and everything is fully
  covered (coverage 1). The published code returns segment widths times 36/pi there (a quirk,
  not a coverage fraction); we return 1, see ``docs/features.md``.

Two coverages are built on the union:

* OSD ``V(x, u)`` (Eq. 3 context): the covered fraction of visual segment u, the segments
  being ``[w + e_j, w + e_{j+1}]`` with the 20 log-spaced boundaries :data:`OSD_EDGES`
  (the paper says equal segments; the code's are log-spaced);
* the *view*: the covered fraction of 36 equal 5-degree bins spanning the field of view,
  used by the optical-flow feature;
* the paper's OSD (``OSD[paper]`` features): the covered fraction of 2m + 1 = 19 EQUAL
  segments spanning the paper's pi/2-wide field of view ``[w - pi/4, w + pi/4]``
  (:data:`PAPER_OSD_EDGES`). The union is the same: restricting it to the narrower field of
  view is measuring coverage only inside these segments.

Structure used for speed (all exact): the union depends on the cell only, not the heading,
so it is built once per cell on the absolute circle [0, 2 pi). Because heading centres are
multiples of 5 degrees, the view of heading bin k is the window ``C[k - 18 .. k + 17]``
(mod 72) of the cell's 72 absolute 5-degree bin coverages ``C`` (:func:`_circle_bins`).
The field-of-view test needs no separate step: an interval outside the field of view
covers nothing in it. The interval core below is numba-compiled (``cache=True``); the batched
kernels that run it over many states or a whole forest (the data samples, the 26-million-state
table) and the view distances of optical flow are in :mod:`mothfit.features.visibility_kernels`, which
imports this module (never the reverse).
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
import pandas as pd

from ..core.errors import InputError
from ..core.numbers import log_spaced
from ..core.reporting import announce_compiling

announce_compiling()  # one line on stderr when the kernels below compile (once per install)

__all__ = [
    "FOV_HALF",
    "DW",
    "RESOLUTION_ANGLE",
    "OSD_HALF_EDGES",
    "OSD_EDGES",
    "OSD_WIDTHS",
    "PAPER_M",
    "PAPER_FOV",
    "PAPER_FOV_HALF",
    "PAPER_OSD_EDGES",
    "PAPER_OSD_WIDTHS",
    "N_VIEW_BINS",
    "VIEW_BIN",
    "N_CIRCLE_BINS",
    "TreeIndex",
    "osd_lower_edges",
    "visibility",
]

TWO_PI: float = 2.0 * np.pi
#: Half width of the field of view (rad): the code's field of view [w - pi/2, w + pi/2]
#: is pi wide (the paper says pi/2 in total: :data:`PAPER_FOV`, the ``OSD[paper]`` features).
FOV_HALF: float = np.pi / 2
#: dw, the heading-bin width (5 degrees) behind the angular-resolution rule.
DW: float = np.deg2rad(5.0)
#: dw / 20 = 0.25 degrees: a tree is seen only if d < r / sin(dw / 20).
RESOLUTION_ANGLE: float = DW / 20.0
_SIN_RES: float = float(np.sin(RESOLUTION_ANGLE))
#: h = logspace(log10(0.001), log10(pi/2), 10): half of the OSD segment boundaries (rad).
OSD_HALF_EDGES: np.ndarray = log_spaced(0.001, np.pi / 2, 10)  # the same bits on every CPU
#: The 20 OSD segment boundaries vr0 = sort([-h, h]) relative to the heading (rad); segment j
#: ``[vr0[j], vr0[j+1]]`` belongs to action j (action 0 turns hardest toward negative angles).
OSD_EDGES: np.ndarray = np.sort(np.concatenate([-OSD_HALF_EDGES, OSD_HALF_EDGES]))
#: Widths of the 19 OSD segments (rad).
OSD_WIDTHS: np.ndarray = np.diff(OSD_EDGES)
#: Number of equal bins of the view (5 degrees each over the pi-wide field of view).
N_VIEW_BINS: int = 36
#: Width of one view bin (rad): 5 degrees.
VIEW_BIN: float = DW
#: Number of 5-degree bins of the full circle (the cell's absolute coverage array C).
N_CIRCLE_BINS: int = 72
#: m of the paper: the field of view is divided into 2m + 1 = 19 segments, one per action.
PAPER_M: int = 9
#: The paper's field of view: "the entire field of view has a range of pi/2" (rad).
PAPER_FOV: float = np.pi / 2
#: Half of it: the paper's field of view is [w - pi/4, w + pi/4].
PAPER_FOV_HALF: float = PAPER_FOV / 2
#: The 2m + 2 = 20 boundaries of the paper's 2m + 1 EQUAL segments relative to the heading
#: (rad), -pi/4 .. pi/4 in steps of (pi/2) / 19; segment j belongs to action j (action 0 turns
#: hardest toward negative angles), as the code's segments.
PAPER_OSD_EDGES: np.ndarray = np.linspace(-PAPER_FOV_HALF, PAPER_FOV_HALF, 2 * PAPER_M + 2)
#: Widths of the paper's 19 segments (rad), all (pi/2) / 19 up to rounding.
PAPER_OSD_WIDTHS: np.ndarray = np.diff(PAPER_OSD_EDGES)
#: OSD thresholds p of the filtered features V_p = [V > p] (float32 storage keeps these exact,
#: :func:`mothfit.features.visibility_kernels._store32`).
OSD_THRESHOLDS: tuple[float, ...] = (0.0, 0.1, 0.5)
for _a in (OSD_HALF_EDGES, OSD_EDGES, OSD_WIDTHS, PAPER_OSD_EDGES, PAPER_OSD_WIDTHS):
    _a.setflags(write=False)


def osd_lower_edges(headings: np.ndarray, edges: np.ndarray = OSD_EDGES) -> np.ndarray:
    """Absolute lower edges ``(5k deg + edges[j]) mod 2 pi`` of 19 segments, shape (n, 19).

    ``edges`` are the 20 relative boundaries: :data:`OSD_EDGES` (the code's, default) or
    :data:`PAPER_OSD_EDGES`. Computed once in numpy so the sample and the table paths use
    bit-identical angles.
    """
    w = np.deg2rad(5.0 * np.asarray(headings, dtype=float))
    a = w[:, None] + np.asarray(edges, dtype=float)[None, :-1]
    return a - TWO_PI * np.floor(a / TWO_PI)


# --------------------------------------------------------------------------- tree index
@dataclass(frozen=True)
class TreeIndex:
    """Trees bucketed on a square lattice (CSR layout) for fast range queries.

    Attributes
    ----------
    x, y, r : ndarray of float64
        Tree centres and radii (m), ordered by bucket.
    start : ndarray of int64, shape (nbx * nby + 1,)
        Trees of bucket ``b = bx * nby + by`` are ``start[b]:start[b + 1]``.
    x0, y0, size : float
        Lower-left corner of bucket (0, 0) and the bucket side (m).
    nbx, nby : int
        Buckets per axis.
    reach : float
        ``max(r) / sin(dw / 20)``: no tree farther than this is ever seen.
    """

    x: np.ndarray
    y: np.ndarray
    r: np.ndarray
    start: np.ndarray
    x0: float
    y0: float
    size: float
    nbx: int
    nby: int
    reach: float

    @classmethod
    def from_forest(cls, forest: pd.DataFrame, size: float = 2.0) -> "TreeIndex":
        """Index a forest frame with columns ``x``, ``y``, ``r`` (m).

        Raises
        ------
        InputError
            A column is missing, a value is not finite or a radius is not positive.
        """
        x, y, r = _forest_columns(forest)
        if x.size == 0:
            return cls(x, y, r, np.zeros(2, np.int64), 0.0, 0.0, float(size), 1, 1, 0.0)
        x0, y0 = float(x.min()), float(y.min())
        nbx = int(np.floor((x.max() - x0) / size)) + 1
        nby = int(np.floor((y.max() - y0) / size)) + 1
        bx = np.minimum(np.floor((x - x0) / size).astype(np.int64), nbx - 1)
        by = np.minimum(np.floor((y - y0) / size).astype(np.int64), nby - 1)
        b = bx * nby + by
        order = np.argsort(b, kind="stable")
        start = np.zeros(nbx * nby + 1, dtype=np.int64)
        np.cumsum(np.bincount(b, minlength=nbx * nby), out=start[1:])
        return cls(x[order].copy(), y[order].copy(), r[order].copy(), start, x0, y0, float(size),
                   nbx, nby, float(r.max() / _SIN_RES))

    def args(self) -> tuple:
        """The fields in the order the numba kernels take them."""
        return (self.x, self.y, self.r, self.start, self.x0, self.y0, self.size, self.nbx,
                self.nby, self.reach)


def _forest_columns(forest: pd.DataFrame) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    if not isinstance(forest, pd.DataFrame):
        raise InputError(f"forest must be a DataFrame with columns x, y, r. Got {type(forest).__name__}.")
    missing = [c for c in ("x", "y", "r") if c not in forest.columns]
    if missing:
        raise InputError(f"forest frame lacks columns {missing} (has {list(forest.columns)})")
    cols = tuple(np.ascontiguousarray(forest[c].to_numpy(dtype=np.float64)) for c in ("x", "y", "r"))
    for name, v in zip("xyr", cols):
        if not np.isfinite(v).all():
            raise InputError(f"forest.{name} holds non-finite values")
    if (cols[2] <= 0).any():
        raise InputError(f"forest.r must be > 0 (found {cols[2].min()})")
    return cols


# --------------------------------------------------------------------------- numba core
@nb.njit(cache=True)
def _arcs(px, py, fog, tx, ty, tr, start, x0, y0, size, nbx, nby, reach, lo, hi, tlo, thi):
    """Union of the seen tree intervals at (px, py) on the circle [0, 2 pi).

    Writes the disjoint sorted arcs into ``lo``/``hi`` and returns their number, or -1 when
    the point is inside a tree (some tree with d < fog has d <= r).
    """
    rad = min(fog, reach)
    ix0 = max(int(np.floor((px - rad - x0) / size)), 0)
    ix1 = min(int(np.floor((px + rad - x0) / size)), nbx - 1)
    iy0 = max(int(np.floor((py - rad - y0) / size)), 0)
    iy1 = min(int(np.floor((py + rad - y0) / size)), nby - 1)
    n = 0
    inside = False
    for bx in range(ix0, ix1 + 1):
        for by in range(iy0, iy1 + 1):
            b = bx * nby + by
            for t in range(start[b], start[b + 1]):
                dx = tx[t] - px
                dy = ty[t] - py
                d = np.sqrt(dx * dx + dy * dy)
                if not d < fog:
                    continue
                r = tr[t]
                if d <= r:
                    inside = True
                    continue
                if not d < r / _SIN_RES:
                    continue
                half = np.arcsin(r / d)
                a = np.arctan2(dy, dx) - half
                a = a - TWO_PI * np.floor(a / TWO_PI)
                e = a + 2.0 * half
                if e > TWO_PI:
                    tlo[n] = a
                    thi[n] = TWO_PI
                    n += 1
                    tlo[n] = 0.0
                    thi[n] = e - TWO_PI
                    n += 1
                else:
                    tlo[n] = a
                    thi[n] = e
                    n += 1
    if inside:
        return -1
    if n == 0:
        return 0
    order = np.argsort(tlo[:n])
    m = 0
    cur_lo = tlo[order[0]]
    cur_hi = thi[order[0]]
    for q in range(1, n):
        i = order[q]
        if tlo[i] <= cur_hi:
            if thi[i] > cur_hi:
                cur_hi = thi[i]
        else:
            lo[m] = cur_lo
            hi[m] = cur_hi
            m += 1
            cur_lo = tlo[i]
            cur_hi = thi[i]
    lo[m] = cur_lo
    hi[m] = cur_hi
    return m + 1


@nb.njit(cache=True)
def _first_after(hi, n, a):
    """Index of the first arc ending after a (the arcs are disjoint, so hi is sorted)."""
    left = 0
    right = n
    while left < right:
        mid = (left + right) // 2
        if hi[mid] <= a:
            left = mid + 1
        else:
            right = mid
    return left


@nb.njit(cache=True)
def _part(lo, hi, n, a, b):
    """Measure of [a, b] (0 <= a <= b <= 2 pi) covered by the first n sorted disjoint arcs;
    -1.0 when one arc covers all of [a, b]."""
    i = _first_after(hi, n, a)
    if i < n and lo[i] <= a and hi[i] >= b:
        return -1.0
    s = 0.0
    while i < n and lo[i] < b:
        top = hi[i] if hi[i] < b else b
        bot = lo[i] if lo[i] > a else a
        if top > bot:
            s += top - bot
        i += 1
    return s


@nb.njit(cache=True)
def _coverage(lo, hi, n, a, width):
    """Covered fraction of the interval [a, a + width] (0 <= a < 2 pi, width <= pi).

    Exactly 1 when the union covers the whole interval (no rounding from the angles).
    """
    b = a + width
    if b > TWO_PI:
        s1 = _part(lo, hi, n, a, TWO_PI)
        s2 = _part(lo, hi, n, 0.0, b - TWO_PI)
        if s1 < 0.0 and s2 < 0.0:
            return 1.0
        s = (TWO_PI - a if s1 < 0.0 else s1) + (b - TWO_PI if s2 < 0.0 else s2)
    else:
        s = _part(lo, hi, n, a, b)
        if s < 0.0:
            return 1.0
    v = s / width
    return 1.0 if v > 1.0 else v


@nb.njit(cache=True)
def _circle_bins(lo, hi, n, out):
    """Coverage of the 72 absolute 5-degree bins [5m, 5m + 5) degrees, m = 0..71."""
    for m in range(N_CIRCLE_BINS):
        out[m] = 0.0
    if n < 0:
        for m in range(N_CIRCLE_BINS):
            out[m] = 1.0
        return
    for i in range(n):
        m0 = int(lo[i] / VIEW_BIN)
        m1 = int(hi[i] / VIEW_BIN)
        if m0 > N_CIRCLE_BINS - 1:
            m0 = N_CIRCLE_BINS - 1
        if m1 > N_CIRCLE_BINS - 1:
            m1 = N_CIRCLE_BINS - 1
        if m0 == m1:
            out[m0] += hi[i] - lo[i]
        else:
            out[m0] += (m0 + 1) * VIEW_BIN - lo[i]
            for m in range(m0 + 1, m1):
                out[m] += VIEW_BIN
            out[m1] += hi[i] - m1 * VIEW_BIN
    for m in range(N_CIRCLE_BINS):
        v = out[m] / VIEW_BIN
        out[m] = 0.0 if v < 0.0 else (1.0 if v > 1.0 else v)


@nb.njit(cache=True)
def _osd_row(lo, hi, n, a_row, widths, out):
    """OSD of the 19 segments with absolute lower edges ``a_row`` (all 1 inside a tree)."""
    for j in range(widths.shape[0]):
        out[j] = 1.0 if n < 0 else _coverage(lo, hi, n, a_row[j], widths[j])


# --------------------------------------------------------------------------- python API
@dataclass(frozen=True)
class Visibility:
    """Visibility at a set of points, for inspection and tests.

    Attributes
    ----------
    inside : ndarray of bool, shape (n,)
        The point is inside a tree.
    arcs : list of ndarray of shape (n_arcs, 2)
        The union of the seen intervals on [0, 2 pi) (empty when inside).
    circle : ndarray of shape (n, 72)
        Coverage of the absolute 5-degree bins [5m, 5m + 5) degrees.
    """

    inside: np.ndarray
    arcs: list
    circle: np.ndarray

    def view(self, heading_bin: np.ndarray) -> np.ndarray:
        """The 36-bin view of each point at its heading bin, shape (n, 36)."""
        k = np.asarray(heading_bin, dtype=np.int64).reshape(-1, 1)
        idx = (k - N_VIEW_BINS // 2 + np.arange(N_VIEW_BINS)[None, :]) % N_CIRCLE_BINS
        return np.take_along_axis(self.circle, idx, axis=1)


def visibility(forest: pd.DataFrame, x: np.ndarray, y: np.ndarray, fog: float | np.ndarray) -> Visibility:
    """The union of seen tree intervals and the 5-degree bin coverage at points (x, y).

    A plain loop over points (each numba-compiled); meant for inspection, not bulk use.
    """
    idx = TreeIndex.from_forest(forest)
    x = np.atleast_1d(np.asarray(x, dtype=float))
    y = np.atleast_1d(np.asarray(y, dtype=float))
    fog = np.broadcast_to(np.asarray(fog, dtype=float), x.shape)
    cap = 2 * idx.x.size + 2
    lo, hi, tlo, thi = (np.empty(cap) for _ in range(4))
    inside = np.zeros(x.size, dtype=bool)
    arcs: list = []
    circle = np.zeros((x.size, N_CIRCLE_BINS))
    for i in range(x.size):
        n = _arcs(x[i], y[i], fog[i], *idx.args(), lo, hi, tlo, thi)
        inside[i] = n < 0
        arcs.append(np.stack([lo[:max(n, 0)], hi[:max(n, 0)]], axis=1).copy())
        _circle_bins(lo, hi, n, circle[i])
    return Visibility(inside, arcs, circle)
