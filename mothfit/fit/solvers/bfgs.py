"""The paper's solver: quasi-Newton BFGS on the objective and its subgradient (S1 Text).

The objective L(theta) + lam ||theta||_1 (Eq. 7, mean scale) is minimized by BFGS started
at theta = 0 with the subgradient g(theta) + lam sign(theta), sign(0) = 0 (paper Eq. S.3):

1. ``scipy.optimize.minimize(method="BFGS")`` with the paper's tolerance (gtol 1e-20, i.e.
   run until it stalls). On this nonsmooth objective scipy's strong-Wolfe line search
   stalls ("precision loss") as soon as a coefficient the penalty wants at zero gets close
   to it; measured on random problems, the objective is then still 1e-6 to 1e-5 (relative)
   above the optimum.
2. When that happens before the duality gap reaches ``tol``, BFGS continues from scipy's
   point with a WEAK Wolfe line search (bisection/doubling, Lewis & Overton 2013,
   "Nonsmooth optimization via quasi-Newton methods"), the line search that makes BFGS work
   on nonsmooth functions. ``phase="scipy"`` skips this continuation (the paper's solver
   alone).

BFGS never lands on an exact zero: the coefficients the L1 penalty zeroes come out small
but nonzero (docs/fit.md gives the measured size), so the KKT violation stays near lam on
those coordinates. The stopping criterion is therefore the duality gap, continuous in theta.
"""

from __future__ import annotations

import numpy as np
from scipy.optimize import minimize

from ._base import Solver, SolverResult

__all__ = ["BFGS", "solve"]

#: scipy's gradient tolerance: the paper's code asks for 1e-20, i.e. run until stalled.
PAPER_GTOL = 1e-20
#: Sufficient decrease and curvature constants of the weak Wolfe line search.
WOLFE_C1, WOLFE_C2 = 1e-4, 0.9
#: Bisection/doubling steps of one weak Wolfe line search.
WOLFE_MAX_STEPS = 60
#: Default duality-gap tolerance. The dual point built from a BFGS iterate is loose while
#: the near-zero coefficients are not exactly zero, so the gap can sit near 1e-8 with the
#: objective already exact to 1e-15 (measured); the line search then has nothing left.
DEFAULT_GAP_TOL = 1e-7
PHASES = ("scipy+weak_wolfe", "scipy")


def _weak_wolfe_bfgs(fun, gap, x, tol, max_iter):
    """BFGS with a weak Wolfe line search from x; stops at gap(x) <= tol or no step."""
    f, g = fun(x)
    n = x.size
    eye = np.eye(n)
    Hinv = eye.copy()
    it = nfev = 0
    for it in range(1, max_iter + 1):
        d = -Hinv @ g
        gd = g @ d
        if gd >= 0:  # not a descent direction: restart the metric
            Hinv = eye.copy()
            d, gd = -g, -(g @ g)
        lo, hi, t = 0.0, np.inf, 1.0
        for _ in range(WOLFE_MAX_STEPS):
            fn, gn = fun(x + t * d)
            nfev += 1
            if fn > f + WOLFE_C1 * t * gd:
                hi = t
            elif gn @ d < WOLFE_C2 * gd:
                lo = t
            else:
                break
            t = 0.5 * (lo + hi) if np.isfinite(hi) else 2.0 * lo
        else:
            return x, it, nfev, "line_search_failed"
        s = t * d
        yv = gn - g
        x, f, g = x + s, fn, gn
        sy = s @ yv
        if sy > 0:
            rho = 1.0 / sy
            V = eye - rho * np.outer(s, yv)
            Hinv = V @ Hinv @ V.T + rho * np.outer(s, s)
        if gap(x) <= tol:
            return x, it, nfev, "optimal"
    return x, it, nfev, "max_iter"


class BFGS(Solver):
    """BFGS on the subgradient from theta = 0 (paper S1 Text); see the module docstring.

    Parameters
    ----------
    tol : float
        Duality gap regarded as converged (a ConvergenceWarning is raised above it).
    max_iter : int
        Iterations allowed in each phase.
    phase : {"scipy+weak_wolfe", "scipy"}
        ``"scipy"``: the paper's scipy BFGS only.
    """

    name = "bfgs"
    datafit_needs = ("value_and_gradient", "duality_gap", "n_features")
    penalty_needs = ("value", "subdiff_distance", "lam")

    def __init__(self, tol: float = DEFAULT_GAP_TOL, max_iter: int = 2000, verbose: bool = False,
                 phase: str = "scipy+weak_wolfe"):
        super().__init__(tol=tol, max_iter=max_iter, verbose=verbose)
        if phase not in PHASES:
            raise ValueError(f"phase must be one of {PHASES}, got {phase!r}")
        self.phase = phase

    def _solve(self, datafit, penalty, theta0):
        lam = penalty.lam

        def fun(theta):
            val, g = datafit.value_and_gradient(theta)
            return val + lam * np.abs(theta).sum(), g + lam * np.sign(theta)

        def gap(theta):
            return datafit.duality_gap(theta, lam)

        res = minimize(fun, theta0, jac=True, method="BFGS",
                       options={"gtol": PAPER_GTOL, "maxiter": self.max_iter, "disp": self.verbose})
        theta = res.x
        n_iter = int(res.nit)
        info = {"scipy_message": str(res.message), "scipy_nit": int(res.nit), "nfev": int(res.nfev),
                "scipy_gap": float(gap(theta))}
        status = "optimal" if info["scipy_gap"] <= self.tol else "stalled"
        if status != "optimal" and self.phase == "scipy+weak_wolfe":
            theta, it2, nfev2, status = _weak_wolfe_bfgs(fun, gap, theta, self.tol, self.max_iter)
            n_iter += it2
            info.update(weak_wolfe_nit=it2, nfev=info["nfev"] + nfev2)
        g_final = gap(theta)
        if g_final <= self.tol:
            status = "optimal"
        else:
            self._warn("duality gap", g_final, lam)
        return theta, n_iter, status, info


def solve(datafit, penalty, theta0=None, tol: float = DEFAULT_GAP_TOL, max_iter: int = 2000, **kwargs) -> SolverResult:
    """Minimize datafit + penalty with :class:`BFGS` (see its docstring)."""
    return BFGS(tol=tol, max_iter=max_iter, **kwargs).solve(datafit, penalty, theta0)
