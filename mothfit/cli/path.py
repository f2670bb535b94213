"""The command line of the regularization path: ``python -m mothfit.path``.

Parses the arguments, checks the output folder before any data is read, then runs the path
and the cross-validation (:mod:`mothfit.fit.cv`), the refit at the chosen lambda by all three
solvers and its audit (:mod:`mothfit.fit.audit`), and writes path.csv, theta.json,
selection.csv (with ``--bootstrap``) and Figs 3-4 (:mod:`mothfit.core.plotting`)::

    python -m mothfit.path --lambdas                 # paper grid logspace(-4, 1, 40)
    python -m mothfit.path --lambdas 1e-4 1e-2 0.1   # a list
    python -m mothfit.path --lambdas 1e-4:10:40      # a log grid lo:hi:n
      [--data DIR] [--features NAMES...] [--solver fast|clarabel|bfgs] [--cv split:0.8 |
       kfold:K | moth | trial] [--seed S] [--out DIR] [--bootstrap B] [--n-jobs J]
      [--cell-size METRES] [--extent=XMIN:XMAX:YMIN:YMAX] [--no-cache]
      [--resume] [--backend loky|threads|dask] [--scheduler ADDRESS|local:N]

The folds of ``--cv kfold:K | moth | trial`` and the ``--bootstrap`` replicates are the units
of two sweeps (:func:`mothfit.sweep.run_sweep`) on ``--n-jobs`` workers of ``--backend``
(default loky: processes of this machine, each mapping the design once; ``dask``: a
cluster's workers, which build the design from the data folder at the same path); their
stores are ``DIR/sweep_cv/`` and ``DIR/sweep_bootstrap/`` (``--resume`` skips their finished
units; without it they are replaced). The numbers do not depend on the backend.

The grid the samples and features are built on (``--cell-size``, default the published
0.23 m; ``--extent``, default the data's bounding box) is recorded in theta.json.

Exit status 0, 1 when the solvers disagree beyond the stated tolerances, 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
import time
import warnings
from typing import Sequence

import numpy as np

from .. import __version__
from ..core import plotting
from ..core.errors import InputError, run_cli
from ..core.files import prepare_output_dir, write_table
from ..fit.audit import BOOTSTRAP_PERCENTILES, bootstrap, refit_all_solvers, solver_agreement, standard_errors
from ..data.cache import add_cache_option, apply_cache_option
from ..fit.cv import DEFAULT_CV, cross_validate
from ..fit.design import load_design
from ..mdp.grid import add_grid_options, grid_options
from ..fit.path import DEFAULT_OUT, as_datafit, parse_lambdas
from ..fit.solvers import SOLVERS, ConvergenceWarning
from ..fit.theta import ThetaFile, grid_record, save_theta
from ._options import backend_config, backend_options, fresh_store

#: Sub-folders of --out holding the sweeps' stores.
CV_STORE, BOOT_STORE = "sweep_cv", "sweep_bootstrap"


def _say(msg: str) -> None:
    print(f"path: {msg}", file=sys.stderr, flush=True)

__all__ = ["main", "run"]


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
    p.add_argument("--n-jobs", type=int, default=2, help="parallel workers of the folds and replicates (default 2)")
    add_grid_options(p)
    add_cache_option(p)
    backend_options(p, "loky", "processes of this machine, --n-jobs of them")
    return p


def _load(data, features, grid=None):
    """The design (F, y, names, groups, standardization) of a data folder, feature list, grid."""
    return load_design(data, features, grid=grid)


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
    """Run the path, the cross-validation, the three-solver refit; write the outputs.

    Parameters
    ----------
    argv : sequence of str, optional
        The arguments (default ``sys.argv[1:]``).

    Returns
    -------
    int
        0, or 1 when the solvers disagree beyond the stated tolerances.

    Raises
    ------
    InputError
        On bad arguments, an output folder that cannot be written, or bad data.
    """
    args = _parser().parse_args(argv)
    lambdas = parse_lambdas(args.lambdas)
    if args.bootstrap < 0:
        raise InputError(f"--bootstrap must be an int >= 0. Got {args.bootstrap} instead.")
    if args.n_jobs < 1:
        raise InputError(f"--n-jobs must be an int >= 1. Got {args.n_jobs} instead.")
    spec = grid_options(args)
    config = backend_config(args, "loky")
    apply_cache_option(args)
    out = prepare_output_dir(args.out)  # before any data is read
    stores = {name: out / name for name in (CV_STORE, BOOT_STORE)}  # made when their sweep starts
    for folder in stores.values():
        fresh_store(folder, config.resume, _say)
    t_start = time.perf_counter()
    print(f"loading data ({args.data or 'embedded synthetic data set'}) ...", file=sys.stderr, flush=True)
    design = _load(args.data, args.features, spec)
    names = tuple(design.names)
    df = as_datafit(design.F, design.y, "the data set")
    print(f"{df.n_samples} samples x {df.n_actions} actions x {df.n_features} features; "
          f"{lambdas.size} lambdas; solver {args.solver}; cv {args.cv}", file=sys.stderr, flush=True)
    folds_groups = {"moth": design.moth, "trial": design.trial}
    where = {"data_dir": str(design.data_dir), "features": list(names), "grid": spec.to_dict()}
    cvres = cross_validate(df, lambdas=lambdas, cv=args.cv, seed=args.seed, solver=args.solver,
                           n_jobs=args.n_jobs, verbose=True, **folds_groups, backend=config.backend,
                           scheduler=config.scheduler, store=stores[CV_STORE], resume=config.resume,
                           recipe={"builder": "mothfit.fit.cv:fold_arrays",
                                   "args": {**where, "cv": args.cv, "seed": args.seed}})
    lam = cvres.best_lambda
    k = cvres.best_index
    print(f"path and cv: {cvres.seconds:.2f} s; refit at lambda={lam:.6g} with all three solvers ...",
          file=sys.stderr, flush=True)
    # the refit at the chosen lambda, by all three solvers
    with warnings.catch_warnings():
        warnings.simplefilter("always", ConvergenceWarning)
        refits = refit_all_solvers(df, lam=lam, fast=cvres.refit)
    agree = solver_agreement(refits)
    final = refits["clarabel"]
    # a singular information (aliased features: NaN standard errors) is one line on stderr
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        se = standard_errors(df, names=names)
    se_warnings = [f"{w.category.__name__}: {w.message}" for w in caught]
    for line in se_warnings:
        print(f"warning: {line}", file=sys.stderr, flush=True)
    boot = None
    if args.bootstrap:
        print(f"bootstrap: {args.bootstrap} replicates resampling whole trials ...", file=sys.stderr, flush=True)
        boot = bootstrap(df, groups=design.trial, lam=lam, n_boot=args.bootstrap, seed=args.seed,
                         n_jobs=args.n_jobs, theta0=np.array(refits["fast"].theta), verbose=True,
                         backend=config.backend, scheduler=config.scheduler, store=stores[BOOT_STORE],
                         resume=config.resume, recipe={"builder": "mothfit.fit.audit:design_arrays",
                                                       "args": {**where, "groups": "trial"}})

    # ---- outputs ------------------------------------------------------------------------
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
        "standard_errors": {"theta_unpenalized": list(se[0]), "se": list(se[1]),
                            "warnings": se_warnings},
    }
    std = design.standardization
    std_dict = std.to_dict() if hasattr(std, "to_dict") else dict(std or {})
    tf = ThetaFile(features=names, theta=tuple(float(t) for t in final.theta), lam=lam,
                   standardization=std_dict, solver="clarabel", certificates=certs,
                   data={"dir": str(design.data_dir), "fingerprint": str(design.fingerprint),
                         "n_samples": int(df.n_samples)},
                   mothfit_version=__version__, grid=grid_record(design.grid))
    save_theta(tf, out / "theta.json")
    if boot is not None:
        sel = pd.DataFrame({"feature": names, "theta": np.array(final.theta), "frequency": boot.frequency,
                            "lo": boot.lo, "hi": boot.hi, "theta_unpenalized": se[0], "se": se[1],
                            "n_boot": boot.thetas.shape[0], "n_trials": boot.n_groups,
                            "resampling": "trials"})
        write_table(sel, out / "selection.csv")
    fig3 = plotting.nll_path(cvres.lambdas, cvres.mean_train_nll, cvres.mean_val_nll, lam,
                             title=f"Sparse logistic regression ({cvres.cv})")
    plotting.save(fig3, out / "fig3", formats=("png", "pdf"))
    fig4 = plotting.coef_path(P.lambdas, P.coefs, names, lam, title="Regularization path")
    plotting.save(fig4, out / "fig4", formats=("png", "pdf"))

    # ---- stdout -------------------------------------------------------------------------
    g = design.grid
    print(f"data: {design.data_dir} ({df.n_samples} samples, fingerprint {design.fingerprint}); "
          f"grid {g.n_x} x {g.n_y} cells of {g.cell_size:g} m")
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
        # the outputs are written all the same (theta.json records agreement.ok = false):
        # they are what is needed to see which solver went wrong
        bad = ", ".join(f"{pair} (max |dtheta| {d['max_abs_theta_diff']:.2e}, tol {d['theta_tol']:.0e}; "
                        f"objective rel diff {d['objective_rel_diff']:.2e}, tol {d['objective_rtol']:.0e})"
                        for pair, d in agree["pairs"].items() if not d["ok"])
        print(f"error: the solvers disagree beyond the stated tolerance at lambda={lam:.6g}: {bad}; "
              f"outputs written to {out}/ with agreement.ok = false", file=sys.stderr)
        return 1
    return 0


def run(argv: Sequence[str] | None = None) -> int:
    """``main`` with an :class:`~mothfit.core.errors.InputError` as one line on stderr and exit 2."""
    return run_cli(main, argv)
