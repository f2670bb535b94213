"""Paper Figs. 3 and 4 and the moth half of Table 1 on the real data (docs/figures/).

1. The reported fit: the outputs of ``python -m mothfit.path --lambdas --data DIR --bootstrap
   200 --out out/real`` (``theta.json``: Clarabel's theta at the chosen lambda, the three
   solvers' objectives, standard errors; ``selection.csv``: the trial bootstrap), run here
   when ``--fit`` holds no ``theta.json`` or ``selection.csv`` yet.
2. The default cross-validation (seeded 80/20 split) and, for comparison, 5-fold, leave-one-
   moth-out and leave-one-trial-out CV with the fast solver, and the fit at the paper's
   lambda 0.0053 on all samples.
3. Writes ``docs/figures/fig3_nll.{png,pdf}``, ``docs/figures/fig4_theta.{png,pdf}``, the data
   files ``docs/figures/table1_moth.csv`` (one row per fit: lambda, weights, validation
   NLL) and ``docs/figures/moth_fit.json`` (the reported fit's audit, the 80/20 path of Figs
   3-4), and the section ``moth`` of docs/reproduction.md (rendered from those two files by
   ``analysis/_reprodoc.py``).

Fig 3 names the samples of each curve; Fig 4 draws the path of the training split (80/20: the
paper's "training and validation results") and, as open circles at the chosen lambda, the
reported theta, refitted on all samples (the table's), each labelled
(:func:`mothfit.fit.estimation.path_figures`, the same figures as ``python -m mothfit.path``).

Run: ``python analysis/fig_regularization_path.py [--data DIR] [--fit out/real]``; ``--data``
defaults to the published data beside the checkout (``mothfit.data.dataset.real_data_dir()``,
``$MOTHFIT_REAL_DATA`` when set). ``--redraw`` only redraws Figs 3-4 from the committed
``docs/figures/moth_fit.json`` (no fit, no data).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import _reprodoc
import numpy as np
import pandas as pd

from mothfit.core import plotting
from mothfit.core.files import write_json, write_table
from mothfit.data.dataset import real_data_dir
from mothfit.fit.audit import BOOTSTRAP_PERCENTILES
from mothfit.fit.cv import cross_validate, make_folds
from mothfit.fit.design import load_design
from mothfit.fit.estimation import path_figures
from mothfit.fit.path import PAPER_GRID, fit_lambda
from mothfit.fit.theta import load_theta

ROOT = _reprodoc.ROOT
FIG_DIR = _reprodoc.FIG_DIR
PAPER_LAMBDA = _reprodoc.PAPER["lambda"]
CVS = ("split:0.8", "kfold:5", "moth", "trial")


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _cli_fit(data: Path, fit: Path, n_boot: int) -> list[str]:
    """The command of the reported fit, run when its outputs are missing."""
    cmd = ["python", "-m", "mothfit.path", "--lambdas", "--data", _reprodoc.rel(data),
           "--bootstrap", str(n_boot), "--out", _reprodoc.rel(fit)]
    if not ((fit / "theta.json").is_file() and (fit / "selection.csv").is_file()):
        _log(f"running {' '.join(cmd)} ...")
        subprocess.run([sys.executable, *cmd[1:]], check=True, cwd=ROOT)
    return cmd


def figures(fit: dict, folds, out: Path) -> tuple:
    """Figs 3-4 of the summary ``moth_fit.json`` (``fit``) written to ``out``; returns (fig3, fig4).

    ``folds``: the sizes (n_train, n_validation) of the CV's folds."""
    P = fit["path"]
    figs = path_figures(P["lambda"], P["train_nll"], P["val_nll"], P["coef_lambda"], np.array(P["coefs"]),
                        fit["features"], fit["lambda"], fit["theta"], fit["cv"]["spec"], fit["cv"]["seed"], folds,
                        fit["data"]["n_samples"], numbered=True)
    for fig, name in zip(figs, ("fig3_nll", "fig4_theta")):
        plotting.save(fig, out / name, formats=("png", "pdf"))
    return figs


def redraw(out: Path) -> tuple:
    """Figs 3-4 again from ``out/moth_fit.json`` (its CV spec must be ``split:F`` or ``kfold:K``)."""
    fit = json.loads((out / "moth_fit.json").read_text())
    folds = make_folds(fit["cv"]["spec"], fit["data"]["n_samples"], seed=fit["cv"]["seed"])
    return figures(fit, [(len(tr), len(va)) for tr, va in folds], out)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(real_data_dir()), help="the published data (default: beside the checkout)")
    ap.add_argument("--fit", default=str(ROOT / "out" / "real"),
                    help="output folder of python -m mothfit.path (run there when missing)")
    ap.add_argument("--bootstrap", type=int, default=200, help="replicates when the CLI is run here")
    ap.add_argument("--out", default=str(FIG_DIR), help="figures and data files (default docs/figures)")
    ap.add_argument("--doc", default=str(_reprodoc.DOC), help="the document whose section 'moth' is written")
    ap.add_argument("--redraw", action="store_true", help="only redraw Figs 3-4 from --out's moth_fit.json")
    args = ap.parse_args(argv)
    data, fit, out = Path(args.data), Path(args.fit), Path(args.out)
    if args.redraw:
        redraw(out)
        print(f"redrew {out / 'fig3_nll.png'} and {out / 'fig4_theta.png'} from {out / 'moth_fit.json'}")
        return 0
    cmd = _cli_fit(data, fit, args.bootstrap)
    tf = load_theta(fit / "theta.json")
    sel = pd.read_csv(fit / "selection.csv")

    d = load_design(data)
    if tf.data.get("fingerprint") != d.fingerprint or tuple(tf.features) != tuple(d.names):
        raise SystemExit(f"{fit / 'theta.json'} was fitted on other data or features "
                         f"({tf.data.get('fingerprint')} vs {d.fingerprint}); rerun {' '.join(cmd)}")
    res = {}
    for cv in CVS:
        _log(f"cross-validation {cv} ...")
        res[cv] = cross_validate(d.F, d.y, PAPER_GRID, cv=cv, seed=0, moth=d.moth, trial=d.trial, n_jobs=2)
    main_cv = res["split:0.8"]
    if not np.isclose(main_cv.best_lambda, tf.lam, rtol=1e-12):
        raise SystemExit(f"the 80/20 CV chose lambda {main_cv.best_lambda:g}, {fit / 'theta.json'} has "
                         f"{tf.lam:g}: stale outputs, rerun {' '.join(cmd)}")

    # table1_moth.csv: one row per fit (the 80/20 row is the reported, Clarabel, theta)
    rows = []
    for cv, r in res.items():
        th = np.asarray(tf.theta if cv == "split:0.8" else r.refit.theta, float)
        rows.append({"key": cv, "lambda": r.best_lambda, **{f"theta_{n}": t for n, t in zip(d.names, th)},
                     "val_nll": float(r.mean_val_nll[r.best_index]), "solver": "clarabel" if cv == "split:0.8" else "fast"})
    pl = fit_lambda(d.F, d.y, PAPER_LAMBDA)
    rows.append({"key": "paper_lambda", "lambda": PAPER_LAMBDA,
                 **{f"theta_{n}": float(t) for n, t in zip(d.names, pl.theta)}, "val_nll": float("nan"),
                 "solver": "fast"})
    write_table(pd.DataFrame(rows), out / "table1_moth.csv")

    # moth_fit.json: the reported fit's audit and the 80/20 path
    cert = tf.certificates
    sel = sel.set_index("feature").loc[list(d.names)]
    P = main_cv.path
    summary = {
        "command": " ".join(cmd),
        "features": list(d.names),
        "data": {"dir": _reprodoc.rel(data), "fingerprint": d.fingerprint, "n_samples": int(d.F.shape[0]),
                 "n_actions": int(d.F.shape[1]), "n_moths": int(np.unique(d.moth).size),
                 "n_trials": int(np.unique(d.trial).size)},
        "grid": {"lo": float(PAPER_GRID.min()), "hi": float(PAPER_GRID.max()), "n": int(PAPER_GRID.size)},
        "cv": {"spec": cert["cv"]["spec"], "seed": cert["cv"]["seed"], "n_folds": cert["cv"]["n_folds"]},
        "lambda_max": float(P.lambda_max),
        "lambda": float(tf.lam),
        "theta": [float(t) for t in tf.theta],
        "solver": tf.solver,
        "theta_unpenalized": [float(v) for v in cert["standard_errors"]["theta_unpenalized"]],
        "standard_errors": [float(v) for v in cert["standard_errors"]["se"]],
        "bootstrap": {"n_boot": int(sel["n_boot"].iloc[0]), "n_groups": int(sel["n_trials"].iloc[0]),
                      "resampling": str(sel["resampling"].iloc[0]), "percentiles": list(BOOTSTRAP_PERCENTILES),
                      "frequency": sel["frequency"].tolist(), "lo": sel["lo"].tolist(), "hi": sel["hi"].tolist(),
                      "theta": sel["theta"].tolist()},
        "solvers": {n: {"objective": s["objective"], "seconds": s["seconds"], "status": s["status"]}
                    for n, s in cert["solvers"].items()},
        "agreement": {p: {k: v[k] for k in ("max_abs_theta_diff", "objective_rel_diff", "ok")}
                      for p, v in cert["agreement"]["pairs"].items()},
        "path": {"lambda": [float(v) for v in main_cv.lambdas],
                 "train_nll": [float(v) for v in main_cv.mean_train_nll],
                 "val_nll": [float(v) for v in main_cv.mean_val_nll],
                 "coef_lambda": [float(v) for v in P.lambdas],
                 "coefs": [[float(v) for v in row] for row in P.coefs]},
    }
    write_json(summary, out / "moth_fit.json")
    figures(summary, [(len(tr), len(va)) for tr, va in main_cv.folds], out)
    _reprodoc.write("moth", out, Path(args.doc))
    print(_reprodoc.render("moth", out))
    print(f"wrote {out / 'table1_moth.csv'}, {out / 'moth_fit.json'}, Figs 3-4 and the section 'moth' of {args.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
