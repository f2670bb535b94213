"""Options and checks the command lines share: ranges, counts, bounds, where sweeps run.

* :func:`parse_range` (``--n 2:20``), :func:`count` (an int >= 1 given as text),
  :func:`bound` (a number > 0 or ``none``);
* :func:`backend_options` / :func:`backend_config`: ``--backend``, ``--scheduler`` (and
  ``--resume``, ``--n-jobs``) of :mod:`mothfit.sweep.options`, with each command's default;
* :func:`refuse_held_sweep`: an output folder holding a sweep is refused without
  ``--resume`` before any data is read (the store would refuse it only after);
  :func:`fresh_store`: for the commands that replace their outputs (refine, path), the
  store of an earlier run is replaced too unless ``--resume``;
* :func:`warnings_as_lines`: warnings of the library as ``command: ...`` lines on stderr.
"""

from __future__ import annotations

import warnings
from contextlib import contextmanager
from pathlib import Path
from typing import Callable, Iterator


from ..core.errors import InputError
from ..sweep import SweepConfig, add_backend_options, sweep_config
from ..sweep.store import MANIFEST, RESULTS, read_results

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


def refuse_held_sweep(folder: str | Path, resume: bool, option: str = "--out") -> None:
    """Refuse a folder whose store holds finished units, unless ``resume``.

    The store (:class:`mothfit.sweep.SweepStore`) refuses it too, with the same words, but
    only once the sweep starts; a command calls this first, before it reads any data.
    """
    folder = Path(folder)
    if resume or not (folder / MANIFEST).is_file():
        return
    done, _, _ = read_results(folder / RESULTS)
    if done:
        raise InputError(f"{option} {folder} already holds a sweep ({len(done)} units done); pass --resume "
                         "to continue it, or choose another folder")


def fresh_store(folder: str | Path, resume: bool, log: Callable[[str], None], what: str = "units") -> None:
    """Without ``resume``, remove the store of an earlier run from ``folder`` (saying so if it
    held finished units): the command starts over, as it replaces its other outputs."""
    folder = Path(folder)
    if resume:
        return
    done, _, _ = read_results(folder / RESULTS)
    if done:
        log(f"{folder} held {len(done)} finished {what} of an earlier run; starting over (--resume continues one)")
    for name in (RESULTS, MANIFEST):
        (folder / name).unlink(missing_ok=True)


@contextmanager
def warnings_as_lines(log: Callable[[str], None]) -> Iterator[None]:
    """Every warning inside as one ``log`` line (diverged runs, the moth policy kept)."""
    with warnings.catch_warnings():
        warnings.simplefilter("always")
        warnings.showwarning = lambda message, *a, **k: log(str(message))
        yield
