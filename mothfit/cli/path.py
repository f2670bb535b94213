"""The command line of the regularization path: ``python -m mothfit.path``.

Parses the arguments, checks the output folder before any data is read, then runs
:func:`mothfit.fit.estimation.estimate` (the path and the cross-validation, the refit at the
chosen lambda by all three solvers and its audit) and writes what it returns: path.csv,
theta.json, selection.csv (with ``--bootstrap``) and Figs 3-4::

    python -m mothfit.path --lambdas                 # paper grid logspace(-4, 1, 40)
    python -m mothfit.path --lambdas 1e-4 1e-2 0.1   # a list
    python -m mothfit.path --lambdas 1e-4:10:40      # a log grid lo:hi:n
      [--data DIR] [--features NAMES...] [--solver fast|clarabel|bfgs] [--check all|none] [--cv split:0.8 |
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

``--check all`` (default) refits the chosen lambda with Clarabel and BFGS as well, checks
their agreement and reports Clarabel's theta, its exact zeros stated by the certificate;
``--check none`` skips those refits (most of the time on the real data) and reports the
fast solver's theta unchecked (theta.json: ``solver`` "fast", ``certificates.check`` "none").

Exit status 0, 1 when the solvers disagree beyond the stated tolerances, 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from typing import Sequence

from ..core.errors import run_cli
from ..core.files import add_overwrite_option, claim_output_dir
from ..data.cache import add_cache_option, apply_cache_option
from ..fit.cv import DEFAULT_CV
from ..fit.estimation import BOOT_STORE, CHECKS, CV_STORE, EstimateConfig, estimate
from ..fit.path import DEFAULT_OUT, parse_lambdas
from ..fit.solvers import SOLVERS
from ..mdp.grid import add_grid_options, grid_options
from ._options import backend_config, backend_options, fresh_store, root_seed

__all__ = ["main", "run"]


def _say(msg: str) -> None:
    print(f"path: {msg}", file=sys.stderr, flush=True)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m mothfit.path",
        description="Sparse logistic regression of the moth policy along a lambda path "
                    "(paper Eq. 7, mean NLL), lambda chosen by cross-validation.")
    p.add_argument("--lambdas", nargs="*", metavar="LAM", default=None,
                   help="no value (or no --lambdas: the default): the paper grid logspace(-4, 1, 40); a list; "
                        "or lo:hi:n (log grid)")
    p.add_argument("--data", default=None, metavar="DIR",
                   help="moth data directory (default: the embedded synthetic data set)")
    p.add_argument("--features", nargs="+", default=None, metavar="NAME",
                   help="feature names (default: Table 1's OSD, OSD(0), OSD(0.5), OF, History, Energy)")
    p.add_argument("--solver", choices=sorted(SOLVERS), default="fast",
                   help="solver of the path (default fast); the refit is solved by all three")
    p.add_argument("--check", choices=CHECKS, default="all",
                   help="all (default): refit the chosen lambda with Clarabel and BFGS too, check their agreement "
                        "and report Clarabel's theta; none: skip both refits (the slow part on the real data) "
                        "and report the fast solver's theta, unchecked")
    p.add_argument("--cv", default=DEFAULT_CV,
                   help="split:F (default split:0.8), kfold:K, moth or trial (leave one group out)")
    p.add_argument("--seed", type=int, default=0, help="seed of the split and the bootstrap (default 0)")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"output directory (default {DEFAULT_OUT})")
    p.add_argument("--bootstrap", type=int, default=0, metavar="B",
                   help="B bootstrap replicates resampling whole trials (selection frequency, intervals; "
                        "default 0: none)")
    p.add_argument("--n-jobs", type=int, default=2, help="parallel workers of the folds and replicates (default 2)")
    add_grid_options(p)
    add_cache_option(p)
    add_overwrite_option(p)
    backend_options(p, "loky", "processes of this machine, --n-jobs of them")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Run the estimation of the arguments; write its outputs. 0, or 1 when the solvers disagree.

    Raises
    ------
    InputError
        On bad arguments, an output folder that cannot be written, or bad data.
    """
    args = _parser().parse_args(argv)
    args.seed = root_seed(args.seed)  # before any data is read
    sweep = backend_config(args, "loky")
    config = EstimateConfig(lambdas=parse_lambdas(args.lambdas), data=args.data, features=args.features,
                            solver=args.solver, cv=args.cv, seed=args.seed, bootstrap=args.bootstrap,
                            n_jobs=args.n_jobs, grid=grid_options(args), backend=sweep.backend,
                            scheduler=sweep.scheduler, resume=sweep.resume, check=args.check)
    apply_cache_option(args)
    out = claim_output_dir(args.out, "path", overwrite=args.overwrite, resume=sweep.resume)  # before any data is read
    for name in (CV_STORE, BOOT_STORE):
        fresh_store(out / name, sweep.resume, _say)
    fit = estimate(config, store=out, log=lambda msg: print(msg, file=sys.stderr, flush=True))
    fit.write(out)
    print("\n".join(fit.report(out)))
    bad = fit.disagreement()
    if bad is not None:  # the outputs are written all the same: they show which solver went wrong
        print(f"error: {bad}; outputs written to {out}/ with agreement.ok = false", file=sys.stderr)
        return 1
    return 0


def run(argv: Sequence[str] | None = None) -> int:
    """``main`` with an :class:`~mothfit.core.errors.InputError` as one line on stderr and exit 2."""
    return run_cli(main, argv)
