"""The regularization path of the sparse logistic regression: one lambda, a grid of lambdas.

The moth policy (paper Eq. 2) is fitted by minimizing, for each lambda of a grid::

    L(theta) + lam ||theta||_1,   L = mean_i [logsumexp_u F[i, u] theta - F[i, y_i] theta]

(Eqs. 5 and 7 on the mean scale, ``reference-conventions.md`` section 6). The path runs
from the largest lambda down, each fit warm-started at the previous solution.

Python API: :func:`fit_lambda` (one lambda), :func:`fit_path` (:class:`PathResult`) and
:func:`parse_lambdas`. Lambda is chosen by cross-validation in :mod:`mothfit.fit.cv`; the fit
is audited (standard errors, bootstrap, solver agreement) in :mod:`mothfit.fit.audit`.

Command line (it lives in :mod:`mothfit.cli.path`; this module runs it as a script)::

    python -m mothfit.path --lambdas                 # paper grid logspace(-4, 1, 40)
    python -m mothfit.path --lambdas 1e-4 1e-2 0.1   # a list
    python -m mothfit.path --lambdas 1e-4:10:40      # a log grid lo:hi:n
      [--data DIR] [--features NAMES...] [--solver fast|clarabel|bfgs] [--cv split:0.8 |
       kfold:K | moth | trial] [--seed S] [--out DIR] [--bootstrap B] [--n-jobs J]
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass, fields
from functools import partial
from typing import Sequence

import numpy as np

from ..core.errors import InputError
from ..core.numbers import log_spaced
from ..core.reporting import progress
from .datafit import ConditionalLogit
from .penalty import L1
from .solvers import SOLVERS, SolverResult, make_solver

__all__ = [
    "PAPER_GRID_LO", "PAPER_GRID_HI", "PAPER_GRID_N", "PAPER_GRID", "MAX_LAMBDAS", "DEFAULT_OUT", "FAST_TOL",
    "PathResult", "fit_lambda", "fit_path", "parse_lambdas",
]

#: The paper's lambda grid: logspace(-4, 1, 40).
PAPER_GRID_LO, PAPER_GRID_HI, PAPER_GRID_N = -4.0, 1.0, 40
PAPER_GRID = log_spaced(10.0 ** PAPER_GRID_LO, 10.0 ** PAPER_GRID_HI, PAPER_GRID_N)  # the same bits on every CPU
#: Most lambdas ``--lambdas`` takes: 25 times the paper's grid (each lambda is fitted on every
#: CV fold; the fast solver's 40 take about 2 s on the real data, Clarabel's minutes each).
MAX_LAMBDAS: int = 1000
#: Default output directory of the command line.
DEFAULT_OUT = "out/path"
#: KKT tolerance of the fast path solver.
FAST_TOL = 1e-10


# ---------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------
def check_lambdas(lambdas, where: str) -> np.ndarray:
    """Lambdas as a float array sorted descending; InputError unless finite floats >= 0."""
    msg = f"{where} must be {'a finite float' if where == 'lam' else 'a non-empty list of finite floats'} >= 0."
    if lambdas is None:
        return PAPER_GRID[::-1].copy()
    try:
        arr = np.atleast_1d(np.asarray(lambdas, dtype=np.float64))
    except (TypeError, ValueError):
        raise InputError(f"{msg} Got {lambdas!r} instead.") from None
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise InputError(f"{msg} Got {list(np.ravel(arr).tolist())} instead.")
    return np.sort(arr)[::-1].copy()


def as_datafit(F, y=None, where="fit_path", sample_weight=None) -> ConditionalLogit:
    if isinstance(F, ConditionalLogit):
        return F
    if F is None or y is None:
        raise InputError("pass the design: F and y (the features and the actions of the samples)")
    return ConditionalLogit(F, y, sample_weight)


def parse_lambdas(values: Sequence[str] | None) -> np.ndarray:
    """CLI lambdas: none -> paper grid; ``lo:hi:n`` -> log grid; else a list of floats.

    At most :data:`MAX_LAMBDAS` of them: a larger grid is refused before any data is read.
    """
    if not values:
        return PAPER_GRID[::-1].copy()
    if len(values) == 1 and ":" in values[0]:
        parts = values[0].split(":")
        try:
            lo, hi, n = float(parts[0]), float(parts[1]), int(parts[2])
            if len(parts) != 3:
                raise ValueError
        except (ValueError, IndexError):
            raise InputError(f"--lambdas: a log grid is written lo:hi:n (e.g. 1e-4:10:40). Got {values[0]!r} instead.") from None
        if not (math.isfinite(lo) and math.isfinite(hi) and 0 < lo <= hi and n >= 1):
            raise InputError(f"--lambdas: a log grid lo:hi:n needs 0 < lo <= hi and n >= 1. Got {values[0]!r} instead.")
        _check_count(n, f"--lambdas {values[0]}")
        return log_spaced(lo, hi, n)[::-1].copy()
    try:
        vals = [float(v) for v in values]
    except ValueError:
        raise InputError(f"--lambdas must be finite floats >= 0 (or lo:hi:n). Got {list(values)} instead.") from None
    _check_count(len(vals), "--lambdas")
    return check_lambdas(vals, "--lambdas")


def _check_count(n: int, given: str) -> None:
    if n > MAX_LAMBDAS:
        raise InputError(f"{given}: {n:,} lambdas, more than the {MAX_LAMBDAS:,} a path takes (the paper's grid has "
                         f"{PAPER_GRID_N}; each lambda is fitted on every CV fold)")


# ---------------------------------------------------------------------------------------
# one lambda, a path
# ---------------------------------------------------------------------------------------
def fit_lambda(F, y=None, lam: float = 0.0, solver: str = "fast", theta0=None, **solver_kw) -> SolverResult:
    """Minimize L(theta) + lam ||theta||_1 (Eq. 7) at one lambda.

    Parameters
    ----------
    F : ndarray of shape (n_samples, n_actions, n_features) or ConditionalLogit
    y : ndarray of shape (n_samples,)
    lam : float >= 0
    solver : {"fast", "clarabel", "bfgs"}
    theta0 : ndarray of shape (n_features,), optional warm start

    Returns
    -------
    SolverResult
    """
    lam_arr = check_lambdas([lam], "lam")
    df = as_datafit(F, y, "fit_lambda")
    return make_solver(solver, **solver_kw).solve(df, L1(lam_arr[0]), theta0)


@dataclass(frozen=True)
class PathResult:
    """A regularization path.

    Attributes
    ----------
    lambdas : ndarray of shape (n_lambdas,), descending
    coefs : ndarray of shape (n_features, n_lambdas)
    objectives, train_nll, gaps, kkt, seconds : ndarray of shape (n_lambdas,)
        Penalised objective, unpenalized mean NLL on the fitted data, duality gap, KKT
        violation and wall-clock seconds of each fit.
    n_iter : ndarray of int, shape (n_lambdas,)
    status : tuple of str
    solver : str
    lambda_max : float
        ||g(0)||_inf of the fitted data.
    """

    lambdas: np.ndarray
    coefs: np.ndarray
    objectives: np.ndarray
    train_nll: np.ndarray
    gaps: np.ndarray
    kkt: np.ndarray
    n_iter: np.ndarray
    seconds: np.ndarray
    status: tuple
    solver: str
    lambda_max: float

    def result(self, k: int) -> SolverResult:
        """The fit at ``lambdas[k]`` as a SolverResult."""
        theta = self.coefs[:, k].copy()
        theta.setflags(write=False)
        return SolverResult(theta=theta, objective=float(self.objectives[k]), n_iter=int(self.n_iter[k]),
                            seconds=float(self.seconds[k]), status=self.status[k], kkt=float(self.kkt[k]),
                            gap=float(self.gaps[k]), solver=self.solver, lam=float(self.lambdas[k]))


def _path_results(df, lambdas, solver, theta0, show_progress, desc):
    """Warm-started sequence of fits, lambdas already descending."""
    fast = solver == "fast"
    slv = make_solver(solver, **({"tol": FAST_TOL} if fast else {}))
    theta = None if theta0 is None else np.asarray(theta0, dtype=np.float64)
    lmax = L1.alpha_max(df.gradient_at_zero())
    it = progress(lambdas, desc=desc) if show_progress else lambdas
    out = []
    for lam in it:
        if fast and lam >= lmax:
            # screening: theta = 0 satisfies the KKT conditions exactly (lambda_max rule)
            theta = np.zeros(df.n_features)
        # BFGS starts every lambda at theta = 0 as the paper's S1 Text; Clarabel takes no start
        res = slv.solve(df, L1(lam), theta if fast else None)
        out.append(res)
        theta = np.array(res.theta)
    return out, lmax


@dataclass(frozen=True)
class LambdaChunk:
    """A unit of the Clarabel path sweep: every ``n_chunks``-th lambda from ``chunk`` on."""

    chunk: int


def _clarabel_chunk(unit: LambdaChunk, seed, *, lambdas, n_chunks, source, data=None) -> dict:
    """One chunk of lambdas, one CVXPY compilation (the unit of :func:`fit_path`'s sweep)."""
    from ..sweep.shared import load_shared

    a = load_shared(source)
    df = ConditionalLogit(a["F"], a["y"], a.get("w"))
    slv = make_solver("clarabel")
    out = []
    mine = lambdas[unit.chunk::n_chunks]
    for k, lam in enumerate(mine):
        out.append(slv.solve(df, L1(lam)))
        print(f"clarabel chunk {unit.chunk + 1}/{n_chunks}: lambda {k + 1}/{len(mine)} "
              f"({lam:.3g}) done", file=sys.stderr, flush=True)
    return {"results": [{f.name: (list(map(float, r.theta)) if f.name == "theta" else getattr(r, f.name))
                         for f in fields(r)} for r in out]}


def fit_path(F, y=None, lambdas=None, solver: str = "fast", theta0=None, sample_weight=None,
             n_jobs: int = 1, verbose: bool = False) -> PathResult:
    """Fit Eq. (7) along a grid of lambdas, from the largest down, warm-started.

    Parameters
    ----------
    F : ndarray of shape (n_samples, n_actions, n_features) or ConditionalLogit
    y : ndarray of shape (n_samples,)
    lambdas : sequence of float >= 0, optional
        Default: the paper's logspace(-4, 1, 40). Sorted descending.
    solver : {"fast", "clarabel", "bfgs"}
    theta0 : ndarray, optional
        Start of the first (largest) lambda.
    sample_weight : ndarray of shape (n_samples,), optional
    n_jobs : int
        Clarabel only: lambdas split into this many chunks solved in parallel processes
        (each compiles the problem once). Other solvers walk the grid warm-started.
    verbose : bool
        Progress lines on stderr.

    Returns
    -------
    PathResult
    """
    lambdas = check_lambdas(lambdas, "lambdas")
    if solver not in SOLVERS:
        raise InputError(f"--solver must be one of {sorted(SOLVERS)}. Got {solver!r} instead.")
    df = as_datafit(F, y, "fit_path", sample_weight)
    if solver == "clarabel" and n_jobs > 1 and lambdas.size > 1:
        from ..sweep import run_sweep
        from ..sweep.shared import digest, share

        n_chunks = min(n_jobs, lambdas.size)
        arrays = {"F": df.F, "y": df.y}
        if df.sample_weight is not None:
            arrays["w"] = df.sample_weight
        params = {"lambdas": [float(v) for v in lambdas], "n_chunks": n_chunks, "data": digest(arrays)}
        with share(arrays, backend="loky", n_jobs=n_chunks, n_units=n_chunks) as source:
            table = run_sweep(partial(_clarabel_chunk, source=source), [LambdaChunk(c) for c in range(n_chunks)],
                              seed=0, params=params, name="clarabel-path", backend="loky", n_jobs=n_chunks,
                              progress=False, seed_key="index")
        results = [None] * lambdas.size
        for c, part in enumerate(table["results"]):
            for k, r in zip(range(c, lambdas.size, n_chunks), part):
                results[k] = SolverResult(**{**r, "theta": np.asarray(r["theta"], dtype=np.float64)})
        lmax = df.lambda_max()
    else:
        results, lmax = _path_results(df, lambdas, solver, theta0, verbose, f"path ({solver})")
    coefs = np.stack([r.theta for r in results], axis=1)
    l1 = np.abs(coefs).sum(axis=0)
    obj = np.array([r.objective for r in results])
    return PathResult(lambdas=lambdas, coefs=coefs, objectives=obj, train_nll=obj - lambdas * l1,
                      gaps=np.array([r.gap for r in results]), kkt=np.array([r.kkt for r in results]),
                      n_iter=np.array([r.n_iter for r in results]),
                      seconds=np.array([r.seconds for r in results]),
                      status=tuple(r.status for r in results), solver=solver, lambda_max=lmax)
