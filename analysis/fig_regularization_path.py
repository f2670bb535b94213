"""Paper Figs. 3 and 4 and the moth half of Table 1 on the real data (docs/figures/).

Runs the default cross-validation (seeded 80/20 split) and, for comparison, 5-fold and
leave-one-moth-out CV, with the fast solver; writes
``docs/figures/fig3_nll.{png,pdf}`` and ``docs/figures/fig4_theta.{png,pdf}`` and prints
the chosen lambda and weights of each CV beside the paper's.

Run: ``python analysis/fig_regularization_path.py [--data DIR]``.
"""

from __future__ import annotations

import argparse
from pathlib import Path

import numpy as np

from mothfit.design import load_design
from mothfit import plotting
from mothfit.cv import cross_validate
from mothfit.path import PAPER_GRID, fit_lambda

REAL = Path(__file__).resolve().parents[2] / "shared" / "moth_navigation" / "raw"
FIG_DIR = Path(__file__).resolve().parents[1] / "docs" / "figures"
#: Table 1 of the paper (moth policy, 8 moths) and its lambda.
PAPER_LAMBDA = 0.0053
PAPER_THETA = {"OSD": 0.0000, "OSD(0)": -0.0817, "OSD(0.5)": 0.1234, "OF": 0.7644,
               "History": -1.1349, "Energy": 0.7546}


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(REAL))
    args = ap.parse_args(argv)
    d = load_design(args.data)
    res = {}
    for cv in ("split:0.8", "kfold:5", "moth"):
        res[cv] = cross_validate(d.F, d.y, PAPER_GRID, cv=cv, seed=0, moth=d.moth, trial=d.trial, n_jobs=2)
    main_cv = res["split:0.8"]
    fig = plotting.nll_path(main_cv.lambdas, main_cv.mean_train_nll, main_cv.mean_val_nll, main_cv.best_lambda,
                            title="Fig 3: mean NLL vs lambda (6 moths, 80/20)")
    plotting.save(fig, FIG_DIR / "fig3_nll", formats=("png", "pdf"))
    fig = plotting.coef_path(main_cv.path.lambdas, main_cv.path.coefs, d.names, main_cv.best_lambda,
                             title="Fig 4: theta vs lambda (training path)")
    plotting.save(fig, FIG_DIR / "fig4_theta", formats=("png", "pdf"))
    print(f"{'':<10}" + "".join(f"{n:>10}" for n in d.names) + f"{'lambda':>10}")
    print(f"{'paper':<10}" + "".join(f"{PAPER_THETA[n]:>10.4f}" for n in d.names) + f"{PAPER_LAMBDA:>10.4g}")
    for cv, r in res.items():
        th = np.asarray(r.refit.theta)
        print(f"{cv:<10}" + "".join(f"{t:>10.4f}" for t in th) + f"{r.best_lambda:>10.4g}")
        pct = 100 * np.abs(th) / np.abs(th).sum()
        print(f"{'  %':<10}" + "".join(f"{p:>9.1f}%" for p in pct))
        print(f"  validation NLL at chosen {r.mean_val_nll[r.best_index]:.6f}, "
              f"at lambda=0.0053-ish grid point {r.mean_val_nll[np.argmin(abs(r.lambdas - PAPER_LAMBDA))]:.6f}")
    # weights at the paper's lambda, all samples
    r = fit_lambda(d.F, d.y, PAPER_LAMBDA)
    print(f"{'lam=.0053':<10}" + "".join(f"{t:>10.4f}" for t in r.theta) + f"{PAPER_LAMBDA:>10.4g}")


if __name__ == "__main__":
    main()
