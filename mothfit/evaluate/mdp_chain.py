"""The full chain of the MDP over states (cell, heading, previous action), for small grids.

Algorithm 1 optimizes the average reward of Eq. (3) on the MDP itself, whose state is
x = (cell, heading bin h, previous action u'); the reduced chain of Eq. (11)
(``mothfit.evaluate.chain``) averages headings and previous actions away.  On small grids the full
chain can be built and solved exactly, which the tests of Algorithm 1 use as the reference:

* :func:`full_chain`: from (c, h, u') the agent draws u from mu(u | c, h, u'; theta) of
  Eq. (2), then (d, h') from the kernel P[h, u, d, h'] (``mothfit.mdp.kernel``), and moves to
  (c + d, h', u) with a periodic boundary.  About 210 entries per row, so
  C x 72 x 19 x 19 x 209 stored entries for C cells;
* :func:`full_chain_average_reward`: ``R . pi`` of Eq. (3) on its stationary distribution.

Both check the memory they need first (:func:`full_chain_nbytes`,
``mothfit.core.memory.check_memory``), so that a grid too large fails in a second with one line.
The GMRES solve keeps BLAS on one thread (``threadpoolctl``): OpenBLAS's threaded
inner products (vectors over 10,000 entries) spin-wait when the cores are busy, and on a
loaded 2-core machine made the 62 inner products of a 15-cell solve take 13 s instead of 0.2 s.
"""

from __future__ import annotations

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from threadpoolctl import threadpool_limits

from ..core.errors import InputError
from ..core.memory import check_memory
from ..mdp.grid import N_ACTIONS, N_HEADINGS
from ..mdp.kernel import transition_kernel
from ..policy.compiled import PolicyFeatures
from .chain import _neighbours

__all__ = ["full_chain", "full_chain_average_reward", "full_chain_nbytes"]

#: Restart length of the GMRES solve of :func:`full_chain_average_reward` (Krylov vectors kept).
_GMRES_RESTART = 200
_HINT = "the full chain is for small grids; use evaluate_policy (the reduced chain) or a smaller forest"


def full_chain_nbytes(n_cells: int, n_support: int, solve: bool = False) -> int:
    """Bytes :func:`full_chain` allocates at its peak (``solve``: :func:`full_chain_average_reward`).

    Parameters
    ----------
    n_cells : int
        Cells of the grid (C).
    n_support : int
        Nonzero entries of the kernel P[h, u, d, h'] (15036 for ``transition_kernel()``).
    solve : bool
        Also the stationary solve: the transpose of T and the GMRES Krylov basis.

    The chain has ``C x 19 x n_support`` stored entries (one per cell, previous action and
    kernel entry).  Building it holds mu (C, 72, 19, 19) float64, the COO rows, cols and vals
    (8 bytes each per entry; cols is formed per cell and kernel entry, then broadcast), scipy's
    int32 copies of rows and cols and the CSR matrix (8 + 4 bytes per entry); the solve holds
    T, its transpose, the ``restart + 1`` Krylov vectors of GMRES and a few work vectors.
    (Within 1% of the peak tracemalloc measures on 5 x 3 and 7 x 5 grids.)
    """
    nnz = int(n_cells) * N_ACTIONS * int(n_support)
    n = int(n_cells) * N_HEADINGS * N_ACTIONS
    idx = 4 if max(nnz, n) < 2**31 else 8  # scipy's index dtype
    mu = int(n_cells) * N_HEADINGS * N_ACTIONS * N_ACTIONS * 8
    csr = nnz * (8 + idx) + (n + 1) * idx
    build = mu + nnz * (8 + 8 + 8) + int(n_cells) * int(n_support) * 2 * 8 + nnz * 2 * idx + csr
    if not solve:
        return int(build)
    return int(max(build, 2 * csr + (_GMRES_RESTART + 1 + 8) * n * 8))


def _check_memory(pf: PolicyFeatures, P: np.ndarray, solve: bool, max_memory) -> None:
    C = pf.grid.n_cells
    ns = int(np.count_nonzero(P))
    what = (f"the full chain ({pf.grid.n_x} x {pf.grid.n_y} cells x {N_HEADINGS} headings x "
            f"{N_ACTIONS} previous actions, {C * N_ACTIONS * ns:,} entries"
            + (", and its stationary solve)" if solve else ")"))
    check_memory(full_chain_nbytes(C, ns, solve), what, _HINT, max_memory)


def _full_policy(pf: PolicyFeatures, theta) -> np.ndarray:
    """mu(u | c, h, u') of Eq. (2) for every state, shape (n_cells, 72, 19, 19) (u' then u)."""
    g = pf.grid
    if (pf.heading_index < 0).any():
        raise InputError("the full chain needs a feature table over all 72 heading bins")
    coef = pf.coef(theta)
    c = np.arange(g.n_cells)
    cx, cy = np.divmod(c, g.n_y)
    out = np.empty((g.n_cells, N_HEADINGS, N_ACTIONS, N_ACTIONS))
    for h in range(N_HEADINGS):  # 72 headings, each vectorized over cells and u'
        for up in range(N_ACTIONS):
            raw = pf.raw(cx, cy, np.full(c.size, h), np.full(c.size, up))
            s = raw @ coef
            s -= s.max(axis=1, keepdims=True)
            e = np.exp(s)
            out[:, h, up] = e / e.sum(axis=1, keepdims=True)
    return out


def full_chain(pf: PolicyFeatures, theta, kernel: np.ndarray | None = None,
               max_memory: int | str | None = None) -> sp.csr_matrix:
    """The MDP's chain over states (cell, heading, previous action) under mu_theta.

    State index ``(c * 72 + h) * 19 + u'``.  From (c, h, u') the agent draws u from mu, then
    (d, h') from the kernel, and moves to (c + d, h', u).  For small grids only (the matrix
    has about 210 entries per row).

    Raises
    ------
    InputError
        The chain would need more than ``max_memory`` (bytes or a size like ``"4GB"``;
        default the memory available), checked before anything is allocated.
    """
    P = transition_kernel() if kernel is None else kernel
    _check_memory(pf, P, False, max_memory)
    g = pf.grid
    mu = _full_policy(pf, theta)  # (C, H, U', U)
    nbr = _neighbours(g)  # (C, 4)
    kk, jj, dd, kn = np.nonzero(P)  # kernel support: (h, u, d, h')
    pv = P[kk, jj, dd, kn]
    C = g.n_cells
    n = C * N_HEADINGS * N_ACTIONS
    # for each cell c, prev action u' and kernel entry e: prob mu[c, h_e, u', u_e] * P_e
    cc = np.arange(C)[:, None, None]
    upp = np.arange(N_ACTIONS)[None, :, None]
    rows = (cc * N_HEADINGS + kk[None, None, :]) * N_ACTIONS + upp
    cols = (nbr[:, dd][:, None, :] * N_HEADINGS + kn[None, None, :]) * N_ACTIONS + jj[None, None, :]
    vals = mu[cc, kk[None, None, :], upp, jj[None, None, :]] * pv[None, None, :]
    T = sp.csr_matrix((vals.ravel(), (rows.ravel(), np.broadcast_to(cols, rows.shape).ravel())),
                      shape=(n, n))
    return T


def full_chain_average_reward(pf: PolicyFeatures, theta, reward: np.ndarray,
                              kernel: np.ndarray | None = None, tol: float = 1e-13,
                              max_iter: int = 20000, max_memory: int | str | None = None
                              ) -> tuple[float, np.ndarray, dict]:
    """Exact average reward of the full MDP (small grids), for tests of Algorithm 1.

    The stationary distribution of :func:`full_chain` is found by GMRES on the nonsingular
    system ``(I - T' + u 1') pi = u`` (u uniform), whose solution is the stationary
    distribution of an irreducible chain, to the stated tolerance on ``||pi T - pi||_1``;
    a lazy power iteration finishes it if GMRES stalls.

    Returns
    -------
    (average reward, pi of shape (n_cells, 72, 19), info)

    Raises
    ------
    InputError
        The chain and its solve would need more than ``max_memory`` (default the memory
        available), checked before anything is allocated.
    """
    g = pf.grid
    P = transition_kernel() if kernel is None else kernel
    _check_memory(pf, P, True, max_memory)
    T = full_chain(pf, theta, P, max_memory=max_memory)
    n = T.shape[0]
    TT = T.T.tocsr()
    u = np.full(n, 1.0 / n)
    op = sla.LinearOperator((n, n), matvec=lambda x: x - TT @ x + u * x.sum(), dtype=float)
    with threadpool_limits(limits=1, user_api="blas"):
        x, info = sla.gmres(op, u, x0=u.copy(), rtol=1e-14, atol=0.0, restart=_GMRES_RESTART,
                            maxiter=50)
    pi = np.maximum(x, 0.0)
    pi /= pi.sum()
    it = 0
    res = float(np.abs(TT @ pi - pi).sum())
    while res > tol and it < max_iter:  # lazy power iteration (aperiodic, same pi)
        pi = 0.5 * (pi + TT @ pi)
        it += 1
        if it % 50 == 0:
            res = float(np.abs(TT @ pi - pi).sum())
    res = float(np.abs(TT @ pi - pi).sum())
    R = np.asarray(reward, dtype=float).ravel()
    r_state = np.repeat(R, N_HEADINGS * N_ACTIONS)
    return float(r_state @ pi), pi.reshape(g.n_cells, N_HEADINGS, N_ACTIONS), \
        {"residual": res, "gmres_info": int(info), "power_steps": it}
