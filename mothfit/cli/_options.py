"""Options and checks the command lines share: counts, where sweeps run, warnings as lines.

* :func:`count` (an int >= 1 given as text);
* :func:`backend_options` / :func:`backend_config`: ``--backend``, ``--scheduler`` (and
  ``--resume``, ``--n-jobs``) of :mod:`mothfit.sweep.options`, with each command's default;
* :func:`refuse_held_sweep` and :func:`fresh_store` (of :mod:`mothfit.sweep.store`): an output
  folder holding a sweep refused without ``--resume`` before any data is read; the store of
  an earlier run replaced by a command that replaces its outputs;
* :func:`warnings_as_lines`: warnings of the library as ``command: ...`` lines on stderr.

The options of one library step live with it: ``--fence`` and the optimizer's in
:mod:`mothfit.refine.options`, ``--n`` ranges in :mod:`mothfit.forests.units`, the grid's in
:mod:`mothfit.mdp.grid`, the cache's in :mod:`mothfit.data.cache`, ``--max-memory`` in
:mod:`mothfit.core.memory`.
"""

from __future__ import annotations

import warnings
from contextlib import contextmanager
from typing import Callable, Iterator

from ..core.errors import InputError
from ..sweep import SweepConfig, add_backend_options, sweep_config
from ..sweep.store import fresh_store, refuse_held_sweep

__all__ = ["count", "backend_options", "backend_config", "refuse_held_sweep", "fresh_store",
           "warnings_as_lines"]


def count(name: str, text) -> int:
    """``text`` as an int >= 1, or a one-line error naming ``--name``."""
    try:
        v = int(str(text))
    except ValueError:
        v = 0
    if v < 1:
        raise InputError(f"--{name} must be an int >= 1. Got {text!r} instead.")
    return v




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




@contextmanager
def warnings_as_lines(log: Callable[[str], None]) -> Iterator[None]:
    """Every warning inside as one ``log`` line (diverged runs, the moth policy kept)."""
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = lambda message, *a, **k: log(str(message))
        yield
