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

import numpy as np

from .._io import InputError
from ..sweep import SweepConfig, add_backend_options, sweep_config
from ..sweep.store import MANIFEST, RESULTS, read_results

__all__ = ["parse_range", "count", "bound", "backend_options", "backend_config", "refuse_held_sweep",
           "fresh_store", "warnings_as_lines"]


def parse_range(text: str, option: str, allow_none: bool = False) -> list[int]:
    """``lo:hi`` (both included), ``n`` or ``a,b,c`` as a sorted list of ints >= 1; ``none`` -> [].

    Raises
    ------
    InputError
        One line naming ``option``.
    """
    text = str(text).strip()
    if allow_none and text.lower() == "none":
        return []
    try:
        if ":" in text:
            lo, hi = (int(v) for v in text.split(":"))
            values = list(range(lo, hi + 1))
        else:
            values = sorted({int(v) for v in text.split(",")})
    except ValueError:
        values = []
    if not values or min(values) < 1:
        none = ", or none" if allow_none else ""
        raise InputError(f"{option} takes LO:HI, N or N1,N2,... of ints >= 1{none}. Got {text!r} instead.")
    return values


def count(name: str, text) -> int:
    """``text`` as an int >= 1, or a one-line error naming ``--name``."""
    try:
        v = int(str(text))
    except ValueError:
        v = 0
    if v < 1:
        raise InputError(f"--{name} must be an int >= 1. Got {text!r} instead.")
    return v


def fence_options(p, prefix: str = "") -> None:
    """``--fence barrier|hold|reject|none``, ``--max-condition K``, ``--barrier-mu0 MU``,
    ``--newton-switch F|none``, ``--restart-tol F|none`` and ``--hold-margin M`` of the exact
    optimizer."""
    from ..held_fence import HOLD_MARGIN
    from ..optimize import BARRIER_MU0, BARRIER_MU_MIN, FENCES, MAX_CONDITION, NEWTON_SWITCH, RESTART_TOL

    p.add_argument("--fence", choices=(*FENCES, "none"), default=None,
                   help=f"{prefix}how the exact optimizer keeps the chain's conditioning below "
                        f"--max-condition: hold (default; the barrier's first stage, then SQP steps "
                        f"holding it --hold-margin inside, KKT certificate), barrier (a log barrier, KKT "
                        f"certificate), reject (points beyond it rejected) or none (every J trusted)")
    p.add_argument("--max-condition", default=None, metavar="K",
                   help=f"{prefix}the fence on the reduced chain's conditioning (default {MAX_CONDITION:.0e})")
    p.add_argument("--barrier-mu0", default=None, metavar="MU",
                   help=f"{prefix}the barrier's first weight, divided by 10 each stage down to "
                        f"{BARRIER_MU_MIN:.0e} (default {BARRIER_MU0:.0e})")
    p.add_argument("--newton-switch", default=None, metavar="F|none",
                   help=f"{prefix}L-BFGS-B hands over to projected Newton steps when an iteration gains "
                        f"less than F (relative, e.g. {NEWTON_SWITCH:.0e}); none (default): L-BFGS-B alone")
    p.add_argument("--restart-tol", default=None, metavar="F|none",
                   help=f"{prefix}L-BFGS-B starts again with an empty memory when an iteration gains less than "
                        f"F (relative; default {RESTART_TOL:.0e}) or its line search fails; none: "
                        f"one run per barrier stage")
    p.add_argument("--hold-margin", default=None, metavar="M",
                   help=f"{prefix}with --fence hold: the fence is held at log(--max-condition) - M "
                        f"(default {HOLD_MARGIN:g})")


def fence_config(fence: str | None, max_condition, barrier_mu0=None, newton_switch=None, restart_tol=None,
                 hold_margin=None) -> dict:
    """``OptimizeConfig`` fields from ``--fence`` / ``--max-condition`` / ``--barrier-mu0`` /
    ``--newton-switch`` / ``--restart-tol`` / ``--hold-margin`` (one-line errors)."""
    gains = {name: _number_or_none(text, name.replace("_", "-"), lambda v: 0 < v < 1, "a number in (0, 1)")
             for name, text in (("newton_switch", newton_switch), ("restart_tol", restart_tol)) if text is not None}
    extra = {}
    if hold_margin is not None:
        if fence not in (None, "hold"):
            raise InputError(f"--hold-margin has no effect with --fence {fence}")
        try:
            m = float(hold_margin)
        except ValueError:
            m = float("nan")
        if not (np.isfinite(m) and m > 0):
            raise InputError(f"--hold-margin must be a number > 0. Got {hold_margin!r} instead.")
        extra["hold_margin"] = m
    return {**_fence_fields(fence, max_condition, barrier_mu0), **gains, **extra}


def _number_or_none(text: str, option: str, valid, expected: str) -> float | None:
    """``--option``: a number for which ``valid`` holds, or None for ``none`` (one-line error)."""
    if str(text).strip().lower() == "none":
        return None
    try:
        v = float(text)
    except ValueError:
        v = float("nan")
    if not valid(v):
        raise InputError(f"--{option} must be {expected} or 'none'. Got {text!r} instead.")
    return v


def _fence_fields(fence: str | None, max_condition, barrier_mu0) -> dict:
    from ..optimize import BARRIER_MU_MIN, DEFAULT_FENCE, MAX_CONDITION

    fence = DEFAULT_FENCE if fence is None else fence
    if fence not in ("barrier", "hold") and barrier_mu0 is not None:
        raise InputError(f"--barrier-mu0 has no effect with --fence {fence}")
    if fence == "none":
        if max_condition is not None:
            raise InputError("--max-condition has no effect with --fence none")
        return {"max_condition": None}
    extra = {}
    if barrier_mu0 is not None:
        try:
            mu0 = float(barrier_mu0)
        except ValueError:
            mu0 = float("nan")
        if not (np.isfinite(mu0) and mu0 >= BARRIER_MU_MIN):
            raise InputError(f"--barrier-mu0 must be a number >= {BARRIER_MU_MIN:g}. Got {barrier_mu0!r} instead.")
        extra["barrier_mu0"] = mu0
    try:
        k = MAX_CONDITION if max_condition is None else float(max_condition)
    except ValueError:
        k = float("nan")
    if not (np.isfinite(k) and k > 1):
        raise InputError(f"--max-condition must be a number > 1. Got {max_condition!r} instead.")
    return {"fence": fence, "max_condition": k, **extra}


def bound(text: str) -> float | None:
    """``--bound``: a number > 0, or None for ``none``."""
    return _number_or_none(text, "bound", lambda v: np.isfinite(v) and v > 0, "a number > 0")


def backend_options(parser, default: str = "loky", what: str | None = None, resume: bool = True,
                    n_jobs: bool = False) -> None:
    """``--backend``, ``--scheduler`` (``--resume``, ``--n-jobs``) with the command's default."""
    add_backend_options(parser, resume=resume, n_jobs=n_jobs, default=default, default_help=what)


def backend_config(args, default: str = "loky") -> SweepConfig:
    """The parsed backend options (the extra checked for ``--backend dask``), before any work;
    ``$MOTHFIT_LU`` checked too (a value outside auto|superlu|pardiso, or pardiso without
    its extra, is refused now rather than at the first stationary solve)."""
    from ..stationary import lu_backend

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
