"""The fast exact solver: proximal Newton with coordinate descent on the quadratic model.

At the current theta the datafit is replaced by its second-order model (glmnet-style, as
for the L1 logistic regression of Friedman, Hastie & Tibshirani 2010)::

    q(z) = g'(z - theta) + (z - theta)' H (z - theta) / 2 + lam ||z||_1

with g and H the gradient and Hessian of the mean NLL (paper Eqs. 5, 7; curvature
diag(p) - p p' per sample). With a handful of features H is a small dense matrix, so the
model is minimized by cyclic coordinate descent to high accuracy; each coordinate update is
a soft threshold, which is what puts EXACT zeros in theta. A backtracking line search on the
true objective (sufficient decrease of Lee, Sun & Saunders 2014) makes the step safe; near
the optimum the unit step is taken and convergence is quadratic.

Stopping criterion: the largest KKT violation ``max_j penalty.subdiff_distance`` <= tol.
"""

from __future__ import annotations

import numpy as np

from ._base import Solver, SolverResult

__all__ = ["ProxNewton", "solve"]

#: Sufficient-decrease fraction of the line search.
ARMIJO_FRACTION = 1e-4
#: Step halvings allowed before the line search gives up.
MAX_HALVINGS = 40
#: Coordinate-descent sweeps on one quadratic model.
MAX_SWEEPS = 1000
#: Relative rounding slack of the sufficient-decrease test: near the optimum the predicted
#: decrease is below the rounding error of a mean over ~1e6 terms, and the unit step is right.
ROUNDING_SLACK = 1e-13
#: Ridge added to zero diagonal curvature (a feature constant over the actions).
CURVATURE_FLOOR = 1e-12


def _cd_quadratic(theta, g, H, lam, tol):
    """argmin_z g'(z - theta) + (z - theta)'H(z - theta)/2 + lam ||z||_1 by cyclic CD."""
    p = theta.size
    z = theta.copy()
    d = np.zeros(p)           # z - theta
    Hd = np.zeros(p)          # H @ d, kept up to date
    diag = np.maximum(np.diag(H), CURVATURE_FLOOR)
    for _ in range(MAX_SWEEPS):
        biggest = 0.0
        for j in range(p):
            # derivative of the smooth part at z_j = 0 change: g_j + (H d)_j - H_jj z_j + H_jj theta_j
            r = g[j] + Hd[j] - diag[j] * z[j]
            # minimize diag/2 z^2 + r z + lam |z|
            zj = -np.sign(r) * max(abs(r) - lam, 0.0) / diag[j]
            delta = zj - z[j]
            if delta != 0.0:
                z[j] = zj
                d[j] += delta
                Hd += H[:, j] * delta
                biggest = max(biggest, abs(delta))
        if biggest <= tol:
            break
    return z


class ProxNewton(Solver):
    """Proximal Newton (coordinate descent on the quadratic model, exact zeros).

    Parameters
    ----------
    tol : float
        Stop when the largest KKT violation is <= tol.
    max_iter : int
        Newton steps allowed.
    """

    name = "fast"
    datafit_needs = ("value", "derivatives", "value_and_gradient", "duality_gap", "n_features")
    penalty_needs = ("value", "subdiff_distance", "lam")

    def _derivs(self, datafit, theta):
        # the datafit caches its last pass: a warm start at the previous lambda's solution
        # costs no pass over the data
        return datafit.derivatives(theta)

    def _solve(self, datafit, penalty, theta0):
        lam = penalty.lam
        theta = theta0.copy()
        val, g, H = self._derivs(datafit, theta)
        n_iter, status, kkt = 0, "optimal", np.inf
        for n_iter in range(self.max_iter + 1):
            kkt = float(np.max(penalty.subdiff_distance(theta, g)))
            if kkt <= self.tol:
                break
            if n_iter == self.max_iter:
                status = "max_iter"
                self._warn("kkt", kkt, lam)
                break
            z = _cd_quadratic(theta, g, H, lam, tol=1e-3 * min(self.tol, kkt))
            d = z - theta
            l1 = np.abs(theta).sum()
            decrease = g @ d + lam * (np.abs(z).sum() - l1)   # <= 0 by construction
            f0 = val + lam * l1
            t = 1.0
            for _ in range(MAX_HALVINGS):
                cand = theta + t * d if t < 1.0 else z   # t = 1 keeps z's exact zeros
                # the unit step is the usual one: evaluate all derivatives there at once
                v_new = self._derivs(datafit, cand)[0] if t == 1.0 else datafit.value(cand)
                slack = ROUNDING_SLACK * max(1.0, abs(f0))
                if v_new + lam * np.abs(cand).sum() <= f0 + ARMIJO_FRACTION * t * decrease + slack:
                    break
                t *= 0.5
            else:
                status = "line_search_failed"
                self._warn("kkt", kkt, lam)
                break
            theta = cand
            val, g, H = self._derivs(datafit, theta)
        return theta, n_iter, status, {}


def solve(datafit, penalty, theta0=None, tol: float = 1e-10, max_iter: int = 100) -> SolverResult:
    """Minimize datafit + penalty with :class:`ProxNewton` (see its docstring)."""
    return ProxNewton(tol=tol, max_iter=max_iter).solve(datafit, penalty, theta0)
