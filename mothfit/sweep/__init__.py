"""Sweeps of independent units through one runner: any backend, same results, resumable.

A study is a sweep of independent units (actor-critic runs, bootstrap replicates, CV folds,
lambdas, forests, reward parameters, seeds). Each unit is a small record of plain
parameters; a function of one unit and its seed returns one row of plain numbers::

    from dataclasses import dataclass
    from mothfit.sweep import run_sweep, worker_cache

    @dataclass(frozen=True)
    class Unit:
        n: int
        theta: tuple[float, ...]

    def evaluate(unit, seed):
        table = worker_cache(("table", unit.n), lambda: build_table(unit.n))  # once per worker
        rng = np.random.default_rng(seed)
        return {"reward": ...}

    table = run_sweep(evaluate, [Unit(n, theta) for n in range(2, 21)], seed=0,
                      backend="loky", store="out/fig8", resume=True)

Modules: :mod:`~mothfit.sweep.units` (parameters, keys, seeds, pickled size),
:mod:`~mothfit.sweep.worker` (the per-process memo of heavy data),
:mod:`~mothfit.sweep.store` (the resumable results store),
:mod:`~mothfit.sweep.backends` (serial and threads in this process; loky and dask through
one ``joblib.Parallel`` under ``joblib.parallel_config``),
:mod:`~mothfit.sweep.shared` (big arrays all units read: joblib's memory-mapping on loky, a
recipe or ``.npy`` files on dask),
:mod:`~mothfit.sweep.options` (``--backend``, ``--scheduler``, ``--resume``),
:mod:`~mothfit.sweep.runner` (:func:`run_sweep`, :func:`read_sweep`).
See ``docs/cluster.md`` for running a sweep on a Dask cluster.
"""

from .backends import BACKENDS, EXTRA_HINT, import_distributed
from .options import SweepConfig, add_backend_options, sweep_config
from .runner import check_sweep, read_sweep, run_sweep
from .store import SweepStore
from .units import spawn_key, unit_key, unit_nbytes, unit_params, unit_seed
from .worker import clear_worker_cache, worker_build, worker_cache, worker_cache_info

__all__ = [
    "run_sweep", "check_sweep", "read_sweep", "SweepConfig", "add_backend_options", "sweep_config", "SweepStore",
    "BACKENDS", "EXTRA_HINT", "import_distributed", "unit_key", "unit_params", "unit_seed", "spawn_key",
    "unit_nbytes", "worker_cache", "worker_build", "clear_worker_cache", "worker_cache_info",
]
