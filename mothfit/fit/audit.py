"""Auditing a fit: standard errors, the trial bootstrap, and the agreement of the solvers.

* :func:`standard_errors`: the unpenalized fit (lam = 0) and its standard errors from the
  observed information (a :class:`SingularInformationWarning` names the aliased features
  when the information is singular);
* :func:`bootstrap`: refits at one lambda on resamples of whole trials (selection
  frequency and percentile intervals, :class:`BootstrapResult`);
* :func:`refit_all_solvers`: the fit at one lambda by all three solvers;
* :func:`solver_agreement`: the largest theta and relative objective differences between
  solvers' fits at one lambda, against the stated tolerances.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass
from functools import partial

import numpy as np

from ..core.errors import InputError
from .datafit import ConditionalLogit
from .path import FAST_TOL, as_datafit, check_lambdas
from .penalty import L1
from .solvers import make_solver

__all__ = [
    "THETA_TOL_EXACT", "THETA_TOL_BFGS", "OBJECTIVE_RTOL", "BOOTSTRAP_PERCENTILES",
    "SingularInformationWarning", "BootstrapResult", "Replicate", "standard_errors", "bootstrap", "design_arrays",
    "refit_all_solvers", "solver_agreement",
]

#: Agreement required of the refit at the chosen lambda (the CLI exits 1 beyond these):
#: largest |theta_fast - theta_clarabel|,
THETA_TOL_EXACT = 1e-5
#: largest |theta_bfgs - theta_clarabel| (BFGS does not land on exact zeros),
THETA_TOL_BFGS = 1e-3
#: and the largest relative objective difference between any two solvers.
OBJECTIVE_RTOL = 1e-7
#: Percentiles of the bootstrap interval.
BOOTSTRAP_PERCENTILES = (2.5, 97.5)


#: A feature is aliased when its component in the null space of the information exceeds this.
ALIAS_TOL = 1e-6


class SingularInformationWarning(UserWarning):
    """The observed information is singular: some coefficients are not identifiable."""


def standard_errors(F, y=None, names=None) -> tuple[np.ndarray, np.ndarray]:
    """Unpenalized fit (lam = 0) and its standard errors from the observed information.

    The observed information of the total log-likelihood is n H(theta_hat), H the Hessian
    of the mean NLL, so Cov(theta_hat) ~ H^{-1} / n.

    When H is singular (``numpy.linalg.matrix_rank``, its default tolerance: e.g. two equal
    feature columns, or a feature constant over the actions) the features with a component
    in its null space are aliased: their coefficients are not identifiable and their
    standard errors are NaN; the others come from the pseudo-inverse (a coordinate
    orthogonal to the null space is estimable). A :class:`SingularInformationWarning`
    names the rank and the aliased features (``names``, default ``feature j``).

    Returns
    -------
    theta_hat, se : ndarray of shape (n_features,)
    """
    df = as_datafit(F, y, "standard_errors")
    p = df.n_features
    names = [f"feature {j}" for j in range(p)] if names is None else [str(n) for n in names]
    if len(names) != p:
        raise InputError(f"names must name the {p} features. Got {len(names)} names.")
    res = make_solver("fast", tol=FAST_TOL).solve(df, L1(0.0))
    H = df.hessian(res.theta)
    rank = int(np.linalg.matrix_rank(H, hermitian=True))
    if rank == p:
        try:
            cov = np.linalg.inv(H) / df.n_samples
            return np.array(res.theta), np.sqrt(np.clip(np.diag(cov), 0, None))
        except np.linalg.LinAlgError:
            pass
    w, V = np.linalg.eigh(H)
    keep = np.argsort(w)[::-1][:rank]          # the rank largest eigenvalues span the range
    null = np.delete(V, keep, axis=1)
    aliased = np.linalg.norm(null, axis=1) > ALIAS_TOL
    pinv = (V[:, keep] / w[keep]) @ V[:, keep].T
    se = np.sqrt(np.clip(np.diag(pinv) / df.n_samples, 0, None))
    se[aliased] = np.nan
    warnings.warn(
        f"the observed information is singular (rank {rank} of {p}); "
        f"aliased (not identifiable) features: {', '.join(n for n, a in zip(names, aliased) if a)}; "
        f"their standard errors are NaN",
        SingularInformationWarning, stacklevel=2)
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


@dataclass(frozen=True)
class Replicate:
    """A unit of :func:`bootstrap`: replicate ``replicate`` (seed ``SeedSequence(seed).spawn(B)[b]``)."""

    replicate: int


def replicate_key(unit: Replicate) -> tuple[int]:
    """The ``spawn_key`` of a replicate's seed, ``(b,)``."""
    return (int(unit.replicate),)


def _boot_unit(unit: Replicate, seed, *, lam, theta0, n_groups, source, data=None) -> dict:
    """One replicate: the groups drawn with replacement, each sample weighted by its group's count."""
    from ..sweep.shared import load_shared

    a = load_shared(source)
    rng = np.random.default_rng(seed)
    counts = np.bincount(rng.integers(0, n_groups, n_groups), minlength=n_groups)
    df = ConditionalLogit(a["F"], a["y"], counts[a["group_index"]].astype(np.float64))
    start = None if theta0 is None else np.asarray(theta0, float)
    return {"theta": np.array(make_solver("fast", tol=FAST_TOL).solve(df, L1(lam), start).theta)}


def design_arrays(data_dir, features, grid=None, groups: str = "trial") -> dict:
    """``{"F", "y", "group_index"}`` of a data folder's design (:func:`mothfit.fit.design.load_design`), as
    a worker of ``--backend dask`` builds them for :func:`bootstrap` (``groups``: ``"trial"`` or ``"moth"``)."""
    from .cv import recipe_design

    d, df = recipe_design(data_dir, features, grid)
    return {"F": df.F, "y": df.y, "group_index": np.unique(getattr(d, groups), return_inverse=True)[1]}


def bootstrap(F, y=None, groups=None, lam: float = 0.0, n_boot: int = 100, seed: int = 0,
              n_jobs: int = 1, theta0=None, verbose: bool = False, *, backend: str = "loky", scheduler=None,
              recipe: dict | None = None, store=None, resume: bool = False) -> BootstrapResult:
    """Refit at ``lam`` on ``n_boot`` resamples of whole groups (trials) with replacement.

    Samples of one trial are correlated, so resampling samples would understate the
    variability; each replicate draws the groups with replacement and weights every sample
    by its group's count (no copy of F). Seeded (``numpy.random.SeedSequence(seed)``; replicate
    ``b`` the child ``b``), the replicates are the units of a sweep
    (:func:`mothfit.sweep.run_sweep`) over ``n_jobs`` workers of ``backend`` (``loky``, the
    default: processes, each mapping F once; ``threads``; ``dask`` at ``scheduler``, whose
    workers build F from ``recipe`` (:func:`design_arrays`) when given); the result does not
    depend on either. ``store`` and ``resume`` are the sweep's (a folder for finished
    replicates).
    """
    from ..sweep import run_sweep
    from ..sweep.shared import digest, share

    df = as_datafit(F, y, "bootstrap")
    if not isinstance(n_boot, (int, np.integer)) or n_boot < 1:
        raise InputError(f"--bootstrap must be an int >= 1. Got {n_boot!r} instead.")
    lam = float(check_lambdas([lam], "lam")[0])
    if groups is None:
        groups = np.arange(df.n_samples)
    uniq, group_index = np.unique(np.asarray(groups), return_inverse=True)
    arrays = {"F": df.F, "y": df.y, "group_index": group_index}
    params = {"lam": lam, "theta0": None if theta0 is None else np.asarray(theta0, float), "n_groups": int(uniq.size),
              "data": digest(arrays)}
    with share(arrays, backend=backend, n_jobs=n_jobs, n_units=int(n_boot), recipe=recipe) as source:
        table = run_sweep(partial(_boot_unit, source=source), [Replicate(b) for b in range(int(n_boot))],
                          seed=seed, params=params, name="bootstrap", backend=backend, n_jobs=max(1, int(n_jobs)),
                          scheduler=scheduler, store=store, resume=resume, progress=verbose,
                          seed_key=replicate_key)
    thetas = np.array(table["theta"].tolist(), dtype=np.float64).reshape(int(n_boot), df.n_features)
    lo, hi = np.percentile(thetas, BOOTSTRAP_PERCENTILES, axis=0)
    return BootstrapResult(lam=lam, thetas=thetas, frequency=(thetas != 0).mean(axis=0), lo=lo, hi=hi,
                           n_groups=int(uniq.size), seed=seed)


def refit_all_solvers(F, y=None, lam: float = 0.0, fast=None) -> dict:
    """The fit at ``lam`` by all three solvers, as the command line audits it.

    ``fast`` is the fast solver's result when already at hand (the cross-validation's
    refit); otherwise it is solved here. BFGS starts at theta = 0 (the paper's S1 Text),
    Clarabel takes no start. Returns ``{"fast": ..., "bfgs": ..., "clarabel": ...}``
    (SolverResults), the input of :func:`solver_agreement`.
    """
    df = as_datafit(F, y, "refit_all_solvers")
    lam = float(check_lambdas([lam], "lam")[0])
    if fast is None:
        fast = make_solver("fast", tol=FAST_TOL).solve(df, L1(lam))
    elif fast.lam != lam:
        raise InputError(f"the fast solver's result (fast=) is at lambda={fast.lam:.6g}, not {lam:.6g}.")
    return {"fast": fast,
            "bfgs": make_solver("bfgs").solve(df, L1(lam)),
            "clarabel": make_solver("clarabel").solve(df, L1(lam))}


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
