"""``python -m mothfit.synthetic``: regenerate the embedded synthetic data set (seeded)."""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Sequence

from ..core.errors import run_cli
from ..core.files import prepare_output_dir
from ..fit.synthetic import SEED, write_dataset
from ._options import root_seed

__all__ = ["main", "run"]


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m mothfit.synthetic",
                                 description="Write the synthetic data set (seeded: the embedded one, bit for bit).")
    ap.add_argument("--out", type=Path, default=Path("synthetic"),
                    help="a new or empty output folder (default synthetic, in the working folder)")
    ap.add_argument("--seed", type=int, default=SEED,
                    help=f"seed of the forest and the flights (default {SEED}: the committed set)")
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Write forest.mat, moth-N-speed-2.mat and theta_true.json into ``--out``."""
    args = _parser().parse_args(argv)
    args.seed = root_seed(args.seed)
    prepare_output_dir(args.out)
    g = write_dataset(args.out, seed=args.seed)
    doc = g["theta_json"]
    print(f"written: {args.out}")
    print(f"grid: {g['grid'].n_x} x {g['grid'].n_y} cells; trees: {doc['n_trees']}; rows: {doc['n_rows']}; "
          f"samples with a previous action: {doc['n_samples_with_previous_action']}")
    print("theta (generating): " + ", ".join(f"{k}={v:+.4f}" for k, v in doc["theta"].items()))
    return 0


def run(argv: Sequence[str] | None = None) -> int:
    """:func:`main` with bad input turned into one line on stderr and exit status 2."""
    return run_cli(main, argv)
