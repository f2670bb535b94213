"""The stationary distribution of a chain: pi = pi T, exact and as published (Eqs. 3 and 11).

The expected average reward of Eq. (3) is ``R . pi`` with pi the stationary distribution of
the reduced chain T of Eq. (11) (``mothfit.chain``).  Two ways to get pi, reported side by
side by ``mothfit.evaluate``; both take any row-stochastic ``scipy.sparse`` matrix and need
no policy:

* exact (:func:`stationary_distribution`): a sparse direct LU solve (SuperLU, minimum-degree
  ordering on A + A') of ``(T' - I) pi = 0`` with pi_0 fixed, then normalized; the residual
  ``||pi T - pi||_1`` is returned with it (about 1e-16 on the experimental forest).  A power
  method would need on the order of the chain's mixing time (tens of thousands of steps on a
  600 x 600 torus) and never converges for periodic chains (even-sized artificial forests
  make the 4-neighbour walk bipartite); the direct solve has neither problem.
* published (:func:`damped_iteration`): :data:`N_DAMPED` = 1000 steps of
  ``p <- 0.01 p + 0.99 T'p`` from the empirical occupancy mixed with :data:`UNIFORM_MIX` = 1%
  uniform (experimental forest) or from uniform (artificial forests).  It need not reach
  stationarity.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

__all__ = [
    "DAMPING",
    "N_DAMPED",
    "UNIFORM_MIX",
    "StationarySolve",
    "stationary_solve",
    "stationary_distribution",
    "damped_iteration",
]

#: Weight kept on p in the published damped iteration p <- 0.01 p + 0.99 T'p.
DAMPING: float = 0.01
#: Steps of the published damped iteration.
N_DAMPED: int = 1000
#: Uniform share mixed into the empirical occupancy that starts the damped iteration.
UNIFORM_MIX: float = 0.01


@dataclass(frozen=True)
class StationarySolve:
    """The stationary distribution of a chain and the factorization that found it.

    Attributes
    ----------
    pi : ndarray of shape (n,)
        ``pi T = pi``, summing to one.
    residual : float
        ``||pi T - pi||_1``.
    lu : scipy.sparse.linalg.SuperLU or None
        LU of ``(T' - I)`` without its first row and column (None for n = 1); reused by
        :meth:`poisson` for the adjoint system.
    """

    pi: np.ndarray
    residual: float
    lu: object

    def poisson(self, g: np.ndarray) -> np.ndarray:
        """The solution h of ``(I - T) h = g`` with ``h_0 = 0``, for g with ``pi . g = 0``.

        ``(I - T)`` without its first row and column is ``-B'`` for the factorized
        ``B = (T' - I)[1:, 1:]``, so one transposed solve with the same LU gives h.
        """
        g = np.asarray(g, dtype=float).ravel()
        h = np.zeros(g.size)
        if self.lu is not None:
            h[1:] = self.lu.solve(-g[1:], trans="T")
        return h


def stationary_solve(T: sp.spmatrix) -> StationarySolve:
    """Exact stationary distribution pi = pi T of an irreducible chain (sparse direct solve).

    Solves ``(T' - I) pi = 0`` with pi_0 = 1 by removing the first equation and unknown
    (SuperLU, ``MMD_AT_PLUS_A`` ordering), then normalizes; the factorization is kept.
    """
    n = T.shape[0]
    if n == 1:
        return StationarySolve(np.ones(1), 0.0, None)
    A = (sp.csr_matrix(T).T - sp.identity(n, format="csr")).tocsc()
    B = A[1:, 1:].tocsc()
    rhs = -A[1:, 0].toarray().ravel()
    lu = sla.splu(B, permc_spec="MMD_AT_PLUS_A")
    x = lu.solve(rhs)
    pi = np.concatenate([[1.0], x])
    pi = np.maximum(pi, 0.0)
    pi /= pi.sum()
    residual = float(np.abs(T.T @ pi - pi).sum())
    return StationarySolve(pi, residual, lu)


def stationary_distribution(T: sp.spmatrix) -> tuple[np.ndarray, float]:
    """Exact stationary distribution pi = pi T of an irreducible chain (sparse direct solve).

    Solves ``(T' - I) pi = 0`` with pi_0 = 1 by removing the first equation and unknown
    (SuperLU, ``MMD_AT_PLUS_A`` ordering), then normalizes (:func:`stationary_solve`).

    Returns
    -------
    pi : ndarray of shape (n,)
        Sums to one.
    residual : float
        ``||pi T - pi||_1``.
    """
    sol = stationary_solve(T)
    return sol.pi, sol.residual


def damped_iteration(T: sp.spmatrix, p0, n_steps: int = N_DAMPED, damping: float = DAMPING) -> np.ndarray:
    """The published iteration ``p <- damping p + (1 - damping) T'p`` for ``n_steps`` steps."""
    p = np.asarray(p0, dtype=float).copy()
    TT = sp.csr_matrix(T).T.tocsr()
    for _ in range(int(n_steps)):  # 1000 sparse products; each is vectorized
        p = damping * p + (1.0 - damping) * (TT @ p)
    return p
