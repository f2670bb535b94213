"""The declarative solver: the problem posed in CVXPY and solved by Clarabel.

The L1-penalised conditional logit (paper Eqs. 5 and 7, mean scale) is written as::

    minimize   sum_i w_i logsumexp(S[i, :]) - c' theta + lam ||theta||_1
    with       S = reshape(F theta, (n_samples, n_actions)),  c = sum_i w_i F[i, y_i]

``lam`` is a ``cvxpy.Parameter``: the problem is compiled (canonicalized to exponential
cones, one per sample and action) once per datafit and re-solved for each lambda of a grid
with only the parameter changed. Two formulations are available:

* ``"lse"``: ``cp.log_sum_exp(S, axis=1)`` (CVXPY builds the cones);
* ``"expcone"``: explicit epigraph variables t_i, E[i, u] with exp(S[i, u] - t_i) <= E[i, u]
  and sum_u E[i, u] <= 1, and the L1 norm through s >= |theta|.

Clarabel is an interior-point method: it takes no warm start (``theta0`` is ignored) and its
zeros are only numerically small. A CVXPY/Clarabel status other than optimal raises
:class:`ClarabelError` naming the lambda and the status.
"""

from __future__ import annotations

import numpy as np

from ._base import Solver, SolverResult

__all__ = ["Clarabel", "ClarabelError", "solve", "DEFAULT_SETTINGS", "FORMULATIONS"]

#: Clarabel settings used by default: Clarabel's own tolerances (1e-8). Tighter ones
#: (1e-10) end in "optimal_inaccurate" on the full real data set (38,213 samples), which is
#: an error here; 1e-8 already gives theta within 1e-6 of the exact solver (docs/fit.md).
DEFAULT_SETTINGS = {
    "tol_gap_abs": 1e-8,
    "tol_gap_rel": 1e-8,
    "tol_feas": 1e-8,
}
FORMULATIONS = ("lse", "expcone")


class ClarabelError(RuntimeError):
    """Clarabel (through CVXPY) did not report an optimal solution."""


def build_problem(datafit, formulation: str = "lse"):
    """The CVXPY problem for ``datafit``: returns (problem, theta variable, lam parameter)."""
    import cvxpy as cp

    if formulation not in FORMULATIONS:
        raise ValueError(f"formulation must be one of {FORMULATIONS}, got {formulation!r}")
    n, m, p = datafit.n_samples, datafit.n_actions, datafit.n_features
    w = datafit._w
    c = datafit._lin
    theta = cp.Variable(p, name="theta")
    lam = cp.Parameter(nonneg=True, name="lam")
    S = cp.reshape(datafit._F2 @ theta, (n, m), order="C")
    if formulation == "lse":
        obj = w @ cp.log_sum_exp(S, axis=1) - c @ theta + lam * cp.norm1(theta)
        cons = []
    else:
        t = cp.Variable(n, name="t")
        E = cp.Variable((n, m), name="E")
        s = cp.Variable(p, name="s")
        ones = np.ones((1, m))
        cons = [cp.constraints.ExpCone(S - t[:, None] @ ones, np.ones((n, m)), E),
                cp.sum(E, axis=1) <= 1, s >= theta, s >= -theta]
        obj = w @ t - c @ theta + lam * cp.sum(s)
    return cp.Problem(cp.Minimize(obj), cons), theta, lam


class Clarabel(Solver):
    """CVXPY + Clarabel, lambda a Parameter, compiled once per datafit.

    Parameters
    ----------
    tol : float
        Clarabel's gap tolerances (absolute and relative) and feasibility tolerance.
    max_iter : int
        Interior-point iterations allowed.
    formulation : {"lse", "expcone"}
        How the problem is written (module docstring).
    settings : dict, optional
        Further Clarabel settings (e.g. ``direct_solve_method="faer"``, ``max_threads``).
    """

    name = "clarabel"
    datafit_needs = ("F", "y", "_F2", "_w", "_lin", "value_and_gradient", "duality_gap", "n_features")
    penalty_needs = ("value", "subdiff_distance", "lam")

    def __init__(self, tol: float = DEFAULT_SETTINGS["tol_gap_abs"], max_iter: int = 200,
                 verbose: bool = False, formulation: str = "lse", settings: dict | None = None):
        super().__init__(tol=tol, max_iter=max_iter, verbose=verbose)
        self.formulation = formulation
        self.settings = dict(DEFAULT_SETTINGS)
        self.settings.update(tol_gap_abs=self.tol, tol_gap_rel=self.tol, tol_feas=self.tol)
        self.settings.update(settings or {})
        self._problem = None

    def _get_problem(self, datafit):
        if self._problem is None or self._problem[0] is not datafit:
            self._problem = (datafit, *build_problem(datafit, self.formulation))
        return self._problem[1:]

    def _solve(self, datafit, penalty, theta0):
        import cvxpy as cp

        problem, theta, lam = self._get_problem(datafit)
        lam.value = penalty.lam
        try:
            problem.solve(solver=cp.CLARABEL, verbose=self.verbose, max_iter=self.max_iter,
                          **self.settings)
        except cp.error.SolverError as exc:
            raise ClarabelError(f"Clarabel failed at lambda={penalty.lam:.6g}: {exc}") from exc
        stats = problem.solver_stats
        raw = getattr(stats, "extra_stats", None)
        raw_status = str(getattr(raw, "status", problem.status))
        if problem.status != cp.OPTIMAL or theta.value is None:
            raise ClarabelError(
                f"Clarabel did not solve the problem at lambda={penalty.lam:.6g}: CVXPY status "
                f"{problem.status!r}, Clarabel status {raw_status!r}"
            )
        info = {"clarabel_status": raw_status, "solve_time": stats.solve_time,
                "setup_time": stats.setup_time}
        return np.array(theta.value), int(stats.num_iters or 0), "optimal", info


def solve(datafit, penalty, theta0=None, tol: float = DEFAULT_SETTINGS["tol_gap_abs"],
          max_iter: int = 200, **kwargs) -> SolverResult:
    """Minimize datafit + penalty with :class:`Clarabel` (see its docstring)."""
    return Clarabel(tol=tol, max_iter=max_iter, **kwargs).solve(datafit, penalty, theta0)
