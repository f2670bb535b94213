"""The sweep runner: units in, one results row per unit out, wherever the units ran.

:func:`run_sweep` derives each unit's seed from the root seed and the unit, sends the units
that are not finished yet to a backend (:mod:`mothfit.sweep.backends`), appends each result
to the output folder's store as it arrives (:mod:`mothfit.sweep.store`), reports progress on
stderr, and returns the table in the order of the units. :func:`read_sweep` reads the table
of a store without running anything (the figures draw from it).
"""

from __future__ import annotations

import json
import sys
import time
from contextlib import ExitStack
from pathlib import Path
from typing import Any, Callable, Iterable, Mapping, Sequence

import numpy as np
import pandas as pd

from ..core.errors import InputError
from .backends import BACKENDS, dask_client, execute, import_distributed
from .store import MANIFEST, RESULTS, SweepStore, manifest_of, read_results
from .units import canonical, check_root_seed, plain, spawn_key, unit_params

__all__ = ["run_sweep", "check_sweep", "read_sweep", "sweep_table", "PROGRESS_EVERY"]

#: Seconds between two progress lines.
PROGRESS_EVERY = 5.0


def _duration(seconds: float) -> str:
    if seconds < 60:
        return f"{seconds:.1f} s"
    minutes, s = divmod(int(round(seconds)), 60)
    if minutes < 60:
        return f"{minutes} min {s:02d} s"
    hours, minutes = divmod(minutes, 60)
    return f"{hours} h {minutes:02d} min"


class _Progress:
    """``sweep NAME: 12/40 units, 3.1 s/unit, eta 1 min 27 s`` on stderr, every few seconds."""

    def __init__(self, name: str, total: int, resumed: int, on: bool, every: float = PROGRESS_EVERY):
        self.name, self.total, self.resumed, self.on, self.every = name, total, resumed, on, every
        self.done = resumed
        self.t0 = self.last = time.perf_counter()
        self.first: float | None = None  # when the first unit came back (after the workers' start)

    def say(self, text: str) -> None:
        if self.on:
            print(f"sweep {self.name}: {text}", file=sys.stderr, flush=True)

    def tick(self) -> None:
        self.done += 1
        now = time.perf_counter()
        ran = self.done - self.resumed
        if self.first is None:
            self.first = now
        if now - self.last >= self.every and self.done < self.total:
            self.last = now
            per = (now - self.t0) / ran
            # the rate since the first result leaves out the workers' start
            rate = (now - self.first) / (ran - 1) if ran > 1 and now > self.first else per
            self.say(f"{self.done}/{self.total} units, {per:.3g} s/unit, "
                     f"eta {_duration(rate * (self.total - self.done))}")

    def end(self) -> None:
        ran = self.done - self.resumed
        elapsed = time.perf_counter() - self.t0
        per = f", {elapsed / ran:.3g} s/unit" if ran else ""
        again = f" ({self.resumed} from the store)" if self.resumed else ""
        self.say(f"{self.done}/{self.total} units done{again} in {_duration(elapsed)}{per}")


def _seed_key_name(seed_key) -> str:
    if callable(seed_key):
        return f"callable:{getattr(seed_key, '__module__', '?')}.{getattr(seed_key, '__qualname__', '?')}"
    return str(seed_key)


def _check_units(units: Sequence[Any]) -> tuple[list[dict], list[str]]:
    params = [unit_params(u) for u in units]
    if params:
        names = list(params[0])
        for i, p in enumerate(params):
            if set(p) != set(names):
                raise ValueError(f"the units of a sweep share their parameter names: unit 0 has {names}, "
                                 f"unit {i} has {list(p)}")
    keys = [canonical(p) for p in params]
    seen: dict[str, int] = {}
    for i, k in enumerate(keys):
        if k in seen:
            raise InputError(f"the units {seen[k]} and {i} of the sweep are the same ({k}); give each unit once")
        seen[k] = i
    return params, keys


def sweep_table(params: Sequence[Mapping[str, Any]], results: Sequence[Mapping[str, Any]]) -> pd.DataFrame:
    """One row per unit: its parameters (the key columns), then its results."""
    rows = []
    names = list(params[0]) if params else []
    for p, r in zip(params, results):
        clash = set(p) & set(r)
        if clash:
            raise ValueError(f"a sweep unit's result names its parameters {sorted(clash)}; rename them")
        rows.append({**p, **r})
    if not rows:
        return pd.DataFrame(columns=names)
    return pd.DataFrame(rows)


def run_sweep(fn: Callable[..., Any], units: Iterable[Any], *, seed: int, params: Mapping[str, Any] | None = None,
              name: str | None = None, backend: str = "loky", n_jobs: int | None = None, scheduler: Any = None,
              store: str | Path | SweepStore | None = None, resume: bool = False, progress: bool = True,
              seed_key: str | Callable[[Any], Sequence[int]] = "params") -> pd.DataFrame:
    """Run ``fn`` on every unit and return one row per unit, in the order of ``units``.

    Parameters
    ----------
    fn : callable
        ``fn(unit, seed, **params) -> dict`` (or a pandas Series or one-row DataFrame) of plain
        numbers; ``seed`` is the unit's :class:`numpy.random.SeedSequence` (draw with
        ``np.random.default_rng(seed)``). A module-level function, importable where the units
        run (loky and dask pickle it by reference). Heavy data it needs comes from
        :func:`~mothfit.sweep.worker_cache`, not from the unit.
    units : iterable of dataclass, named tuple or dict
        Small records of plain parameters, each unit once; they share their parameter names.
    seed : int
        The root seed: unit ``u`` gets ``SeedSequence(seed, spawn_key=...)`` (see ``seed_key``),
        so its result does not depend on the backend, the workers or the order of the units.
    params : mapping, optional
        Plain parameters common to every unit, passed to ``fn`` as keyword arguments and
        recorded in the store's manifest (a resumed sweep must have the same).
    name : str, optional
        The sweep's name in the manifest and the progress lines (default ``fn``'s module and name).
    backend : {"loky", "threads", "dask", "serial"}
    n_jobs : int, optional
        Workers of loky and threads (default every core).
    scheduler : str or distributed.Client, optional
        For ``dask``: ``tcp://host:8786``, ``"local:N"``, a client (default the current one).
    store : path or SweepStore, optional
        The output folder: each finished unit is appended to ``DIR/sweep.jsonl`` at once.
    resume : bool
        Skip the units the store holds; refused if the name, seed, ``params`` or units differ.
        Without it, a store holding finished units is refused.
    progress : bool
        Progress lines on stderr.
    seed_key : {"params", "index"} or callable
        What a unit's ``spawn_key`` derives from: a hash of its parameters (default), its
        position (``(i,)``), or ``seed_key(unit)`` (ints >= 0); see :func:`~mothfit.sweep.spawn_key`.

    Returns
    -------
    DataFrame
        One row per unit: its parameters, then the names ``fn`` returned.

    Raises
    ------
    InputError
        From the store's checks (one line), a bad ``seed``, ``backend`` or ``scheduler``, or
        the ``distributed`` extra missing for ``backend="dask"``.

    Notes
    -----
    A unit raising stops the sweep: the units finished before it stay in the store, the
    exception (naming the unit, Python >= 3.11) propagates, and ``resume=True`` continues.
    The dask scheduler is reached before the store is opened, and a sweep failing before its
    first unit is stored leaves no store behind (:meth:`SweepStore.close
    <mothfit.sweep.SweepStore.close>`).
    Results are equal bit for bit across backends as long as ``fn`` depends only on its unit,
    seed and parameters (BLAS reductions with another number of threads can differ in the
    last bits; joblib's loky limits each worker's BLAS threads).
    """
    root = check_root_seed(seed)
    if backend not in BACKENDS:
        raise InputError(f"--backend must be one of {', '.join(BACKENDS[:3])}. Got {backend!r} instead.")
    if backend == "dask":
        import_distributed()  # the extra's error before the output folder is touched
    units = list(units)
    unit_dicts, keys = _check_units(units)
    common = dict(params or {})
    plain(common, where="the sweep's params")
    name = name or f"{getattr(fn, '__module__', '?')}.{getattr(fn, '__qualname__', repr(fn))}"
    seeds = [np.random.SeedSequence(root, spawn_key=spawn_key(u, i, seed_key)) for i, u in enumerate(units)]

    sweep_store = None if store is None else (store if isinstance(store, SweepStore) else SweepStore(store))
    with ExitStack() as stack:
        # the scheduler first (a local:N cluster started): one that cannot be reached costs one
        # line, and leaves no store; the units then go through a client of their own on it
        if backend == "dask" and units:
            scheduler = stack.enter_context(dask_client(scheduler))
        done: dict[str, dict] = {}
        if sweep_store is not None:
            manifest = manifest_of(name, common, root, _seed_key_name(seed_key), unit_dicts)
            done = sweep_store.open(manifest, resume)
        try:
            results: dict[str, dict] = dict(done)
            pending = [i for i, k in enumerate(keys) if k not in results]
            bar = _Progress(name, len(units), len(units) - len(pending), progress)
            if pending:
                bar.say(f"{len(pending)} of {len(units)} units to run on {backend}"
                        + (f" ({len(units) - len(pending)} done in {sweep_store.folder})" if results else ""))
            tasks = [(fn, units[i], i, seeds[i], common) for i in pending]
            for index, result, seconds, worker in execute(tasks, backend=backend, n_jobs=n_jobs, scheduler=scheduler):
                results[keys[index]] = result
                if sweep_store is not None:
                    sweep_store.append(keys[index], result, seconds, worker)
                bar.tick()
            bar.end()
        except BaseException:
            if sweep_store is not None:
                sweep_store.close(discard=True)  # nothing stored yet: no store left behind
            raise
        finally:
            if sweep_store is not None:
                sweep_store.close()
    return sweep_table(unit_dicts, [results[k] for k in keys])


def check_sweep(units: Iterable[Any], *, seed: int, store: str | Path, name: str, params: Mapping | None = None,
                resume: bool = False, seed_key: str | Callable[[Any], Sequence[int]] = "params") -> None:
    """Refuse now what :func:`run_sweep` with these arguments would refuse at its start.

    A command calls it before its heavy work (building tables, loading data): a folder
    holding a sweep without ``resume``, or a resumed sweep with other parameters, costs one
    line and nothing else. Nothing is written.

    Raises
    ------
    InputError
        As :meth:`SweepStore.open <mothfit.sweep.SweepStore.open>`.
    """
    unit_dicts, _ = _check_units(list(units))
    common = dict(params or {})
    manifest = manifest_of(name, common, check_root_seed(seed), _seed_key_name(seed_key), unit_dicts)
    (store if isinstance(store, SweepStore) else SweepStore(store)).check(manifest, resume)


def read_sweep(folder: str | Path, complete: bool = True) -> pd.DataFrame:
    """The table of the sweep stored in ``folder``, in the order of its manifest's units.

    Parameters
    ----------
    folder : path
        An output folder of :func:`run_sweep` (``sweep.json`` and ``sweep.jsonl``).
    complete : bool
        Refuse a sweep with unfinished units (default); otherwise return the finished ones.

    Returns
    -------
    DataFrame
        As :func:`run_sweep` returned it, except that tuple parameters read back as lists.

    Raises
    ------
    InputError
        No manifest; units not finished (with ``complete``).
    """
    folder = Path(folder)
    try:
        manifest = json.loads((folder / MANIFEST).read_text())
    except FileNotFoundError:
        raise InputError(f"{folder}: no {MANIFEST} (not the output folder of a sweep)") from None
    except ValueError:
        raise InputError(f"{folder / MANIFEST}: not a sweep manifest") from None
    done, _, _ = read_results(folder / RESULTS)
    units = manifest.get("units", [])
    have = [u for u in units if canonical(u) in done]
    if complete and len(have) < len(units):
        raise InputError(f"{folder}: {len(have)} of {len(units)} units finished; run the sweep again "
                         "with --resume to finish it")
    return sweep_table(have, [done[canonical(u)] for u in have])
