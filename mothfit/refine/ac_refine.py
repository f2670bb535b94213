"""Refine the moth policy with the LSTD actor-critic and evaluate both (Table 1, Figs 5-6).

The library of ``python -m mothfit.refine`` (whose command line is :mod:`mothfit.cli.refine`).
The pipeline (paper, "Refining the moth control policy"):

1. :func:`mothfit.fit.theta.check_theta`: the refiner can compute the theta's features (names it supports, in
   order) and the stored standardization is the one the feature library fits on that data
   set (when it is the data set the theta was fitted on); otherwise InputError;
2. :func:`refine_policy`: in the experimental forest's :class:`~mothfit.world.World` (the
   action frequencies and occupancy of Eq. (11), the reward map), the state-space feature table of the forest at fog 6.6 (all 72 heading bins)
   and the reward map (Eqs. 9-10); the moth policy evaluated exactly on the reduced chain of
   Eq. (11) (its average reward of Eq. 3 starts the estimate, unless the configuration's
   ``a0`` says 0 or the damped value); ``runs`` independent runs of Algorithm 1 in the
   configuration's variant (threads, seeds ``SeedSequence(seed).spawn(runs)``); one run
   chosen by a protocol (:func:`mothfit.refine.protocols.select_runs`): ``"paper"`` (default)
   evaluates exactly the ``top`` runs with the highest final average-reward estimate and
   keeps the best, ``"code"`` keeps the largest final estimate with no evaluation in the
   choice; the chosen run evaluated exactly and with the published damped iteration.  Runs
   that diverged (non-finite estimate or theta) are excluded, counted
   (:attr:`Refinement.n_diverged`) and reported by a RuntimeWarning.  Under a protocol that
   evaluates, the best run is kept only if its exact Eq. (11) reward is at least the moth
   policy's; otherwise the moth theta is kept (:attr:`Refinement.kept` is ``"moth"``, with a
   RuntimeWarning).  Under ``"code"`` the chosen run is kept whatever its exact reward (a
   RuntimeWarning says when it falls short of the moth policy's).  It returns a
   :class:`Refinement`.

The command line writes theta.json, runs.csv (:meth:`Refinement.runs_frame`),
evaluation.json, estimates.png and stationary.npz from it.  The exact optimizer beside the
actor-critic (``--method exact``, L-BFGS-B on the exact J) is :mod:`mothfit.refine.exact_refine`.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from ..core.errors import InputError
from ..core.reporting import progress
from ..evaluate.evaluation import Evaluation, evaluate_policy
from ..world.builder import World, world_and_table, world_recipe
from ..world.reward import RewardConfig
from .actor_critic import ActorCriticConfig, RunResult, run_many
from .protocols import PROTOCOLS, Protocol, diverged_runs, select_runs

__all__ = ["Refinement", "refine_policy", "runs_recipe", "runs_world"]


@dataclass(frozen=True)
class Refinement:
    """The result of :func:`refine_policy`.

    Attributes
    ----------
    features : tuple of str
        Feature names of theta.
    theta0 : ndarray of shape (p,)
        The moth policy the runs start from.
    moth, refined : Evaluation
        Exact and damped evaluation (Eqs. 3 and 11) of the moth policy and of the chosen run.
    runs : tuple of RunResult
        Every actor-critic run, in run order (the diverged ones included).
    top : tuple of (float, RunResult)
        The exact average reward and the run of each of the top runs, in the order of their
        final estimates (highest first); NaN for a protocol that does not evaluate.
    best : RunResult
        The run the protocol chose: the top run with the highest exact average reward
        (``"paper"``), or the run with the largest final estimate (``"code"``).
    reward : ndarray of shape (n_x, n_y)
        The one-step reward map.
    config : ActorCriticConfig
    reward_config : RewardConfig
    seed : int
        Root seed of the runs.
    n_samples : int
        Samples of the data set (they give the weights and the occupancy of Eq. 11).
    table_nbytes : int
        Bytes of the state-space feature table.
    seconds : dict
        Wall-clock seconds of the table (``"table"``) and of the runs (``"runs"``).
    n_diverged : int
        Runs whose final estimate or theta is not finite; excluded from the top runs.
    kept : {"refined", "moth"}
        ``"refined"`` if the best run's exact reward is >= the moth policy's or the protocol
        does not evaluate, else ``"moth"`` (then :attr:`theta` is the moth theta).
    protocol : Protocol
        The protocol that chose the run (with ``runs`` and ``top`` as used).
    """

    features: tuple
    theta0: np.ndarray = field(repr=False)
    moth: Evaluation
    refined: Evaluation
    runs: tuple = field(repr=False)
    top: tuple = field(repr=False)
    best: RunResult = field(repr=False)
    reward: np.ndarray = field(repr=False)
    config: ActorCriticConfig
    reward_config: RewardConfig
    seed: int
    n_samples: int
    table_nbytes: int
    seconds: dict
    n_diverged: int = 0
    kept: str = "refined"
    protocol: Protocol = PROTOCOLS["paper"]

    @property
    def theta(self) -> np.ndarray:
        """The theta kept: the best run's, or the moth theta if that run is worse."""
        return self.best.theta if self.kept == "refined" else self.theta0

    def runs_frame(self) -> pd.DataFrame:
        """One row per run (runs.csv): run, seed, variant, a0, protocol (the same in every
        row), estimate, seconds, n_singular, diverged, theta_<name>..., top, exact (the top
        runs' exact reward, else NaN; NaN throughout for a protocol that does not
        evaluate), best."""
        runs = self.runs
        bad = set(diverged_runs(runs))
        rows = pd.DataFrame({"run": [r.run for r in runs], "seed": self.seed,
                             "variant": self.config.variant, "a0": self.config.a0,
                             "protocol": self.protocol.name,
                             "estimate": [r.estimate for r in runs],
                             "seconds": [r.seconds for r in runs],
                             "n_singular": [r.n_singular for r in runs],
                             "diverged": [i in bad for i in range(len(runs))]})
        for j, n in enumerate(self.features):
            rows[f"theta_{n}"] = [float(r.theta[j]) for r in runs]
        rows["top"] = rows["run"].isin([r.run for _, r in self.top])
        rows["exact"] = np.nan
        for e, r in self.top:
            rows.loc[rows["run"] == r.run, "exact"] = e
        rows["best"] = rows["run"] == self.best.run
        return rows


def runs_recipe(world: World, features: Sequence[str], standardization) -> dict:
    """How a worker of another process rebuilds the runs' compiled features and reward
    (:func:`runs_world`): the world's recipe and the policy's features, plain values only."""
    return {"builder": "mothfit.refine.ac_refine:runs_world",
            "args": {"world": world_recipe(world)["args"], "features": [str(n) for n in features],
                     "standardization": standardization.to_dict()}}


def runs_world(world: dict, features, standardization: dict):
    """The compiled features (fog 6.6, 72 headings) and reward map of :func:`runs_recipe`'s world,
    as :func:`refine_policy` builds them here: what a worker of ``--backend loky|dask`` builds.

    Raises
    ------
    InputError
        The folder holds another data set than the one the sweep was made with.
    """
    w, table = world_and_table(**world)
    return w.policy_features(features, standardization, table=table), w.reward


def refine_policy(world: World, features: Sequence[str], theta0, standardization, runs: int, top: int,
                  config: ActorCriticConfig = ActorCriticConfig(), seed: int = 0, n_jobs: int = -1,
                  max_memory: int | str | None = None,
                  log: Callable[[str], None] | None = None,
                  protocol: str | Protocol = "paper", *, backend: str = "threads", scheduler=None,
                  store=None, resume: bool = False) -> Refinement:
    """Refine ``theta0`` by the actor-critic in ``world`` and evaluate both exactly.

    Parameters
    ----------
    world : World
        The experimental forest (:func:`mothfit.world.make_world`): its trees, grid, reward,
        the weights and occupancy of Eq. (11).
    features : sequence of str
        Feature names of theta (:class:`PolicyFeatures` must support them).
    theta0 : array_like of shape (p,)
        The moth policy.
    standardization : Standardization
        The fit's standardization of ``features`` (:func:`check_theta`).
    runs, top : int
        Actor-critic runs, and how many of them (highest final estimate) the protocol
        chooses from (``"paper"``: evaluated exactly; ``"code"``: the first is kept).
    config : ActorCriticConfig
        Its ``variant`` chooses the algorithm; its ``a0`` the start of the estimate (the moth
        policy's exact value, its damped value, or 0).
    seed, n_jobs : int
        Root seed and threads of the runs.
    max_memory : int or str, optional
        Limit on the feature table and the runs' buffers (default the memory available).
    log : callable, optional
        Receives progress messages (and progress lines are printed on stderr); silent if None.
    protocol : {"paper", "code"} or Protocol
        How the run is chosen (:func:`mothfit.refine.protocols.select_runs`, with ``top``).
    backend, scheduler : str
        Where the runs go (:func:`mothfit.refine.actor_critic.run_many`): ``threads`` (default) share
        the table built here; ``loky`` / ``dask`` workers build it themselves
        (:func:`runs_recipe`, :func:`runs_world`).
    store, resume
        The runs' results store (a folder) and whether to continue the sweep it holds
        (:func:`mothfit.sweep.run_sweep`).

    Raises
    ------
    InputError
        Bad ``runs`` / ``top`` / ``protocol``, features or standardization the refiner cannot
        use, memory beyond ``max_memory``, or every run diverged.

    Warns
    -----
    RuntimeWarning
        Some runs diverged (they are excluded); or the chosen run falls short of the moth
        policy's exact reward (under ``"paper"`` the moth theta is then kept).
    """
    for name, v in (("runs", runs), ("top", top)):
        if not (isinstance(v, (int, np.integer)) and v >= 1):
            raise InputError(f"--{name} must be an int >= 1. Got {v!r} instead.")
    if top > runs:
        raise InputError(f"--top {top} exceeds --runs {runs}")
    if isinstance(protocol, str) and protocol not in PROTOCOLS:
        raise InputError(f"--protocol must be one of {list(PROTOCOLS)}. Got {protocol!r} instead.")
    say = log if log is not None else (lambda msg: None)
    features = tuple(str(n) for n in features)
    theta0 = np.asarray(theta0, dtype=float).ravel()
    g, weights, occupancy, R = world.grid, world.weights, world.occupancy, world.reward
    say(f"data {world.data_dir} ({len(world.trees)} trees, grid {g.n_x} x {g.n_y}, {world.source.n_samples} samples)")
    t0 = time.perf_counter()
    say("building the state-space feature table (fog 6.6, 72 headings) ...")
    table = world.table(max_memory=max_memory)
    t_table = time.perf_counter() - t0
    say(f"table {table.nbytes / 2**30:.2f} GiB in {t_table:.1f} s")
    pf = world.policy_features(features, standardization, table=table)
    ev0 = evaluate_policy(pf, theta0, R, weights, start=occupancy)
    say(f"moth policy: exact {ev0.exact:.6f}, damped {ev0.damped:.6f} "
        f"({sum(ev0.seconds.values()):.1f} s)")

    t0 = time.perf_counter()
    a0 = ev0.damped if config.a0 == "damped" else ev0.exact  # ignored for a0 = "zero"
    results = run_many(pf, theta0, R, a0, runs, config, seed=seed, n_jobs=n_jobs,
                       progress_desc="refine: actor-critic runs" if log is not None else None,
                       max_memory=max_memory, backend=backend, scheduler=scheduler, store=store, resume=resume,
                       recipe=runs_recipe(world, features, standardization))
    t_runs = time.perf_counter() - t0
    protocol = replace(PROTOCOLS[protocol] if isinstance(protocol, str) else protocol, runs=runs)  # as used
    evaluates = protocol.evaluate
    n_eval = min(top, len(results) - len(diverged_runs(results)))
    ticks = None
    if log is not None and evaluates and n_eval > 0:
        ticks = progress(range(n_eval), desc="refine: exact evaluation of the top runs")
        next(ticks)  # starts the clock; each evaluation then moves it on

    def exact(theta) -> float:
        value = evaluate_policy(pf, theta, R, weights, start=occupancy, damped=False).exact
        if ticks is not None:
            next(ticks, None)
        return value

    sel = select_runs(results, protocol, evaluate=exact, top=top)  # InputError if all diverged
    if sel.n_diverged:
        warnings.warn(f"{sel.n_diverged} of {len(results)} runs diverged (non-finite theta); they are "
                      "excluded", RuntimeWarning, stacklevel=2)
    best = sel.best
    ev1 = evaluate_policy(pf, best.theta, R, weights, start=occupancy)
    kept = "refined" if ev1.exact >= ev0.exact or not sel.protocol.evaluate else "moth"
    if kept == "moth":
        warnings.warn(f"no refined run reaches the moth policy's exact reward (best run {best.run}: "
                      f"{ev1.exact:.6f} < moth {ev0.exact:.6f}); the moth theta is kept",
                      RuntimeWarning, stacklevel=2)
    elif ev1.exact < ev0.exact:
        warnings.warn(f"the run kept by the {sel.protocol.name!r} protocol (run {best.run}, largest final "
                      f"estimate) falls short of the moth policy's exact reward ({ev1.exact:.6f} < moth "
                      f"{ev0.exact:.6f}); it is kept, as the protocol evaluates nothing", RuntimeWarning,
                      stacklevel=2)
    return Refinement(features=features, theta0=theta0, moth=ev0, refined=ev1, runs=tuple(results), top=sel.top,
                      best=best, reward=R, config=config, reward_config=world.reward_config, seed=int(seed),
                      n_samples=world.source.n_samples, table_nbytes=int(table.nbytes),
                      seconds={"table": t_table, "runs": t_runs}, n_diverged=sel.n_diverged, kept=kept,
                      protocol=sel.protocol)
