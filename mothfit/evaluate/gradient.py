"""The exact gradient of the Eq. (11) average reward J(theta) = R . pi(theta).

Differentiating ``pi (I - T) = 0`` and ``pi 1 = 1`` (``docs/refine.md``, after the note
``policy-gradient.md``): with h a solution of the Poisson equation

    (I - T) h = R - J 1,

    dJ / dtheta_j = sum_c pi_c D[c, j],    D[c, j] = sum_d (dT[c, n(c, d)] / dtheta_j) h[n(c, d)].

The derivative of a row of the reduced chain (Eq. 11) is the score-function form

    dT[c, d] / dtheta_j = 1/8 sum_w sum_u' f(u') sum_u mu(u | c, w, u') psi_j(c, w, u', u) P(d | w, u)

with psi = phi - E_mu[phi] (paper Eq. 8) on the standardized scale (the raw feature over its
scale; the shift cancels). The gradient needs dT only along h, so :func:`derivative_along`
forms D in one compiled pass over the cells (``mothfit.evaluate.gradient_kernels``) after the
evaluation's pass and solve: the sums over actions carry the single value
``k(u) = sum_d P(d | w, u) h[n(c, d)]`` instead of the 4 move probabilities, and the
previous action, which enters mu only through the History factor exp(c |u - u'|) = r^|u - u'|,
is summed by products with the matrix r^|u - u'| (``mothfit.policy.kms``; where the History span
|c| 18 exceeds ``mothfit.policy.kms.KMS_SPAN`` nats every sum is formed directly). The Poisson
equation is solved with the LU of the stationary solve
(``mothfit.evaluate.stationary.StationarySolve.poisson``): one transposed pair of triangular solves.
The same D gives the derivative of the conditioning (:func:`log_condition_gradient`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ..core.errors import InputError
from ..policy.compiled import PolicyFeatures, history_terms, score_terms
from ..policy.kms import KMS_SPAN, history_ratio
from .chain import _neighbours, _pass_inputs, chain_matrix, move_probabilities
from .gradient_kernels import _derivative_along, _derivative_along_kms
from .stationary import stationary_solve

__all__ = ["KMS_SPAN", "MAX_CONDITION", "ExactGradient", "derivative_along", "chain_and_derivative", "average_reward_gradient",
           "log_condition_gradient"]

#: Largest conditioning ``ExactGradient.condition`` (steps for the chain to forget its start)
#: at which J is trusted: rounding of the chain's entries (1e-16) moves J by up to about
#: condition x 1e-16, here 1e-6, what a line search comparing values needs (the experimental
#: forest's moth policy: about 10^4; an unguarded optimizer climbed to 2.5e16, where J jumped
#: from 0.62 to 0.01 as theta moved by 1e-3).
MAX_CONDITION: float = 1e10


def derivative_along(pf: PolicyFeatures, theta, weights, values, kernel: np.ndarray | None = None,
                     headings: np.ndarray | None = None) -> np.ndarray:
    """The derivative of the reduced chain's rows (Eq. 11) along a value per move, in one pass.

    Parameters
    ----------
    pf, theta, weights, kernel, headings
        As for :func:`mothfit.evaluate.chain.reduced_chain`.
    values : ndarray of shape (n_cells, 4)
        ``values[c, d]``: a value of the move d = E, N, W, S from cell c (for the gradient,
        h at the cell it goes to).

    Returns
    -------
    ndarray of shape (n_cells, p)
        ``D[c, j] = sum_d dP(d | c) / dtheta_j values[c, d]``, standardized-feature weights.
        A constant added to a row of ``values`` leaves it unchanged (the rows of T sum to one).
    """
    hs, w, K = _pass_inputs(pf, weights, kernel, headings)
    n = pf.grid.n_cells
    v = np.ascontiguousarray(values, dtype=float)
    if v.shape != (n, 4):
        raise InputError(f"values must have shape ({n}, 4), one per cell and move; got {v.shape}")
    coef = pf.coef(theta)
    scale = np.asarray(pf.scale, dtype=float)
    out = np.empty((n, pf.p))
    lin, step_thr, step_coef, energy_score, term = score_terms(pf, coef)
    args = (pf.osd, pf.of, pf.heading_index, hs, lin, step_thr, step_coef, energy_score,
            np.asarray(pf.energy, dtype=float), term, scale, w)
    r = history_ratio(pf.kinds, coef)  # H[u', u] = c_hist |u - u'|, r = exp(c_hist)
    if r is not None:
        _derivative_along_kms(*args, r, K, v, out)
    else:
        _derivative_along(*args, *history_terms(pf, coef), K, v, out)
    return out


def chain_and_derivative(pf: PolicyFeatures, theta, weights, kernel: np.ndarray | None = None,
                         headings: np.ndarray | None = None) -> tuple[sp.csr_matrix, np.ndarray]:
    """The reduced chain T of Eq. (11) and its whole derivative dT/dtheta.

    For inspecting the chain's sensitivity: one :func:`derivative_along` per move (the
    gradient itself needs only one, along h).

    Returns
    -------
    T : scipy.sparse.csr_matrix of shape (n_cells, n_cells)
        :func:`mothfit.evaluate.chain.reduced_chain`.
    dT : ndarray of shape (n_cells, 4, p)
        ``dT[c, d, j] = d T[c, n(c, d)] / d theta_j`` for the moves d = E, N, W, S; every
        ``dT[c, :, j]`` sums to zero.
    """
    moves = move_probabilities(pf, theta, weights, kernel, headings)
    dT = np.empty(moves.shape + (pf.p,))
    for d in range(4):
        e = np.zeros_like(moves)
        e[:, d] = 1.0
        dT[:, d] = derivative_along(pf, theta, weights, e, kernel, headings)
    return chain_matrix(pf.grid, moves), dT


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
        ``chain`` (the evaluation's pass, ``mothfit.evaluate.chain.move_probabilities``), ``stationary``
        (the LU solve), ``adjoint`` (the Poisson solve), ``derivative`` (the pass of
        :func:`derivative_along` and its contraction with pi), ``condition``.
    chain : scipy.sparse.csr_matrix
        The reduced chain T (``mothfit.evaluate.chain.reduced_chain``; for the damped iteration of an
        evaluation).
    condition : float
        ``(max h - min h) / max |R - J|``: how many steps, in the reward's units, the chain
        takes to forget where it started (the size of its group inverse on R). About 10^4 for
        the moth policy in the experimental forest; rounding the chain's entries moves J by
        up to about condition x 1e-16. When a policy nearly closes a set of cells on itself
        it grows without bound, and pi (so J) is then not determined by the arithmetic: J jumps between the values of the nearly closed sets as theta moves by
        1e-3 (``docs/evaluate.md``). ``mothfit.refine.optimize`` keeps its optimizers below
        :data:`MAX_CONDITION`.
    log_condition_gradient : ndarray of shape (p,)
        d log(condition) / dtheta, by a second adjoint solve (:func:`log_condition_gradient`).
    trusted : bool
        The stationary solve's raw residual is at rounding level
        (``mothfit.evaluate.stationary.StationarySolve.trusted``); else value, gradient and condition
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
                            kernel: np.ndarray | None = None, pin: int = 0, lu: str | None = None) -> ExactGradient:
    """J(theta) = R . pi of the reduced chain (Eq. 11) and dJ/dtheta by one adjoint solve.

    Parameters
    ----------
    pf : PolicyFeatures
    theta : array_like of shape (p,)
    reward : ndarray of shape (n_x, n_y)
    weights : array_like of shape (19,)
        Previous-action distribution (``mothfit.world.builder.action_frequencies``).
    kernel : ndarray, optional
    pin : int
        The cell the stationary solve fixes first (``mothfit.evaluate.stationary.stationary_solve``; an
        optimizer passes the last point's ``argmax pi``).
    lu : {"auto", "superlu", "pardiso"}, optional
        The stationary solve's sparse LU (``mothfit.evaluate.stationary.lu_backend``; by default
        ``$MOTHFIT_LU``, else "auto": PARDISO on large chains when the extra is installed).

    Returns
    -------
    ExactGradient
    """
    g = pf.grid
    R = np.asarray(reward, dtype=float)
    if R.shape != g.shape:
        raise InputError(f"reward map shape {R.shape} differs from the grid {g.shape}")
    t0 = time.perf_counter()
    T = chain_matrix(g, move_probabilities(pf, theta, weights, kernel))
    t1 = time.perf_counter()
    sol = stationary_solve(T, g.shape, pin, lu)
    t2 = time.perf_counter()
    r = R.ravel()
    J = float(r @ sol.pi)
    h = sol.poisson(r - J)
    t3 = time.perf_counter()
    D = derivative_along(pf, theta, weights, h[_neighbours(g)], kernel)
    grad = np.einsum("c,cj->j", sol.pi, D)  # not BLAS: its sums' order follows its threads
    t4 = time.perf_counter()
    condition, dlogc = log_condition_gradient(sol, r, J, grad, h, D)
    t5 = time.perf_counter()
    return ExactGradient(J, grad, sol.pi.reshape(g.shape), h.reshape(g.shape), sol.residual,
                         {"chain": t1 - t0, "stationary": t2 - t1, "adjoint": t3 - t2, "derivative": t4 - t3,
                          "condition": t5 - t4}, T, condition, dlogc, bool(sol.trusted))


def log_condition_gradient(sol, r, J, grad, h, D) -> tuple[float, np.ndarray]:
    """The conditioning ``kappa = (h_a - h_b) / |r_k - J|`` and d log(kappa) / dtheta.

    a, b are the cells of the largest and smallest h, k the cell of the largest |r - J|
    (kappa is smooth wherever they are unique). Differentiating the Poisson equation,
    ``(I - T) dh = dT h - dJ 1``; with w the solution of ``w (I - T) = e_a - e_b`` (one more
    pair of triangular solves with the stationary solve's LU,
    :meth:`mothfit.evaluate.stationary.StationarySolve.left_poisson`) and D = dT h (the gradient's
    :func:`derivative_along`),

        d(h_a - h_b) = w . D - dJ (w . 1),    d|r_k - J| = -sign(r_k - J) dJ.

    Parameters
    ----------
    sol : StationarySolve
    r : ndarray of shape (n,)
        The reward, flat.
    J, grad : float, ndarray of shape (p,)
        The average reward and its gradient.
    h : ndarray of shape (n,)
        The Poisson solution.
    D : ndarray of shape (n, p)
        ``dT h``: :func:`derivative_along` with h at the cell each move goes to.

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
    dspan = np.einsum("c,cj->j", w, D) - grad * w.sum()
    dspread = -np.sign(dev[k]) * grad
    return float(kappa), dspan / span - dspread / spread
