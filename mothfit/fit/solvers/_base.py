"""What every solver shares: the result type, the certificates and the checked interface.

A solver minimizes ``datafit.value(theta) + penalty.value(theta)`` (paper Eq. 7 on the
mean-NLL scale). Each one declares the datafit and penalty methods it needs; the public
:meth:`Solver.solve` checks them (and ``theta0``) before the private ``_solve`` runs, times
the call and certifies the answer the same way for every solver: the largest KKT violation
(``penalty.subdiff_distance`` at the datafit gradient) and the duality gap of
:meth:`mothfit.fit.datafit.ConditionalLogit.duality_gap`.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field

import numpy as np

from ...core.errors import InputError

__all__ = ["ConvergenceWarning", "SolverResult", "Solver", "certify"]


class ConvergenceWarning(UserWarning):
    """A solver stopped before its stopping criterion was met."""


@dataclass(frozen=True)
class SolverResult:
    """The answer of one solver at one lambda.

    Attributes
    ----------
    theta : ndarray of shape (n_features,)
        The minimizer found (read-only).
    objective : float
        L(theta) + lam ||theta||_1 (mean NLL plus penalty, Eq. 7).
    n_iter : int
        Outer iterations (Newton steps, BFGS iterations, interior-point iterations).
    seconds : float
        Wall-clock time of the solve (Clarabel: includes the first CVXPY compilation).
    status : str
        ``"optimal"`` or what stopped the solver.
    kkt : float
        Largest KKT violation max_j dist(-g_j, lam * d|theta_j|).
    gap : float
        Duality gap (primal minus the dual value of the scaled-gradient dual point).
    solver : str
        Name of the solver.
    lam : float
        The penalty weight.
    """

    theta: np.ndarray
    objective: float
    n_iter: int
    seconds: float
    status: str
    kkt: float
    gap: float
    solver: str
    lam: float
    info: dict = field(default_factory=dict, compare=False)


def certify(datafit, penalty, theta) -> tuple[float, float, float]:
    """(objective, kkt, gap) of theta: the certificates every solver reports."""
    val, grad = datafit.value_and_gradient(theta)
    kkt = float(np.max(penalty.subdiff_distance(theta, grad)))
    gap = datafit.duality_gap(theta, penalty.lam, grad=grad, value=val)
    return val + penalty.value(theta), kkt, gap


class Solver:
    """Base class: subclasses set ``name``, the needs tuples, and implement ``_solve``.

    ``_solve(datafit, penalty, theta0)`` returns ``(theta, n_iter, status, info)``.
    """

    name = "base"
    datafit_needs: tuple[str, ...] = ("value_and_gradient", "duality_gap")
    penalty_needs: tuple[str, ...] = ("value", "subdiff_distance")

    def __init__(self, tol: float = 1e-10, max_iter: int = 100, verbose: bool = False):
        if not (isinstance(tol, (int, float)) and np.isfinite(tol) and tol > 0):
            raise InputError(f"the {self.name} solver's tol must be a float > 0. Got {tol!r} instead.")
        if not (isinstance(max_iter, (int, np.integer)) and max_iter >= 1):
            raise InputError(f"the {self.name} solver's max_iter must be an int >= 1. Got {max_iter!r} instead.")
        self.tol = float(tol)
        self.max_iter = int(max_iter)
        self.verbose = verbose

    def _check(self, datafit, penalty, theta0):
        for obj, needs, what in ((datafit, self.datafit_needs, "datafit"),
                                 (penalty, self.penalty_needs, "penalty")):
            missing = [a for a in needs if not hasattr(obj, a)]
            if missing:
                raise AttributeError(
                    f"solver {self.name!r} needs the {what} to provide {', '.join(missing)}; "
                    f"{type(obj).__name__} does not"
                )
        p = datafit.n_features
        if theta0 is None:
            return np.zeros(p)
        theta0 = np.array(theta0, dtype=np.float64)
        if theta0.shape != (p,) or not np.all(np.isfinite(theta0)):
            raise InputError(
                f"the {self.name} solver's start theta0 must be {p} finite floats. "
                f"Got shape {theta0.shape} instead."
            )
        return theta0

    def solve(self, datafit, penalty, theta0=None) -> SolverResult:
        """Minimize datafit + penalty from theta0 (default 0) and certify the answer."""
        theta0 = self._check(datafit, penalty, theta0)
        t0 = time.perf_counter()
        theta, n_iter, status, info = self._solve(datafit, penalty, theta0)
        seconds = time.perf_counter() - t0
        theta = np.asarray(theta, dtype=np.float64).copy()
        theta.setflags(write=False)
        objective, kkt, gap = certify(datafit, penalty, theta)
        return SolverResult(theta=theta, objective=objective, n_iter=int(n_iter), seconds=seconds,
                            status=status, kkt=kkt, gap=gap, solver=self.name, lam=penalty.lam,
                            info=info)

    def _solve(self, datafit, penalty, theta0):  # pragma: no cover - abstract
        raise NotImplementedError

    def _warn(self, criterion: str, value: float, lam: float):
        warnings.warn(
            f"{self.name} solver did not converge at lambda={lam:.6g}: {criterion}={value:.3g} "
            f"> tol={self.tol:.3g} after max_iter={self.max_iter}",
            ConvergenceWarning, stacklevel=3,
        )
