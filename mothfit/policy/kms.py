"""Products with the Kac-Murdock-Szego matrix Q[i, j] = r^|i - j|: History's sums over actions.

History makes the Boltzmann policy of Eq. (2) proportional to E(u) r^|u - u'| with
r = exp(c), c the History weight (``mothfit.policy.compiled``): every sum over u of
mu(u | u') times a function of u, for all 19 previous actions u' at once, is a product with
Q (divided by the product of Q with E itself). Two recursions down the 19 rows replace the
19 x 19 product (:func:`kms_product`), and the History feature's own sums, the products with
|i - j| Q, follow from the same recursions (:func:`kms_moments`). The reduced chain
(``mothfit.evaluate.chain``) and its derivative (``mothfit.evaluate.gradient_kernels``) use them when
:func:`history_ratio` gives an r whose powers stay well inside float64.
"""

from __future__ import annotations

import numba
import numpy as np

from ..mdp.grid import N_ACTIONS
from .compiled import KIND_HISTORY

__all__ = ["KMS_SPAN", "history_ratio", "kms_product", "kms_moments"]

#: Largest History span |c| * 18 (nats) for which the passes use the r^|u - u'| recursions;
#: beyond it (r^18 near the limits of float64) every sum is formed directly.
KMS_SPAN: float = 600.0


def history_ratio(kinds, coef) -> float | None:
    """r = exp(c) for c the summed History weight of ``coef`` (0 without History: r = 1), or
    None when the span |c| * 18 exceeds :data:`KMS_SPAN` (the sums are then formed directly)."""
    c = float(np.asarray(coef, dtype=float)[np.asarray(kinds) == KIND_HISTORY].sum())
    return float(np.exp(c)) if abs(c) * (N_ACTIONS - 1) <= KMS_SPAN else None


@numba.njit(cache=True, inline="always")
def kms_product(X, r, Y, F, Bk):
    """Y = Q X for Q[i, j] = r^|i-j|, every column of X at once; F and Bk keep the recursions.

    Two recursions down the rows instead of a 19 x 19 product: with F_i = x_i + r F_{i-1}
    (the sum over j <= i) and B_i = x_i + r B_{i+1} (over j >= i), ``(Q x)_i = F_i + r B_{i+1}``.
    The inner loops run along a row, over all columns, so they vectorize. Every term is added,
    none subtracted.
    """
    n, ncol = X.shape
    for j in range(ncol):
        F[0, j] = X[0, j]
        Bk[n - 1, j] = X[n - 1, j]
    for i in range(1, n):
        for j in range(ncol):
            F[i, j] = X[i, j] + r * F[i - 1, j]
    for i in range(n - 2, -1, -1):
        for j in range(ncol):
            Bk[i, j] = X[i, j] + r * Bk[i + 1, j]
    for i in range(n - 1):
        for j in range(ncol):
            Y[i, j] = F[i, j] + r * Bk[i + 1, j]
    for j in range(ncol):
        Y[n - 1, j] = F[n - 1, j]


@numba.njit(cache=True, inline="always")
def kms_moments(F, Bk, r, YD, FD, BD):
    """YD = D X for D[i, j] = |i-j| r^|i-j|, for the first ``YD.shape[1]`` columns of the X
    whose recursions :func:`kms_product` left in F and Bk: the first moments obey
    ``FD_i = r (FD_{i-1} + F_{i-1})`` and ``BD_i = r (BD_{i+1} + B_{i+1})``, ``(D x)_i = FD_i + BD_i``."""
    n, ncol = YD.shape
    for j in range(ncol):
        FD[0, j] = 0.0
        BD[n - 1, j] = 0.0
    for i in range(1, n):
        for j in range(ncol):
            FD[i, j] = r * (FD[i - 1, j] + F[i - 1, j])
    for i in range(n - 2, -1, -1):
        for j in range(ncol):
            BD[i, j] = r * (BD[i + 1, j] + Bk[i + 1, j])
    for i in range(n):
        for j in range(ncol):
            YD[i, j] = FD[i, j] + BD[i, j]
