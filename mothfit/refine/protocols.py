"""Which run of many the actor-critic keeps: the paper's protocol and the published code's.

A single run of Algorithm 1 is noisy (and, in the published variant, a random search), so
both publications select among many runs (``reference-conventions.md`` section 8):

* ``"paper"``: 1000 runs; the 10 with the highest final average-reward estimate are
  evaluated exactly (Eq. 11) and the best of them is kept;
* ``"code"``: the published step-4 script's 20 runs; the run with the largest final
  estimate is kept, and no evaluation enters the choice.

:func:`select_runs` applies a protocol to runs already made (:func:`mothfit.refine.actor_critic.run_many`
with :attr:`Protocol.runs` runs); the evaluation is a callable ``theta -> float`` (e.g. the
exact value of ``mothfit.evaluate.evaluation.evaluate_policy``), so this module needs no forest.  Runs
whose final estimate or theta is not finite have diverged: they are never selected and are
counted.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..core.errors import InputError
from .actor_critic import RunResult

__all__ = ["Protocol", "PROTOCOLS", "Selection", "diverged_runs", "search_counts", "select_runs"]


@dataclass(frozen=True)
class Protocol:
    """How many runs are made, how many of the highest final estimates are kept, and
    whether those are evaluated to choose among them."""

    name: str
    runs: int
    top: int
    evaluate: bool
    description: str

    def to_dict(self) -> dict:
        return {"name": self.name, "runs": self.runs, "top": self.top, "evaluate": self.evaluate}


#: The two protocols, by name.
PROTOCOLS: dict[str, Protocol] = {
    "paper": Protocol("paper", 1000, 10, True,
                      "1000 runs; the 10 highest final estimates evaluated exactly; the best kept"),
    "code": Protocol("code", 20, 1, False,
                     "20 runs; the largest final estimate kept; no evaluation in the choice"),
}


def search_counts(runs: int | None, top: int | None, default_runs: int, default_top: int) -> tuple[int, int]:
    """The runs of a search and the top final estimates it keeps: the values given, else the defaults.

    A default never conflicts with a value given: without ``top`` it is ``default_top`` or
    the runs, whichever is fewer (``--runs 8`` keeps the top 8 of 8); a ``top`` given above
    the runs is refused, naming both options.

    Parameters
    ----------
    runs, top : int or None
        ``--runs`` and ``--top`` as given (None: not given).
    default_runs, default_top : int
        The command's defaults (a protocol's, e.g. :data:`PROTOCOLS` ``["paper"]``).

    Raises
    ------
    InputError
        A count below 1, or ``top`` given above the runs.
    """
    n = default_runs if runs is None else runs
    for name, v in (("runs", n), ("top", top)):
        if v is not None and not (isinstance(v, (int, np.integer)) and v >= 1):
            raise InputError(f"--{name} must be an int >= 1. Got {v!r} instead.")
    if top is None:
        return int(n), int(min(default_top, n))
    if top > n:
        given = f"--runs {n}" if runs is not None else f"the default --runs {n}"
        raise InputError(f"--top {top} exceeds {given}: a search keeps its top runs among its runs; "
                         f"give --top {n} or less, or --runs {top} or more")
    return int(n), int(top)


@dataclass(frozen=True)
class Selection:
    """The outcome of :func:`select_runs`.

    Attributes
    ----------
    protocol : Protocol
        The protocol applied (with ``top`` as used).
    best : RunResult
        The run kept.
    top : tuple of (float, RunResult)
        The runs with the highest final estimates, highest first, each with its evaluation
        (NaN when the protocol does not evaluate).
    n_runs : int
        Runs given.
    diverged : tuple of int
        Indices (in the runs given) of the diverged runs.
    """

    protocol: Protocol
    best: RunResult
    top: tuple
    n_runs: int
    diverged: tuple

    @property
    def n_diverged(self) -> int:
        return len(self.diverged)

    @property
    def best_value(self) -> float:
        """The evaluation of the kept run (NaN for a protocol that does not evaluate)."""
        return next(v for v, r in self.top if r is self.best)

    def to_dict(self) -> dict:
        return {"protocol": self.protocol.to_dict(), "n_runs": self.n_runs,
                "n_diverged": self.n_diverged, "diverged_runs": [int(i) for i in self.diverged],
                "best_run": int(self.best.run), "best_estimate": float(self.best.estimate),
                "top_runs": [{"run": int(r.run), "estimate": float(r.estimate), "value": float(v)}
                             for v, r in self.top]}


def diverged_runs(runs: Sequence[RunResult]) -> list[int]:
    """Indices (in ``runs``) of the runs whose final estimate or theta is not finite."""
    return [i for i, r in enumerate(runs)
            if not (np.isfinite(r.estimate) and np.isfinite(r.theta).all())]


def select_runs(runs: Sequence[RunResult], protocol: str | Protocol = "paper",
                evaluate: Callable[[np.ndarray], float] | None = None,
                top: int | None = None) -> Selection:
    """Apply a protocol to ``runs``: the run kept and the runs it was chosen from.

    Parameters
    ----------
    runs : sequence of RunResult
        The runs made (normally ``protocol.runs`` of them; any number is accepted).
    protocol : {"paper", "code"} or Protocol
    evaluate : callable, optional
        ``theta -> float``, larger is better; required by a protocol that evaluates
        (``"paper"``), never called by one that does not (``"code"``).
    top : int, optional
        Overrides the protocol's number of highest final estimates kept (``--top``).

    Ties in the final estimate keep run order; ties in the evaluation keep the higher
    estimate.

    Raises
    ------
    InputError
        Unknown protocol, bad ``top``, no ``evaluate`` for a protocol that needs it, no runs,
        or every run diverged.
    """
    if isinstance(protocol, str):
        if protocol not in PROTOCOLS:
            raise InputError(f"--protocol must be one of {list(PROTOCOLS)}. Got {protocol!r} instead.")
        protocol = PROTOCOLS[protocol]
    if top is not None:
        if not (isinstance(top, (int, np.integer)) and top >= 1):
            raise InputError(f"--top must be an int >= 1. Got {top!r} instead.")
        protocol = Protocol(protocol.name, protocol.runs, int(top), protocol.evaluate, protocol.description)
    if protocol.evaluate and evaluate is None:
        raise InputError(f"the {protocol.name!r} protocol evaluates its top runs: pass evaluate=")
    runs = list(runs)
    if not runs:
        raise InputError("no runs to select from")
    bad = diverged_runs(runs)
    if len(bad) == len(runs):
        raise InputError(f"every one of the {len(runs)} actor-critic runs diverged (non-finite theta)")
    skip = set(bad)
    finite = [r for i, r in enumerate(runs) if i not in skip]
    ranked = sorted(finite, key=lambda r: -r.estimate)[:protocol.top]
    if protocol.evaluate:
        scored = tuple((float(evaluate(r.theta)), r) for r in ranked)
        best = max(scored, key=lambda t: t[0])[1]  # first of equal values: the higher estimate
    else:
        scored = tuple((float("nan"), r) for r in ranked)
        best = ranked[0]
    return Selection(protocol, best, scored, len(runs), tuple(bad))
