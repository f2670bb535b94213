"""Benchmark of the feature library: ours against the plain per-state oracle.

Times (wall clock, after numba's one-off compilation, which is cached on disk):

1. the raw features of all data samples with a previous action (38,213 on the published
   data; target < 10 s), default 6 features and all the registry's features;
2. the per-state oracle (``tests/feature_oracle.py``) on a random subsample of the same
   samples, extrapolated to all of them (said so in the output);
3. the full state-space table of the experimental forest (605 x 599 cells x 72 headings x
   19 actions, fog 6.6, wrap; target < 5 min and < 8 GB), run in a child process so that its
   peak resident memory is measured on its own; the oracle's time per state (OSD + OF) on a
   subsample, extrapolated to the 26 million states.

Writes the ``features`` section of docs/benchmarks.md. Usage::

    python analysis/bench_features.py [--data DIR] [--oracle-samples 60] [--skip-table]
"""

from __future__ import annotations

import argparse
import json
import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import numpy as np

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))
sys.path.insert(0, str(HERE.parent / "tests"))

from _benchdoc import machine, update_section  # noqa: E402

from mothfit.data.dataset import load_dataset, real_data_dir
from mothfit.data.samples import samples_from_dataset
from mothfit.features import DEFAULT_FEATURES, FEATURE_NAMES, sample_features, state_space_table

SAMPLE_TARGET_S = 10.0
TABLE_TARGET_S = 300.0
TABLE_TARGET_GB = 8.0


def _load() -> float:
    return os.getloadavg()[0]


def table_child(data_dir: str) -> None:
    """Child process: build the full table, print its timing as JSON."""
    ds = load_dataset(data_dir)
    small = ds.grid.__class__(ds.grid.x_min, ds.grid.x_min + 1.0, ds.grid.y_min, ds.grid.y_min + 1.0, 4, 4)
    state_space_table(ds.forest, small)  # load the compiled kernels from numba's cache
    rss0 = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    t0 = time.perf_counter()
    T = state_space_table(ds.forest, ds.grid, 6.6, wrap=True)
    dt = time.perf_counter() - t0
    rss = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss
    print(json.dumps({"seconds": dt, "peak_rss_kb": rss, "rss_before_kb": rss0, "shape": list(T.osd.shape),
                      "nbytes": T.nbytes, "load": _load()}))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", type=Path, default=real_data_dir())
    ap.add_argument("--oracle-samples", type=int, default=60)
    ap.add_argument("--skip-table", action="store_true")
    ap.add_argument("--table-child", action="store_true", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)
    if args.table_child:
        table_child(str(args.data))
        return 0
    import feature_oracle as oracle

    ds = load_dataset(args.data)
    s = samples_from_dataset(ds)
    s = s[s["prev_action"] >= 0]
    n = len(s)
    sample_features(s.iloc[:10], ds.forest, FEATURE_NAMES, ds.grid)  # compile / cache load
    load0 = _load()
    times = {}
    for label, names in (("default 6", DEFAULT_FEATURES), ("all", FEATURE_NAMES)):
        t0 = time.perf_counter()
        sample_features(s, ds.forest, names, ds.grid)
        times[label] = time.perf_counter() - t0
    rng = np.random.default_rng(0)
    sub = s.iloc[rng.choice(n, args.oracle_samples, replace=False)]
    t0 = time.perf_counter()
    for r in sub.itertuples():
        oracle.features(ds.forest, ds.grid, r.cell_x, r.cell_y, r.heading_bin, r.prev_action, r.fog, DEFAULT_FEATURES)
    per_sample = (time.perf_counter() - t0) / len(sub)
    oracle_samples = per_sample * n
    print(f"data samples ({n}): ours {times['default 6']:.2f} s (default 6 features), "
          f"{times['all']:.2f} s (all {len(FEATURE_NAMES)}); oracle {per_sample * 1e3:.1f} ms/sample on {len(sub)} samples "
          f"-> {oracle_samples:.0f} s extrapolated; ratio {oracle_samples / times['default 6']:.0f}x")

    lines = [
        f"Machine: {machine()}. Load average when the sample timing started: {load0:.1f} "
        "(other jobs share these 2 cores, so times are upper bounds).",
        "",
        "| what | ours | plain per-state oracle | ratio | target |",
        "|---|---|---|---|---|",
        f"| raw features of the {n:,} data samples, default 6 features | {times['default 6']:.2f} s | "
        f"{oracle_samples:,.0f} s (extrapolated from {len(sub)} samples, {per_sample * 1e3:.0f} ms each) | "
        f"{oracle_samples / times['default 6']:,.0f}x | < {SAMPLE_TARGET_S:.0f} s |",
        f"| same, all {len(FEATURE_NAMES)} features of the registry | {times['all']:.2f} s | | | |",
    ]
    if not args.skip_table:
        out = subprocess.run([sys.executable, __file__, "--table-child", "--data", str(args.data)],
                             check=True, capture_output=True, text=True).stdout
        tab = json.loads(out.strip().splitlines()[-1])
        ks = rng.integers(0, 72, 20)
        cx, cy = rng.integers(0, ds.grid.n_x, 20), rng.integers(0, ds.grid.n_y, 20)
        t0 = time.perf_counter()
        for a, b, k in zip(cx, cy, ks):
            oracle.features(ds.forest, ds.grid, int(a), int(b), int(k), 9, 6.6, ["OSD", "OF"], wrap=True)
        per_state = (time.perf_counter() - t0) / ks.size
        n_states = ds.grid.n_x * ds.grid.n_y * 72
        oracle_table = per_state * n_states
        gb = tab["peak_rss_kb"] / 2**20
        print(f"state-space table {tab['shape']}: {tab['seconds']:.1f} s, peak RSS {gb:.2f} GiB "
              f"(arrays {tab['nbytes'] / 2**30:.2f} GiB); oracle {per_state * 1e3:.1f} ms/state -> "
              f"{oracle_table / 86400:.1f} days extrapolated; ratio {oracle_table / tab['seconds']:,.0f}x")
        lines.append(
            f"| state-space table, experimental forest {' x '.join(map(str, tab['shape']))} (fog 6.6, wrap), "
            f"OSD + OF float32 | {tab['seconds']:.1f} s, peak RSS {gb:.2f} GiB (arrays "
            f"{tab['nbytes'] / 2**30:.2f} GiB) | {oracle_table / 86400:,.1f} days (extrapolated from "
            f"{ks.size} states, {per_state * 1e3:.0f} ms each) | {oracle_table / tab['seconds']:,.0f}x | "
            f"< {TABLE_TARGET_S / 60:.0f} min, < {TABLE_TARGET_GB:.0f} GB |")
        lines.append("")
        lines.append(f"The table ran in a child process (load average at its end {tab['load']:.1f}); "
                     "peak RSS is that process's maximum resident set, data loading included.")
    lines.append("")
    lines.append("numba compilation is excluded (cached on disk after the first run). "
                 "`python analysis/bench_features.py` reproduces these numbers.")
    update_section("features", "## Features (`analysis/bench_features.py`)\n\n" + "\n".join(lines))
    return 0


if __name__ == "__main__":
    sys.exit(main())
