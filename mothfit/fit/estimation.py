"""The estimation behind ``python -m mothfit.path``: a data folder in, an audited theta.json out.

:func:`estimate` runs the whole fit of the paper's "Learning the moth's policy":

1. the design of a data folder (:func:`mothfit.fit.design.load_design`: samples, standardized
   features F, labels y) on the grid of ``EstimateConfig.grid``;
2. the regularization path of Eq. (7) and the choice of lambda by cross-validation
   (:func:`mothfit.fit.cv.cross_validate`), then the refit at the chosen lambda by all three
   solvers and their agreement (:mod:`mothfit.fit.audit`); the reported theta is Clarabel's,
   its support stated by the certificate (:func:`certified_support`). ``check="none"``
   (``--check none``) skips the Clarabel and BFGS refits: theta is the fast solver's;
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
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np
import pandas as pd

from .. import __version__
from ..core import plotting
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
from .datafit import ConditionalLogit
from .design import Design, load_design
from .path import PAPER_GRID_N, as_datafit
from .penalty import L1
from .solvers import SOLVERS, ConvergenceWarning, SolverResult, certify
from .theta import ThetaFile, grid_record, save_theta

__all__ = ["CV_STORE", "BOOT_STORE", "CHECKS", "SUPPORT_TOL", "EstimateConfig", "Estimate", "certified_support",
           "estimate", "path_figures"]

#: Sub-folders of the store folder holding the two sweeps' stores.
CV_STORE, BOOT_STORE = "sweep_cv", "sweep_bootstrap"
#: The values of ``--check``: ``all`` refits the chosen lambda with Clarabel and BFGS as well and
#: checks their agreement (theta is Clarabel's); ``none`` reports the fast solver's refit unchecked.
CHECKS = ("all", "none")
#: Tolerance of the subgradient condition |grad_j| <= lambda + SUPPORT_TOL at Clarabel's point
#: (:func:`certified_support`), above the stationarity Clarabel reaches at its tolerances (docs/fit.md).
SUPPORT_TOL = 1e-6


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
    check : str
        ``all`` (default): the refit at the chosen lambda by all three solvers, their agreement
        checked, theta Clarabel's; ``none``: the fast solver's refit only (:data:`CHECKS`).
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
    check: str = "all"

    def __post_init__(self) -> None:
        if self.check not in CHECKS:
            raise InputError(f"--check must be one of {', '.join(CHECKS)}. Got {self.check!r} instead.")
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
        The fit at the chosen lambda by each solver (``--check none``: the fast solver's only).
    reported : SolverResult
        The reported fit: Clarabel's with the support of :func:`certified_support` (its
        objective, kkt and gap recomputed), or with ``--check none`` the fast solver's.
    agreement : dict
        :func:`mothfit.fit.audit.solver_agreement` of the refits (``--check none``: ``ok`` None).
    support : dict or None
        theta.json's ``certificates.support`` (:func:`certified_support`); None with ``--check none``.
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
    reported: SolverResult = field(repr=False)
    agreement: dict
    theta_unpenalized: np.ndarray = field(repr=False)
    se: np.ndarray = field(repr=False)
    se_warnings: tuple = ()
    support: dict | None = field(default=None, repr=False)
    bootstrap: BootstrapResult | None = field(default=None, repr=False)
    seconds: float = 0.0

    @property
    def final(self) -> SolverResult:
        """The reported refit (:attr:`reported`)."""
        return self.reported

    @property
    def names(self) -> tuple:
        return tuple(self.design.names)

    def certificates(self) -> dict:
        """theta.json's ``certificates``: the check, kkt, gap, the refits, agreement, support, CV, errors."""
        final, cvres = self.final, self.cv
        return {
            "check": self.config.check, "kkt": final.kkt, "gap": final.gap, "status": final.status,
            "solvers": {n: {"objective": r.objective, "kkt": r.kkt, "gap": r.gap, "seconds": r.seconds,
                            "n_iter": r.n_iter, "status": r.status, "theta": list(r.theta)}
                        for n, r in self.refits.items()},
            "agreement": self.agreement,
            **({"support": self.support} if self.support is not None else {}),
            "cv": {"spec": self.config.cv, "seed": self.config.seed, "n_folds": len(cvres.folds),
                   "best_val_nll": float(cvres.mean_val_nll[cvres.best_index])},
            "standard_errors": {"theta_unpenalized": list(self.theta_unpenalized), "se": list(self.se),
                                "warnings": list(self.se_warnings)},
        }

    def theta_file(self) -> ThetaFile:
        """The theta.json of the fit: the reported theta and its solver, the standardization, the data set, the grid."""
        d, std = self.design, self.design.standardization
        std_dict = std.to_dict() if hasattr(std, "to_dict") else dict(std or {})
        return ThetaFile(features=self.names, theta=tuple(float(t) for t in self.final.theta),
                         lam=self.cv.best_lambda, standardization=std_dict, solver=self.final.solver,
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
        out = Path(out)
        write_table(self.path_frame(), out / "path.csv")
        save_theta(self.theta_file(), out / "theta.json")
        sel = self.selection_frame()
        if sel is not None:
            write_table(sel, out / "selection.csv")
        for name, fig in zip(("fig3", "fig4"), self.figures()):
            plotting.save(fig, out / name, formats=("png", "pdf"))

    def figures(self) -> tuple:
        """Figs 3-4 of the fit (:func:`path_figures`): the NLL along the path, theta along the path."""
        cvres = self.cv
        return path_figures(cvres.lambdas, cvres.mean_train_nll, cvres.mean_val_nll, cvres.path.lambdas,
                            cvres.path.coefs, self.names, cvres.best_lambda, np.array(self.final.theta), cvres.cv,
                            self.config.seed, [(len(tr), len(va)) for tr, va in cvres.folds], len(self.design.y))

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
        if cfg.check == "none":
            r = self.final
            lines += ["theta reported: the fast solver's; --check none: not refitted by Clarabel and BFGS, "
                      "no agreement check (theta.json: solver 'fast', certificates.check 'none')",
                      f"  {'fast':<9} objective {r.objective:.12f}  kkt {r.kkt:.2e}  gap {r.gap:.2e}  {r.status}",
                      f"outputs in {out}/ ({self.seconds:.1f} s)"]
            return lines
        lines.append("theta reported: Clarabel's, its support stated by the certificate. "
                     "Solver agreement at the chosen lambda:")
        for n, r in self.refits.items():
            lines.append(f"  {n:<9} objective {r.objective:.12f}  kkt {r.kkt:.2e}  gap {r.gap:.2e}  "
                         f"{r.seconds:.3f} s  {r.status}")
        for pair, a in self.agreement["pairs"].items():
            lines.append(f"  {pair:<15} max |dtheta| {a['max_abs_theta_diff']:.2e} (tol {a['theta_tol']:.0e})  "
                         f"objective rel diff {a['objective_rel_diff']:.2e} (tol {a['objective_rtol']:.0e})  "
                         f"{'ok' if a['ok'] else 'DISAGREE'}")
        lines += ["  (kkt is the largest subdifferential distance; interior-point (clarabel) and "
                  "subgradient (bfgs) solutions put ~1e-10 where the exact solver has zeros, which "
                  "inflates their kkt: their duality gap is the certificate)", *self._support_lines(),
                  f"outputs in {out}/ ({self.seconds:.1f} s)"]
        return lines

    def _support_lines(self) -> list[str]:
        """What :func:`certified_support` did, and the certificates of the reported theta."""
        sup, r = self.support, self.final
        tol = f"|grad| <= lambda + {sup['tol']:.0e} at Clarabel's point"
        lines = [f"  support: {what} {tol}: " + ", ".join(f"{n} (Clarabel {v['raw']:.1e})" for n, v in sup[key].items())
                 for key, what in (("zeroed", "reported as 0, exact zeros of the fast solver and"),
                                   ("not_zeroed", "NOT zeroed, exact zeros of the fast solver but not"))
                 if sup[key]]
        return lines + [f"  reported theta: objective {r.objective:.12f}  kkt {r.kkt:.2e}  gap {r.gap:.2e}"
                        " (Clarabel's raw values: theta.json certificates.support.theta_raw)"]

    def disagreement(self) -> str | None:
        """None when the solvers agree within the stated tolerances (or were not checked); else who does not."""
        if self.agreement["ok"] is not False:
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
    if config.check == "all":
        say(f"path and cv: {cvres.seconds:.2f} s; refit at lambda={lam:.6g} with all three solvers ...")
        with warnings.catch_warnings():
            warnings.simplefilter("always", ConvergenceWarning)
            refits = refit_all_solvers(df, lam=lam, fast=cvres.refit)
        agreement = solver_agreement(refits)
        reported, support = certified_support(df, refits["fast"], refits["clarabel"], names)
    else:
        say(f"path and cv: {cvres.seconds:.2f} s; --check none: theta at lambda={lam:.6g} is the fast solver's "
            f"refit, not checked by Clarabel and BFGS")
        refits, reported, support = {"fast": cvres.refit}, cvres.refit, None
        agreement = {"reference": None, "pairs": {}, "ok": None, "skipped": "--check none"}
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
    return Estimate(config=config, design=design, cv=cvres, refits=refits, reported=reported, agreement=agreement,
                    theta_unpenalized=np.asarray(theta_unpen), se=np.asarray(se), se_warnings=se_warnings,
                    support=support, bootstrap=boot, seconds=time.perf_counter() - t_start)


def path_figures(lambdas, train_nll, val_nll, path_lambdas, coefs, names, lam: float, theta, cv: str, seed: int,
                 folds, n_samples: int, numbered: bool = False) -> tuple:
    """Figs 3-4, each saying which samples it shows: (NLL against lambda, theta along the path).

    Parameters
    ----------
    lambdas, train_nll, val_nll : array
        The CV's grid and its mean training and validation NLL (Fig 3).
    path_lambdas, coefs : array
        The path of Fig 4 (:attr:`mothfit.fit.cv.CVResult.path`): with one fold the path on the
        training split, with several the path on all samples.
    names, lam, theta, cv, seed, n_samples
        The features, the chosen lambda, the reported theta (refitted on all ``n_samples``
        samples, drawn at ``lam`` in Fig 4), the CV spec and its seed.
    folds : sequence of (n_train, n_validation)
    numbered : bool
        Begin the titles with ``Fig 3:`` and ``Fig 4:`` (the paper's numbers).
    """
    if len(folds) == 1:
        (n_tr, n_va), = folds
        labels = (f"training ({n_tr:,} samples)", f"validation ({n_va:,} held-out samples)")
        on = f"the training split ({n_tr:,} of {n_samples:,} samples)"
    else:
        labels = (f"training (mean over {len(folds)} folds)",
                  f"validation (pooled over the {len(folds)} held-out folds, {n_samples:,} samples)")
        on = f"all {n_samples:,} samples"
    fig3 = plotting.nll_path(lambdas, train_nll, val_nll, lam, labels=labels,
                             title=f"{'Fig 3: ' * numbered}Mean NLL along the path, cv {cv} (seed {seed})")
    fig4 = plotting.coef_path(path_lambdas, coefs, names, lam, refit=theta,
                              title=f"{'Fig 4: ' * numbered}Regularization path on {on}",
                              refit_label=f"reported theta:\nrefit on all {n_samples:,} samples")
    return fig3, fig4


def certified_support(df: ConditionalLogit, fast: SolverResult, clarabel: SolverResult, names,
                      tol: float = SUPPORT_TOL) -> tuple[SolverResult, dict]:
    """Clarabel's refit with its support stated by the certificate: its exact zeros set.

    Clarabel, an interior-point method, puts ~1e-10 where the exact solution of Eq. (7) is 0.
    Coordinate j is reported as exactly 0 when the fast solver puts it at an exact zero and
    its subgradient condition holds at Clarabel's point with those coordinates at 0:
    |grad_j L| <= lam + tol there, i.e. 0 lies within ``tol`` of grad_j + lam * d|t|(0) and
    theta_j = 0 meets the KKT condition of Eq. (7) (a nonzero coordinate zeroed by mistake fails:
    its gradient moves). Every other coordinate keeps Clarabel's value.

    Parameters
    ----------
    df : ConditionalLogit
        The data of the refit.
    fast, clarabel : SolverResult
        The fast solver's and Clarabel's refits at one lambda.
    names : sequence of str
        The features, naming the coordinates of the record.
    tol : float
        Tolerance of the subgradient condition (:data:`SUPPORT_TOL`).

    Returns
    -------
    reported : SolverResult
        Clarabel's result with the reported theta, its objective, kkt and gap recomputed there.
    record : dict
        theta.json's ``certificates.support``: the rule, ``tol``, Clarabel's raw theta
        (``theta_raw``) and, for each exact zero of the fast solver, Clarabel's raw value and
        |grad_j| under ``zeroed`` (the condition holds) or ``not_zeroed`` (it fails).
    """
    lam, theta, at_zero = clarabel.lam, np.array(clarabel.theta, dtype=np.float64), np.asarray(fast.theta) == 0
    grad = np.abs(df.gradient(np.where(at_zero, 0.0, theta)))
    holds = grad <= lam + tol
    zero = at_zero & holds
    reported = np.where(zero, 0.0, theta)
    reported.setflags(write=False)
    objective, kkt, gap = certify(df, L1(lam), reported)

    def coords(mask):
        return {str(names[j]): {"raw": float(theta[j]), "abs_grad": float(grad[j])} for j in np.flatnonzero(mask)}

    record = {"rule": "theta_j reported as 0 where the fast solver has theta_j = 0 and |grad_j| <= lambda + tol "
                      "at Clarabel's theta with those coordinates at 0; its raw value is theta_raw[j]",
              "tol": float(tol), "theta_raw": [float(t) for t in theta],
              "zeroed": coords(zero), "not_zeroed": coords(at_zero & ~holds)}
    return replace(clarabel, theta=reported, objective=objective, kkt=kkt, gap=gap), record
