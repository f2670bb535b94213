"""The compiled pass of the exact gradient: the reduced chain T of Eq. (11) and dT/dtheta.

One pass over the cells (``numba.prange``) forms, for each cell, heading bin and previous
action u', the policy mu(u | cell, heading, u'), its means of the features and of the move
probabilities, and from them the row of T and its derivative in the score-function form
(``mothfit.gradient``, whose :func:`mothfit.gradient.chain_and_derivative` calls these
kernels). Two forms: :func:`_chain_and_derivative` forms every sum over u directly (any
History weight); :func:`_chain_and_derivative_kms` uses that History makes mu(. | u')
proportional to E(u) r^|u - u'|, so all sums for all u' are products with the matrix
r^|u - u'|, formed by recursions (``mothfit.kms``).
"""

from __future__ import annotations

import numba
import numpy as np

from .chain import _policy_row
from .kms import _kms, _kms_moments
from .policy_features import _raw_feature

__all__: list[str] = []


@numba.njit(cache=True, inline="always")
def _finish_row(acc, dacc, scale, c, out, dout):
    """Row c of T and dT from the sums over headings and previous actions: divided by their
    total (the 8 headings' weight) and, for dT, by each feature's scale."""
    tot = acc[0] + acc[1] + acc[2] + acc[3]
    for d in range(4):
        out[c, d] = acc[d] / tot
        for f in range(dacc.shape[1]):
            dout[c, d, f] = dacc[d, f] / (tot * scale[f])


@numba.njit(cache=True, inline="always")
def _heading_scores(osd, of, cx, cy, h, kinds, thr, coef, energy, phi, base, E):
    """For cell (cx, cy) and heading bin h: phi[u, f] (History's column 0), the score base[u]
    of every feature but History, and E[u] = exp(base[u] - max_u base)."""
    n_a, p = phi.shape[0], phi.shape[1]
    mx = -np.inf
    for u in range(n_a):
        b = 0.0
        for f in range(p):
            if kinds[f] != 3:
                v = _raw_feature(kinds[f], thr[f], osd[cx, cy, h, u], of[cx, cy, h, u], u, 0, energy)
                phi[u, f] = v
                b += coef[f] * v
            else:
                phi[u, f] = 0.0
        base[u] = b
        if b > mx:
            mx = b
    for u in range(n_a):
        E[u] = np.exp(base[u] - mx)


@numba.njit(cache=True, nogil=True, parallel=True)
def _chain_and_derivative(osd, of, hidx, headings, kinds, thr, coef, scale, energy, weights, H, G, K,
                          out, dout):
    """out[c, d] = T[c, n(c, d)] and dout[c, d, j] = its derivative in theta_j (Eq. 11)."""
    n_x, n_y = osd.shape[0], osd.shape[1]
    n_a = osd.shape[3]
    p = kinds.shape[0]
    nh = headings.shape[0]
    for c in numba.prange(n_x * n_y):
        cx = c // n_y
        cy = c - cx * n_y
        base = np.empty(n_a)
        E = np.empty(n_a)
        s = np.empty(n_a)
        mbar = np.empty(n_a)
        phi = np.empty((n_a, p))
        m = np.empty(p)
        q = np.empty(4)
        acc = np.zeros(4)
        dacc = np.zeros((4, p))
        for i in range(nh):
            _heading_scores(osd, of, cx, cy, hidx[headings[i]], kinds, thr, coef, energy, phi, base, E)
            for u in range(n_a):
                mbar[u] = 0.0
            for up in range(n_a):
                w = weights[up]
                if w == 0.0:
                    continue
                z = _policy_row(E, base, G, H, up, s)
                for f in range(p):
                    m[f] = 0.0
                for d in range(4):
                    q[d] = 0.0
                for u in range(n_a):
                    mu = s[u] / z
                    mbar[u] += w * mu
                    for f in range(p):
                        if kinds[f] == 3:
                            m[f] += mu * abs(u - up)
                        else:
                            m[f] += mu * phi[u, f]
                    for d in range(4):
                        q[d] += mu * K[i, u, d]
                for d in range(4):
                    acc[d] += w * q[d]
                    for f in range(p):
                        dacc[d, f] -= w * m[f] * q[d]
                for f in range(p):  # History: phi depends on u' too
                    if kinds[f] == 3:
                        for u in range(n_a):
                            t = w * (s[u] / z) * abs(u - up)
                            for d in range(4):
                                dacc[d, f] += t * K[i, u, d]
            for u in range(n_a):
                for f in range(p):
                    if kinds[f] != 3:
                        t = mbar[u] * phi[u, f]
                        for d in range(4):
                            dacc[d, f] += t * K[i, u, d]
        _finish_row(acc, dacc, scale, c, out, dout)


@numba.njit(cache=True, nogil=True, parallel=True)
def _chain_and_derivative_kms(osd, of, hidx, headings, kinds, thr, coef, scale, energy, weights, r, K,
                              out, dout):
    """:func:`_chain_and_derivative` for G[u', u] proportional to r^|u - u'| (History's form).

    The previous action enters mu only through the History factor r^|u - u'| (up to a factor
    per u' that cancels in mu), so every sum over u of mu(u | u') times a function of u is a
    product with the Kac-Murdock-Szego matrix Q[u', u] = r^|u - u'| (``mothfit.kms``), and the
    History feature's own sums a product with |u - u'| Q: O(19) per
    column instead of O(19^2). The columns of all headings of a cell go through one product:
    for heading i, ``E`` (column i), ``E P(d | u)`` (``nh + 4 i + d``) and ``E phi_f`` for the
    features but History (``5 nh + nf i + k``); History's moments are needed for the first
    5 nh columns only.
    """
    n_x, n_y = osd.shape[0], osd.shape[1]
    n_a = osd.shape[3]
    p = kinds.shape[0]
    nh = headings.shape[0]
    has_hist = False
    fcol = np.full(p, -1)  # column offset of each feature but History
    nf = 0
    for f in range(p):
        if kinds[f] == 3:
            has_hist = True
        else:
            fcol[f] = nf
            nf += 1
    n5 = 5 * nh
    ncol = n5 + nf * nh
    for c in numba.prange(n_x * n_y):
        cx = c // n_y
        cy = c - cx * n_y
        base = np.empty(n_a)
        E = np.empty((nh, n_a))
        phi = np.empty((nh, n_a, p))
        X = np.empty((n_a, ncol))
        Y = np.empty((n_a, ncol))
        F = np.empty((n_a, ncol))
        Bk = np.empty((n_a, ncol))
        YD = np.zeros((n_a, n5))
        FD = np.empty((n_a, n5))
        BD = np.empty((n_a, n5))
        V = np.empty((n_a, nh))
        QV = np.empty((n_a, nh))
        m = np.empty(p)
        q = np.empty(4)
        acc = np.zeros(4)
        dacc = np.zeros((4, p))
        dh = np.zeros((nh, 4, p))  # each heading's terms, which nearly cancel, summed apart
        for i in range(nh):
            _heading_scores(osd, of, cx, cy, hidx[headings[i]], kinds, thr, coef, energy, phi[i], base, E[i])
            for u in range(n_a):
                e = E[i, u]
                X[u, i] = e
                for d in range(4):
                    X[u, nh + 4 * i + d] = e * K[i, u, d]
                for f in range(p):
                    if kinds[f] != 3:
                        X[u, n5 + nf * i + fcol[f]] = e * phi[i, u, f]
        _kms(X, r, Y, F, Bk)
        if has_hist:
            _kms_moments(F, Bk, r, YD, FD, BD)
        for up in range(n_a):
            w = weights[up]
            for i in range(nh):
                V[up, i] = 0.0
            if w == 0.0:
                continue
            for i in range(nh):
                inv = 1.0 / Y[up, i]
                V[up, i] = w * inv
                for d in range(4):
                    q[d] = Y[up, nh + 4 * i + d] * inv
                    acc[d] += w * q[d]
                for f in range(p):
                    m[f] = (YD[up, i] if kinds[f] == 3 else Y[up, n5 + nf * i + fcol[f]]) * inv
                for d in range(4):
                    for f in range(p):
                        dh[i, d, f] -= w * m[f] * q[d]
                if has_hist:
                    for f in range(p):
                        if kinds[f] == 3:
                            for d in range(4):
                                dh[i, d, f] += w * YD[up, nh + 4 * i + d] * inv
        _kms(V, r, QV, F, Bk)  # mbar[u] = E[u] (Q v)[u], each heading a column
        for i in range(nh):
            for u in range(n_a):
                mb = E[i, u] * QV[u, i]
                for f in range(p):
                    if kinds[f] != 3:
                        t = mb * phi[i, u, f]
                        for d in range(4):
                            dh[i, d, f] += t * K[i, u, d]
            for d in range(4):
                for f in range(p):
                    dacc[d, f] += dh[i, d, f]
        _finish_row(acc, dacc, scale, c, out, dout)
