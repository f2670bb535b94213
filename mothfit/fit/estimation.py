"""The estimation behind ``python -m mothfit.path``: a data folder in, an audited theta.json out.

:func:`estimate` runs the whole fit of the paper's "Learning the moth's policy":

1. the design of a data folder (:func:`mothfit.fit.design.load_design`: samples, standardized
   features F, labels y) on the grid of ``EstimateConfig.grid``;
2. the regularization path of Eq. (7) and the choice of lambda by cross-validation
   (:func:`mothfit.fit.cv.cross_validate`), then the refit at the chosen lambda by all three
   solvers and their agreement (:mod:`mothfit.fit.audit`); the reported theta is Clarabel's;
3. the standard errors of the unpenalized fit and, with ``bootstrap > 0``, the bootstrap over
   whole trials (selection frequencies, percentile intervals).

It returns an :class:`Estimate`, which writes the command's outputs (:meth:`Estimate.write`:
``path.csv``, ``theta.json``, ``selection.csv``, Figs 3-4) and says what it found
(:meth:`Estimate.report`: the command's stdout). The folds and bootstrap replicates are two
sweeps (:func:`mothfit.sweep.run_sweep`) whose stores are ``STORE/sweep_cv`` and
``STORE/sweep_bootstrap`` when a store folder is given.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from .. import __version__
from ..core.errors import InputError
from ..core.files import write_table
from ..mdp.grid import GridSpec
from .audit import (
    BOOTSTRAP_PERCENTILES,
    BootstrapResult,
    bootstrap,
    refit_all_solvers,
    solver_agreement,
    standard_errors,
)
from .cv import DEFAULT_CV, CVResult, cross_validate
from .design import Design, load_design
from .path import PAPER_GRID_N, as_datafit
from .solvers import SOLVERS, ConvergenceWarning
from .theta import ThetaFile, grid_record, save_theta

__all__ = ["CV_STORE", "BOOT_STORE", "EstimateConfig", "Estimate", "estimate"]

#: Sub-folders of the store folder holding the two sweeps' stores.
CV_STORE, BOOT_STORE = "sweep_cv", "sweep_bootstrap"


@dataclass(frozen=True)
class EstimateConfig:
    """The settings of one estimation (the options of ``python -m mothfit.path``).

    Attributes
    ----------
    lambdas : ndarray or None
        The lambda grid (None: the paper's logspace(-4, 1, 40)).
    data : str or None
        The data folder (None: the embedded synthetic data set).
    features : tuple of str or None
        Feature names or set names (None: Table 1's).
    solver : str
        The path's solver (``fast``, ``clarabel`` or ``bfgs``); the refit is solved by all three.
    cv : str
        ``split:F``, ``kfold:K``, ``moth`` or ``trial``.
    seed : int
        Seed of the split and of the bootstrap.
    bootstrap : int
        Bootstrap replicates over whole trials (0: none).
    n_jobs : int
        Workers of the folds and replicates.
    grid : GridSpec
        The grid the samples are made on.
    backend, scheduler, resume
        Where the sweeps run, and whether they continue their stores.
    """

    lambdas: np.ndarray | None = field(default=None, repr=False)
    data: str | None = None
    features: tuple | None = None
    solver: str = "fast"
    cv: str = DEFAULT_CV
    seed: int = 0
    bootstrap: int = 0
    n_jobs: int = 2
    grid: GridSpec = GridSpec()
    backend: str = "loky"
    scheduler: object = None
    resume: bool = False

    def __post_init__(self) -> None:
        if self.solver not in SOLVERS:
            raise InputError(f"--solver must be one of {', '.join(sorted(SOLVERS))}. Got {self.solver!r} instead.")
        if not (isinstance(self.bootstrap, (int, np.integer)) and self.bootstrap >= 0):
            raise InputError(f"--bootstrap must be an int >= 0. Got {self.bootstrap} instead.")
        if not (isinstance(self.n_jobs, (int, np.integer)) and self.n_jobs >= 1):
            raise InputError(f"--n-jobs must be an int >= 1. Got {self.n_jobs} instead.")


@dataclass(frozen=True)
class Estimate:
    """The result of :func:`estimate`: the design, the path and CV, the audited refit.

    Attributes
    ----------
    config : EstimateConfig
    design : Design
    cv : CVResult
        The path on the training part(s), the scores per lambda, the chosen lambda, the refit.
    refits : dict of str to SolverResult
        The fit at the chosen lambda by each solver (``clarabel`` is reported).
    agreement : dict
        :func:`mothfit.fit.audit.solver_agreement` of the refits.
    theta_unpenalized, se : ndarray
        The unpenalized fit and its standard errors.
    se_warnings : tuple of str
        Warnings of the standard errors (aliased features), one line each.
    bootstrap : BootstrapResult or None
    seconds : float
    """

    config: EstimateConfig
    design: Design = field(repr=False)
    cv: CVResult = field(repr=False)
    refits: dict = field(repr=False)
    agreement: dict
    theta_unpenalized: np.ndarray = field(repr=False)
    se: np.ndarray = field(repr=False)
    se_warnings: tuple = ()
    bootstrap: BootstrapResult | None = field(default=None, repr=False)
    seconds: float = 0.0

    @property
    def final(self):
        """The reported refit: Clarabel's."""
        return self.refits["clarabel"]

    @property
    def names(self) -> tuple:
        return tuple(self.design.names)

    def certificates(self) -> dict:
        """theta.json's ``certificates``: every solver's refit, their agreement, the CV, the errors."""
        final, cvres = self.final, self.cv
        return {
            "kkt": final.kkt, "gap": final.gap, "status": final.status,
            "solvers": {n: {"objective": r.objective, "kkt": r.kkt, "gap": r.gap, "seconds": r.seconds,
                            "n_iter": r.n_iter, "status": r.status, "theta": list(r.theta)}
                        for n, r in self.refits.items()},
            "agreement": self.agreement,
            "cv": {"spec": self.config.cv, "seed": self.config.seed, "n_folds": len(cvres.folds),
                   "best_val_nll": float(cvres.mean_val_nll[cvres.best_index])},
            "standard_errors": {"theta_unpenalized": list(self.theta_unpenalized), "se": list(self.se),
                                "warnings": list(self.se_warnings)},
        }

    def theta_file(self) -> ThetaFile:
        """The theta.json of the fit: Clarabel's theta, the standardization, the data set, the grid."""
        d, std = self.design, self.design.standardization
        std_dict = std.to_dict() if hasattr(std, "to_dict") else dict(std or {})
        return ThetaFile(features=self.names, theta=tuple(float(t) for t in self.final.theta),
                         lam=self.cv.best_lambda, standardization=std_dict, solver="clarabel",
                         certificates=self.certificates(),
                         data={"dir": str(d.data_dir), "fingerprint": str(d.fingerprint), "n_samples": int(len(d.y))},
                         mothfit_version=__version__, grid=grid_record(d.grid))

    def path_frame(self) -> pd.DataFrame:
        """path.csv: per lambda the path's coefficients, the CV scores, certificates, the choice."""
        P, cvres = self.cv.path, self.cv
        table = {"lambda": P.lambdas}
        for j, name in enumerate(self.names):
            table[f"theta_{name}"] = P.coefs[j]
        table.update(train_nll=cvres.mean_train_nll, val_nll=cvres.mean_val_nll, path_nll=P.train_nll,
                     nonzeros=(P.coefs != 0).sum(axis=0), solver=P.solver, gap=P.gaps, kkt=P.kkt,
                     seconds=P.seconds, chosen=np.arange(P.lambdas.size) == cvres.best_index)
        return pd.DataFrame(table)

    def selection_frame(self) -> pd.DataFrame | None:
        """selection.csv (with a bootstrap): per feature theta, selection frequency, interval, se."""
        b = self.bootstrap
        if b is None:
            return None
        return pd.DataFrame({"feature": self.names, "theta": np.array(self.final.theta), "frequency": b.frequency,
                             "lo": b.lo, "hi": b.hi, "theta_unpenalized": self.theta_unpenalized, "se": self.se,
                             "n_boot": b.thetas.shape[0], "n_trials": b.n_groups, "resampling": "trials"})

    def write(self, out: str | Path) -> None:
        """path.csv, theta.json, selection.csv (with a bootstrap), fig3 and fig4 (png, pdf) in ``out``."""
        from ..core import plotting

        out = Path(out)
        write_table(self.path_frame(), out / "path.csv")
        save_theta(self.theta_file(), out / "theta.json")
        sel = self.selection_frame()
        if sel is not None:
            write_table(sel, out / "selection.csv")
        cvres, lam = self.cv, self.cv.best_lambda
        fig3 = plotting.nll_path(cvres.lambdas, cvres.mean_train_nll, cvres.mean_val_nll, lam,
                                 title=f"Sparse logistic regression ({cvres.cv})")
        plotting.save(fig3, out / "fig3", formats=("png", "pdf"))
        fig4 = plotting.coef_path(cvres.path.lambdas, cvres.path.coefs, self.names, lam, title="Regularization path")
        plotting.save(fig4, out / "fig4", formats=("png", "pdf"))

    def table(self) -> str:
        """The coefficient table: theta, its share of ||theta||_1, the unpenalized fit, se, bootstrap."""
        theta, b = np.array(self.final.theta), self.bootstrap
        l1 = float(np.abs(theta).sum())
        head = f"{'feature':<12}{'theta':>10}{'percent':>9}{'theta(lam=0)':>14}{'se':>9}"
        if b is not None:
            head += f"{'selected':>10}{'boot lo':>10}{'boot hi':>10}"
        lines = [head]
        for j, name in enumerate(self.names):
            pct = 100 * abs(theta[j]) / l1 if l1 > 0 else 0.0
            row = f"{name:<12}{theta[j]:>10.4f}{pct:>8.1f}%{self.theta_unpenalized[j]:>14.4f}{self.se[j]:>9.4f}"
            if b is not None:
                row += f"{b.frequency[j]:>10.2f}{b.lo[j]:>10.4f}{b.hi[j]:>10.4f}"
            lines.append(row)
        return "\n".join(lines)

    def report(self, out: str | Path) -> list[str]:
        """The command's stdout: the data, the choice of lambda, the table, the solvers' agreement."""
        d, g, cfg, cvres, P = self.design, self.design.grid, self.config, self.cv, self.cv.path
        k, lam, b = cvres.best_index, cvres.best_lambda, self.bootstrap
        lines = [f"data: {d.data_dir} ({len(d.y)} samples, fingerprint {d.fingerprint}); "
                 f"grid {g.n_x} x {g.n_y} cells of {g.cell_size:g} m",
                 f"cv {cfg.cv} (seed {cfg.seed}, {len(cvres.folds)} fold(s)); path solver {cfg.solver}",
                 f"chosen lambda = {lam:.6g} (validation mean NLL {cvres.mean_val_nll[k]:.6f}; "
                 f"lambda_max = {P.lambda_max:.4g})", self.table()]
        if b is not None:
            lines.append(f"(bootstrap: {b.thetas.shape[0]} replicates resampling whole trials ({b.n_groups} "
                         f"trials), {BOOTSTRAP_PERCENTILES[0]}-{BOOTSTRAP_PERCENTILES[1]} percentile)")
        lines.append("theta reported: Clarabel's. Solver agreement at the chosen lambda:")
        for n, r in self.refits.items():
            lines.append(f"  {n:<9} objective {r.objective:.12f}  kkt {r.kkt:.2e}  gap {r.gap:.2e}  "
                         f"{r.seconds:.3f} s  {r.status}")
        for pair, a in self.agreement["pairs"].items():
            lines.append(f"  {pair:<15} max |dtheta| {a['max_abs_theta_diff']:.2e} (tol {a['theta_tol']:.0e})  "
                         f"objective rel diff {a['objective_rel_diff']:.2e} (tol {a['objective_rtol']:.0e})  "
                         f"{'ok' if a['ok'] else 'DISAGREE'}")
        lines += ["  (kkt is the largest subdifferential distance; interior-point (clarabel) and "
                  "subgradient (bfgs) solutions put ~1e-10 where the exact solver has zeros, which "
                  "inflates their kkt: their duality gap is the certificate)",
                  f"outputs in {out}/ ({self.seconds:.1f} s)"]
        return lines

    def disagreement(self) -> str | None:
        """None when the solvers agree within the stated tolerances; else the pairs that do not."""
        if self.agreement["ok"]:
            return None
        lam = self.cv.best_lambda
        bad = ", ".join(f"{pair} (max |dtheta| {a['max_abs_theta_diff']:.2e}, tol {a['theta_tol']:.0e}; "
                        f"objective rel diff {a['objective_rel_diff']:.2e}, tol {a['objective_rtol']:.0e})"
                        for pair, a in self.agreement["pairs"].items() if not a["ok"])
        return f"the solvers disagree beyond the stated tolerance at lambda={lam:.6g}: {bad}"


def estimate(config: EstimateConfig = EstimateConfig(), store: str | Path | None = None,
             log: Callable[[str], None] | None = None) -> Estimate:
    """The fit of ``config`` (module docstring): design, path and CV, the audited refit.

    Parameters
    ----------
    config : EstimateConfig
    store : path, optional
        The folder of the sweeps' stores (``store/sweep_cv``, ``store/sweep_bootstrap``).
    log : callable, optional
        Receives progress lines (the folds' and replicates' progress goes to stderr).
    """
    say = log if log is not None else (lambda msg: None)
    stores = {name: None if store is None else Path(store) / name for name in (CV_STORE, BOOT_STORE)}
    t_start = time.perf_counter()
    say(f"loading data ({config.data or 'embedded synthetic data set'}) ...")
    design = load_design(config.data, config.features, grid=config.grid)
    names = tuple(design.names)
    df = as_datafit(design.F, design.y, "the data set")
    n_lam = PAPER_GRID_N if config.lambdas is None else np.size(config.lambdas)
    say(f"{df.n_samples} samples x {df.n_actions} actions x {df.n_features} features; {n_lam} lambdas; "
        f"solver {config.solver}; cv {config.cv}")
    where = {"data_dir": str(design.data_dir), "features": list(names), "grid": config.grid.to_dict()}
    sweep = dict(backend=config.backend, scheduler=config.scheduler, resume=config.resume)
    cvres = cross_validate(df, lambdas=config.lambdas, cv=config.cv, seed=config.seed, solver=config.solver,
                           n_jobs=config.n_jobs, verbose=True, moth=design.moth, trial=design.trial,
                           store=stores[CV_STORE], **sweep,
                           recipe={"builder": "mothfit.fit.cv:fold_arrays",
                                   "args": {**where, "cv": config.cv, "seed": config.seed}})
    lam = cvres.best_lambda
    say(f"path and cv: {cvres.seconds:.2f} s; refit at lambda={lam:.6g} with all three solvers ...")
    with warnings.catch_warnings():
        warnings.simplefilter("always", ConvergenceWarning)
        refits = refit_all_solvers(df, lam=lam, fast=cvres.refit)
    # a singular information (aliased features: NaN standard errors) is one line on stderr
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        theta_unpen, se = standard_errors(df, names=names)
    se_warnings = tuple(f"{w.category.__name__}: {w.message}" for w in caught)
    for line in se_warnings:
        say(f"warning: {line}")
    boot = None
    if config.bootstrap:
        say(f"bootstrap: {config.bootstrap} replicates resampling whole trials ...")
        boot = bootstrap(df, groups=design.trial, lam=lam, n_boot=config.bootstrap, seed=config.seed,
                         n_jobs=config.n_jobs, theta0=np.array(refits["fast"].theta), verbose=True,
                         store=stores[BOOT_STORE], **sweep,
                         recipe={"builder": "mothfit.fit.audit:design_arrays", "args": {**where, "groups": "trial"}})
    return Estimate(config=config, design=design, cv=cvres, refits=refits, agreement=solver_agreement(refits),
                    theta_unpenalized=np.asarray(theta_unpen), se=np.asarray(se), se_warnings=se_warnings,
                    bootstrap=boot, seconds=time.perf_counter() - t_start)
