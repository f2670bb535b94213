"""The stationary distribution of a chain: pi = pi T, exact and as published (Eqs. 3 and 11).

The expected average reward of Eq. (3) is ``R . pi`` with pi the stationary distribution of
the reduced chain T of Eq. (11) (``mothfit.evaluate.chain``).  Two ways to get pi, reported side by
side by ``mothfit.evaluate``; both take any row-stochastic ``scipy.sparse`` matrix and need
no policy:

* exact (:func:`stationary_distribution`): a sparse direct LU solve (SuperLU) of
  ``(T' - I) pi = 0`` with one pi_k fixed, then normalized; the residual ``||pi T - pi||_1`` is
  returned with it (about 1e-16 on the experimental forest). For a chain over the cells of a
  periodic grid (give its ``shape``) the unknowns are ordered by nested dissection of the
  torus (:func:`torus_dissection`) and factorized without pivoting, which is stable here:
  ``(I - T)`` without a row and column is a nonsingular M-matrix, and Gaussian elimination
  keeps that property. On the 605 x 599-cell experimental forest this cuts the fill by a
  sixth and the factorization time by about three against SuperLU's minimum-degree ordering
  (``docs/benchmarks.md``); any other chain uses that ordering (``MMD_AT_PLUS_A``). With the
  optional extra ``[pardiso]`` installed, chains of at least :data:`PARDISO_MIN_CELLS` cells
  are factorized by MKL's PARDISO instead (``mothfit.evaluate.pardiso``: the ordering done once per
  pattern, the numbers on every core); ``lu=`` or ``$MOTHFIT_LU`` chooses (:func:`lu_backend`).  A power
  method would need on the order of the chain's mixing time (tens of thousands of steps on a
  600 x 600 torus) and never converges for periodic chains (even-sized artificial forests
  make the 4-neighbour walk bipartite); the direct solve has neither problem.
* published (:func:`damped_iteration`): :data:`N_DAMPED` = 1000 steps of
  ``p <- 0.01 p + 0.99 T'p`` from the empirical occupancy mixed with :data:`UNIFORM_MIX` = 1%
  uniform (experimental forest) or from uniform (artificial forests).  It need not reach
  stationarity.
"""

from __future__ import annotations

import os
from dataclasses import dataclass

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as sla

from ..core.errors import InputError
from . import pardiso

__all__ = [
    "DAMPING",
    "LU_BACKENDS",
    "PARDISO_MIN_CELLS",
    "N_DAMPED",
    "UNIFORM_MIX",
    "StationarySolve",
    "stationary_solve",
    "stationary_distribution",
    "damped_iteration",
    "torus_dissection",
    "lu_backend",
    "describe_solve",
]

#: Weight kept on p in the published damped iteration p <- 0.01 p + 0.99 T'p.
DAMPING: float = 0.01
#: Steps of the published damped iteration.
N_DAMPED: int = 1000
#: Uniform share mixed into the empirical occupancy that starts the damped iteration.
UNIFORM_MIX: float = 0.01
#: Largest block of cells :func:`torus_dissection` leaves undivided.
DISSECTION_LEAF: int = 16
#: A solve is trusted when the raw solution's ``||pi T - pi||_1`` is at most this (and its
#: negative weight at most :data:`NEGATIVE_TOL`; :func:`stationary_solve`).
TRUST_TOL: float = 1e-12
#: The fixed unknown's pi must be at least this share of the largest pi, or the solve is
#: redone fixing the cell the raw solution points at (the Poisson solves need that too).
PIN_SHARE: float = 1e-3
#: Negative weight a trusted raw solution may carry (normalized): what rounding leaves in the
#: cells of least mass of a chain of conditioning 1e8.
NEGATIVE_TOL: float = 1e-8
#: Solves :func:`stationary_solve` tries, each fixing the cell the last one points at.
MAX_SOLVES: int = 3
#: The sparse LU of a stationary solve: ``"superlu"`` (scipy's, always there), ``"pardiso"``
#: (MKL's, the optional extra ``[pardiso]``, ``mothfit.evaluate.pardiso``) or ``"auto"``: PARDISO for
#: chains of at least :data:`PARDISO_MIN_CELLS` cells when it is installed, else SuperLU.
LU_BACKENDS: tuple[str, ...] = ("auto", "superlu", "pardiso")
#: Smallest chain ``"auto"`` gives to PARDISO; below it SuperLU takes milliseconds anyway.
PARDISO_MIN_CELLS: int = 20_000


def lu_backend(n: int, lu: str | None = None) -> str:
    """The LU a stationary solve of an n-cell chain uses: ``"superlu"`` or ``"pardiso"``.

    Parameters
    ----------
    n : int
        Cells of the chain.
    lu : {"auto", "superlu", "pardiso"}, optional
        The choice; by default ``$MOTHFIT_LU``, else ``"auto"`` (:data:`LU_BACKENDS`).

    Raises
    ------
    InputError
        An unknown choice, or ``"pardiso"`` without the extra (the message names it).
    """
    source = "lu" if lu is not None else "MOTHFIT_LU"
    choice = (lu if lu is not None else os.environ.get("MOTHFIT_LU", "") or "auto").strip().lower()
    if choice not in LU_BACKENDS:
        raise InputError(f"{source}={choice!r}: expected one of {', '.join(LU_BACKENDS)}")
    if choice == "pardiso" and not pardiso.available():
        raise InputError(f"{source}=pardiso: {pardiso.EXTRA_MESSAGE}")
    if choice == "auto":
        return "pardiso" if n >= PARDISO_MIN_CELLS and pardiso.available() else "superlu"
    return choice


def describe_solve(n: int, lu: str | None = None) -> str:
    """One line saying how :func:`stationary_solve` finds pi of an n-cell chain (for outputs)."""
    return (f"sparse direct LU ({lu_backend(n, lu)}) of (T' - I) pi = 0 with the pi of one heavy cell "
            "fixed, each solve checked (mothfit.evaluate.stationary.stationary_solve)")


@dataclass(frozen=True)
class StationarySolve:
    """The stationary distribution of a chain and the factorization that found it.

    Attributes
    ----------
    pi : ndarray of shape (n,)
        ``pi T = pi``, summing to one.
    residual : float
        ``||pi T - pi||_1``.
    lu : object with ``solve(b, trans="N"|"T")``, or None
        LU of ``B = (T' - I)`` without the row and column ``pin`` (a SuperLU, or one of B with
        its unknowns reordered, answering for B), None for n = 1; reused by :meth:`poisson`
        and :meth:`left_poisson` for the adjoint systems.
    pin : int
        The unknown fixed by the solve.
    trusted : bool
        The raw solution's residual is at rounding level (:data:`TRUST_TOL`, :data:`NEGATIVE_TOL`).
    backend : str
        The LU that factorized B (:func:`lu_backend`).
    """

    pi: np.ndarray
    residual: float
    lu: object
    pin: int = 0
    trusted: bool = True
    backend: str = "superlu"

    def _solve_others(self, b: np.ndarray, trans: str) -> np.ndarray:
        """x with ``x_pin = 0`` and ``B x = b`` ("N") or ``B' x = b`` ("T") on the other entries."""
        b = np.asarray(b, dtype=float).ravel()
        x = np.zeros(b.size)
        if self.lu is not None:
            keep = np.delete(np.arange(b.size), self.pin)
            x[keep] = self.lu.solve(b[keep], trans=trans)
        return x

    def poisson(self, g: np.ndarray) -> np.ndarray:
        """The solution h of ``(I - T) h = g`` with ``h_pin = 0``, for g with ``pi . g = 0``.

        ``(I - T)`` without the row and column ``pin`` is ``-B'`` for the factorized B, so one
        transposed solve with the same LU gives h.
        """
        return self._solve_others(-np.asarray(g, dtype=float), "T")

    def left_poisson(self, v: np.ndarray) -> np.ndarray:
        """The solution w of ``w (I - T) = v`` with ``w_pin = 0``, for v summing to zero.

        The adjoint of :meth:`poisson`: ``(I - T)' = -(T' - I)``, whose columns sum to zero,
        so the equation ``pin`` follows from the others; one solve with the factorized B.
        """
        return self._solve_others(-np.asarray(v, dtype=float), "N")


def torus_dissection(n_x: int, n_y: int, leaf: int = DISSECTION_LEAF) -> np.ndarray:
    """A nested-dissection order of the cells ``c = x * n_y + y`` of an n_x x n_y torus.

    The lines x = 0 and y = 0 cut the torus into a plain (n_x - 1) x (n_y - 1) grid; that grid
    is halved across its longer side again and again (the halves first, the cutting line
    after them) down to blocks of at most ``leaf`` cells; the two wrap lines come last.
    Eliminating the unknowns in this order keeps the fill of a 4-neighbour chain's LU near
    ``n log n``.

    Returns
    -------
    ndarray of shape (n_x * n_y,)
        A permutation of ``range(n_x * n_y)``.
    """
    parts: list[np.ndarray] = []

    def block(x0, x1, y0, y1):
        return (np.arange(x0, x1)[:, None] * n_y + np.arange(y0, y1)[None, :]).ravel()

    stack = [("split", 1, n_x, 1, n_y)]
    while stack:  # an explicit stack: the depth-first order of the recursion, without its depth
        kind, x0, x1, y0, y1 = stack.pop()
        if kind == "emit" or (x1 - x0) * (y1 - y0) <= leaf:
            parts.append(block(x0, x1, y0, y1))
        elif x1 - x0 >= y1 - y0:
            m = (x0 + x1) // 2
            stack += [("emit", m, m + 1, y0, y1), ("split", m + 1, x1, y0, y1), ("split", x0, m, y0, y1)]
        else:
            m = (y0 + y1) // 2
            stack += [("emit", x0, x1, m, m + 1), ("split", x0, x1, m + 1, y1), ("split", x0, x1, y0, m)]
    parts += [np.arange(1, n_y), np.arange(n_x) * n_y]  # the wrap lines y = 0 (x > 0), x = 0
    return np.concatenate(parts).astype(np.int64)


def stationary_solve(T: sp.spmatrix, shape: tuple[int, int] | None = None, pin: int = 0,
                     lu: str | None = None) -> StationarySolve:
    """Exact stationary distribution pi = pi T of an irreducible chain (sparse direct solve).

    Solves ``(T' - I) pi = 0`` with pi_pin = 1 by removing that equation and unknown, then
    normalizes; the factorization is kept for the Poisson solves. Which unknown is fixed
    matters: the system without it is well conditioned when its cell carries much of pi (the
    chain returns to it soon), and can be hopeless when it carries almost none. On the
    experimental forest, under a policy that gathers the agents round a few trees, fixing cell
    0 (pi_0 1.8e-17, the largest pi 0.035) gave a raw solution with most of its weight
    negative, ``||pi T - pi||_1`` = 6e-8 and J = 0.014; fixing the cell of the largest pi gave
    J = 0.632 with ``||pi T - pi||_1`` = 1.5e-16 (``docs/evaluate.md``). So a solve is redone,
    up to :data:`MAX_SOLVES` in all, fixing the cell of the raw solution's largest magnitude,
    when it is untrusted (:data:`TRUST_TOL`) or its cell carries less than :data:`PIN_SHARE` of
    the largest pi (the Poisson solves need that too). Even a failed solve points at the
    heavy cells: ``x = pi / pi_pin`` is huge there, whatever the rounding did to its signs
    (in the case above it named the heaviest cell, where neither iterative refinement nor the
    damped iteration's heaviest cell, at 6e-10 of the largest pi, helped). The trusted solve
    whose cell carries most is returned; when none is trusted, the first, marked
    ``trusted = False``, and the caller decides (the exact optimizer rejects the point).

    Parameters
    ----------
    T : scipy.sparse matrix of shape (n, n)
        Row-stochastic.
    shape : (n_x, n_y), optional
        When T is a chain over the cells ``c = x * n_y + y`` of a periodic grid: the unknowns
        are ordered by :func:`torus_dissection` and factorized without pivoting. Otherwise
        SuperLU's ``MMD_AT_PLUS_A`` ordering with partial pivoting.
    pin : int
        The unknown fixed first (default 0; a caller that solves a sequence of nearby chains
        passes the last solve's ``argmax pi`` and mostly saves the later solves).
    lu : {"auto", "superlu", "pardiso"}, optional
        The sparse LU (:func:`lu_backend`; by default ``$MOTHFIT_LU``, else ``"auto"``). PARDISO
        orders the unknowns itself (METIS), so ``shape`` then only names the chain's size.
    """
    n = T.shape[0]
    backend = lu_backend(n, lu)
    if n == 1:
        return StationarySolve(np.ones(1), 0.0, None)
    T = sp.csr_matrix(T)
    A = (T.T - sp.identity(n, format="csr")).tocsc()
    solves, cell = [], int(pin) % n
    while cell not in [s.pin for s in solves] and len(solves) < MAX_SOLVES:
        sol, cell = _pinned_solve(T, A, shape, cell, backend)
        if sol.trusted and sol.pi[sol.pin] >= PIN_SHARE * sol.pi.max():
            return sol
        solves.append(sol)
    trusted = [s for s in solves if s.trusted]
    return max(trusted, key=lambda s: s.pi[s.pin] / s.pi.max()) if trusted else solves[0]


def _pinned_solve(T: sp.csr_matrix, A: sp.csc_matrix, shape, pin: int,
                  backend: str = "superlu") -> tuple[StationarySolve, int]:
    """The solve with pi_pin = 1, marked trusted or not (:func:`_normalized`), and the cell of
    the raw solution's largest magnitude (where the next solve should fix pi)."""
    n = T.shape[0]
    keep = np.delete(np.arange(n), pin)
    rhs = -A[keep, pin].toarray().ravel()
    if backend == "pardiso":
        lu = pardiso.factorize(A[keep][:, keep])
    elif shape is not None and int(shape[0]) * int(shape[1]) == n and min(shape) > 1:
        cells = torus_dissection(int(shape[0]), int(shape[1]))
        cells = cells[cells != pin]  # B's unknowns in elimination order, one indexing of A
        order = np.where(cells > pin, cells - 1, cells)  # the same, as indices into B
        lu = _PermutedLU(sla.splu(A[cells][:, cells].tocsc(), permc_spec="NATURAL", diag_pivot_thresh=0.0,
                                 options=dict(SymmetricMode=True)), order)
    else:
        lu = sla.splu(A[keep][:, keep].tocsc(), permc_spec="MMD_AT_PLUS_A")
    x = lu.solve(rhs)
    size = np.nan_to_num(np.abs(x), nan=0.0, posinf=np.inf)  # x has n - 1 >= 1 entries
    big = int(np.argmax(size))
    heavy = int(keep[big]) if size[big] > 1.0 else pin  # x_pin = 1
    pi, residual, trusted = _normalized(T, x, keep, pin)
    return StationarySolve(pi, residual, lu, pin, trusted, backend), heavy


def _normalized(T, x, keep, pin) -> tuple[np.ndarray, float, bool]:
    """pi from the raw solution x (pi_pin = 1; negatives clipped, then normalized), its
    residual ``||pi T - pi||_1``, and whether x is trusted: the residual of x itself, normalized,
    at most :data:`TRUST_TOL`, and its negative entries weighing at most :data:`NEGATIVE_TOL`."""
    p = np.empty(T.shape[0])
    p[pin] = 1.0
    p[keep] = x
    total = p.sum()
    if not (np.isfinite(total) and total > 0):
        return np.full(p.size, 1.0 / p.size), float("inf"), False
    p /= total
    raw_residual = float(np.abs(T.T @ p - p).sum())
    negative = float(-p[p < 0].sum())
    if negative == 0.0:  # nothing to clip
        return p, raw_residual, raw_residual <= TRUST_TOL
    pi = np.maximum(p, 0.0)
    pi /= pi.sum()
    residual = float(np.abs(T.T @ pi - pi).sum())
    return pi, residual, bool(raw_residual <= TRUST_TOL and negative <= NEGATIVE_TOL)


class _PermutedLU:
    """The LU of ``B[order][:, order]`` answering for B: ``solve(b, trans)`` solves B x = b."""

    def __init__(self, lu, order: np.ndarray):
        self.lu, self.order = lu, order

    def solve(self, b: np.ndarray, trans: str = "N") -> np.ndarray:
        x = np.empty_like(b, dtype=float)
        x[self.order] = self.lu.solve(np.asarray(b, dtype=float)[self.order], trans=trans)
        return x


def stationary_distribution(T: sp.spmatrix, shape: tuple[int, int] | None = None) -> tuple[np.ndarray, float]:
    """Exact stationary distribution pi = pi T of an irreducible chain (sparse direct solve).

    Solves ``(T' - I) pi = 0`` with pi_0 = 1 by removing the first equation and unknown, then
    normalizes (:func:`stationary_solve`, whose ``shape`` orders a grid chain's unknowns).

    Returns
    -------
    pi : ndarray of shape (n,)
        Sums to one.
    residual : float
        ``||pi T - pi||_1``.
    """
    sol = stationary_solve(T, shape)
    return sol.pi, sol.residual


def damped_iteration(T: sp.spmatrix, p0, n_steps: int = N_DAMPED, damping: float = DAMPING) -> np.ndarray:
    """The published iteration ``p <- damping p + (1 - damping) T'p`` for ``n_steps`` steps."""
    p = np.asarray(p0, dtype=float).copy()
    TT = sp.csr_matrix(T).T.tocsr()
    for _ in range(int(n_steps)):  # 1000 sparse products; each is vectorized
        p = damping * p + (1.0 - damping) * (TT @ p)
    return p
