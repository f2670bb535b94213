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
(mod 72) of the cell's 72 absolute 5-degree bin coverages ``C`` (:func:`circle_bins`).
The field-of-view test needs no separate step: an interval outside the field of view
covers nothing in it. Hot loops are numba-compiled (``cache=True``) so the 26-million-state
table of a forest and the data samples run in seconds instead of hours of Python loops.
"""

from __future__ import annotations

from dataclasses import dataclass

import numba as nb
import numpy as np
import pandas as pd

from ._io import InputError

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
OSD_HALF_EDGES: np.ndarray = np.logspace(np.log10(0.001), np.log10(np.pi / 2), 10)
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


@nb.njit(cache=True)
def _window_sq(cn, c, s, out, e, suf, pre):
    """``out[k] = ||view(cn, k + s) - view(c, k)||^2`` for every heading bin k (0 <= s < 72).

    The view of heading k is the window ``C[k - 18 .. k + 17]`` (mod 72). Each window is a
    suffix of one aligned 36-block plus a prefix of the next, so every value is a sum of
    non-negative terms (no cancellation: exact to rounding, zero when the views agree).
    ``e``, ``suf`` and ``pre`` are scratch arrays of 72.
    """
    nb_ = N_CIRCLE_BINS
    half = N_VIEW_BINS
    for m in range(nb_ - s):
        dlt = cn[m + s] - c[m]
        e[m] = dlt * dlt
    for m in range(nb_ - s, nb_):
        dlt = cn[m + s - nb_] - c[m]
        e[m] = dlt * dlt
    for blk in range(2):
        b0 = blk * half
        acc = 0.0
        for m in range(b0 + half - 1, b0 - 1, -1):
            acc = e[m] + acc
            suf[m] = acc
        acc = 0.0
        for m in range(b0, b0 + half):
            acc = acc + e[m]
            pre[m] = acc
    q = half // 2  # heading k's window starts at m0 = k - 18 (mod 72)
    for k in range(nb_):
        m0 = k - q if k >= q else k - q + nb_
        if m0 == 0 or m0 == half:
            out[k] = suf[m0]
        elif m0 < half:
            out[k] = suf[m0] + pre[m0 + half - 1]
        else:
            out[k] = suf[m0] + pre[m0 - half - 1]


@nb.njit(cache=True)
def _window_sq_pairs(cns, c, pair_d, pair_s, E, SUF, PRE, out_t):
    """:func:`_window_sq` for every (move, shift) pair at once, then the square root.

    ``cns`` (4, 72) are the neighbour cells' bin coverages, ``out_t[k, q]`` gets
    ``||view(neighbour pair_d[q], k + pair_s[q]) - view(c, k)||``. The arithmetic of each
    pair is that of :func:`_window_sq` (same operations, same order); laying pairs along the
    inner axis lets the running sums vectorize across pairs. ``E``, ``SUF``, ``PRE`` are
    (72, n_pairs) scratch arrays.
    """
    nb_ = N_CIRCLE_BINS
    half = N_VIEW_BINS
    n_pairs = pair_d.shape[0]
    for q in range(n_pairs):
        cn = cns[pair_d[q]]
        s = pair_s[q]
        for m in range(nb_ - s):
            dlt = cn[m + s] - c[m]
            E[m, q] = dlt * dlt
        for m in range(nb_ - s, nb_):
            dlt = cn[m + s - nb_] - c[m]
            E[m, q] = dlt * dlt
    for blk in range(2):
        b0 = blk * half
        last = b0 + half - 1
        for q in range(n_pairs):
            SUF[last, q] = E[last, q] + 0.0
            PRE[b0, q] = 0.0 + E[b0, q]
        for m in range(last - 1, b0 - 1, -1):
            for q in range(n_pairs):
                SUF[m, q] = E[m, q] + SUF[m + 1, q]
        for m in range(b0 + 1, b0 + half):
            for q in range(n_pairs):
                PRE[m, q] = PRE[m - 1, q] + E[m, q]
    qh = half // 2
    for k in range(nb_):
        m0 = k - qh if k >= qh else k - qh + nb_
        if m0 == 0 or m0 == half:
            for q in range(n_pairs):
                out_t[k, q] = np.sqrt(SUF[m0, q])
        else:
            m1 = m0 + half - 1 if m0 < half else m0 - half - 1
            for q in range(n_pairs):
                out_t[k, q] = np.sqrt(SUF[m0, q] + PRE[m1, q])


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


# --------------------------------------------------------------------------- batched kernels
#: OSD thresholds p of the filtered features V_p = [V > p] (float32 storage keeps these exact).
OSD_THRESHOLDS: tuple[float, ...] = (0.0, 0.1, 0.5)
_T0, _T1, _T2 = OSD_THRESHOLDS
_CHUNK: int = 256


@nb.njit(cache=True)
def _store32(v):
    """float32 of v that keeps ``v > p`` for every OSD threshold p (nudged by one ulp)."""
    f = np.float32(v)
    for t in (_T0, _T1, _T2):
        if v > t and np.float64(f) <= t:
            f = np.nextafter(f, np.float32(2.0))
        elif v <= t and np.float64(f) > t:
            f = np.nextafter(f, np.float32(-1.0))
    return f


@nb.njit(cache=True)
def states_range(i0, i1, px, py, nbx_pos, nby_pos, fog, hk, tx, ty, tr, start, x0, y0, size, nbx,
                 nby, reach, a_rows, widths, a_rows_p, widths_p, kstart, ej, ed, ekp, ep, straight,
                 want_of, want_paper, want_next, osd_out, of_out, osdp_out, next_out):
    """OSD, OF, paper OSD and the expected next paper OSD (straight flight) of states
    i0..i1-1 (serial).

    ``osd_out``, ``of_out``, ``osdp_out`` and ``next_out`` (n, 19) float64 must be zero on
    entry. ``a_rows``/``widths`` are the code's segments, ``a_rows_p``/``widths_p`` the
    paper's (by heading bin); the paper OSD is computed when ``want_paper`` and the expected
    next paper OSD (the input of Eq. 4) when ``want_next`` (which needs ``want_paper``). The
    neighbour positions ``nbx_pos``/``nby_pos`` (n, 4) are the centres of the E, N, W, S
    cells. ``(kstart, ej, ed, ekp, ep)`` list the kernel's nonzero entries by heading bin.
    """
    cap = 2 * tx.shape[0] + 2
    lo = np.empty(cap)
    hi = np.empty(cap)
    tlo = np.empty(cap)
    thi = np.empty(cap)
    c0 = np.empty(N_CIRCLE_BINS)
    cn = np.empty((4, N_CIRCLE_BINS))
    sq = np.empty(N_CIRCLE_BINS)
    dist = np.empty((4, N_CIRCLE_BINS))
    have = np.zeros((4, N_CIRCLE_BINS), dtype=np.bool_)
    row = np.empty(widths_p.shape[0])
    e1 = np.empty(N_CIRCLE_BINS)
    e2 = np.empty(N_CIRCLE_BINS)
    e3 = np.empty(N_CIRCLE_BINS)
    for i in range(i0, i1):
        k = hk[i]
        na = _arcs(px[i], py[i], fog[i], tx, ty, tr, start, x0, y0, size, nbx, nby, reach,
                   lo, hi, tlo, thi)
        _osd_row(lo, hi, na, a_rows[k], widths, osd_out[i])
        if want_paper:
            _osd_row(lo, hi, na, a_rows_p[k], widths_p, osdp_out[i])
        if not (want_of or want_next):
            continue
        _circle_bins(lo, hi, na, c0)
        for d in range(4):
            nd = _arcs(nbx_pos[i, d], nby_pos[i, d], fog[i], tx, ty, tr, start, x0, y0, size,
                       nbx, nby, reach, lo, hi, tlo, thi)
            _circle_bins(lo, hi, nd, cn[d])
            if want_next:
                for e in range(kstart[k], kstart[k + 1]):
                    if ej[e] == straight and ed[e] == d:
                        _osd_row(lo, hi, nd, a_rows_p[ekp[e]], widths_p, row)
                        for j in range(row.shape[0]):
                            next_out[i, j] += ep[e] * row[j]
        if want_of:
            have[:, :] = False
            for e in range(kstart[k], kstart[k + 1]):
                d = ed[e]
                kp = ekp[e]
                if not have[d, kp]:
                    _window_sq(cn[d], c0, (kp - k) % N_CIRCLE_BINS, sq, e1, e2, e3)
                    dist[d, kp] = np.sqrt(sq[k])
                    have[d, kp] = True
                of_out[i, ej[e]] += ep[e] * dist[d, kp]


@nb.njit(parallel=True, cache=True)
def states_kernel(px, py, nbx_pos, nby_pos, fog, hk, tx, ty, tr, start, x0, y0, size, nbx, nby,
                  reach, a_rows, widths, a_rows_p, widths_p, kstart, ej, ed, ekp, ep, straight,
                  want_of, want_paper, want_next, osd_out, of_out, osdp_out, next_out):
    """:func:`states_range` over all states, chunks of states in parallel."""
    n = px.shape[0]
    n_chunks = (n + _CHUNK - 1) // _CHUNK
    for ch in nb.prange(n_chunks):
        states_range(ch * _CHUNK, min(n, (ch + 1) * _CHUNK), px, py, nbx_pos, nby_pos, fog, hk,
                     tx, ty, tr, start, x0, y0, size, nbx, nby, reach, a_rows, widths, a_rows_p,
                     widths_p, kstart, ej, ed, ekp, ep, straight, want_of, want_paper, want_next,
                     osd_out, of_out, osdp_out, next_out)


@nb.njit(parallel=True, cache=True)
def table_circle_osd(cx, cy, off, nx, ny, fog, tx, ty, tr, start, x0, y0, size, nbx, nby, reach,
                     a_rows, widths, nudge, circle, osd_out):
    """Phase 1 of the state-space table: per cell of the (possibly bordered) grid.

    ``cx``/``cy`` are the cell centres of the extended grid (border ``off`` cells on each
    side); ``circle`` (n_xe, n_ye, 72) float64 gets the 5-degree bin coverage of every cell
    and ``osd_out`` (nx, ny, n_headings, 19) the OSD of the interior cells at the headings
    whose lower segment edges are ``a_rows`` (n_headings, 19).
    """
    nxe = cx.shape[0]
    nye = cy.shape[0]
    cap = 2 * tx.shape[0] + 2
    nh = a_rows.shape[0]
    nw = widths.shape[0]
    for ix in nb.prange(nxe):
        lo = np.empty(cap)
        hi = np.empty(cap)
        tlo = np.empty(cap)
        thi = np.empty(cap)
        row = np.empty(nw)
        for iy in range(nye):
            na = _arcs(cx[ix], cy[iy], fog, tx, ty, tr, start, x0, y0, size, nbx, nby, reach,
                       lo, hi, tlo, thi)
            _circle_bins(lo, hi, na, circle[ix, iy])
            qx = ix - off
            qy = iy - off
            if qx < 0 or qy < 0 or qx >= nx or qy >= ny:
                continue
            for h in range(nh):
                _osd_row(lo, hi, na, a_rows[h], widths, row)
                for j in range(nw):
                    if nudge:
                        osd_out[qx, qy, h, j] = _store32(row[j])
                    else:
                        osd_out[qx, qy, h, j] = row[j]


@nb.njit(parallel=True, cache=True)
def table_of(circle, off, nx, ny, wrap, pair_d, pair_s, headings, jstart, eslot, ep, nudge,
             of_out):
    """Phase 2 of the state-space table: OF of every interior cell, heading and action.

    ``(pair_d, pair_s)`` list the (move, heading shift) pairs the kernel uses; for the h-th
    computed heading ``headings[h]`` and action j the kernel entries are
    ``jstart[h * 19 + j]:jstart[h * 19 + j + 1]`` with pair slot ``eslot`` and probability
    ``ep``, in the order :func:`states_range` adds them (so both paths give bit-identical
    float64 sums).
    """
    n_pairs = pair_d.shape[0]
    nh = headings.shape[0]
    nw = of_out.shape[3]
    mdx = (1, 0, -1, 0)
    mdy = (0, 1, 0, -1)
    for qx in nb.prange(nx):
        dist_t = np.empty((N_CIRCLE_BINS, n_pairs))
        E = np.empty((N_CIRCLE_BINS, n_pairs))
        SUF = np.empty((N_CIRCLE_BINS, n_pairs))
        PRE = np.empty((N_CIRCLE_BINS, n_pairs))
        cns = np.empty((4, N_CIRCLE_BINS))
        for qy in range(ny):
            c0 = circle[qx + off, qy + off]
            for d in range(4):
                if wrap:
                    ux = (qx + mdx[d]) % nx
                    uy = (qy + mdy[d]) % ny
                else:
                    ux = qx + off + mdx[d]
                    uy = qy + off + mdy[d]
                cns[d] = circle[ux, uy]
            _window_sq_pairs(cns, c0, pair_d, pair_s, E, SUF, PRE, dist_t)
            for h in range(nh):
                row = dist_t[headings[h]]
                for j in range(nw):
                    acc = 0.0
                    for e in range(jstart[h * nw + j], jstart[h * nw + j + 1]):
                        acc += ep[e] * row[eslot[e]]
                    if nudge:
                        of_out[qx, qy, h, j] = np.float32(acc)
                    else:
                        of_out[qx, qy, h, j] = acc
