"""Benchmark: what a sweep unit costs on each backend, and the speed-up from 1 to 2 workers.

Usage: ``python analysis/bench_sweep.py [--units 200] [--cpu-units 8] [--cpu-seconds 0.5]``.

* Per-unit overhead: ``--units`` no-op units through :func:`mothfit.sweep.run_sweep` on each
  backend (serial, threads, loky, dask on a LocalCluster), 2 workers; (wall time) / units,
  with the pool already started ("warm": a second sweep on loky's reused workers, a Dask
  client kept open) and from nothing ("cold": loky's workers spawned, the LocalCluster
  started); and loky with the results store (one ``fsync``-ed line per unit).
* Speed-up: ``--cpu-units`` units of numpy work (one BLAS thread each, about ``--cpu-seconds``
  each on one core) with 1 and then 2 workers, per backend (warm pools); the tables of every
  run are checked equal bit for bit.
* The bytes one unit ships: :func:`mothfit.sweep.unit_nbytes` of a forest unit (layout, n,
  theta of 6 floats), alone and as the whole task, against the state-space table it leaves
  on the worker.

* joblib against ours (``--compare``, the section ``sweep-joblib``): one ``joblib.Parallel``
  under ``parallel_config(backend="threading" | "loky" | "dask")`` (the runner's for loky and
  dask, :mod:`mothfit.sweep.backends`; ``_sweep_rival.joblib_threads`` for threads) against
  the hand-written backends of mothfit 0.2 (``analysis/_sweep_rival.py``), on the same units
  and the same warm pools: ``--small-units`` tiny units, ``--nap-units`` units that only wait,
  ``--cpu-units`` CPU-bound ones; and ``--design-units`` units reading a shared design of
  ``--design-mb`` MB, handed over by joblib's memory-mapping (loky), inside each task
  (joblib's dask backend) or by our ``.npy`` files; each loky worker's bytes read per task
  (``/proc/self/io``) show whether the design travels with each task.

Writes the section ``sweep`` of docs/benchmarks.md and the section ``sweep-unit`` of
docs/cluster.md (the bytes), and with ``--compare`` the section ``sweep-joblib``
(``--only-compare``: that one alone). Dask rows need ``pip install 'mothfit[distributed]'``
(skipped without it).
"""

from __future__ import annotations

import argparse
import importlib.util
import logging
import os
import pickle
import sys
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _benchdoc import machine, update_section, write_section  # noqa: E402
from _sweep_rival import best_of, compare_body, in_task, nothing, per_task_read, pre_dispatch_n_jobs  # noqa: E402

from mothfit.core.memory import format_size
from mothfit.sweep import run_sweep, unit_nbytes, worker_cache

CLUSTER_DOC = Path(__file__).resolve().parent.parent / "docs" / "cluster.md"
TABLE1_MOTH = (0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546)


@dataclass(frozen=True)
class Unit:
    i: int


@dataclass(frozen=True)
class ForestUnit:
    """A representative unit of the forest study: which forest, which policy."""

    layout: str
    n: int
    theta: tuple[float, ...]


def noop(unit, seed) -> dict:
    return {"x": 0}


def cpu_work(unit, seed, reps: int = 100) -> dict:
    """About ``reps`` 200 x 200 matrix products on one BLAS thread."""
    from threadpoolctl import threadpool_limits

    # one BLAS thread in this process from now on (kept in the worker memo: set once per
    # process, not undone by a thread finishing while another computes)
    worker_cache(("blas-threads", 1), lambda: threadpool_limits(1))
    rng = np.random.default_rng(seed)
    a = rng.standard_normal((200, 200)) / 20.0
    x = rng.standard_normal((200, 200))
    for _ in range(reps):
        x = np.tanh(a @ x)
    return {"s": float(x.sum())}


def forest_unit(unit, seed) -> dict:
    """Stands for a unit of the forest study: a few numbers back."""
    return {"R_moth": 0.1, "R_best": 0.2, "ci95": 0.01, "steps": 100000}


def tiny(unit, seed) -> dict:
    """A few numbers drawn from the unit's seed: the per-unit cost of the runner, bits checked."""
    rng = np.random.default_rng(seed)
    return {"x": float(rng.standard_normal(8).sum()), "k": int(rng.integers(1 << 30))}


def nap(unit, seed, seconds: float = 0.25) -> dict:
    """Waits ``seconds`` (no CPU): a sweep of these times the runner alone, whatever the load."""
    time.sleep(seconds)
    return tiny(unit, seed)


def _rchar() -> int:
    """Bytes this process has read so far by ``read`` calls (pipes, files; not socket receives), or -1."""
    try:
        for line in Path("/proc/self/io").read_text().splitlines():
            if line.startswith("rchar:"):
                return int(line.split()[1])
    except OSError:
        pass
    return -1


def design_unit(unit, seed, *, source, evals: int = 2) -> dict:
    """A bootstrap-like unit on the shared design: weights and thetas drawn from the seed,
    ``evals`` passes of the NLL and its gradient (mothfit's compiled kernel)."""
    import _sweep_rival

    from mothfit.fit.datafit import ConditionalLogit
    from mothfit.sweep.shared import load_shared

    rchar, cpu0 = _rchar(), time.process_time()
    a = _sweep_rival.load_shared(source) if source[0] == "files" else load_shared(source)
    rng = np.random.default_rng(seed)
    df = ConditionalLogit(a["F"], a["y"], 1.0 + rng.integers(0, 3, a["y"].size))
    out = {}
    for k in range(evals):
        v, g = df.value_and_gradient(rng.standard_normal(a["F"].shape[2]) * 0.3)
        out[f"v{k}"], out[f"g{k}"] = v, g
    return {**out, "rchar": rchar, "pid": os.getpid(), "cpu": time.process_time() - cpu0}


REPEATS = 1


def timed(fn, units, repeats: int | None = None, **kw) -> tuple[float, pd.DataFrame]:
    """Best wall time of ``repeats`` sweeps (default ``--repeats``; 1 for a cold start)."""
    best, table = float("inf"), None
    for _ in range(REPEATS if repeats is None else repeats):
        t0 = time.perf_counter()
        table = run_sweep(fn, units, seed=0, progress=False, **kw)
        best = min(best, time.perf_counter() - t0)
    return best, table


def calibrate(mod, seconds: float) -> int:
    """Repetitions of :func:`cpu_work` that take about ``seconds`` here."""
    mod.cpu_work(mod.Unit(0), np.random.SeedSequence(0), reps=2)  # imports, the BLAS limit
    t0 = time.perf_counter()
    mod.cpu_work(mod.Unit(0), np.random.SeedSequence(0), reps=50)
    per = (time.perf_counter() - t0) / 50
    return max(1, int(round(seconds / per)))


def compare(mod, args, load0) -> str:
    """joblib's backends and memory-mapping against ours (``_sweep_rival``): the section ``sweep-joblib``."""
    import warnings
    from functools import partial

    import _sweep_rival as rival
    import cloudpickle

    from mothfit.sweep.shared import share

    warnings.filterwarnings("ignore", message="Sending large graph")  # the in-task variant's, measured
    R = max(1, args.compare_repeats)
    has_dask = importlib.util.find_spec("distributed") is not None
    client = cluster = None
    if has_dask:
        from distributed import Client, LocalCluster

        cluster = LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
        client = Client(cluster)
    places = [("threads", dict(backend="threads", n_jobs=2)), ("loky", dict(backend="loky", n_jobs=2))] + (
        [("dask local:2", dict(backend="dask", scheduler=client))] if has_dask else [])
    rows, equal = [], []

    def pair(label, fn, units, kw, per, ref, extra=None, R=R, joblib_side=nothing):
        """Old and new on the same warm pool, alternating, R sweeps each; every table checked equal to ``ref``
        (the first one when None)."""
        sweep = lambda: run_sweep(fn, units, seed=0, progress=False, **kw)  # noqa: E731
        with rival.patched():
            sweep()  # warm: workers up, imports, numba compiled
        with joblib_side():
            sweep()
        times = {"ours": [], "joblib": [], "variant": []}
        for r in range(R):  # alternating, each first in turn
            order = ("ours", "joblib") if r % 2 == 0 else ("joblib", "ours")
            for who in order + (("variant",) if extra is not None else ()):
                patch = {"ours": rival.patched, "joblib": joblib_side}.get(who) or extra[1]
                with patch():
                    t, out = best_of(sweep, 1)
                times[who].append(t)
                if who == "joblib":
                    b = out
                ref = out if ref is None else ref
                equal.append(out.equals(ref))
        rows.append((label, times["ours"], times["joblib"], None if extra is None else (extra[0], times["variant"]),
                     per, b))
        print(f"{label}: ours {min(times['ours']):.3f} s, joblib {min(times['joblib']):.3f} s, "
              f"x{min(times['joblib']) / min(times['ours']):.2f} (medians x"
              f"{np.median(times['joblib']) / np.median(times['ours']):.2f})", flush=True)
        return b

    # -- many tiny units, few CPU-bound ones ---------------------------------------------------
    small = [mod.Unit(i) for i in range(args.small_units)]
    reference = run_sweep(mod.tiny, small, seed=0, backend="serial", progress=False)
    reps = calibrate(mod, args.cpu_seconds)
    cpu = [mod.Unit(i) for i in range(args.cpu_units)]
    cpu_ref = None  # the first CPU sweep's table: every other must equal it
    naps = [mod.Unit(i) for i in range(args.nap_units)]
    nap_ref = run_sweep(mod.tiny, naps, seed=0, backend="serial", progress=False)
    parts = set(args.parts.split(","))
    for name, kw in places if "runner" in parts else []:
        extra = ("joblib with pre_dispatch='n_jobs'", pre_dispatch_n_jobs) if name.startswith("dask") else None
        side = rival.joblib_threads if name == "threads" else nothing
        pair(f"{len(small)} tiny units, {name}", mod.tiny, small, kw, len(small), reference, extra, 5 * R, side)
        pair(f"{len(naps)} units waiting {args.nap_seconds} s, {name}", mod.nap, naps,
             {**kw, "params": {"seconds": args.nap_seconds}}, len(naps), nap_ref, extra, R, side)
        cpu_ref = pair(f"{len(cpu)} CPU units of {args.cpu_seconds} s, {name}", mod.cpu_work, cpu,
                       {**kw, "params": {"reps": reps}}, len(cpu), cpu_ref, extra, R, side)

    # -- few units reading a large shared design ------------------------------------------------
    rng = np.random.default_rng(1)
    n = int(args.design_mb * 1e6 / (19 * 6 * 8))
    arrays = {"F": rng.standard_normal((n, 19, 6)), "y": rng.integers(0, 19, n)} if "design" in parts else {}
    units = [mod.Unit(i) for i in range(args.design_units)]
    drop = ["rchar", "pid", "cpu"]
    here = run_sweep(partial(mod.design_unit, source=("arrays", arrays)), units, seed=0, backend="serial",
                     progress=False).drop(columns=drop) if "design" in parts else None
    warm = {k: a[: n // 20].copy() for k, a in arrays.items()}  # > 1 MB: mapped too
    files = lambda a: rival.share(a)  # noqa: E731
    variants = [] if "design" not in parts else [("loky", "ours: .npy files mapped once per worker", files, rival.patched),
                ("loky", "joblib: memory-mapped by joblib.Parallel (the runner's share)",
                 lambda a: share(a, backend="loky", n_jobs=2, n_units=len(units)), nothing)]
    if has_dask and variants:
        variants += [("dask local:2", "ours: client.map, .npy files mapped once per worker", files, rival.patched),
                     ("dask local:2", "joblib's dask backend, the arrays inside each task", in_task, nothing),
                     ("dask local:2", "joblib's dask backend, .npy files mapped once per worker (the runner's share)",
                      lambda a: share(a, backend="dask", n_units=len(units)), nothing)]
    kws = dict(places)

    def sweep(variant, a):
        name, _, make, patch = variant
        with patch(), make(a) as source:
            return run_sweep(partial(mod.design_unit, source=source), units, seed=0, progress=False, **kws[name])

    for v in variants:
        sweep(v, warm)  # workers up, numba compiled for read-only arrays
    times = {k: [] for k in range(len(variants))}
    cpus = {k: [] for k in range(len(variants))}
    tables, pids = {}, {k: set() for k in range(len(variants))}
    for _ in range(R):  # alternating
        for k, v in enumerate(variants):
            c0 = time.process_time()
            t, tables[k] = best_of(lambda: sweep(v, arrays), 1)
            times[k].append(t)
            cpus[k].append(time.process_time() - c0 + tables[k]["cpu"].sum())
            pids[k] |= set(tables[k]["pid"])
    design = []
    for k, (name, label, make, _) in enumerate(variants):
        if name == "loky":
            nbytes = per_task_read(tables[k])
        else:  # what the client pickles for one task (dask sends it by socket, unseen by rchar)
            with make(arrays) as source:
                nbytes = len(cloudpickle.dumps((partial(mod.design_unit, source=source), units[0])))
        equal.append(tables[k].drop(columns=drop).equals(here))
        design.append((name, label, min(times[k]), times[k], nbytes, len(pids[k]), min(cpus[k])))
        print(f"design {name}, {label}: best {min(times[k]):.2f} s of {[round(x, 2) for x in times[k]]}, "
              f"CPU {[round(float(x), 2) for x in cpus[k]]} s, {nbytes:,.0f} B per task", flush=True)
    if has_dask:
        client.close()
        cluster.close()
    load1 = os.getloadavg()
    return compare_body(rows, design, equal, args, n, arrays, reps, R, load0, load1)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--units", type=int, default=200, help="no-op units per overhead measurement")
    ap.add_argument("--cpu-units", type=int, default=8, help="CPU-bound units of the speed-up")
    ap.add_argument("--cpu-seconds", type=float, default=0.5, help="work of one CPU-bound unit (s, one core)")
    ap.add_argument("--repeats", type=int, default=1, help="sweeps per warm measurement (the best is kept)")
    ap.add_argument("--compare", action="store_true", help="also time joblib's backends against ours (sweep-joblib)")
    ap.add_argument("--only-compare", action="store_true", help="only the section sweep-joblib")
    ap.add_argument("--parts", default="runner,design", help="of the comparison: runner (tiny, waiting, CPU "
                    "units), design (the shared design), or both")
    ap.add_argument("--small-units", type=int, default=400, help="tiny units of the comparison")
    ap.add_argument("--nap-units", type=int, default=16, help="units that only wait (the runner's own cost)")
    ap.add_argument("--nap-seconds", type=float, default=0.25, help="wait of one such unit (s)")
    ap.add_argument("--design-mb", type=float, default=300.0, help="size of the comparison's shared design (MB)")
    ap.add_argument("--design-units", type=int, default=8, help="units reading the shared design")
    ap.add_argument("--compare-repeats", type=int, default=3, help="sweeps per comparison (the best is kept)")
    args = ap.parse_args(argv)
    global REPEATS
    REPEATS = max(1, args.repeats)
    import bench_sweep as mod  # this file as a module: workers import its functions by reference

    load0 = os.getloadavg()
    if args.compare or args.only_compare:
        text = compare(mod, args, load0)
        update_section("sweep-joblib", text)
        print(text)
        if args.only_compare:
            return 0
        load0 = os.getloadavg()
    has_dask = importlib.util.find_spec("distributed") is not None
    units = [mod.Unit(i) for i in range(args.units)]
    over: dict[str, tuple[float, float | None]] = {}

    # -- per-unit overhead ----------------------------------------------------------------
    over["serial"] = (timed(mod.noop, units, backend="serial")[0], None)
    over["threads"] = (timed(mod.noop, units, backend="threads", n_jobs=2)[0], None)  # a new pool each sweep
    from joblib.externals.loky import get_reusable_executor

    get_reusable_executor().shutdown(wait=True)  # loky from nothing
    cold = timed(mod.noop, units, repeats=1, backend="loky", n_jobs=2)[0]
    over["loky"] = (timed(mod.noop, units, backend="loky", n_jobs=2)[0], cold)
    with tempfile.TemporaryDirectory(prefix="bench-sweep-") as tmp:  # a new folder for each sweep
        best = min(timed(mod.noop, units, repeats=1, backend="loky", n_jobs=2, store=Path(tmp) / f"s{r}")[0]
                   for r in range(REPEATS))
        over["loky + store"] = (best, None)
    clients = {}
    if has_dask:
        from distributed import Client, LocalCluster

        cold = timed(mod.noop, units, repeats=1, backend="dask", scheduler="local:2")[0]
        for n in (1, 2):
            cluster = LocalCluster(n_workers=n, threads_per_worker=1, processes=True, dashboard_address=":0")
            clients[n] = (cluster, Client(cluster))
        run_sweep(mod.noop, units[:4], seed=0, backend="dask", scheduler=clients[2][1], progress=False)
        over["dask local:2"] = (timed(mod.noop, units, backend="dask", scheduler=clients[2][1])[0], cold)
    for name, (warm, c) in over.items():
        print(f"overhead {name}: {1e3 * warm / len(units):.2f} ms/unit warm"
              + (f", {1e3 * c / len(units):.2f} ms/unit cold" if c is not None else ""), flush=True)

    # -- speed-up from 1 to 2 workers ------------------------------------------------------
    reps = calibrate(mod, args.cpu_seconds)
    cpu_units = [mod.Unit(i) for i in range(args.cpu_units)]
    kw = {"params": {"reps": reps}}
    speed: dict[str, tuple[float, float]] = {}
    tables = []
    for name, one, two in [("threads", dict(backend="threads", n_jobs=1), dict(backend="threads", n_jobs=2)),
                           ("loky", dict(backend="loky", n_jobs=1), dict(backend="loky", n_jobs=2))] + (
            [("dask", dict(backend="dask", scheduler=clients[1][1]), dict(backend="dask", scheduler=clients[2][1]))]
            if has_dask else []):
        if name == "dask":
            run_sweep(mod.noop, units[:2], seed=0, backend="dask", scheduler=clients[1][1], progress=False)
        t1, a = timed(mod.cpu_work, cpu_units, **one, **kw)
        t2, b = timed(mod.cpu_work, cpu_units, **two, **kw)
        speed[name] = (t1, t2)
        tables += [a, b]
        print(f"speed-up {name}: 1 worker {t1:.2f} s, 2 workers {t2:.2f} s, x{t1 / t2:.2f}", flush=True)
    logging.getLogger("distributed").setLevel(logging.ERROR)  # quiet closing
    for cluster, client in clients.values():
        client.close()
        cluster.close()
    equal = all(t.equals(tables[0]) for t in tables)
    load1 = os.getloadavg()

    # -- bytes of one unit -----------------------------------------------------------------
    from mothfit.features.table import table_nbytes
    from mothfit.world.layouts import artificial_forest

    funit = mod.ForestUnit("paper", 8, TABLE1_MOTH)
    nb_unit = unit_nbytes(funit)
    nb_dict = unit_nbytes({"layout": "paper", "n": 8, "theta": TABLE1_MOTH})
    nb_task = unit_nbytes(funit, fn=mod.forest_unit, params={"steps": 100000, "runs": 10})
    nb_table = {n: table_nbytes(artificial_forest(n).grid) for n in (8, 20)}
    from mothfit.sweep.backends import run_task

    back = run_task(mod.forest_unit, funit, 0, np.random.SeedSequence(0), {})  # what comes back
    nb_back = len(pickle.dumps(back, protocol=pickle.HIGHEST_PROTOCOL))
    print(f"unit {nb_unit} B (dict {nb_dict} B), task {nb_task} B; tables "
          + ", ".join(f"paper:{n} {format_size(v)}" for n, v in nb_table.items()), flush=True)

    n = len(units)
    best_said = "one sweep each" if REPEATS == 1 else f"best of {REPEATS} sweeps"
    rows = "\n".join(f"| {name} | {1e3 * warm / n:.2f} ms | " + (f"{1e3 * c / n:.2f} ms |" if c is not None else "- |")
                     + f" {warm / over['serial'][0]:.0f} x serial |" for name, (warm, c) in over.items())
    srows = "\n".join(f"| {name} | {t1:.2f} s | {t2:.2f} s | {t1 / t2:.2f} |" for name, (t1, t2) in speed.items())
    body = f"""## sweep: per-unit overhead of each backend, speed-up from 1 to 2 workers (`analysis/bench_sweep.py`)

Machine: {machine()}; load average {load0[0]:.1f} / {load0[1]:.1f} (1 / 5 min) at the start,
{load1[0]:.1f} / {load1[1]:.1f} at the end (other jobs share the cores: the times are upper
bounds and the speed-ups lower bounds). One run of the script.

Per-unit overhead: {n} no-op units through `run_sweep` on 2 workers, (wall time) / units.
Warm: the pool already up (loky's reused workers, an open Dask client), {best_said};
cold: the first sweep of the process (loky's workers spawned and importing mothfit;
`--scheduler local:2`: the LocalCluster started, then closed; threads start a new pool with
each sweep). "loky + store": the results store written, one `fsync`ed line per unit.

| backend | per unit, warm | per unit, cold | warm vs serial |
| --- | ---: | ---: | ---: |
{rows}

Speed-up: {len(cpu_units)} units of numpy work ({reps} products of 200 x 200 matrices on one
BLAS thread, calibrated at the start to {args.cpu_seconds} s a unit on one core), 1 then 2 workers
(dask: LocalClusters of 1 and 2 single-threaded workers), warm pools, {best_said}. With other
jobs on the two cores, two workers get less than two cores' worth. The tables of every sweep
are equal bit for bit: {"yes" if equal else "NO"}.

| backend | 1 worker | 2 workers | speed-up |
| --- | ---: | ---: | ---: |
{srows}

One unit of the forest study ships {nb_unit} bytes (a frozen dataclass: layout, n, theta of 6
floats; {nb_dict} bytes as a dict); the whole task (the function by reference, the unit, its
SeedSequence and two common parameters) {nb_task} bytes; a result of four numbers comes back in
{nb_back} bytes. The state-space table a worker builds instead:
{", ".join(f"{format_size(v)} for paper:{k}" for k, v in nb_table.items())} (`table_nbytes`: the peak
of its construction, 72 headings).
"""
    update_section("sweep", body)
    write_section(CLUSTER_DOC, "bench", "sweep-unit",
                  f"A unit of the forest study (a frozen dataclass: layout, n, theta of 6 floats) pickles to "
                  f"**{nb_unit} bytes** ({nb_dict} bytes as a dict); the whole task a worker receives (the unit "
                  f"function by reference, the unit, its `SeedSequence`, two common parameters) to "
                  f"**{nb_task} bytes**; a result of four numbers comes back in {nb_back} bytes (with the "
                  f"unit's position, its time and the worker's name). The state-space table the worker "
                  f"builds instead takes "
                  + ", ".join(f"{format_size(v)} for paper:{k}" for k, v in nb_table.items())
                  + " (`table_nbytes`: the peak of its construction, 72 headings). Measured by "
                  "`analysis/bench_sweep.py` "
                  "(`mothfit.sweep.unit_nbytes`).")
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
