"""The exact gradient of the Eq. (11) average reward J(theta) = R . pi(theta).

Differentiating ``pi (I - T) = 0`` and ``pi 1 = 1`` (``docs/refine.md``, after the note
``policy-gradient.md``): with h a solution of the Poisson equation

    (I - T) h = R - J 1,

    dJ / dtheta_j = sum_c pi_c sum_d (dT[c, n(c, d)] / dtheta_j) h[n(c, d)].

The derivative of a row of the reduced chain (Eq. 11) is the score-function form

    dT[c, d] / dtheta_j = 1/8 sum_w sum_u' f(u') sum_u mu(u | c, w, u') psi_j(c, w, u', u) P(d | w, u)

with psi = phi - E_mu[phi] (paper Eq. 8) on the standardized scale (the raw feature over its
scale; the shift cancels). :func:`chain_and_derivative` builds T and dT in one compiled pass
over the cells: for each (cell, heading, previous action) it forms mu, the policy means
``m_j(u') = sum_u mu(u) phi_j(u)`` and the move probabilities ``q_d(u') = sum_u mu(u) P(d|w,u)``,
so that ``sum_u mu (phi_j - m_j) P = sum_u mu phi_j P - m_j q_d`` costs p + 4 numbers per
previous action instead of 4 p per action. The previous action enters mu only through the
History factor exp(c |u - u'|) = r^|u - u'|, so those sums over u for all 19 u' at once are
products with the matrix r^|u - u'|, formed by two short recursions per column
(``_chain_and_derivative_kms``) rather than a 19 x 19 product; where the History span
|c| 18 exceeds :data:`KMS_SPAN` nats every sum is formed directly. The Poisson equation is solved with the LU of the
stationary solve (``mothfit.stationary.StationarySolve.poisson``): one transposed pair of
triangular solves.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numba
import numpy as np
import scipy.sparse as sp

from ._io import InputError
from .chain import _neighbours, _policy_row, eval_headings
from .grid import N_ACTIONS
from .kernel import transition_kernel
from .policy_features import KIND_HISTORY, PolicyFeatures, _history_terms, _raw_feature
from .stationary import stationary_solve

__all__ = ["KMS_SPAN", "ExactGradient", "chain_and_derivative", "average_reward_gradient", "log_condition_gradient"]

#: Largest History span |c| * 18 (nats) for which the pass uses the r^|u - u'| recursions;
#: beyond it (r^18 near the limits of float64) every sum is formed directly.
KMS_SPAN: float = 600.0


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


@numba.njit(cache=True, inline="always")
def _kms(X, r, ncol, Y, YD, want_d, F, Bk, FD, BD):
    """Y = Q X and (if want_d) YD = D X for Q[i, j] = r^|i-j| and D[i, j] = |i-j| r^|i-j|.

    Two recursions per column instead of a 19 x 19 product: with F_i = x_i + r F_{i-1} (the
    sum over j <= i) and B_i = x_i + r B_{i+1} (over j >= i), ``(Q x)_i = F_i + r B_{i+1}``;
    their first moments obey ``FD_i = r (FD_{i-1} + F_{i-1})`` and ``BD_i = r (BD_{i+1} + B_{i+1})``,
    and ``(D x)_i = FD_i + BD_i``. Every term is added, none subtracted.
    """
    n = X.shape[0]
    for j in range(ncol):
        F[0] = X[0, j]
        FD[0] = 0.0
        for i in range(1, n):
            F[i] = X[i, j] + r * F[i - 1]
            FD[i] = r * (FD[i - 1] + F[i - 1])
        Bk[n - 1] = X[n - 1, j]
        BD[n - 1] = 0.0
        for i in range(n - 2, -1, -1):
            Bk[i] = X[i, j] + r * Bk[i + 1]
            BD[i] = r * (BD[i + 1] + Bk[i + 1])
        for i in range(n - 1):
            Y[i, j] = F[i] + r * Bk[i + 1]
        Y[n - 1, j] = F[n - 1]
        if want_d:
            for i in range(n):
                YD[i, j] = FD[i] + BD[i]


@numba.njit(cache=True, nogil=True, parallel=True)
def _chain_and_derivative_kms(osd, of, hidx, headings, kinds, thr, coef, scale, energy, weights, r, K,
                              out, dout):
    """:func:`_chain_and_derivative` for G[u', u] proportional to r^|u - u'| (History's form).

    The previous action enters mu only through the History factor r^|u - u'| (up to a factor
    per u' that cancels in mu), so every sum over u of mu(u | u') times a function of u is a
    product with the Kac-Murdock-Szego matrix Q[u', u] = r^|u - u'| (:func:`_kms`), and the
    History feature's own sums a product with |u - u'| Q: O(19) per column instead of O(19^2).
    """
    n_x, n_y = osd.shape[0], osd.shape[1]
    n_a = osd.shape[3]
    p = kinds.shape[0]
    nh = headings.shape[0]
    has_hist = False
    for f in range(p):
        if kinds[f] == 3:
            has_hist = True
    ncol = 5 + p
    for c in numba.prange(n_x * n_y):
        cx = c // n_y
        cy = c - cx * n_y
        base = np.empty(n_a)
        E = np.empty(n_a)
        phi = np.empty((n_a, p))
        X = np.empty((n_a, ncol))
        Y = np.empty((n_a, ncol))
        YD = np.zeros((n_a, ncol))
        V = np.empty((n_a, 1))
        QV = np.empty((n_a, 1))
        F = np.empty(n_a)
        Bk = np.empty(n_a)
        FD = np.empty(n_a)
        BD = np.empty(n_a)
        m = np.empty(p)
        q = np.empty(4)
        acc = np.zeros(4)
        dacc = np.zeros((4, p))
        for i in range(nh):
            _heading_scores(osd, of, cx, cy, hidx[headings[i]], kinds, thr, coef, energy, phi, base, E)
            for u in range(n_a):
                X[u, 0] = E[u]
                for d in range(4):
                    X[u, 1 + d] = E[u] * K[i, u, d]
                for f in range(p):
                    X[u, 5 + f] = E[u] * phi[u, f]
            _kms(X, r, ncol, Y, YD, has_hist, F, Bk, FD, BD)
            for up in range(n_a):
                w = weights[up]
                V[up, 0] = 0.0
                if w == 0.0:
                    continue
                inv = 1.0 / Y[up, 0]
                V[up, 0] = w * inv
                for d in range(4):
                    q[d] = Y[up, 1 + d] * inv
                    acc[d] += w * q[d]
                for f in range(p):
                    m[f] = (YD[up, 0] if kinds[f] == 3 else Y[up, 5 + f]) * inv
                for d in range(4):
                    for f in range(p):
                        dacc[d, f] -= w * m[f] * q[d]
                if has_hist:
                    for f in range(p):
                        if kinds[f] == 3:
                            for d in range(4):
                                dacc[d, f] += w * YD[up, 1 + d] * inv
            _kms(V, r, 1, QV, QV, False, F, Bk, FD, BD)  # mbar[u] = E[u] (Q v)[u]
            for u in range(n_a):
                mb = E[u] * QV[u, 0]
                for f in range(p):
                    if kinds[f] != 3:
                        t = mb * phi[u, f]
                        for d in range(4):
                            dacc[d, f] += t * K[i, u, d]
        _finish_row(acc, dacc, scale, c, out, dout)


def chain_and_derivative(pf: PolicyFeatures, theta, weights, kernel: np.ndarray | None = None,
                         headings: np.ndarray | None = None) -> tuple[sp.csr_matrix, np.ndarray]:
    """The reduced chain T of Eq. (11) and dT/dtheta, in one compiled pass.

    Returns
    -------
    T : scipy.sparse.csr_matrix of shape (n_cells, n_cells)
        Equal to :func:`mothfit.chain.reduced_chain` to rounding (the sums run in another order).
    dT : ndarray of shape (n_cells, 4, p)
        ``dT[c, d, j] = d T[c, n(c, d)] / d theta_j`` for the moves d = E, N, W, S; every
        ``dT[c, :, j]`` sums to zero.
    """
    P = transition_kernel() if kernel is None else kernel
    hs = eval_headings() if headings is None else np.asarray(headings, dtype=np.int64)
    if (pf.heading_index[hs] < 0).any():
        raise InputError(f"feature table lacks some of the heading bins {hs.tolist()}")
    w = np.asarray(weights, dtype=float).ravel()
    if w.size != N_ACTIONS or (w < 0).any() or not np.isclose(w.sum(), 1.0):
        raise InputError("weights must be 19 non-negative numbers summing to one")
    K = np.ascontiguousarray(P[hs].sum(axis=3))
    g = pf.grid
    coef = pf.coef(theta)
    out = np.empty((g.n_cells, 4))
    dout = np.empty((g.n_cells, 4, pf.p))
    c_hist = float(coef[pf.kinds == KIND_HISTORY].sum())  # H[u', u] = c_hist |u - u'|
    scale = np.asarray(pf.scale, dtype=float)
    if abs(c_hist) * (N_ACTIONS - 1) <= KMS_SPAN:
        _chain_and_derivative_kms(pf.osd, pf.of, pf.heading_index, hs, pf.kinds, pf.thresholds, coef, scale,
                                  pf.energy, w, float(np.exp(c_hist)), K, out, dout)
    else:
        H, G = _history_terms(pf, coef)
        _chain_and_derivative(pf.osd, pf.of, pf.heading_index, hs, pf.kinds, pf.thresholds, coef, scale,
                              pf.energy, w, H, G, K, out, dout)
    n = g.n_cells
    T = sp.csr_matrix((out.ravel(), _neighbours(g).ravel(), np.arange(0, 4 * n + 1, 4)), shape=(n, n))
    return T, dout


@dataclass(frozen=True)
class ExactGradient:
    """J(theta) of Eq. (11) and its exact gradient.

    Attributes
    ----------
    value : float
        ``J = R . pi``.
    gradient : ndarray of shape (p,)
        dJ/dtheta (standardized-feature weights, theta's own scale).
    pi : ndarray of shape (n_x, n_y)
    h : ndarray of shape (n_x, n_y)
        The Poisson solution (zero at the stationary solve's fixed cell, ``StationarySolve.pin``).
    residual : float
        ``||pi T - pi||_1``.
    seconds : dict
        The compiled pass, the stationary solve and the adjoint step.
    chain : scipy.sparse.csr_matrix
        The reduced chain T of the pass (for the damped iteration of an evaluation).
    condition : float
        ``(max h - min h) / max |R - J|``: how many steps, in the reward's units, the chain
        takes to forget where it started (the size of its group inverse on R). About 10^4 for
        the moth policy in the experimental forest; rounding the chain's entries moves J by
        up to about condition x 1e-16. When a policy nearly closes a set of cells on itself
        it grows without bound, and pi (so J) is then not determined by the arithmetic: J jumps between the values of the nearly closed sets as theta moves by
        1e-3 (``docs/evaluate.md``). ``mothfit.optimize`` keeps its optimizers below
        :data:`mothfit.optimize.MAX_CONDITION`.
    log_condition_gradient : ndarray of shape (p,)
        d log(condition) / dtheta, by a second adjoint solve (:func:`log_condition_gradient`).
    trusted : bool
        The stationary solve's raw residual is at rounding level
        (``mothfit.stationary.StationarySolve.trusted``); else value, gradient and condition
        are not to be used.
    """

    value: float
    gradient: np.ndarray
    pi: np.ndarray = field(repr=False)
    h: np.ndarray = field(repr=False)
    residual: float
    seconds: dict
    chain: sp.csr_matrix = field(repr=False, default=None)
    condition: float = float("nan")
    log_condition_gradient: np.ndarray = field(repr=False, default=None)
    trusted: bool = True


def average_reward_gradient(pf: PolicyFeatures, theta, reward: np.ndarray, weights,
                            kernel: np.ndarray | None = None, pin: int = 0) -> ExactGradient:
    """J(theta) = R . pi of the reduced chain (Eq. 11) and dJ/dtheta by one adjoint solve.

    Parameters
    ----------
    pf : PolicyFeatures
    theta : array_like of shape (p,)
    reward : ndarray of shape (n_x, n_y)
    weights : array_like of shape (19,)
        Previous-action distribution (``mothfit.chain.action_frequencies``).
    kernel : ndarray, optional
    pin : int
        The cell the stationary solve fixes first (``mothfit.stationary.stationary_solve``; an
        optimizer passes the last point's ``argmax pi``).

    Returns
    -------
    ExactGradient
    """
    g = pf.grid
    R = np.asarray(reward, dtype=float)
    if R.shape != g.shape:
        raise InputError(f"reward map shape {R.shape} differs from the grid {g.shape}")
    t0 = time.perf_counter()
    T, dT = chain_and_derivative(pf, theta, weights, kernel)
    t1 = time.perf_counter()
    sol = stationary_solve(T, g.shape, pin)
    t2 = time.perf_counter()
    r = R.ravel()
    J = float(r @ sol.pi)
    h = sol.poisson(r - J)
    hn = h[_neighbours(g)]  # (n_cells, 4): h of the cell each move goes to
    grad = np.einsum("c,cd,cdj->j", sol.pi, hn, dT)
    t3 = time.perf_counter()
    condition, dlogc = log_condition_gradient(sol, r, J, grad, h, hn, dT)
    t4 = time.perf_counter()
    return ExactGradient(J, grad, sol.pi.reshape(g.shape), h.reshape(g.shape), sol.residual,
                         {"chain_and_derivative": t1 - t0, "stationary": t2 - t1, "adjoint": t3 - t2,
                          "condition": t4 - t3}, T, condition, dlogc, bool(sol.trusted))


def log_condition_gradient(sol, r, J, grad, h, hn, dT) -> tuple[float, np.ndarray]:
    """The conditioning ``kappa = (h_a - h_b) / |r_k - J|`` and d log(kappa) / dtheta.

    a, b are the cells of the largest and smallest h, k the cell of the largest |r - J|
    (kappa is smooth wherever they are unique). Differentiating the Poisson equation,
    ``(I - T) dh = dT h - dJ 1``; with w the solution of ``w (I - T) = e_a - e_b`` (one more
    pair of triangular solves with the stationary solve's LU,
    :meth:`mothfit.stationary.StationarySolve.left_poisson`),

        d(h_a - h_b) = w . (dT h) - dJ (w . 1),    d|r_k - J| = -sign(r_k - J) dJ.

    Parameters
    ----------
    sol : StationarySolve
    r : ndarray of shape (n,)
        The reward, flat.
    J, grad : float, ndarray of shape (p,)
        The average reward and its gradient.
    h : ndarray of shape (n,)
        The Poisson solution.
    hn : ndarray of shape (n, 4)
        h of the cell each move goes to.
    dT : ndarray of shape (n, 4, p)

    Returns
    -------
    kappa : float
        ``inf`` if not finite (its gradient then NaN).
    dlog : ndarray of shape (p,)
    """
    dev = r - J
    k = int(np.argmax(np.abs(dev)))
    spread = float(abs(dev[k]))
    a, b = int(np.argmax(h)), int(np.argmin(h))
    span = float(h[a] - h[b])
    if not (spread > 0):
        return 0.0, np.zeros_like(grad)
    kappa = span / spread
    if not (np.isfinite(kappa) and span > 0):
        return (float("inf") if not np.isfinite(kappa) else kappa), np.full_like(grad, np.nan)
    v = np.zeros(r.size)
    v[a], v[b] = 1.0, -1.0
    w = sol.left_poisson(v)
    dspan = np.einsum("c,cd,cdj->j", w, hn, dT) - grad * w.sum()
    dspread = -np.sign(dev[k]) * grad
    return float(kappa), dspan / span - dspread / spread
