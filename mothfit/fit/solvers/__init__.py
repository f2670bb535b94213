"""Solvers of the L1-penalised conditional logit (paper Eq. 7), one file per solver.

All share one interface, ``solve(datafit, penalty, theta0=None, tol=..., max_iter=...)``,
and one result type, :class:`SolverResult`, with the same certificates (KKT violation and
duality gap) computed the same way:

* ``"fast"``: :class:`ProxNewton`, proximal Newton with coordinate descent, exact zeros;
* ``"clarabel"``: :class:`Clarabel`, the problem in CVXPY solved by Clarabel;
* ``"bfgs"``: :class:`BFGS`, the paper's scipy BFGS on the subgradient from theta = 0.
"""

from __future__ import annotations

from ...core.errors import InputError
from ._base import ConvergenceWarning, Solver, SolverResult, certify
from .bfgs import BFGS
from .clarabel import Clarabel, ClarabelError
from .prox_newton import ProxNewton

__all__ = ["ConvergenceWarning", "Solver", "SolverResult", "certify", "BFGS", "Clarabel",
           "ClarabelError", "ProxNewton", "SOLVERS", "make_solver", "solve"]

SOLVERS = {"fast": ProxNewton, "clarabel": Clarabel, "bfgs": BFGS}


def make_solver(name: str = "fast", **kwargs) -> Solver:
    """A solver instance by name (``"fast"``, ``"clarabel"`` or ``"bfgs"``)."""
    if isinstance(name, Solver):
        return name
    if name not in SOLVERS:
        raise InputError(f"--solver must be one of {sorted(SOLVERS)}. Got {name!r} instead.")
    return SOLVERS[name](**kwargs)


def solve(datafit, penalty, theta0=None, solver: str = "fast", **kwargs) -> SolverResult:
    """Minimize ``datafit + penalty`` with the named solver; ``kwargs`` go to its constructor."""
    return make_solver(solver, **kwargs).solve(datafit, penalty, theta0)
