"""The compiled batch kernels over the visibility core: many states at once, or every cell of a forest.

:mod:`mothfit.features.visibility` holds the geometry of one point (the seen intervals, their union,
segment and bin coverages). This module runs it in bulk, numba-compiled (``cache=True``,
``parallel=True`` where chunks of work are independent):

* :func:`states_range` / :func:`states_kernel`: OSD, OF, the paper's OSD and its expected
  value after a straight step for a list of states (the data samples, a simulation step);
* :func:`table_circle_osd` / :func:`table_of`: the two passes of the state-space table of a
  whole forest (per cell the 72 bin coverages and the OSD of every heading, then the optical
  flow of every heading and action);
* :func:`_window_sq` / :func:`_window_sq_pairs`: the squared distances between the 36-bin
  views of a cell and of its neighbours, for every heading at once (optical flow);
* :func:`_store32`: float32 storage that keeps the OSD thresholds exact.

The callers are :mod:`mothfit.features.assembly` and :mod:`mothfit.features.table`.

numba's on-disk cache is keyed on the file that defines a compiled function: a kernel here
inlines the core of :mod:`mothfit.features.visibility`, so after editing that core remove the cached
``visibility_kernels.*.nbi/.nbc`` files in ``mothfit/__pycache__`` (or touch this file).
"""

from __future__ import annotations

import numba as nb
import numpy as np

from .visibility import N_CIRCLE_BINS, N_VIEW_BINS, OSD_THRESHOLDS, _arcs, _circle_bins, _osd_row

__all__ = ["OSD_THRESHOLDS", "states_range", "states_kernel", "table_circle_osd", "table_of"]

_T0, _T1, _T2 = OSD_THRESHOLDS
_CHUNK: int = 256


# --------------------------------------------------------------------------- view distances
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


# --------------------------------------------------------------------------- batched kernels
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
