"""The command line of the feature audit: ``python -m mothfit.features``.

Checks its outputs before any data is read, then computes the raw features of a data set's
samples (:func:`mothfit.fit.design.load_design`) and writes them one row per (sample, action)
(``--out FILE``, .csv or .parquet) and/or the audit (``--audit OUTDIR``): the per-feature
table and the correlation matrix (:mod:`mothfit.features.audit`) and two figures
(:mod:`mothfit.core.plotting`)::

    python -m mothfit.features [--data DIR] (--audit OUTDIR | --out FILE)
      [--features NAMES] [--per-trial] [--cell-size METRES] [--extent=XMIN:XMAX:YMIN:YMAX]
      [--no-cache]

Exit status 0, 2 on bad input.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Sequence

import pandas as pd

from ..core import plotting
from ..core.errors import InputError, run_cli
from ..core.files import add_overwrite_option, atomic_path, claim_output_dir, prepare_output_file, write_table
from ..data.cache import add_cache_option, apply_cache_option
from ..features import FEATURE_NAMES, check_names
from ..features.audit import audit_table, long_table
from ..fit.design import load_design
from ..mdp.grid import N_ACTIONS, add_grid_options, grid_options

__all__ = ["main", "run"]

_SUFFIXES = (".csv", ".parquet")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m mothfit.features",
        description="Audit the features of a data set, or write the raw features of its samples.")
    ap.add_argument("--data", type=Path, default=None,
                    help="data folder with forest.mat and moth-N-speed-2.mat "
                         "(default: the embedded synthetic data set)")
    ap.add_argument("--audit", type=Path, default=None, metavar="OUTDIR",
                    help="write features_audit.csv, features_correlation.csv and two figures here")
    ap.add_argument("--out", type=Path, default=None, metavar="FILE",
                    help="write the raw features, one row per (sample, action), .csv or .parquet")
    ap.add_argument("--features", default=",".join(FEATURE_NAMES),
                    help="comma-separated feature names or set names (table1, paper); "
                         "default: all registered")
    ap.add_argument("--per-trial", action="store_true",
                    help="do not chain samples across trial boundaries")
    add_grid_options(ap)
    add_cache_option(ap)
    add_overwrite_option(ap, "--out and --audit")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """``python -m mothfit.features --data DIR (--audit OUTDIR | --out FILE)``."""
    args = _parser().parse_args(argv)
    if args.audit is None and args.out is None:
        raise InputError("give --audit OUTDIR and/or --out FILE")
    spec = grid_options(args)
    apply_cache_option(args)
    if args.out is not None:
        prepare_output_file(args.out, "--out", _SUFFIXES, overwrite=args.overwrite)
    if args.audit is not None:
        claim_output_dir(args.audit, "features", overwrite=args.overwrite, option="--audit")
    names = check_names(args.features)

    d = load_design(args.data, names, cross_trials=not args.per_trial, grid=spec)
    print(f"data: {d.data_dir}")
    print(f"samples with features: {d.n_samples} (of {d.n_samples_total}; sample 0 has no previous action)")
    if args.out is not None:
        write_table(long_table(d.raw, d.samples["sample"].to_numpy(), names), args.out)
        print(f"written: {args.out} ({d.n_samples * N_ACTIONS} rows)")
    if args.audit is not None:
        table, corr = audit_table(d.raw, d.y, names, d.standardization)
        write_table(table, args.audit / "features_audit.csv")
        with atomic_path(args.audit / "features_correlation.csv") as tmp:
            corr.to_csv(tmp, float_format="%.4f")
        figs = plotting.save(plotting.feature_histograms(d.raw, names), args.audit / "features_distribution.png")
        figs += plotting.save(plotting.features_by_action(d.raw, names), args.audit / "features_by_action.png")
        with pd.option_context("display.width", 160, "display.max_columns", 20):
            print(table.drop(columns=["symbol"]).to_string(index=False, float_format=lambda v: f"{v:.4g}"))
        print(f"written: {args.audit / 'features_audit.csv'}, {args.audit / 'features_correlation.csv'}, "
              + ", ".join(str(f) for f in figs))
    return 0


def run(argv: Sequence[str] | None = None) -> int:
    """:func:`main` with bad input turned into one line on stderr and exit status 2."""
    return run_cli(main, argv)
