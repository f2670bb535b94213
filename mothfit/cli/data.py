"""The command line of the data folders: ``python -m mothfit.data``.

Usage::

    python -m mothfit.data convert --data DIR --out DIR2 [--format csv|parquet] [--no-cache]
    python -m mothfit.data info [--data DIR] [--cell-size METRES] [--extent=XMIN:XMAX:YMIN:YMAX] [--no-cache]

``convert`` writes any readable data folder (the published ``.mat`` files, or tables) as
``trajectories.<fmt>``, ``obstacles.<fmt>`` and ``source.json`` (:mod:`mothfit.data.tables`),
reads them back and checks that they give the same rows, forest and fingerprint. ``info``
prints what a folder holds: format, rows, NaN rows dropped, trials, trees, grid, fingerprint
(with ``--cell-size`` / ``--extent``, the grid those build) and whether it came from the
parsed-data cache (:mod:`mothfit.data.cache`). Exit status 0, 2 on bad input.
"""

from __future__ import annotations

import argparse
from pathlib import Path
from typing import Sequence

from ..core.errors import run_cli
from ..core.files import add_overwrite_option, claim_output_dir
from ..data.cache import add_cache_option, apply_cache_option, cache_dir
from ..data.dataset import DEFAULT_DATA_DIR, convert, load_dataset, load_raw
from ..data.tables import TABLE_FORMATS
from ..mdp.grid import add_grid_options, grid_options

__all__ = ["main", "run"]


def _parser() -> argparse.ArgumentParser:
    ap = argparse.ArgumentParser(prog="python -m mothfit.data",
                                 description="Convert and inspect data folders (.mat files or tables).")
    sub = ap.add_subparsers(dest="command", required=True, metavar="{convert,info}")
    conv = sub.add_parser("convert", help="write a data folder as trajectories and obstacles tables",
                          description="Write a data folder (.mat files or tables) as tables.")
    conv.add_argument("--data", type=Path, required=True, metavar="DIR", help="the folder to convert")
    conv.add_argument("--out", type=Path, required=True, metavar="DIR2", help="output folder")
    conv.add_argument("--format", choices=TABLE_FORMATS, default="csv",
                      help="csv (default) or parquet (needs pyarrow: pip install 'mothfit[parquet]')")
    add_cache_option(conv)
    add_overwrite_option(conv)
    info = sub.add_parser("info", help="what a data folder holds", description="Describe a data folder.")
    info.add_argument("--data", type=Path, default=None, metavar="DIR",
                      help="data folder (default: the embedded synthetic data set)")
    add_grid_options(info)
    add_cache_option(info)
    return ap


def _describe(ds, raw) -> list[str]:
    n_animals = ds.rows["moth"].nunique()
    where = "read from the parsed-data cache" if raw.from_cache else "parsed"
    return [f"data: {ds.data_dir} ({raw.format})",
            f"rows: {ds.n_raw} ({ds.n_dropped} dropped for a NaN); trials: {ds.n_trials}; animals: {n_animals}",
            f"trees: {len(ds.forest)}; grid: {ds.grid.n_x} x {ds.grid.n_y} cells of {ds.grid.cell_size:g} m "
            f"(x [{ds.grid.x_min:.6g}, {ds.grid.x_max:.6g}], y [{ds.grid.y_min:.6g}, {ds.grid.y_max:.6g}])",
            f"fingerprint: {ds.fingerprint}",
            f"{where} in {raw.seconds:.2f} s (cache: {cache_dir() or 'off'})"]


def main(argv: Sequence[str] | None = None) -> int:
    """``convert`` or ``info``; print a report. Exit 0, or 2 on bad input."""
    args = _parser().parse_args(argv)
    apply_cache_option(args)
    if args.command == "convert":
        claim_output_dir(args.out, "data convert", overwrite=args.overwrite)
        raw, paths = convert(args.data, args.out, args.format)
        print("\n".join(_describe(load_dataset(args.data), raw)))
        print(f"wrote {', '.join(str(p) for p in paths)}")
        print(f"read back: same rows, forest and fingerprint {raw.fingerprint}")
        return 0
    spec = grid_options(args)
    data = args.data if args.data is not None else DEFAULT_DATA_DIR
    raw = load_raw(data)
    print("\n".join(_describe(load_dataset(data, spec), raw)))
    return 0


def run(argv: Sequence[str] | None = None) -> int:
    """:func:`main` with bad input turned into one line on stderr and exit status 2."""
    return run_cli(main, argv)
