"""Big arrays every unit of a sweep reads (a design matrix): handed over once per worker.

A unit ships a few numbers; the arrays all units share (the design ``F`` of a fit, its
labels) reach the unit function through a *source* that :func:`share` makes and
:func:`load_shared` reads where the unit runs:

* ``serial``, ``threads`` and ``loky``: the arrays themselves (``("arrays", {...})``). In this
  process nothing is copied; to loky's worker processes joblib's memory-mapping hands them
  over: each array over ``max_nbytes`` (1 MB) is dumped once per sweep (one
  ``joblib.Parallel`` call) to a temporary file, in ``/dev/shm`` when it has room, and every
  task carries a reference that the worker maps read-only; smaller arrays are pickled with
  each task. joblib removes the files after the sweep;
* ``dask`` with a recipe (``{"builder": "module:function", "args": {...}}``): each worker
  builds the arrays itself (:func:`mothfit.sweep.worker.call_recipe`, once per process), e.g.
  from a data folder at the same path on every machine, and checks them against the
  client's (:func:`digest`);
* ``dask`` without a recipe (workers that see the client's disk, e.g. a LocalCluster): the
  arrays are saved once to ``.npy`` files in a temporary folder that each worker maps
  read-only (``numpy.load(mmap_mode="r")``), once per process; the folder is removed after
  the sweep. joblib's dask backend would pickle arrays riding in the unit function into
  every task (``docs/benchmarks.md``, section ``sweep-joblib``).

The source rides in the unit function (``functools.partial(fn, source=...)``), not in the
sweep's parameters: :func:`digest` names the arrays in the manifest instead, so that a
resumed sweep is checked against the same data.
"""

from __future__ import annotations

import hashlib
import shutil
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Any, Iterator, Mapping

import numpy as np

from ..core.errors import InputError
from .backends import resolve_n_jobs
from .worker import call_recipe, worker_cache

__all__ = ["share", "load_shared", "digest", "in_process"]


def in_process(backend: str, n_jobs: int | None, n_units: int) -> bool:
    """Whether the units of a sweep run in the caller's process."""
    return backend in ("serial", "threads") or (backend == "loky" and resolve_n_jobs(n_jobs, max(n_units, 1)) == 1)


def digest(arrays: Mapping[str, np.ndarray]) -> str:
    """BLAKE2b (16 bytes, hex) of the arrays' names, dtypes, shapes and bytes."""
    h = hashlib.blake2b(digest_size=16)
    for name in sorted(arrays):
        a = np.ascontiguousarray(arrays[name])
        h.update(f"{name}:{a.dtype.str}:{a.shape};".encode())
        h.update(memoryview(a).cast("B"))
    return h.hexdigest()


@contextmanager
def share(arrays: Mapping[str, np.ndarray], *, backend: str, n_jobs: int | None = None, n_units: int = 1,
          recipe: Mapping[str, Any] | None = None) -> Iterator[tuple]:
    """The source of ``arrays`` for the units of one sweep (see the module's docstring).

    Parameters
    ----------
    arrays : mapping of str to ndarray
    backend, n_jobs, n_units
        Where the sweep's units run (as given to :func:`~mothfit.sweep.run_sweep`); only the
        backend chooses the source (on loky joblib decides what to map).
    recipe : mapping, optional
        For ``dask``: how a worker builds the same arrays (a dict of them) itself.
    """
    if backend != "dask":
        yield ("arrays", dict(arrays))
        return
    if recipe is not None:
        yield ("recipe", dict(recipe), digest(arrays))
        return
    folder = Path(tempfile.mkdtemp(prefix="mothfit-shared-"))
    try:
        for name, a in arrays.items():
            np.save(folder / f"{name}.npy", np.ascontiguousarray(a))
        yield ("files", str(folder), digest(arrays), tuple(arrays))
    finally:
        shutil.rmtree(folder, ignore_errors=True)


def load_shared(source: tuple) -> dict[str, np.ndarray]:
    """The arrays of a :func:`share` source, where the unit runs (mapped or built once per process)."""
    kind = source[0]
    if kind == "arrays":
        return source[1]
    if kind == "recipe":
        _, recipe, key = source

        def build():
            arrays = call_recipe(recipe)
            if digest(arrays) != key:
                raise InputError(f"the arrays {recipe['builder']} built on this worker differ from the client's: give "
                                 "every worker the same data at the same path, and the same mothfit")
            return arrays

        return worker_cache(("shared", key), build)
    if kind == "files":
        _, folder, key, names = source
        return worker_cache(("shared", key), lambda: {n: np.load(Path(folder) / f"{n}.npy", mmap_mode="r")
                                                      for n in names})
    raise ValueError(f"unknown shared source {kind!r}")
