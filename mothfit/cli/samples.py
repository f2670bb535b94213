"""``python -m mothfit.samples``: write the state-action samples of a data folder.

Usage::

    python -m mothfit.samples --out FILE [--data DIR] [--per-trial]
        [--cell-size METRES] [--extent=XMIN:XMAX:YMIN:YMAX] [--no-cache]
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Sequence

from ..core.errors import run_cli
from ..core.files import add_overwrite_option, prepare_output_file, write_table
from ..data.cache import add_cache_option, apply_cache_option
from ..data.dataset import DEFAULT_DATA_DIR, load_dataset
from ..data.samples import SampleConfig, samples_from_dataset
from ..mdp.grid import add_grid_options, grid_options

__all__ = ["main", "run"]

_SUFFIXES = (".csv", ".parquet")


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(
        prog="python -m mothfit.samples",
        description="Turn 60 Hz moth trajectories into MDP state-action samples (csv or parquet).",
    )
    ap.add_argument("--data", type=Path, default=None,
                    help="data folder with forest.mat and moth-N-speed-2.mat "
                         "(default: the embedded synthetic data set)")
    ap.add_argument("--out", type=Path, required=True, help="output table, .csv or .parquet")
    ap.add_argument("--per-trial", action="store_true",
                    help="do not merge runs or chain previous actions across trial boundaries")
    add_grid_options(ap)
    add_cache_option(ap)
    add_overwrite_option(ap)
    return ap


def main(argv: Sequence[str] | None = None) -> int:
    """Write the sample table (columns: :data:`mothfit.data.samples.SAMPLE_COLUMNS`)."""
    args = _parser().parse_args(argv)
    spec = grid_options(args)
    apply_cache_option(args)
    prepare_output_file(args.out, "--out", _SUFFIXES, overwrite=args.overwrite)
    ds = load_dataset(args.data if args.data is not None else DEFAULT_DATA_DIR, spec)
    samples = samples_from_dataset(ds, SampleConfig(cross_trials=not args.per_trial))
    write_table(samples, args.out)
    n_prev = int((samples["prev_action"] >= 0).sum())
    print(f"data: {ds.data_dir}")
    print(f"grid: {ds.grid.n_x} x {ds.grid.n_y} cells of {ds.grid.width_x:.4f} x {ds.grid.width_y:.4f} m "
          f"(--cell-size {ds.grid.cell_size:g})")
    print(f"raw rows: {ds.n_raw}")
    print(f"NaN rows dropped: {ds.n_dropped}")
    print(f"samples: {len(samples)} ({n_prev} with a previous action)")
    print(f"written: {args.out}")
    return 0


def run(argv: Sequence[str] | None = None) -> int:
    """:func:`main` with bad input turned into one line on stderr and exit status 2."""
    return run_cli(main, argv)
