"""The compiled pass of the exact gradient: the derivative of the reduced chain of Eq. (11)
along a value per move.

For values v[c, d] on the moves of each cell c (the Poisson solution at the cell each move
goes to, for the gradient), one pass over the cells (``numba.prange``) forms

    out[c, j] = sum_d (d P(d | c) / d theta_j) v[c, d],

the derivative of the chain's rows in the score-function form (``mothfit.evaluate.gradient``, whose
:func:`mothfit.evaluate.gradient.derivative_along` calls these kernels) contracted with v in the pass,
so the pass never forms the 4 p numbers of dT per cell. With k(u) = sum_d P(d | w, u) v[c, d]
(v centred on its mean over the 4 moves: the rows of T sum to one, so a constant drops out)
and psi = phi - E_mu[phi] (paper Eq. 8),

    out[c, j] = 1/8 sum_w sum_u' f(u') sum_u mu(u | c, w, u') psi_j(u, u') k(u).

Two forms: :func:`_derivative_along` forms every sum over u directly (any History weight);
:func:`_derivative_along_kms` uses that History makes mu(. | u') proportional to
E(u) r^|u - u'|, so every sum for all u' at once is a product with the symmetric matrix
Q[u', u] = r^|u - u'| (``mothfit.policy.kms``), and the features' double sums are turned around
(``sum_u' a(u') (Q b)(u') = sum_u b(u) (Q a)(u)``) so that only 2 columns per heading go
through each of two products, whatever the number of features.
"""

from __future__ import annotations

import numba
import numpy as np

from ..policy.compiled import linear_base, policy_row
from ..policy.kms import kms_moments, kms_product

__all__: list[str] = []


@numba.njit(cache=True, inline="always")
def _move_values(K, i, vals, c, vm, kk):
    """kk[u] = sum_d P(d | heading i, u) (v[c, d] - vm): the value of action u's move."""
    for u in range(K.shape[1]):
        t = 0.0
        for d in range(4):
            t += K[i, u, d] * (vals[c, d] - vm)
        kk[u] = t


@numba.njit(cache=True, nogil=True, parallel=True)
def _derivative_along(osd, of, hidx, headings, lin, step_thr, step_coef, energy_score, energy, term, scale,
                      weights, H, G, K, vals, out):
    """out[c, j] = sum_d dP(d | c)/dtheta_j vals[c, d] (Eq. 11), every sum over u direct.

    The features' sums are grouped by kind as in :func:`_derivative_along_kms` (S[term[f]]).
    """
    n_x, n_y = osd.shape[0], osd.shape[1]
    n_a = osd.shape[3]
    p = term.shape[0]
    nh = headings.shape[0]
    n_t = 4 + step_thr.shape[0]
    tot = 0.0  # the weight of all headings (a plain loop: .sum() would be a parallel reduction)
    for up in range(n_a):
        tot += weights[up]
    tot *= nh
    for c in numba.prange(n_x * n_y):
        cx = c // n_y
        cy = c - cx * n_y
        base = np.empty(n_a)
        E = np.empty(n_a)
        s = np.empty(n_a)
        kk = np.empty(n_a)
        ph = np.empty(n_t)
        m = np.empty(n_t)
        a = np.empty(n_t)
        S = np.zeros(n_t)
        vm = 0.25 * (vals[c, 0] + vals[c, 1] + vals[c, 2] + vals[c, 3])
        for i in range(nh):
            h = hidx[headings[i]]
            linear_base(osd, of, cx, cy, h, lin, step_thr, step_coef, energy_score, base, E)
            _move_values(K, i, vals, c, vm, kk)
            for up in range(n_a):
                w = weights[up]
                if w == 0.0:
                    continue
                z = policy_row(E, base, G, H, up, s)
                qk = 0.0
                m[:] = 0.0
                a[:] = 0.0
                for u in range(n_a):
                    mu = s[u] / z
                    qk += mu * kk[u]
                    o = osd[cx, cy, h, u]
                    ph[0], ph[1], ph[2], ph[3] = o, of[cx, cy, h, u], energy[u], abs(u - up)
                    for k in range(4, n_t):
                        ph[k] = 1.0 if o > step_thr[k - 4] else 0.0
                    for t in range(n_t):
                        m[t] += mu * ph[t]
                        a[t] += mu * ph[t] * kk[u]
                for t in range(n_t):
                    S[t] += w * (a[t] - m[t] * qk)
        for f in range(p):
            out[c, f] = S[term[f]] / (tot * scale[f])


@numba.njit(cache=True, nogil=True, parallel=True)
def _derivative_along_kms(osd, of, hidx, headings, lin, step_thr, step_coef, energy_score, energy, term, scale,
                          weights, r, K, vals, out):
    """:func:`_derivative_along` for G[u', u] proportional to r^|u - u'| (History's form).

    For heading i, with Z = Q E, A = Q (E k) and q = A / Z (the expected move value after u'):

    - a feature f but History: ``sum_u' f(u') [(Q (E phi k))(u') - (Q (E phi))(u') q(u')] / Z(u')
      = sum_u E(u) phi(u) [k(u) (Q V)(u) - (Q V q)(u)]`` with V = f / Z: the products of Q
      with V and V q (2 columns) serve every feature;
    - History (phi = |u - u'|): ``sum_u' f(u') [(D (E k))(u') - (D E)(u') q(u')] / Z(u')`` with
      D[u', u] = |u - u'| r^|u - u'| (:func:`mothfit.policy.kms.kms_moments` of the same 2 columns).

    The scores come grouped by kind (``mothfit.policy.compiled.score_terms``), and so do the
    sums: S[0] of OSD, S[1] of OF, S[2] of Energy, S[3] History's, S[4 + k] of the k-th OSD
    threshold; feature f reads ``S[term[f]]``.
    """
    n_x, n_y = osd.shape[0], osd.shape[1]
    n_a = osd.shape[3]
    p = term.shape[0]
    nh = headings.shape[0]
    n_steps = step_thr.shape[0]
    has_hist = False
    for f in range(p):
        if term[f] == 3:
            has_hist = True
    tot = 0.0  # the weight of all headings (a plain loop: .sum() would be a parallel reduction)
    for up in range(n_a):
        tot += weights[up]
    tot *= nh
    for c in numba.prange(n_x * n_y):
        cx = c // n_y
        cy = c - cx * n_y
        base = np.empty(n_a)
        E = np.empty((nh, n_a))
        kk = np.empty((nh, n_a))
        X = np.empty((n_a, 2 * nh))  # E (column i) and E k (nh + i) of each heading
        Y = np.empty((n_a, 2 * nh))
        F = np.empty((n_a, 2 * nh))
        Bk = np.empty((n_a, 2 * nh))
        YD = np.empty((n_a, 2 * nh))
        FD = np.empty((n_a, 2 * nh))
        BD = np.empty((n_a, 2 * nh))
        V = np.empty((n_a, 2 * nh))  # f / Z (column i) and f q / Z (nh + i)
        QV = np.empty((n_a, 2 * nh))
        S = np.zeros(4 + n_steps)
        vm = 0.25 * (vals[c, 0] + vals[c, 1] + vals[c, 2] + vals[c, 3])
        for i in range(nh):
            linear_base(osd, of, cx, cy, hidx[headings[i]], lin, step_thr, step_coef, energy_score, base, E[i])
            _move_values(K, i, vals, c, vm, kk[i])
            for u in range(n_a):
                X[u, i] = E[i, u]
                X[u, nh + i] = E[i, u] * kk[i, u]
        kms_product(X, r, Y, F, Bk)
        if has_hist:
            kms_moments(F, Bk, r, YD, FD, BD)
        for up in range(n_a):
            w = weights[up]
            for i in range(nh):
                if w == 0.0:
                    V[up, i] = 0.0
                    V[up, nh + i] = 0.0
                    continue
                inv = 1.0 / Y[up, i]
                q = Y[up, nh + i] * inv
                V[up, i] = w * inv
                V[up, nh + i] = w * inv * q
                if has_hist:
                    S[3] += w * inv * (YD[up, nh + i] - YD[up, i] * q)
        kms_product(V, r, QV, F, Bk)
        s_osd = s_of = s_energy = 0.0
        for i in range(nh):
            h = hidx[headings[i]]
            for u in range(n_a):
                t = E[i, u] * (kk[i, u] * QV[u, i] - QV[u, nh + i])
                o = osd[cx, cy, h, u]
                s_osd += t * o
                s_of += t * of[cx, cy, h, u]
                s_energy += t * energy[u]
                for k in range(n_steps):
                    S[4 + k] += t * (o > step_thr[k])
        S[0], S[1], S[2] = s_osd, s_of, s_energy
        for f in range(p):
            out[c, f] = S[term[f]] / (tot * scale[f])
