"""Options and checks the command lines share: counts, seeds, where sweeps run.

* :func:`count` (an int >= 1 given as text); :func:`root_seed` (``--seed``: an int >= 0);
* :func:`backend_options` / :func:`backend_config`: ``--backend``, ``--scheduler`` (and
  ``--resume``, ``--n-jobs``) of :mod:`mothfit.sweep.options`, with each command's default;
* :func:`refuse_held_sweep` and :func:`fresh_store` (of :mod:`mothfit.sweep.store`): an output
  folder holding a sweep refused without ``--resume`` before any data is read; the store of
  an earlier run replaced by a command that replaces its outputs.

Warnings of the library are shown as ``mothfit.X: warning: ...`` lines by
:func:`mothfit.core.errors.run_cli`, for every command.

The options of one library step live with it: ``--fence`` and the optimizer's in
:mod:`mothfit.refine.options`, ``--n`` ranges in :mod:`mothfit.forests.units`, the grid's in
:mod:`mothfit.mdp.grid`, the cache's in :mod:`mothfit.data.cache`, ``--max-memory`` in
:mod:`mothfit.core.memory`.
"""

from __future__ import annotations

from ..core.errors import InputError
from ..sweep import SweepConfig, add_backend_options, sweep_config
from ..sweep.store import fresh_store, refuse_held_sweep

__all__ = ["count", "root_seed", "backend_options", "backend_config", "refuse_held_sweep", "fresh_store"]


def count(name: str, text) -> int:
    """``text`` as an int >= 1, or a one-line error naming ``--name``."""
    try:
        v = int(str(text))
    except ValueError:
        v = 0
    if v < 1:
        raise InputError(f"--{name} must be an int >= 1. Got {text!r} instead.")
    return v


def root_seed(value) -> int:
    """``--seed`` as an int >= 0 (what numpy seeds with), or a one-line error.

    Every command line that takes ``--seed`` checks it here, before any data is read.
    """
    if isinstance(value, bool) or not isinstance(value, int) or value < 0:
        raise InputError(f"--seed must be an int >= 0 (numpy's seeds). Got {value!r} instead.")
    return value




def backend_options(parser, default: str = "loky", what: str | None = None, resume: bool = True,
                    n_jobs: bool = False) -> None:
    """``--backend``, ``--scheduler`` (``--resume``, ``--n-jobs``) with the command's default."""
    add_backend_options(parser, resume=resume, n_jobs=n_jobs, default=default, default_help=what)


def backend_config(args, default: str = "loky") -> SweepConfig:
    """The parsed backend options (the extra checked for ``--backend dask``), before any work;
    ``$MOTHFIT_LU`` checked too (a value outside auto|superlu|pardiso, or pardiso without
    its extra, is refused now rather than at the first stationary solve)."""
    from ..evaluate.stationary import lu_backend

    lu_backend(0)
    return sweep_config(args, default=default)


