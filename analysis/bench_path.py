"""Benchmark the regularization path on the real data with each solver (docs/benchmarks.md).

* fast: the full default run of ``python -m mothfit.path --lambdas`` minus I/O: the paper's
  40 lambdas on the 80/20 training part, validation NLL, refit on all samples (repeats, best
  and median);
* bfgs: the same 40-lambda path and refit with the paper's BFGS (each lambda from 0);
* clarabel: on all samples only a few lambdas (one is ~1-2 min), first solve (compile +
  solve) and re-solve with lam a Parameter; Clarabel's formulations and direct solvers on a
  subsample; lambdas in parallel (joblib) on a subsample.

Run: ``python analysis/bench_path.py [--data DIR] [--clarabel-lambdas K]``.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
import warnings
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _benchdoc import machine, update_section  # noqa: E402

from mothfit.data.dataset import real_data_dir
from mothfit.fit.cv import cross_validate
from mothfit.fit.datafit import ConditionalLogit
from mothfit.fit.design import load_design
from mothfit.fit.path import PAPER_GRID, fit_path
from mothfit.fit.penalty import L1
from mothfit.fit.solvers import ConvergenceWarning, make_solver

REPEATS = 3
SUBSAMPLE = 3000
SUB_LAMBDAS = (1e-2, 5.3e-3, 1e-3, 1e-4)


def timed(fn):
    t = time.perf_counter()
    out = fn()
    return out, time.perf_counter() - t


def main(argv=None):
    ap = argparse.ArgumentParser()
    ap.add_argument("--data", default=str(real_data_dir()))
    ap.add_argument("--clarabel-lambdas", type=int, default=2)
    args = ap.parse_args(argv)
    warnings.simplefilter("ignore", ConvergenceWarning)
    d = load_design(args.data)
    df = ConditionalLogit(d.F, d.y)
    n = d.y.size
    load0 = os.getloadavg()[0]
    rows = []
    log = lambda *a: print(*a, file=sys.stderr, flush=True)  # noqa: E731

    # warm the numba cache so compile time is not counted
    fit_path(ConditionalLogit(d.F[:50], d.y[:50]), lambdas=[0.1])

    # ---- fast: full default path -------------------------------------------------------
    times = []
    for _ in range(REPEATS):
        cv, t = timed(lambda: cross_validate(d.F, d.y, PAPER_GRID))
        times.append(t)
    fast_total = min(times)
    fast_path_s = float(cv.path.seconds.sum())
    n_active = int((cv.path.lambdas < cv.path.lambda_max).sum())
    log(f"fast: {times}")
    rows.append(("fast (prox-Newton)", "40 + split 80/20 + refit", f"{fast_total:.2f}",
                 f"{np.median(times):.2f}", f"{fast_path_s / 40 * 1e3:.1f} ms/lambda", "1"))

    # ---- bfgs ----------------------------------------------------------------------------
    def bfgs_run():
        tr = cv.folds[0][0]
        p = fit_path(ConditionalLogit(d.F[tr], d.y[tr]), lambdas=PAPER_GRID, solver="bfgs")
        r = make_solver("bfgs").solve(df, L1(cv.best_lambda))
        return p, r

    (bp, br), bt = timed(bfgs_run)
    log(f"bfgs: {bt:.1f}")
    rows.append(("bfgs (scipy + weak Wolfe)", "40 + split 80/20 + refit", f"{bt:.2f}", "",
                 f"{bp.seconds.sum() / 40 * 1e3:.0f} ms/lambda", f"{bt / fast_total:.0f}"))
    dtheta_bfgs = float(np.max(np.abs(bp.coefs - cv.path.coefs)))
    zeros = cv.path.coefs == 0
    bfgs_zero_max = float(np.abs(bp.coefs[zeros]).max()) if zeros.any() else float("nan")
    dobj_bfgs = float(np.max(np.abs(bp.objectives - cv.path.objectives) / cv.path.objectives))

    # ---- clarabel on all samples: a few lambdas --------------------------------------------
    lams = [cv.best_lambda, 5.3e-3, 1e-2, 1e-3][: args.clarabel_lambdas]
    slv = make_solver("clarabel")
    fast = make_solver("fast")
    cl = []
    for k, lam in enumerate(lams):
        r, t = timed(lambda: slv.solve(df, L1(lam)))
        f = fast.solve(df, L1(lam))
        cl.append((lam, t, r, f))
        log(f"clarabel all samples lambda={lam:.3g}: {t:.1f} s ({r.n_iter} it)")
    first = cl[0][1]
    resolve = np.mean([c[1] for c in cl[1:]]) if len(cl) > 1 else float("nan")
    fast_refit = cv.refit.seconds
    rows.append(("clarabel (CVXPY, lse)", f"{len(lams)} lambdas, all samples", f"{sum(c[1] for c in cl):.1f}", "",
                 f"first {first:.1f} s, re-solve {resolve:.1f} s",
                 f"{first / max(fast_refit, 1e-9):.0f} (vs fast refit)"))
    agree = [(lam, float(np.abs(np.asarray(r.theta) - np.asarray(f.theta)).max()),
              abs(r.objective - f.objective) / f.objective, r.n_iter) for lam, t, r, f in cl]

    # ---- clarabel options on a subsample ---------------------------------------------------
    rng = np.random.default_rng(0)
    idx = np.sort(rng.choice(n, SUBSAMPLE, replace=False))
    sub = ConditionalLogit(d.F[idx], d.y[idx])
    opts = []
    for form in ("lse", "expcone"):
        for meth, thr in (("qdldl", 1), ("faer", 1), ("faer", 2)):
            s = make_solver("clarabel", formulation=form,
                            settings={"direct_solve_method": meth, "max_threads": thr})
            r1, t1 = timed(lambda: s.solve(sub, L1(5.3e-3)))
            r2, t2 = timed(lambda: s.solve(sub, L1(1e-3)))
            opts.append((form, meth, thr, t1, t2, r1.n_iter, r1.info.get("solve_time")))
            log(f"clarabel sub {form} {meth} x{thr}: {t1:.1f} / {t2:.1f}")
    par = {}
    for nj in (1, 2):
        _, t = timed(lambda: fit_path(sub, lambdas=SUB_LAMBDAS, solver="clarabel", n_jobs=nj))
        par[nj] = t
        log(f"clarabel sub path n_jobs={nj}: {t:.1f}")

    # ---- markdown --------------------------------------------------------------------------
    md = [f"Machine: {machine()}. Load average at start {load0:.2f} (other sessions share the "
          f"2 cores; numbers are noisy, see the repeats).",
          "",
          f"Real data: {n} samples x 19 actions x {d.F.shape[2]} features (6 moths). Paper grid "
          f"logspace(-4, 1, 40); {40 - n_active} lambdas are >= lambda_max = {cv.path.lambda_max:.3f} "
          f"and cost nothing (theta = 0 exactly).",
          "",
          "| solver | work | seconds (best) | median | per lambda | ratio to fast |",
          "|---|---|---|---|---|---|"]
    md += [f"| {' | '.join(r)} |" for r in rows]
    md += ["", f"Fast default path: best {fast_total:.2f} s of {REPEATS} "
           f"({', '.join(f'{t:.2f}' for t in times)}); target < 2 s: "
           f"{'met' if fast_total < 2 else 'NOT met'} in this run.",
           f"BFGS vs fast over the 40-lambda path: max |dtheta| {dtheta_bfgs:.1e}, max relative "
           f"objective difference {dobj_bfgs:.1e}, largest |theta_j| where the exact solution is "
           f"0: {bfgs_zero_max:.1e}.",
           "", "Clarabel on all samples, agreement with the fast solver:", "",
           "| lambda | seconds | IP iterations | max abs theta diff | rel objective diff |", "|---|---|---|---|---|"]
    md += [f"| {lam:.4g} | {t:.1f} | {a[3]} | {a[1]:.1e} | {a[2]:.1e} |" for (lam, t, r, f), a in zip(cl, agree)]
    md += ["", f"Clarabel options on a {SUBSAMPLE}-sample subsample (first solve includes the CVXPY "
           "compilation; the second is a re-solve with a new lambda Parameter value):", "",
           "| formulation | direct solver | threads | first (s) | re-solve (s) | IP iterations | Clarabel solve_time (s) |",
           "|---|---|---|---|---|---|---|"]
    md += [f"| {o[0]} | {o[1]} | {o[2]} | {o[3]:.2f} | {o[4]:.2f} | {o[5]} | {o[6]:.2f} |" for o in opts]
    md += ["", f"{len(SUB_LAMBDAS)} lambdas on the subsample through `fit_path(solver='clarabel')`: "
           f"n_jobs=1 {par[1]:.1f} s, n_jobs=2 (joblib, one compile per worker) {par[2]:.1f} s."]
    body = "\n".join(md)
    update_section("path", body)
    print(body)


if __name__ == "__main__":
    main()
