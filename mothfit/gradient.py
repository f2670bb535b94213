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
(``mothfit.gradient_kernels``) rather than a 19 x 19 product; where the History span
|c| 18 exceeds ``mothfit.kms.KMS_SPAN`` nats every sum is formed directly. The Poisson equation is solved with the LU of the
stationary solve (``mothfit.stationary.StationarySolve.poisson``): one transposed pair of
triangular solves.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
import scipy.sparse as sp

from ._io import InputError
from .chain import _neighbours, eval_headings
from .gradient_kernels import _chain_and_derivative, _chain_and_derivative_kms
from .grid import N_ACTIONS
from .kernel import transition_kernel
from .kms import KMS_SPAN, history_ratio
from .policy_features import PolicyFeatures, _history_terms
from .stationary import stationary_solve

__all__ = ["KMS_SPAN", "ExactGradient", "chain_and_derivative", "average_reward_gradient", "log_condition_gradient"]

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
    scale = np.asarray(pf.scale, dtype=float)
    r = history_ratio(pf.kinds, coef)  # H[u', u] = c_hist |u - u'|, r = exp(c_hist)
    if r is not None:
        _chain_and_derivative_kms(pf.osd, pf.of, pf.heading_index, hs, pf.kinds, pf.thresholds, coef, scale,
                                  pf.energy, w, r, K, out, dout)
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
                            kernel: np.ndarray | None = None, pin: int = 0, lu: str | None = None) -> ExactGradient:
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
    lu : {"auto", "superlu", "pardiso"}, optional
        The stationary solve's sparse LU (``mothfit.stationary.lu_backend``; by default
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
    T, dT = chain_and_derivative(pf, theta, weights, kernel)
    t1 = time.perf_counter()
    sol = stationary_solve(T, g.shape, pin, lu)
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
