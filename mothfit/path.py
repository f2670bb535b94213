"""The regularization path of the sparse logistic regression, cross-validation, the CLI.

The moth policy (paper Eq. 2) is fitted by minimizing, for each lambda of a grid::

    L(theta) + lam ||theta||_1,   L = mean_i [logsumexp_u F[i, u] theta - F[i, y_i] theta]

(Eqs. 5 and 7 on the mean scale, ``reference-conventions.md`` section 6). The path runs
from the largest lambda down, each fit warm-started at the previous solution; lambda is
chosen by the least held-out mean NLL (unpenalized) and refit on all samples.

Python API: :func:`fit_lambda` (one lambda), :func:`fit_path`, :func:`cross_validate`,
:func:`standard_errors`, :func:`bootstrap`, and :func:`mothfit.theta.load_theta`.

Command line::

    python -m mothfit.path --lambdas                 # paper grid logspace(-4, 1, 40)
    python -m mothfit.path --lambdas 1e-4 1e-2 0.1   # a list
    python -m mothfit.path --lambdas 1e-4:10:40      # a log grid lo:hi:n
      [--data DIR] [--features NAMES...] [--solver fast|clarabel|bfgs] [--cv split:0.8 |
       kfold:K | moth | trial] [--seed S] [--out DIR] [--bootstrap B] [--n-jobs J]
"""

from __future__ import annotations

import argparse
import math
import sys
import time
import warnings
from dataclasses import dataclass
from pathlib import Path
from typing import Sequence

import numpy as np

from ._io import InputError, atomic_path, progress, run_cli, write_table
from .datafit import ConditionalLogit
from .penalty import L1
from .solvers import SOLVERS, ConvergenceWarning, SolverResult, make_solver

__all__ = [
    "PAPER_GRID", "PathResult", "CVResult", "BootstrapResult", "fit_lambda", "fit_path",
    "cross_validate", "make_folds", "standard_errors", "bootstrap", "parse_lambdas",
    "solver_agreement", "main",
]

#: The paper's lambda grid: logspace(-4, 1, 40).
PAPER_GRID_LO, PAPER_GRID_HI, PAPER_GRID_N = -4.0, 1.0, 40
PAPER_GRID = np.logspace(PAPER_GRID_LO, PAPER_GRID_HI, PAPER_GRID_N)
#: Default cross-validation: one seeded 80/20 split (the paper's; the code used 70/30).
DEFAULT_CV = "split:0.8"
#: Default output directory of the CLI.
DEFAULT_OUT = "out/path"
#: KKT tolerance of the fast path solver.
FAST_TOL = 1e-10
#: Agreement required of the refit at the chosen lambda (the CLI exits 1 beyond these):
#: largest |theta_fast - theta_clarabel|,
THETA_TOL_EXACT = 1e-5
#: largest |theta_bfgs - theta_clarabel| (BFGS does not land on exact zeros),
THETA_TOL_BFGS = 1e-3
#: and the largest relative objective difference between any two solvers.
OBJECTIVE_RTOL = 1e-7
#: Percentiles of the bootstrap interval.
BOOTSTRAP_PERCENTILES = (2.5, 97.5)


# ---------------------------------------------------------------------------------------
# validation
# ---------------------------------------------------------------------------------------
def _check_lambdas(lambdas, where: str) -> np.ndarray:
    """Lambdas as a float array sorted descending; InputError unless finite floats >= 0."""
    msg = f"The 'lambdas' parameter of {where} must be a non-empty list of finite floats >= 0."
    if lambdas is None:
        return PAPER_GRID[::-1].copy()
    try:
        arr = np.atleast_1d(np.asarray(lambdas, dtype=np.float64))
    except (TypeError, ValueError):
        raise InputError(f"{msg} Got {lambdas!r} instead.") from None
    if arr.ndim != 1 or arr.size == 0 or not np.all(np.isfinite(arr)) or np.any(arr < 0):
        raise InputError(f"{msg} Got {list(np.ravel(arr).tolist())} instead.")
    return np.sort(arr)[::-1].copy()


def _datafit(F, y=None, where="fit_path", sample_weight=None) -> ConditionalLogit:
    if isinstance(F, ConditionalLogit):
        return F
    if F is None or y is None:
        raise InputError(f"{where} needs F and y (or a ConditionalLogit).")
    try:
        return ConditionalLogit(F, y, sample_weight)
    except InputError as exc:
        raise InputError(str(exc).replace("ConditionalLogit", where)) from None


def parse_lambdas(values: Sequence[str] | None) -> np.ndarray:
    """CLI lambdas: none -> paper grid; ``lo:hi:n`` -> log grid; else a list of floats."""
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
        return np.logspace(math.log10(lo), math.log10(hi), n)[::-1].copy()
    try:
        vals = [float(v) for v in values]
    except ValueError:
        raise InputError(f"--lambdas must be finite floats >= 0 (or lo:hi:n). Got {list(values)} instead.") from None
    return _check_lambdas(vals, "--lambdas")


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
    lam_arr = _check_lambdas([lam], "fit_lambda")
    df = _datafit(F, y, "fit_lambda")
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


def _clarabel_chunk(F, y, w, lambdas, idx, n_chunks):
    # worker: one compile, several lambdas (joblib process)
    df = ConditionalLogit(F, y, w)
    slv = make_solver("clarabel")
    out = []
    for k, lam in enumerate(lambdas):
        out.append(slv.solve(df, L1(lam)))
        print(f"clarabel chunk {idx + 1}/{n_chunks}: lambda {k + 1}/{len(lambdas)} "
              f"({lam:.3g}) done", file=sys.stderr, flush=True)
    return out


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
    lambdas = _check_lambdas(lambdas, "fit_path")
    if solver not in SOLVERS:
        raise InputError(f"The 'solver' parameter of fit_path must be one of {sorted(SOLVERS)}. Got {solver!r} instead.")
    df = _datafit(F, y, "fit_path", sample_weight)
    if solver == "clarabel" and n_jobs > 1 and lambdas.size > 1:
        from joblib import Parallel, delayed

        n_chunks = min(n_jobs, lambdas.size)
        chunks = [np.arange(c, lambdas.size, n_chunks) for c in range(n_chunks)]
        parts = Parallel(n_jobs=n_chunks)(
            delayed(_clarabel_chunk)(df.F, df.y, df.sample_weight, lambdas[ix], c, n_chunks)
            for c, ix in enumerate(chunks))
        results = [None] * lambdas.size
        for ix, part in zip(chunks, parts):
            for k, r in zip(ix, part):
                results[k] = r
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


# ---------------------------------------------------------------------------------------
# cross-validation
# ---------------------------------------------------------------------------------------
def make_folds(cv: str, n_samples: int, seed: int = 0, moth=None, trial=None):
    """Train/validation index pairs for a CV spec.

    ``split:f`` one seeded split with a fraction f for training; ``kfold:K`` K seeded
    folds; ``moth`` / ``trial`` leave one group out (samples of one flight are correlated).
    """
    rng = np.random.default_rng(seed)
    if not isinstance(cv, str):
        raise InputError(f"The 'cv' parameter must be split:F, kfold:K, moth or trial. Got {cv!r} instead.")
    kind, _, arg = cv.partition(":")
    if kind == "split":
        try:
            frac = float(arg) if arg else 0.8
        except ValueError:
            frac = float("nan")
        if not (0 < frac < 1):
            raise InputError(f"The 'cv' parameter split:F needs 0 < F < 1. Got {cv!r} instead.")
        perm = rng.permutation(n_samples)
        n_train = int(round(frac * n_samples))
        if n_train < 1 or n_train >= n_samples:
            raise InputError(f"The 'cv' parameter {cv!r} leaves an empty part of {n_samples} samples.")
        return [(np.sort(perm[:n_train]), np.sort(perm[n_train:]))]
    if kind == "kfold":
        try:
            k = int(arg)
        except ValueError:
            k = 0
        if k < 2 or k > n_samples:
            raise InputError(f"The 'cv' parameter kfold:K needs 2 <= K <= n_samples. Got {cv!r} instead.")
        perm = rng.permutation(n_samples)
        parts = np.array_split(perm, k)
        return [(np.sort(np.concatenate(parts[:j] + parts[j + 1:])), np.sort(parts[j])) for j in range(k)]
    if kind in ("moth", "trial") and not arg:
        groups = moth if kind == "moth" else trial
        if groups is None:
            raise InputError(f"The 'cv' parameter {cv!r} needs the {kind} of every sample.")
        groups = np.asarray(groups)
        if groups.shape != (n_samples,):
            raise InputError(f"The '{kind}' labels must have shape ({n_samples},). Got {groups.shape} instead.")
        uniq = np.unique(groups)
        if uniq.size < 2:
            raise InputError(f"The 'cv' parameter {cv!r} needs >= 2 distinct {kind}s. Got {uniq.size}.")
        return [(np.flatnonzero(groups != g), np.flatnonzero(groups == g)) for g in uniq]
    raise InputError(f"The 'cv' parameter must be split:F, kfold:K, moth or trial. Got {cv!r} instead.")


@dataclass(frozen=True)
class CVResult:
    """Cross-validated regularization path.

    Attributes
    ----------
    lambdas : ndarray of shape (n_lambdas,), descending
    cv : str
    folds : list of (train_index, validation_index)
    train_nll, val_nll : ndarray of shape (n_folds, n_lambdas)
        Mean NLL (unpenalized) of each fold's path on its training and validation samples.
    fold_coefs : ndarray of shape (n_folds, n_features, n_lambdas)
    mean_train_nll, mean_val_nll : ndarray of shape (n_lambdas,)
        Validation: pooled over all held-out samples (weighted by fold size); train: mean.
    best_index : int
    best_lambda : float
        The lambda of least ``mean_val_nll``.
    path : PathResult
        The path of Fig. 4: with one split (``split:F``) the path on the training part, as
        in the paper ("the training and validation results are shown in Figs 3 and 4");
        with several folds the path on all samples.
    refit : SolverResult
        The fit on all samples at ``best_lambda`` (fast solver, warm-started from the
        path's solution there).
    """

    lambdas: np.ndarray
    cv: str
    folds: list
    train_nll: np.ndarray
    val_nll: np.ndarray
    fold_coefs: np.ndarray
    mean_train_nll: np.ndarray
    mean_val_nll: np.ndarray
    best_index: int
    best_lambda: float
    path: PathResult
    refit: SolverResult
    seconds: float = 0.0


def _fold_path(F, y, train, val, lambdas, solver, verbose=False, n_jobs=1):
    tr = ConditionalLogit(F[train], y[train])
    va = ConditionalLogit(F[val], y[val])
    path = fit_path(tr, lambdas=lambdas, solver=solver, verbose=verbose, n_jobs=n_jobs)
    val_nll = np.array([va.value(path.coefs[:, k]) for k in range(lambdas.size)])
    return path, val_nll


def cross_validate(F, y=None, lambdas=None, cv: str = DEFAULT_CV, seed: int = 0, moth=None,
                   trial=None, solver: str = "fast", n_jobs: int = 1, verbose: bool = False) -> CVResult:
    """Choose lambda by held-out mean NLL and refit on all samples.

    The folds are made once (:func:`make_folds`); each fold gets one warm-started path
    (in parallel with joblib when ``n_jobs > 1`` and there are several folds); every
    fold's train and validation NLL is kept. The chosen lambda is the one of least pooled
    validation NLL (unpenalized); the path on all samples gives the refit there.

    Parameters
    ----------
    F : ndarray of shape (n_samples, n_actions, n_features)
    y : ndarray of shape (n_samples,)
    lambdas : sequence of float, optional (paper grid by default)
    cv : str
        ``split:0.8`` (default), ``kfold:K``, ``moth`` or ``trial``.
    seed : int
    moth, trial : ndarray of shape (n_samples,), optional group labels
    solver : str
        Solver of the fold paths and of the full path.
    n_jobs : int
    verbose : bool

    Returns
    -------
    CVResult
    """
    t0 = time.perf_counter()
    lambdas = _check_lambdas(lambdas, "cross_validate")
    df = _datafit(F, y, "cross_validate")
    folds = make_folds(cv, df.n_samples, seed=seed, moth=moth, trial=trial)
    F_, y_ = df.F, df.y
    single = len(folds) == 1
    if not single and n_jobs > 1:
        from joblib import Parallel, delayed

        out = Parallel(n_jobs=min(n_jobs, len(folds)))(
            delayed(_fold_path)(F_, y_, tr, va, lambdas, solver) for tr, va in folds)
    else:
        it = progress(folds, desc=f"cv folds ({cv})") if verbose and not single else folds
        out = [_fold_path(F_, y_, tr, va, lambdas, solver, verbose and single and solver != "fast",
                          n_jobs if single else 1)
               for tr, va in it]
    train_nll = np.stack([o[0].train_nll for o in out])
    val_nll = np.stack([o[1] for o in out])
    coefs = np.stack([o[0].coefs for o in out])
    n_val = np.array([va.size for _, va in folds], dtype=np.float64)
    mean_val = (n_val @ val_nll) / n_val.sum()
    mean_train = train_nll.mean(axis=0)
    best = int(np.argmin(mean_val))
    lam = float(lambdas[best])
    if single:
        path = out[0][0]
        start = path.coefs[:, best]
    else:
        path = fit_path(df, lambdas=lambdas, solver=solver, verbose=verbose and solver != "fast")
        start = path.coefs[:, best]
    refit = make_solver("fast", tol=FAST_TOL).solve(df, L1(lam), start)
    return CVResult(lambdas=lambdas, cv=cv, folds=folds, train_nll=train_nll, val_nll=val_nll,
                    fold_coefs=coefs, mean_train_nll=mean_train, mean_val_nll=mean_val,
                    best_index=best, best_lambda=lam, path=path,
                    refit=refit, seconds=time.perf_counter() - t0)


# ---------------------------------------------------------------------------------------
# audit: standard errors, bootstrap, solver agreement
# ---------------------------------------------------------------------------------------
def standard_errors(F, y=None) -> tuple[np.ndarray, np.ndarray]:
    """Unpenalized fit (lam = 0) and its standard errors from the observed information.

    The observed information of the total log-likelihood is n H(theta_hat), H the Hessian
    of the mean NLL, so Cov(theta_hat) ~ H^{-1} / n.

    Returns
    -------
    theta_hat, se : ndarray of shape (n_features,)
    """
    df = _datafit(F, y, "standard_errors")
    res = make_solver("fast", tol=FAST_TOL).solve(df, L1(0.0))
    H = df.hessian(res.theta)
    try:
        cov = np.linalg.inv(H) / df.n_samples
        se = np.sqrt(np.clip(np.diag(cov), 0, None))
    except np.linalg.LinAlgError:
        se = np.full(df.n_features, np.nan)
    return np.array(res.theta), se


@dataclass(frozen=True)
class BootstrapResult:
    """Bootstrap of the fit at one lambda, resampling whole groups (trials).

    Attributes
    ----------
    lam : float
    thetas : ndarray of shape (n_boot, n_features)
    frequency : ndarray of shape (n_features,)  fraction of replicates with theta_j != 0
    lo, hi : ndarray of shape (n_features,)     percentile interval (BOOTSTRAP_PERCENTILES)
    n_groups : int
    seed : int
    """

    lam: float
    thetas: np.ndarray
    frequency: np.ndarray
    lo: np.ndarray
    hi: np.ndarray
    n_groups: int
    seed: int


def _boot_chunk(F, y, group_index, n_groups, lam, theta0, seeds):
    out = []
    slv = make_solver("fast", tol=FAST_TOL)
    for ss in seeds:
        rng = np.random.default_rng(ss)
        counts = np.bincount(rng.integers(0, n_groups, n_groups), minlength=n_groups)
        w = counts[group_index].astype(np.float64)
        df = ConditionalLogit(F, y, w)
        out.append(np.array(slv.solve(df, L1(lam), theta0).theta))
    return out


def bootstrap(F, y=None, groups=None, lam: float = 0.0, n_boot: int = 100, seed: int = 0,
              n_jobs: int = 1, theta0=None, verbose: bool = False) -> BootstrapResult:
    """Refit at ``lam`` on ``n_boot`` resamples of whole groups (trials) with replacement.

    Samples of one trial are correlated, so resampling samples would understate the
    variability; each replicate draws the groups with replacement and weights every sample
    by its group's count (no copy of F). Seeded (``numpy.random.SeedSequence(seed)``),
    replicates split over ``n_jobs`` processes.
    """
    df = _datafit(F, y, "bootstrap")
    if not isinstance(n_boot, (int, np.integer)) or n_boot < 1:
        raise InputError(f"The 'n_boot' parameter of bootstrap must be an int >= 1. Got {n_boot!r} instead.")
    lam = float(_check_lambdas([lam], "bootstrap")[0])
    if groups is None:
        groups = np.arange(df.n_samples)
    uniq, group_index = np.unique(np.asarray(groups), return_inverse=True)
    seeds = np.random.SeedSequence(seed).spawn(int(n_boot))
    n_chunks = max(1, min(int(n_jobs), int(n_boot)))
    chunks = [seeds[c::n_chunks] for c in range(n_chunks)]
    if n_chunks > 1:
        from joblib import Parallel, delayed

        parts = Parallel(n_jobs=n_chunks)(
            delayed(_boot_chunk)(df.F, df.y, group_index, uniq.size, lam, theta0, ch) for ch in chunks)
    else:
        parts = [_boot_chunk(df.F, df.y, group_index, uniq.size, lam, theta0, chunks[0])]
    # undo the round-robin dealing so replicate b is seeds[b] whatever n_jobs
    thetas = np.empty((int(n_boot), df.n_features))
    for c, part in enumerate(parts):
        thetas[c::n_chunks] = np.array(part)
    lo, hi = np.percentile(thetas, BOOTSTRAP_PERCENTILES, axis=0)
    return BootstrapResult(lam=lam, thetas=thetas, frequency=(thetas != 0).mean(axis=0), lo=lo, hi=hi,
                           n_groups=int(uniq.size), seed=seed)


def solver_agreement(results: dict) -> dict:
    """Largest theta difference and relative objective gap between solver results.

    ``results`` maps solver name to SolverResult; the reference is Clarabel when present.
    Returns a dict with per-pair ``max_abs_theta_diff`` and ``objective_rel_diff``, and
    ``ok`` according to THETA_TOL_EXACT, THETA_TOL_BFGS and OBJECTIVE_RTOL.
    """
    names = list(results)
    ref = "clarabel" if "clarabel" in results else names[0]
    pairs = {}
    ok = True
    for a in names:
        if a == ref:
            continue
        ra, rr = results[a], results[ref]
        dth = float(np.max(np.abs(np.asarray(ra.theta) - np.asarray(rr.theta))))
        dobj = float(abs(ra.objective - rr.objective) / max(1.0, abs(rr.objective)))
        tol = THETA_TOL_BFGS if a == "bfgs" else THETA_TOL_EXACT
        good = dth <= tol and dobj <= OBJECTIVE_RTOL
        ok &= good
        pairs[f"{a}-{ref}"] = {"max_abs_theta_diff": dth, "objective_rel_diff": dobj,
                               "theta_tol": tol, "objective_rtol": OBJECTIVE_RTOL, "ok": bool(good)}
    return {"reference": ref, "pairs": pairs, "ok": bool(ok)}


# ---------------------------------------------------------------------------------------
# figures
# ---------------------------------------------------------------------------------------
def plot_fig3(cvres: CVResult, path_stem: str | Path, title: str = "") -> list[Path]:
    """Paper Fig. 3: train and validation mean NLL against lambda (png and pdf)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    ax.semilogx(cvres.lambdas, cvres.mean_train_nll, "o-", ms=3, label="training")
    ax.semilogx(cvres.lambdas, cvres.mean_val_nll, "s-", ms=3, label="validation")
    ax.axvline(cvres.best_lambda, ls=":", color="k", label=f"chosen lambda = {cvres.best_lambda:.3g}")
    ax.set_xlabel("lambda")
    ax.set_ylabel("mean negative log-likelihood")
    ax.set_title(title or f"Sparse logistic regression ({cvres.cv})")
    ax.legend()
    fig.tight_layout()
    return _save_fig(fig, path_stem)


def plot_fig4(cvres: CVResult, names: Sequence[str], path_stem: str | Path, title: str = "") -> list[Path]:
    """Paper Fig. 4: each theta_j of the all-sample path against lambda, chosen lambda marked."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(5.5, 4))
    for j, name in enumerate(names):
        ax.semilogx(cvres.path.lambdas, cvres.path.coefs[j], "-", label=name)
    ax.axvline(cvres.best_lambda, ls=":", color="k")
    ax.axhline(0, color="0.7", lw=0.5)
    ax.set_xlabel("lambda")
    ax.set_ylabel("theta")
    ax.set_title(title or "Regularization path")
    ax.legend(fontsize=8)
    fig.tight_layout()
    return _save_fig(fig, path_stem)


def _save_fig(fig, stem) -> list[Path]:
    import matplotlib.pyplot as plt

    stem = Path(stem)
    out = []
    for ext in ("png", "pdf"):
        target = stem.with_suffix("." + ext)
        with atomic_path(target) as tmp:
            fig.savefig(tmp, format=ext, dpi=150)
        out.append(target)
    plt.close(fig)  # two formats of one figure: save_figure would close it after the first
    return out


# ---------------------------------------------------------------------------------------
# CLI
# ---------------------------------------------------------------------------------------
def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m mothfit.path",
        description="Sparse logistic regression of the moth policy along a lambda path "
                    "(paper Eq. 7, mean NLL), lambda chosen by cross-validation.")
    p.add_argument("--lambdas", nargs="*", metavar="LAM", default=None,
                   help="no value: the paper grid logspace(-4, 1, 40); a list; or lo:hi:n (log grid)")
    p.add_argument("--data", default=None, metavar="DIR",
                   help="moth data directory (default: the embedded synthetic data set)")
    p.add_argument("--features", nargs="+", default=None, metavar="NAME",
                   help="feature names (default: Table 1's OSD, OSD(0), OSD(0.5), OF, History, Energy)")
    p.add_argument("--solver", choices=sorted(SOLVERS), default="fast",
                   help="solver of the path (default fast); the refit is solved by all three")
    p.add_argument("--cv", default=DEFAULT_CV,
                   help="split:F (default split:0.8), kfold:K, moth or trial (leave one group out)")
    p.add_argument("--seed", type=int, default=0, help="seed of the split and the bootstrap")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"output directory (default {DEFAULT_OUT})")
    p.add_argument("--bootstrap", type=int, default=0, metavar="B",
                   help="B bootstrap replicates resampling whole trials (selection frequency, intervals)")
    p.add_argument("--n-jobs", type=int, default=2, help="parallel processes (default 2)")
    return p


def _load(data, features):
    try:
        from .design import load_design
    except ImportError as exc:  # the feature library is built separately
        raise InputError(f"mothfit.design is not available ({exc}); cannot load the data") from None
    return load_design(data, features)


def _table(names, theta, se=None, boot=None) -> str:
    l1 = float(np.abs(theta).sum())
    head = f"{'feature':<12}{'theta':>10}{'percent':>9}"
    if se is not None:
        head += f"{'theta(lam=0)':>14}{'se':>9}"
    if boot is not None:
        head += f"{'selected':>10}{'boot lo':>10}{'boot hi':>10}"
    lines = [head]
    for j, name in enumerate(names):
        pct = 100 * abs(theta[j]) / l1 if l1 > 0 else 0.0
        row = f"{name:<12}{theta[j]:>10.4f}{pct:>8.1f}%"
        if se is not None:
            row += f"{se[0][j]:>14.4f}{se[1][j]:>9.4f}"
        if boot is not None:
            row += f"{boot.frequency[j]:>10.2f}{boot.lo[j]:>10.4f}{boot.hi[j]:>10.4f}"
        lines.append(row)
    return "\n".join(lines)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the path, the cross-validation, the three-solver refit; write the outputs."""
    from . import __version__
    from .theta import ThetaFile, save_theta

    args = _parser().parse_args(argv)
    lambdas = parse_lambdas(args.lambdas)
    if args.bootstrap < 0:
        raise InputError(f"--bootstrap must be an int >= 0. Got {args.bootstrap} instead.")
    if args.n_jobs < 1:
        raise InputError(f"--n-jobs must be an int >= 1. Got {args.n_jobs} instead.")
    out = Path(args.out)
    t_start = time.perf_counter()
    print(f"loading data ({args.data or 'embedded synthetic data set'}) ...", file=sys.stderr, flush=True)
    design = _load(args.data, args.features)
    names = tuple(design.names)
    df = _datafit(design.F, design.y, "the data set")
    print(f"{df.n_samples} samples x {df.n_actions} actions x {df.n_features} features; "
          f"{lambdas.size} lambdas; solver {args.solver}; cv {args.cv}", file=sys.stderr, flush=True)
    folds_groups = {"moth": design.moth, "trial": design.trial}
    cvres = cross_validate(df, lambdas=lambdas, cv=args.cv, seed=args.seed, solver=args.solver,
                           n_jobs=args.n_jobs, verbose=True, **folds_groups)
    lam = cvres.best_lambda
    k = cvres.best_index
    print(f"path and cv: {cvres.seconds:.2f} s; refit at lambda={lam:.6g} with all three solvers ...",
          file=sys.stderr, flush=True)
    # the refit at the chosen lambda, by all three solvers
    refits = {}
    with warnings.catch_warnings():
        warnings.simplefilter("always", ConvergenceWarning)
        refits["fast"] = cvres.refit
        refits["bfgs"] = make_solver("bfgs").solve(df, L1(lam))
        refits["clarabel"] = make_solver("clarabel").solve(df, L1(lam))
    agree = solver_agreement(refits)
    final = refits["clarabel"]
    se = standard_errors(df)
    boot = None
    if args.bootstrap:
        print(f"bootstrap: {args.bootstrap} replicates resampling whole trials ...", file=sys.stderr, flush=True)
        boot = bootstrap(df, groups=design.trial, lam=lam, n_boot=args.bootstrap, seed=args.seed,
                         n_jobs=args.n_jobs, theta0=np.array(refits["fast"].theta))

    # ---- outputs ------------------------------------------------------------------------
    out.mkdir(parents=True, exist_ok=True)
    import pandas as pd

    P = cvres.path
    table = {"lambda": P.lambdas}
    for j, name in enumerate(names):
        table[f"theta_{name}"] = P.coefs[j]
    table.update(train_nll=cvres.mean_train_nll, val_nll=cvres.mean_val_nll, path_nll=P.train_nll,
                 nonzeros=(P.coefs != 0).sum(axis=0), solver=P.solver, gap=P.gaps, kkt=P.kkt,
                 seconds=P.seconds, chosen=np.arange(P.lambdas.size) == k)
    write_table(pd.DataFrame(table), out / "path.csv")
    certs = {
        "kkt": final.kkt, "gap": final.gap, "status": final.status,
        "solvers": {n: {"objective": r.objective, "kkt": r.kkt, "gap": r.gap, "seconds": r.seconds,
                        "n_iter": r.n_iter, "status": r.status, "theta": list(r.theta)}
                    for n, r in refits.items()},
        "agreement": agree,
        "cv": {"spec": args.cv, "seed": args.seed, "n_folds": len(cvres.folds),
               "best_val_nll": float(cvres.mean_val_nll[k])},
        "standard_errors": {"theta_unpenalized": list(se[0]), "se": list(se[1])},
    }
    std = design.standardization
    std_dict = std.to_dict() if hasattr(std, "to_dict") else dict(std or {})
    tf = ThetaFile(features=names, theta=tuple(float(t) for t in final.theta), lam=lam,
                   standardization=std_dict, solver="clarabel", certificates=certs,
                   data={"dir": str(design.data_dir), "fingerprint": str(design.fingerprint),
                         "n_samples": int(df.n_samples)},
                   mothfit_version=__version__)
    save_theta(tf, out / "theta.json")
    if boot is not None:
        sel = pd.DataFrame({"feature": names, "theta": np.array(final.theta), "frequency": boot.frequency,
                            "lo": boot.lo, "hi": boot.hi, "theta_unpenalized": se[0], "se": se[1],
                            "n_boot": boot.thetas.shape[0], "n_trials": boot.n_groups,
                            "resampling": "trials"})
        write_table(sel, out / "selection.csv")
    plot_fig3(cvres, out / "fig3")
    plot_fig4(cvres, names, out / "fig4")

    # ---- stdout -------------------------------------------------------------------------
    print(f"data: {design.data_dir} ({df.n_samples} samples, fingerprint {design.fingerprint})")
    print(f"cv {args.cv} (seed {args.seed}, {len(cvres.folds)} fold(s)); path solver {args.solver}")
    print(f"chosen lambda = {lam:.6g} (validation mean NLL {cvres.mean_val_nll[k]:.6f}; "
          f"lambda_max = {P.lambda_max:.4g})")
    print(_table(names, np.array(final.theta), se=se, boot=boot))
    if boot is not None:
        print(f"(bootstrap: {boot.thetas.shape[0]} replicates resampling whole trials "
              f"({boot.n_groups} trials), {BOOTSTRAP_PERCENTILES[0]}-{BOOTSTRAP_PERCENTILES[1]} percentile)")
    print("theta reported: Clarabel's. Solver agreement at the chosen lambda:")
    for n, r in refits.items():
        print(f"  {n:<9} objective {r.objective:.12f}  kkt {r.kkt:.2e}  gap {r.gap:.2e}  "
              f"{r.seconds:.3f} s  {r.status}")
    for pair, d in agree["pairs"].items():
        print(f"  {pair:<15} max |dtheta| {d['max_abs_theta_diff']:.2e} (tol {d['theta_tol']:.0e})  "
              f"objective rel diff {d['objective_rel_diff']:.2e} (tol {d['objective_rtol']:.0e})  "
              f"{'ok' if d['ok'] else 'DISAGREE'}")
    print("  (kkt is the largest subdifferential distance; interior-point (clarabel) and "
          "subgradient (bfgs) solutions put ~1e-10 where the exact solver has zeros, which "
          "inflates their kkt: their duality gap is the certificate)")
    print(f"outputs in {out}/ ({time.perf_counter() - t_start:.1f} s)")
    if not agree["ok"]:
        print("error: the solvers disagree beyond the stated tolerance", file=sys.stderr)
        return 1
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
