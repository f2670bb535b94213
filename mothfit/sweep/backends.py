"""Where the units of a sweep run: in this process, on threads, on loky processes, on Dask.

:func:`execute` takes the pending tasks (a function, a unit, its position, its seed and the
common parameters) and yields what :func:`run_task` returns for each, in the order the units
finish. ``serial`` runs them here; ``loky`` and ``dask`` run them through one
``joblib.Parallel(return_as="generator_unordered")`` under ``joblib.parallel_config(backend=
"loky" | "dask")``; ``threads`` on a :class:`~concurrent.futures.ThreadPoolExecutor` of this
process, every task submitted at once (joblib's ``"threading"`` backend gave the same bits but
cost more per unit: ``docs/benchmarks.md``, section ``sweep-joblib``). Every backend calls the
same :func:`run_task` on the same arguments, so a unit's result does not depend on the
backend, the number of workers or the order.

``"dask"`` needs the optional extra ``distributed`` (``pip install 'mothfit[distributed]'``),
imported only when asked for. Its ``scheduler`` is the address of a running
``dask.distributed`` scheduler (``tcp://host:8786``), ``"local:N"`` (a ``LocalCluster`` of N
single-threaded worker processes, started for the sweep and closed after it), a
``distributed.Client`` of the caller, or None (the caller's current client). The sweep
submits its tasks through a client of its own on that scheduler (:func:`dask_client`), closed
after it: joblib's dask backend keeps up to ``2 * n_jobs`` tasks submitted ahead, and closing
the client releases those a sweep stopped early leaves queued. joblib groups units shorter
than 0.2 s into batches of several units (its auto-batching), one dask task each. A
scheduler's address is reached first, within :data:`CONNECT_TIMEOUT` seconds
(:func:`check_scheduler`: the host resolved, a TCP connection, a client's handshake); a
scheduler that cannot be reached is one line naming the address and why.
"""

from __future__ import annotations

import json
import logging
import multiprocessing
import os
import signal
import socket
import threading
import time
import warnings
from contextlib import contextmanager
from typing import Any, Callable, Iterator, Mapping, Sequence

import numpy as np
import pandas as pd

from ..core.errors import InputError
from .store import worker_name
from .units import plain, unit_key

__all__ = ["BACKENDS", "EXTRA_HINT", "JOBLIB_BACKENDS", "CONNECT_TIMEOUT", "run_task", "result_dict", "execute",
           "import_distributed", "dask_client", "check_scheduler", "parse_local", "resolve_n_jobs"]

#: Backends of :func:`~mothfit.sweep.run_sweep` (``"serial"``: in this process, one by one).
BACKENDS = ("loky", "threads", "dask", "serial")
#: How to install what ``--backend dask`` needs.
EXTRA_HINT = "pip install 'mothfit[distributed]'"
#: The joblib backend of each of ours that runs through joblib (``joblib.parallel_config(backend=...)``).
JOBLIB_BACKENDS = {"loky": "loky", "dask": "dask"}
#: Seconds a dask sweep waits for the scheduler's first worker (then a one-line error).
WAIT_FOR_WORKERS = 60
#: Seconds to reach a dask scheduler's address (the TCP connection, then the client's handshake).
CONNECT_TIMEOUT = 5
#: Tasks joblib hands to the workers ahead of the results (joblib's default).
PRE_DISPATCH = "2 * n_jobs"

#: One task: (fn, unit, index, seed, params).
Task = tuple[Callable, Any, int, np.random.SeedSequence, Mapping[str, Any]]


def result_dict(out: Any) -> dict[str, Any]:
    """A unit function's result as a dict of plain values, in its JSON form.

    Accepts a dict, a :class:`pandas.Series` or a one-row :class:`pandas.DataFrame` of plain
    values; numpy scalars become int / float, tuples become lists (as they read back from
    the results store, so that a resumed sweep's table equals an uninterrupted one's).
    """
    if isinstance(out, pd.DataFrame):
        if len(out) != 1:
            raise TypeError(f"a sweep unit returns one row; its DataFrame has {len(out)}")
        out = out.iloc[0]
    if isinstance(out, pd.Series):
        out = out.to_dict()
    if not isinstance(out, Mapping):
        raise TypeError(f"a sweep unit returns a dict (or one pandas row) of plain values; "
                        f"got a {type(out).__name__}")
    text = json.dumps(plain(dict(out), where="a sweep unit's result"), separators=(",", ":"), allow_nan=True)
    return json.loads(text)  # the names keep their order: the table's column order


def run_task(fn: Callable, unit: Any, index: int, seed: np.random.SeedSequence,
             params: Mapping[str, Any]) -> tuple[int, dict, float, str]:
    """Run one unit where it was sent: ``fn(unit, seed, **params)``.

    Returns
    -------
    (index, result, seconds, worker)
        The unit's position, its result (:func:`result_dict`), the wall time of ``fn`` and
        ``host:pid`` of the process that ran it.

    Notes
    -----
    In a worker process (loky's) a Ctrl-C is left to the client: a terminal sends it to the
    workers too, whose tracebacks would bury the client's one line (:func:`~mothfit.core.errors.run_cli`).
    """
    if multiprocessing.parent_process() is not None and threading.current_thread() is threading.main_thread():
        signal.signal(signal.SIGINT, signal.SIG_IGN)
    t0 = time.perf_counter()
    try:
        out = fn(unit, seed, **params) if params else fn(unit, seed)
        result = result_dict(out)
    except Exception as exc:
        if hasattr(exc, "add_note"):  # Python >= 3.11: say which unit failed
            exc.add_note(f"in the sweep unit {unit_key(unit)}")
        raise
    return index, result, time.perf_counter() - t0, worker_name()


def resolve_n_jobs(n_jobs: int | None, n_tasks: int) -> int:
    """Workers of the loky and threads backends: ``n_jobs`` (None or -1: every core), at most
    one per task."""
    if n_jobs is None or n_jobs == -1:
        n = os.cpu_count() or 1
    elif isinstance(n_jobs, (int, np.integer)) and not isinstance(n_jobs, bool) and n_jobs >= 1:
        n = int(n_jobs)
    else:
        raise InputError(f"--n-jobs must be an int >= 1 (or -1: every core). Got {n_jobs!r} instead.")
    return max(1, min(n, n_tasks))


def import_distributed():
    """The ``distributed`` module, or a one-line :class:`InputError` naming the extra."""
    try:
        import distributed
    except ImportError:
        raise InputError(f"--backend dask needs dask.distributed, the optional extra 'distributed' ({EXTRA_HINT})") from None
    return distributed


def parse_local(scheduler: str) -> int | None:
    """N of ``"local:N"`` (an int >= 1), None for anything else."""
    text = str(scheduler)
    if not text.startswith("local:"):
        return None
    try:
        n = int(text[len("local:"):])
    except ValueError:
        n = 0
    if n < 1:
        raise InputError(f"--scheduler local:N takes an int N >= 1. Got {text!r} instead.")
    return n


def _reach(address: str) -> None:
    """Refuse in one line an address where no server answers within :data:`CONNECT_TIMEOUT`:
    the host resolved and a TCP connection opened (tcp:// and tls://; others are left to dask)."""
    from distributed.comm.addressing import parse_address, parse_host_port

    try:
        scheme, where = parse_address(address)
        host, port = parse_host_port(where, default_port=8786)
    except (ValueError, TypeError):
        raise InputError(f"--scheduler {address}: not an address; expected tcp://HOST:PORT or local:N") from None
    if scheme not in ("tcp", "tls"):
        return
    try:
        socket.getaddrinfo(host, port, type=socket.SOCK_STREAM)
    except (socket.gaierror, UnicodeError):
        raise InputError(f"--scheduler {address}: unknown host {host!r}; expected tcp://HOST:PORT of a running "
                         "dask scheduler, or local:N") from None
    try:
        socket.create_connection((host, port), timeout=CONNECT_TIMEOUT).close()
    except OSError as exc:
        why = "no answer" if isinstance(exc, TimeoutError) else (exc.strerror or type(exc).__name__).lower()
        raise InputError(f"--scheduler {address}: no dask scheduler reached at {host}:{port} within "
                         f"{CONNECT_TIMEOUT} s ({why}); start one (dask scheduler) or check the address") from None


def _client(distributed, address, security, scheduler):
    """``distributed.Client`` on ``address`` within :data:`CONNECT_TIMEOUT`, or one line naming ``scheduler``."""
    try:
        return distributed.Client(address, security=security, timeout=f"{CONNECT_TIMEOUT}s", set_as_default=False)
    except Exception as exc:  # a timeout, refused, or another server answering there
        text = " ".join(str(exc).split()) or type(exc).__name__
        raise InputError(f"--scheduler {scheduler}: cannot reach a dask scheduler there ({text})") from None


def check_scheduler(scheduler: Any) -> None:
    """Connect to ``scheduler`` (an address) now, and close: one line if it cannot be reached.

    A command calls it (through :func:`~mothfit.sweep.sweep_config`) before any work, so that
    a wrong ``--scheduler`` costs :data:`CONNECT_TIMEOUT` seconds at most, and no store. A
    ``local:N`` (started by the sweep) or a client of the caller is not checked.
    """
    if not isinstance(scheduler, str) or parse_local(scheduler) is not None:
        return
    distributed = import_distributed()
    _reach(scheduler)
    _client(distributed, scheduler, None, scheduler).close()


@contextmanager
def _ctrl_c_left_to_the_client() -> Iterator[None]:
    """Processes started inside ignore SIGINT (inherited): a terminal's Ctrl-C reaches every
    process of its group, and a LocalCluster's workers would each print their tracebacks."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return
    before = signal.signal(signal.SIGINT, signal.SIG_IGN)
    try:
        yield
    finally:
        signal.signal(signal.SIGINT, before)


@contextmanager
def dask_client(scheduler: Any = None) -> Iterator[Any]:
    """A ``distributed.Client`` of the sweep's own on ``scheduler`` (see the module's docstring).

    It is closed on exit, which releases every task it submitted: a sweep stopped early
    leaves none queued on the cluster. A LocalCluster started here (``local:N``) is closed
    too; a client of the caller (or the current one, for None) only names the scheduler (and
    its security) and is left open.
    """
    distributed = import_distributed()
    if scheduler is None:
        try:
            scheduler = distributed.get_client()
        except ValueError:
            raise InputError("--backend dask needs --scheduler ADDRESS (a running dask scheduler, e.g. "
                             "tcp://host:8786) or --scheduler local:N") from None
    n = parse_local(scheduler) if isinstance(scheduler, str) else None
    cluster = None
    if n is not None:
        # dashboard on a free port: another user's cluster may hold the default 8787
        # its workers' warnings on the tasks a stopped sweep cancels are noise: errors only
        with _ctrl_c_left_to_the_client():
            cluster = distributed.LocalCluster(n_workers=n, threads_per_worker=1, processes=True,
                                               dashboard_address=":0", silence_logs=logging.ERROR)
        address, security = cluster, None
    elif isinstance(scheduler, str):
        address, security = scheduler, None
        _reach(address)
    else:  # the caller's Client
        address, security = scheduler.scheduler.address, scheduler.security
    try:
        client = _client(distributed, address, security, scheduler)
        try:
            yield client
        finally:
            client.close()
    finally:
        if cluster is not None:
            cluster.close()


def execute(tasks: Sequence[Task], backend: str = "loky", n_jobs: int | None = None,
            scheduler: Any = None) -> Iterator[tuple[int, dict, float, str]]:
    """Run ``tasks`` on ``backend`` and yield :func:`run_task`'s output of each as it finishes.

    ``serial`` runs them here one by one, ``threads`` on a thread pool of this process;
    ``loky`` and ``dask`` through one :class:`joblib.Parallel` (``return_as=
    "generator_unordered"``) under ``joblib.parallel_config(backend=...)``
    (:data:`JOBLIB_BACKENDS`), the dask one on the client of :func:`dask_client`. Closing the
    generator early (an exception in a unit, a KeyboardInterrupt) cancels the tasks not yet
    started.
    """
    if backend not in BACKENDS:
        raise InputError(f"--backend must be one of {', '.join(BACKENDS[:3])}. Got {backend!r} instead.")
    if not tasks:
        return
    if backend == "serial":
        for task in tasks:
            yield run_task(*task)
    elif backend == "threads":
        yield from _threads(tasks, resolve_n_jobs(n_jobs, len(tasks)))
    elif backend == "dask":
        with dask_client(scheduler) as client:
            yield from _joblib(tasks, "dask", None, client=client, wait_for_workers_timeout=WAIT_FOR_WORKERS)
    else:
        yield from _joblib(tasks, JOBLIB_BACKENDS[backend], resolve_n_jobs(n_jobs, len(tasks)))


def _threads(tasks: Sequence[Task], n: int):
    """The tasks on ``n`` threads of this process, every one submitted at once, as they finish."""
    from concurrent.futures import ThreadPoolExecutor, as_completed

    pool = ThreadPoolExecutor(max_workers=n, thread_name_prefix="mothfit-sweep")
    try:
        futures = [pool.submit(run_task, *task) for task in tasks]
        for future in as_completed(futures):
            yield future.result()
    finally:
        pool.shutdown(wait=True, cancel_futures=True)


def _joblib(tasks: Sequence[Task], backend: str, n_jobs: int | None, **backend_params):
    """The tasks through one ``joblib.Parallel`` on joblib's ``backend``, as they finish."""
    import joblib

    version = tuple(int(p) for p in joblib.__version__.split(".")[:2] if p.isdigit())
    order = "generator_unordered" if version >= (1, 4) else "generator"
    try:
        # the config is read when the call starts: leave it before the first yield, so that
        # it does not reach the caller's code between two results
        with joblib.parallel_config(backend=backend, n_jobs=n_jobs, **backend_params):
            par = joblib.Parallel(return_as=order, pre_dispatch=PRE_DISPATCH)
            gen = par(joblib.delayed(run_task)(*task) for task in tasks)
    except TimeoutError:
        if backend != "dask":
            raise
        raise InputError(f"--backend dask: no dask worker joined the scheduler within {WAIT_FOR_WORKERS} s "
                         "(start them with: dask worker ADDRESS)") from None
    try:
        for out in gen:  # not ``yield from``: that would close gen before the filter below
            yield out
    finally:
        with warnings.catch_warnings():  # closed on purpose: joblib's note on the cancelled tasks is noise
            warnings.filterwarnings("ignore", message=r".*(tasks which were still being processed|"
                                    r"been successfully executed)", category=UserWarning)
            gen.close()
