"""The reduced Markov chain over cells of paper Eq. (11), and the empirical weights it needs.

The state (x, y, w) of the MDP is reduced to the cell (x, y) by averaging over headings and
previous actions (paper Eq. 11, ``reference-conventions.md`` section 9)::

    P(d | c) = 1/8 sum_{w in W8} sum_{u'} f_sym(u') sum_u mu(u | c, w, u'; theta) P(d | w, u)   (11)

where W8 are the heading bins 0, 9, ..., 63 (every 9th bin, :func:`eval_headings`), f_sym =
(f + reverse(f)) / 2 the symmetrized empirical action frequencies (f from the samples'
``action`` column, :func:`action_frequencies`), mu the Boltzmann policy of Eq. (2) (its
scores compiled by ``mothfit.policy.compiled``) and P(d | w, u) = sum_{w'} P[w, u, d, w'] the
kernel's move probabilities (``mothfit.mdp.kernel``).  The move d in (E, N, W, S) goes to the
neighbour cell with a periodic boundary.  The chain (:func:`reduced_chain`) is a
``scipy.sparse`` CSR matrix T of n_cells x n_cells with 4 entries per row, cells numbered
``c = cell_x * n_y + cell_y`` (the numbering of :func:`empirical_occupancy` too).

The compiled pass over the cells forms the sums over previous actions u' by products with
r^|u - u'| (``mothfit.policy.kms``: History makes mu(. | u') proportional to E(u) r^|u - u'|), the
5 columns of each of the 8 headings of a cell in one product; where History's span is too
wide for those powers every 19 x 19 sum is formed directly.

Its stationary distribution is found by ``mothfit.evaluate.stationary``; the expected average reward
of Eq. (3) by ``mothfit.evaluate``.
"""

from __future__ import annotations

import numba
import numpy as np
import scipy.sparse as sp

from ..core.errors import InputError
from ..mdp.grid import N_ACTIONS, Grid
from ..mdp.kernel import MOVE_DX, MOVE_DY, transition_kernel
from ..policy.compiled import PolicyFeatures, heading_base, history_terms, policy_row
from ..policy.kms import history_ratio, kms_product
from ..world.builder import eval_headings

__all__ = ["move_probabilities", "chain_matrix", "reduced_chain"]



# --------------------------------------------------------------------------------------------
# empirical inputs


# --------------------------------------------------------------------------------------------
# the chain




@numba.njit(cache=True, nogil=True, parallel=True)
def _move_probabilities(osd, of, hidx, headings, kinds, thr, coef, energy, weights, H, G, K, out):
    """P(d | c) of Eq. (11) for every cell; out has shape (n_x * n_y, 4).

    The score of action u after u' is ``base[u] + H[u', u]`` (H: the History terms), so
    ``exp(score) = E[u] G[u', u]`` with E = exp(base - max base), G = exp(H - row max):
    19 exponentials per (cell, heading) instead of 361.  Where the factored normalizer
    underflows (score ranges past ~700) the log-sum-exp form is used instead.
    """
    n_x, n_y = osd.shape[0], osd.shape[1]
    n_a = osd.shape[3]
    nh = headings.shape[0]
    for c in numba.prange(n_x * n_y):
        cx = c // n_y
        cy = c - cx * n_y
        base = np.empty(n_a)
        E = np.empty(n_a)
        s = np.empty(n_a)
        mbar = np.empty(n_a)
        acc = np.zeros(4)
        for i in range(nh):
            heading_base(osd, of, cx, cy, hidx[headings[i]], kinds, thr, coef, energy, base, E)
            for u in range(n_a):
                mbar[u] = 0.0
            for up in range(n_a):
                w = weights[up]
                if w == 0.0:
                    continue
                z = policy_row(E, base, G, H, up, s)
                for u in range(n_a):
                    mbar[u] += w * s[u] / z
            for u in range(n_a):
                for d in range(4):
                    acc[d] += mbar[u] * K[i, u, d]
        tot = acc[0] + acc[1] + acc[2] + acc[3]
        for d in range(4):
            out[c, d] = acc[d] / tot


@numba.njit(cache=True, nogil=True, parallel=True)
def _move_probabilities_kms(osd, of, hidx, headings, kinds, thr, coef, energy, weights, r, K, out):
    """:func:`_move_probabilities` for History's form G[u', u] proportional to r^|u - u'|.

    For heading i and previous action u', ``sum_u mu(u | u') P(d | u) = (Q X_d)[u'] / (Q E)[u']``
    with Q[u', u] = r^|u - u'| and X_d = E P(d | .): the 5 columns of every heading of a cell go
    through one product with Q (``mothfit.policy.kms``), O(19) per column instead of O(19^2).
    """
    n_x, n_y = osd.shape[0], osd.shape[1]
    n_a = osd.shape[3]
    nh = headings.shape[0]
    for c in numba.prange(n_x * n_y):
        cx = c // n_y
        cy = c - cx * n_y
        base = np.empty(n_a)
        E = np.empty(n_a)
        X = np.empty((n_a, 5 * nh))
        Y = np.empty((n_a, 5 * nh))
        F = np.empty((n_a, 5 * nh))
        Bk = np.empty((n_a, 5 * nh))
        acc = np.zeros(4)
        for i in range(nh):
            heading_base(osd, of, cx, cy, hidx[headings[i]], kinds, thr, coef, energy, base, E)
            for u in range(n_a):
                X[u, i] = E[u]
                for d in range(4):
                    X[u, nh + 4 * i + d] = E[u] * K[i, u, d]
        kms_product(X, r, Y, F, Bk)
        for up in range(n_a):
            w = weights[up]
            if w == 0.0:
                continue
            for i in range(nh):
                v = w / Y[up, i]
                for d in range(4):
                    acc[d] += v * Y[up, nh + 4 * i + d]
        tot = acc[0] + acc[1] + acc[2] + acc[3]
        for d in range(4):
            out[c, d] = acc[d] / tot


def _neighbours(grid: Grid) -> np.ndarray:
    c = np.arange(grid.n_cells)
    cx, cy = np.divmod(c, grid.n_y)
    return ((cx[:, None] + MOVE_DX) % grid.n_x) * grid.n_y + (cy[:, None] + MOVE_DY) % grid.n_y


def _pass_inputs(pf: PolicyFeatures, weights, kernel: np.ndarray | None,
                 headings: np.ndarray | None) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The checked inputs of a compiled pass over the cells: headings, weights and the move
    probabilities ``K[i, u, d] = P(d | headings[i], u)`` (each summing to one over d)."""
    P = transition_kernel() if kernel is None else kernel
    hs = eval_headings() if headings is None else np.asarray(headings, dtype=np.int64)
    if (pf.heading_index[hs] < 0).any():
        raise InputError(f"feature table lacks some of the heading bins {hs.tolist()}")
    w = np.asarray(weights, dtype=float).ravel()
    if w.size != N_ACTIONS or (w < 0).any() or not np.isclose(w.sum(), 1.0):
        raise InputError("weights must be 19 non-negative numbers summing to one")
    K = np.ascontiguousarray(P[hs].sum(axis=3))  # (n_h, 19, 4): P(d | w, u)
    if not np.allclose(K.sum(axis=2), 1.0, rtol=0, atol=1e-12):
        raise InputError("kernel: the move probabilities P(d | w, u) must sum to one over the 4 moves")
    return hs, w, K


def move_probabilities(pf: PolicyFeatures, theta, weights, kernel: np.ndarray | None = None,
                       headings: np.ndarray | None = None) -> np.ndarray:
    """P(d | c) of Eq. (11) for every cell and move: the rows of :func:`reduced_chain`.

    Parameters are those of :func:`reduced_chain`.

    Returns
    -------
    ndarray of shape (n_cells, 4)
        ``P[c, d]`` for the moves d = E, N, W, S (to the cells ``_neighbours(grid)[c, d]``);
        every row sums to one.
    """
    hs, w, K = _pass_inputs(pf, weights, kernel, headings)
    out = np.empty((pf.grid.n_cells, 4))
    coef = pf.coef(theta)
    r = history_ratio(pf.kinds, coef)
    if r is not None:  # History's sums by the r^|u - u'| recursions
        _move_probabilities_kms(pf.osd, pf.of, pf.heading_index, hs, pf.kinds, pf.thresholds,
                                coef, pf.energy, w, r, K, out)
    else:
        H, G = history_terms(pf, coef)
        _move_probabilities(pf.osd, pf.of, pf.heading_index, hs, pf.kinds, pf.thresholds,
                            coef, pf.energy, w, H, G, K, out)
    return out


def chain_matrix(grid: Grid, moves: np.ndarray) -> sp.csr_matrix:
    """The CSR matrix of n_cells x n_cells with ``moves[c, d]`` at (c, the neighbour d of c)."""
    n = grid.n_cells
    return sp.csr_matrix((np.asarray(moves, dtype=float).ravel(), _neighbours(grid).ravel(),
                          np.arange(0, 4 * n + 1, 4)), shape=(n, n))


def reduced_chain(pf: PolicyFeatures, theta, weights, kernel: np.ndarray | None = None,
                  headings: np.ndarray | None = None) -> sp.csr_matrix:
    """The transition matrix of the reduced chain over cells, Eq. (11).

    Parameters
    ----------
    pf : PolicyFeatures
        Features bound to the table (which must hold ``headings``).
    theta : array_like of shape (p,)
    weights : array_like of shape (19,)
        Distribution of the previous action (the symmetrized empirical frequencies).
    kernel : ndarray, optional
        ``transition_kernel()`` by default.
    headings : ndarray of int, optional
        Heading bins averaged over; :func:`eval_headings` by default.

    Returns
    -------
    scipy.sparse.csr_matrix of shape (n_cells, n_cells)
        Row-stochastic, 4 stored entries per row (E, N, W, S neighbours, periodic;
        :func:`move_probabilities`).
    """
    return chain_matrix(pf.grid, move_probabilities(pf, theta, weights, kernel, headings))
