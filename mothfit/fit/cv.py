"""Cross-validation of the regularization path: folds, held-out NLL, the chosen lambda.

The folds are made once (:func:`make_folds`: one seeded split, K seeded folds, or leave
one moth / trial out); each fold's training part gets a warm-started path
(:func:`mothfit.fit.path.fit_path`) and its validation part the unpenalized mean NLL of every
lambda. Lambda is chosen by the least pooled held-out mean NLL and refit on all samples
(:func:`cross_validate`, :class:`CVResult`).
"""

from __future__ import annotations

import time
from dataclasses import dataclass
from functools import partial

import numpy as np

from ..core.errors import InputError
from .datafit import ConditionalLogit
from .path import FAST_TOL, PathResult, as_datafit, check_lambdas, fit_path
from .penalty import L1
from .solvers import SolverResult, make_solver

__all__ = ["DEFAULT_CV", "CVResult", "Fold", "make_folds", "cross_validate", "fold_arrays", "recipe_design"]

#: Default cross-validation: one seeded 80/20 split (the paper's; the code used 70/30).
DEFAULT_CV = "split:0.8"


def make_folds(cv: str, n_samples: int, seed: int = 0, moth=None, trial=None):
    """Train/validation index pairs for a CV spec.

    ``split:f`` one seeded split with a fraction f for training; ``kfold:K`` K seeded
    folds; ``moth`` / ``trial`` leave one group out (samples of one flight are correlated).
    """
    rng = np.random.default_rng(seed)
    if not isinstance(cv, str):
        raise InputError(f"--cv takes split:F, kfold:K, moth or trial. Got {cv!r} instead.")
    kind, _, arg = cv.partition(":")
    if kind == "split":
        try:
            frac = float(arg) if arg else 0.8
        except ValueError:
            frac = float("nan")
        if not (0 < frac < 1):
            raise InputError(f"--cv split:F needs 0 < F < 1. Got {cv!r} instead.")
        perm = rng.permutation(n_samples)
        n_train = int(round(frac * n_samples))
        if n_train < 1 or n_train >= n_samples:
            raise InputError(f"--cv {cv} leaves an empty part of the {n_samples} samples.")
        return [(np.sort(perm[:n_train]), np.sort(perm[n_train:]))]
    if kind == "kfold":
        try:
            k = int(arg)
        except ValueError:
            k = 0
        if k < 2 or k > n_samples:
            raise InputError(f"--cv kfold:K needs 2 <= K <= {n_samples} (the samples). Got {cv!r} instead.")
        perm = rng.permutation(n_samples)
        parts = np.array_split(perm, k)
        return [(np.sort(np.concatenate(parts[:j] + parts[j + 1:])), np.sort(parts[j])) for j in range(k)]
    if kind in ("moth", "trial") and not arg:
        groups = moth if kind == "moth" else trial
        if groups is None:
            raise InputError(f"--cv {cv} needs the {kind} of every sample.")
        groups = np.asarray(groups)
        if groups.shape != (n_samples,):
            raise InputError(f"the {kind} labels must have shape ({n_samples},). Got {groups.shape} instead.")
        uniq = np.unique(groups)
        if uniq.size < 2:
            raise InputError(f"--cv {cv} needs >= 2 distinct {kind}s. Got {uniq.size}.")
        return [(np.flatnonzero(groups != g), np.flatnonzero(groups == g)) for g in uniq]
    raise InputError(f"--cv takes split:F, kfold:K, moth or trial. Got {cv!r} instead.")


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


@dataclass(frozen=True)
class Fold:
    """A unit of :func:`cross_validate`: the fold ``fold`` (its validation part, the rest its training)."""

    fold: int


def _fold_unit(unit: Fold, seed, *, lambdas, solver, source, data=None) -> dict:
    """One fold's path: its training and validation NLL and coefficients at every lambda."""
    from ..sweep.shared import load_shared

    a = load_shared(source)
    train, val = np.flatnonzero(a["fold"] != unit.fold), np.flatnonzero(a["fold"] == unit.fold)
    path, val_nll = _fold_path(a["F"], a["y"], train, val, np.asarray(lambdas, float), solver)
    return {"train_nll": path.train_nll, "val_nll": val_nll, "coefs": path.coefs}


def recipe_design(data_dir, features, grid=None):
    """The design and datafit of a data folder for a worker's recipe (``grid``: ``GridSpec.to_dict()``)."""
    from ..mdp.grid import GridSpec
    from .design import load_design

    spec = None if grid is None else GridSpec(grid["cell_size"], None if grid["extent"] is None
                                              else tuple(grid["extent"]))
    d = load_design(data_dir, list(features), grid=spec)
    return d, as_datafit(d.F, d.y, "the data set")


def fold_arrays(data_dir, features, grid=None, cv: str = DEFAULT_CV, seed: int = 0) -> dict:
    """``{"F", "y", "fold"}`` (each sample's validation fold) of a data folder, as a worker of
    ``--backend dask`` builds them for :func:`cross_validate`."""
    d, df = recipe_design(data_dir, features, grid)
    fold = np.full(df.n_samples, -1, dtype=np.int64)
    for j, (_, va) in enumerate(make_folds(cv, df.n_samples, seed=seed, moth=d.moth, trial=d.trial)):
        fold[va] = j
    return {"F": df.F, "y": df.y, "fold": fold}


def _fold_paths(F, y, folds, lambdas, solver, n_jobs, verbose, sweep, recipe=None) -> list:
    """The folds of a partition (every sample validated once) as a sweep: (train_nll, val_nll, coefs)."""
    from ..sweep import run_sweep
    from ..sweep.shared import digest, share

    fold = np.full(len(y), -1, dtype=np.int64)
    for j, (_, va) in enumerate(folds):
        fold[va] = j
    arrays = {"F": F, "y": y, "fold": fold}
    params = {"lambdas": lambdas, "solver": solver, "data": digest(arrays)}
    with share(arrays, backend=sweep["backend"], n_jobs=n_jobs, n_units=len(folds), recipe=recipe) as source:
        table = run_sweep(partial(_fold_unit, source=source), [Fold(j) for j in range(len(folds))], seed=0,
                          params=params, name="cv folds", n_jobs=max(1, int(n_jobs)), progress=verbose, **sweep)
    return [(np.asarray(r["train_nll"], float), np.asarray(r["val_nll"], float), np.asarray(r["coefs"], float))
            for r in table.to_dict("records")]


def cross_validate(F, y=None, lambdas=None, cv: str = DEFAULT_CV, seed: int = 0, moth=None,
                   trial=None, solver: str = "fast", n_jobs: int = 1, verbose: bool = False, *,
                   backend: str = "loky", scheduler=None, recipe: dict | None = None, store=None,
                   resume: bool = False) -> CVResult:
    """Choose lambda by held-out mean NLL and refit on all samples.

    The folds are made once (:func:`make_folds`); each fold gets one warm-started path (with
    several folds, the units of a sweep, :func:`mothfit.sweep.run_sweep`, on ``n_jobs``
    workers of ``backend``: ``loky`` processes by default, ``threads``, ``dask`` at
    ``scheduler``; the folds' numbers do not depend on where they ran); every fold's train
    and validation NLL is kept. The chosen lambda is the one of least pooled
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
    backend, scheduler, store, resume
        Of the folds' sweep (several folds only; ``store``: a folder for finished folds).
    recipe : dict, optional
        For ``dask``: how a worker builds F, y and the folds itself (:func:`fold_arrays`).

    Returns
    -------
    CVResult
    """
    t0 = time.perf_counter()
    lambdas = check_lambdas(lambdas, "lambdas")
    df = as_datafit(F, y, "cross_validate")
    folds = make_folds(cv, df.n_samples, seed=seed, moth=moth, trial=trial)
    F_, y_ = df.F, df.y
    single = len(folds) == 1
    if single:
        tr, va = folds[0]
        out = [_fold_path(F_, y_, tr, va, lambdas, solver, verbose and solver != "fast", n_jobs)]
        parts = [(out[0][0].train_nll, out[0][1], out[0][0].coefs)]
    else:
        sweep = {"backend": backend, "scheduler": scheduler, "store": store, "resume": resume}
        parts = _fold_paths(F_, y_, folds, lambdas, solver, n_jobs, verbose, sweep, recipe)
    train_nll = np.stack([p[0] for p in parts])
    val_nll = np.stack([p[1] for p in parts])
    coefs = np.stack([p[2] for p in parts])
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
