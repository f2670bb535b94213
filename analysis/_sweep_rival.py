"""The rival of the sweep benchmark: mothfit's hand-written backends and shared-array files before joblib's.

``analysis/bench_sweep.py`` times these against :mod:`mothfit.sweep.backends` and
:mod:`mothfit.sweep.shared` on the same units. They are the code of mothfit 0.2 (commit
d6236c4) as it was, kept here only as the rival:

* :func:`execute`: ``loky`` through ``joblib.Parallel(backend="loky")``, ``dask`` by
  ``client.map`` and ``as_completed(...).batches()`` (serial and threads are the runner's own,
  unchanged);
* :func:`dask_client`: the caller's own client used as it is (the runner now opens one of its
  own on that scheduler);
* :func:`share` / :func:`load_shared`: the ``"files"`` source, the arrays saved once by the
  client as ``.npy`` files in a temporary folder that each worker maps read-only
  (``numpy.load(mmap_mode="r")``) once per process: for loky then, for dask without a recipe
  still (the runner's own code, used here).

:func:`patched` makes :func:`mothfit.sweep.run_sweep` use this :func:`execute` for a while,
:func:`joblib_threads` its threads go through joblib's ``"threading"`` backend (the joblib side
of the comparison there, as mothfit kept its thread pool);
the rest are the comparison's helpers (timing, bytes read per task, the section's text).
"""

from __future__ import annotations

import time
from contextlib import contextmanager, nullcontext
from typing import Any, Iterator, Mapping, Sequence

import numpy as np
import pandas as pd
from _benchdoc import machine

from mothfit.core.errors import InputError
from mothfit.sweep.backends import execute as library_execute
from mothfit.sweep.backends import import_distributed, parse_local, resolve_n_jobs, run_task
from mothfit.sweep.shared import load_shared as library_load_shared
from mothfit.sweep.shared import share as library_share

Task = tuple


def execute(tasks: Sequence[Task], backend: str = "loky", n_jobs: int | None = None,
            scheduler: Any = None):
    """The hand-written ``execute`` of mothfit 0.2: loky and dask by their own code paths
    (serial and threads, unchanged since, are the runner's own)."""
    if backend in ("serial", "threads") or not tasks:
        yield from library_execute(tasks, backend, n_jobs, scheduler)
    elif backend == "loky":
        yield from _loky(tasks, resolve_n_jobs(n_jobs, len(tasks)))
    else:
        yield from _dask(tasks, scheduler)


def _loky(tasks: Sequence[Task], n: int):
    import joblib

    if n == 1:  # joblib would run them here anyway; skip its machinery
        for task in tasks:
            yield run_task(*task)
        return
    version = tuple(int(p) for p in joblib.__version__.split(".")[:2] if p.isdigit())
    order = "generator_unordered" if version >= (1, 4) else "generator"
    par = joblib.Parallel(n_jobs=n, backend="loky", return_as=order)
    gen = par(joblib.delayed(run_task)(*task) for task in tasks)
    try:
        yield from gen
    finally:
        gen.close()


def _dask(tasks: Sequence[Task], scheduler: Any):
    distributed = import_distributed()
    with dask_client(scheduler) as client:
        futures = client.map(run_task, *zip(*tasks), pure=False)
        try:
            # batches: every result that has arrived, at once (less overhead than one by one)
            for batch in distributed.as_completed(futures, with_results=True).batches():
                for _, out in batch:
                    yield out
        finally:
            client.cancel(futures)


@contextmanager
def dask_client(scheduler: Any = None) -> Iterator[Any]:
    """The ``dask_client`` of mothfit 0.2: the caller's client itself when it gives one.

    A LocalCluster started here, and a client connected here, are closed on exit; a client
    of the caller is left open.
    """
    distributed = import_distributed()
    if scheduler is None:
        try:
            yield distributed.get_client()
        except ValueError:
            raise InputError("--backend dask needs --scheduler ADDRESS (a running dask scheduler, e.g. "
                             "tcp://host:8786) or --scheduler local:N") from None
        return
    if not isinstance(scheduler, str):  # the caller's Client
        yield scheduler
        return
    n = parse_local(scheduler)
    if n is not None:
        # dashboard on a free port: another user's cluster may hold the default 8787
        cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                           dashboard_address=":0")
        client = distributed.Client(cluster)
        try:
            yield client
        finally:
            client.close()
            cluster.close()
        return
    try:
        client = distributed.Client(scheduler, timeout="20s")
    except (OSError, TimeoutError) as exc:
        raise InputError(f"--scheduler {scheduler}: cannot reach a dask scheduler there ({exc})".replace("\n", " ")) from None
    try:
        yield client
    finally:
        client.close()


@contextmanager
def joblib_threads():
    """:func:`mothfit.sweep.run_sweep`'s ``threads`` through ``joblib.Parallel`` under
    ``parallel_config(backend="threading")`` inside the block (the joblib side of the threads
    rows; mothfit kept its thread pool), the other backends as they are."""
    import mothfit.sweep.runner as runner
    from mothfit.sweep.backends import _joblib

    saved = runner.execute

    def execute_joblib_threads(tasks, backend="loky", n_jobs=None, scheduler=None):
        if backend == "threads" and tasks:
            yield from _joblib(tasks, "threading", resolve_n_jobs(n_jobs, len(tasks)))
        else:
            yield from saved(tasks, backend=backend, n_jobs=n_jobs, scheduler=scheduler)

    runner.execute = execute_joblib_threads
    try:
        yield
    finally:
        runner.execute = saved


@contextmanager
def patched():
    """:func:`mothfit.sweep.run_sweep` on this module's :func:`execute` inside the block."""
    import mothfit.sweep.runner as runner

    saved = runner.execute
    runner.execute = execute
    try:
        yield
    finally:
        runner.execute = saved


def share(arrays: Mapping[str, np.ndarray]):
    """The ``"files"`` source of mothfit 0.2 (``.npy`` files in a temporary folder, removed after):
    what the runner still gives dask without a recipe (:func:`mothfit.sweep.shared.share`)."""
    return library_share(arrays, backend="dask", n_jobs=None, n_units=1)


def load_shared(source: tuple) -> dict[str, np.ndarray]:
    """The arrays of a ``"files"`` source, mapped once per process (the runner's own reader)."""
    return library_load_shared(source)


# ---- the comparison's helpers ------------------------------------------------------------

def best_of(run, repeats: int) -> tuple[float, pd.DataFrame]:
    """Best wall time of ``repeats`` calls of ``run()`` (which returns a table), and the table."""
    best, table = float("inf"), None
    for _ in range(repeats):
        t0 = time.perf_counter()
        table = run()
        best = min(best, time.perf_counter() - t0)
    return best, table


def per_task_read(table: pd.DataFrame) -> float:
    """Bytes a worker process read per task (``rchar``: pipes and files, not sockets), mean over workers."""
    per = [(r[-1] - r[0]) / (r.size - 1) for r in (np.sort(g["rchar"].to_numpy()) for _, g in table.groupby("pid"))
           if r.size > 1 and r[0] >= 0]
    return float(np.mean(per)) if per else float("nan")


@contextmanager
def nothing():
    yield


def in_task(arrays):
    """A source that carries the arrays themselves, whatever the backend."""
    return nullcontext(("arrays", dict(arrays)))


@contextmanager
def pre_dispatch_n_jobs():
    """The runner with ``pre_dispatch="n_jobs"`` (one task ahead per worker, not joblib's two) inside the block."""
    import mothfit.sweep.backends as backends

    saved = backends.PRE_DISPATCH
    backends.PRE_DISPATCH = "n_jobs"
    try:
        yield
    finally:
        backends.PRE_DISPATCH = saved


def compare_body(rows, design, equal, args, n, arrays, reps, R, load0, load1) -> str:
    """The markdown of the section ``sweep-joblib``."""
    def cell(seconds, count):
        return f"{seconds:.2f} s ({1e3 * seconds / count:.2f} ms/unit)"

    def ratio(a, b):
        return f"{min(a) / min(b):.2f} ({np.median(a) / np.median(b):.2f})"

    runner = "\n".join(
        f"| {label} | {cell(min(told), per)}, median {np.median(told):.2f} s | {cell(min(tnew), per)}, median "
        f"{np.median(tnew):.2f} s | {ratio(tnew, told)} |"
        + (f" {extra[0]}: {cell(min(extra[1]), per)}, {ratio(extra[1], told)} x ours |" if extra else " |")
        for label, told, tnew, extra, per, _ in rows)
    ours = {name: best for name, label, best, *_ in design if label.startswith("ours")}
    ours_cpu = {name: cpu for name, label, *_, cpu in design if label.startswith("ours")}
    shared = "\n".join(f"| {name} | {label} | {best:.2f} s | {', '.join(f'{x:.2f}' for x in times)} | "
                        f"{best / ours[name]:.2f} | {cpu:.2f} s ({cpu / ours_cpu[name]:.2f}) | {nbytes:,.0f} B | {procs} |"
                        for name, label, best, times, nbytes, procs, cpu in design)
    mb = sum(a.nbytes for a in arrays.values()) / 1e6
    text = f"""## sweep-joblib: joblib's backends and memory-mapping against the hand-written ones (`analysis/bench_sweep.py --compare`)

Machine: {machine()}; load average {load0[0]:.1f} / {load0[1]:.1f} (1 / 5 min) at the start,
{load1[0]:.1f} / {load1[1]:.1f} at the end (other jobs share the two cores: the CPU-bound rows' times
measure them as much as us). One run of the script.
"""
    if rows:
        text += f"""
"Ours": the hand-written backends of mothfit 0.2 (`analysis/_sweep_rival.py`: threads on a
`ThreadPoolExecutor` with every task submitted at once, which mothfit keeps; loky through
`joblib.Parallel(backend="loky")`; dask by `client.map` on the caller's client and
`as_completed(...).batches()`); "joblib": one `joblib.Parallel(return_as="generator_unordered")`
under `joblib.parallel_config(backend="threading" | "loky" | "dask")` (`mothfit.sweep.backends` for
loky and dask, dask on a client of the sweep's own, connected and closed with each sweep;
`_sweep_rival.joblib_threads` for threading). Both through `run_sweep` on the same warm pools (2 threads, loky's 2 reused workers, one
LocalCluster of 2 single-threaded workers), alternating (each first in turn), {5 * R} sweeps each for the
tiny units, {R} for the others: the best and the median. Tiny units: a few numbers drawn from the unit's seed; waiting units:
`time.sleep({args.nap_seconds})`, then the same numbers (no CPU: the runner's own cost, whatever the
load; {args.nap_units} of them on 2 workers take {args.nap_units * args.nap_seconds / 2:.1f} s at best);
CPU units: {reps} products of 200 x 200 matrices on one BLAS thread (about {args.cpu_seconds} s).

| sweep | ours: best | joblib: best | joblib / ours: best (medians) | variant |
| --- | ---: | ---: | ---: | --- |
{runner}
"""
    if design:
        text += f"""
A shared design of {mb:,.0f} MB (F: {n:,} samples x 19 actions x 6 features, float64; y int64),
{args.design_units} units each drawing bootstrap weights and thetas from its seed and making 2 passes
of the NLL and its gradient (`ConditionalLogit.value_and_gradient`), on 2 workers; the time
includes handing the arrays over (saving our files, joblib's dump), best of {R} (all listed).
CPU: the client process's CPU time over the sweep (saving or dumping the arrays, pickling the
tasks; with dask also the LocalCluster's scheduler, which runs in it) plus each unit's process
CPU time in its worker (mapping, page faults, the passes), least of the {R} sweeps: less
sensitive than the wall time to the other jobs on the cores. Bytes per task: on loky what a
worker process read per task (`/proc/self/io` rchar: the pipe from the client and any file
read), on dask the client's pickle of one task (it goes by socket). Worker processes: how many
ran the units over the {R} sweeps (2 when no worker was replaced; loky replaces a worker whose
memory grew by 300 MB, mapped pages counted).

| backend | how the design reaches the workers | best | all | vs ours | CPU (vs ours) | bytes per task | worker processes |
| --- | --- | ---: | --- | ---: | ---: | ---: | ---: |
{shared}
"""
    return text + f"""
The tables of every sweep are equal bit for bit, old against new and against the serial run
(the design's in this process): {"yes" if all(equal) else "NO"}.
"""
