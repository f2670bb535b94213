"""Policies in one periodic artificial forest: evaluated, and the actor-critic's search for its best.

:func:`compare_in_forest` evaluates named policies exactly (Eq. 11) in an artificial forest
(:mod:`mothfit.world.layouts`) and optionally searches it for its best policy by
actor-critic runs (:func:`search_best`: ``R_best`` of the paper's Fig. 8b). The whole
study of Figs 8-9 (many forests, rewards, searches and the exact optimizer, as a sweep) is
:func:`mothfit.forests.study.study_forests`.
"""

from __future__ import annotations

import warnings
from dataclasses import dataclass, field

import numpy as np

from ..core.errors import InputError
from ..world.builder import World

__all__ = ["ForestComparison", "SearchResult", "search_best", "compare_in_forest"]


@dataclass(frozen=True)
class ForestComparison:
    """Policies evaluated in one artificial forest.

    Attributes
    ----------
    world : World
        The forest (:func:`mothfit.world.make_world`), its reward and Eq. (11) weights.
    exact, damped : dict of str to float
        Expected average reward (Eq. 3 on the reduced chain of Eq. 11) of each named policy:
        with the exact stationary distribution, and after the published damped iteration
        started from the uniform distribution (section 9).
    best_theta : ndarray or None
        The best policy found by actor-critic runs in this forest (when asked for): the top
        run with the highest exact reward, or the start policy if none reaches it.
    n_runs, n_diverged : int
        Actor-critic runs made, and those of them that diverged (non-finite estimate or
        theta; excluded, with a RuntimeWarning); 0 when no runs were asked for.
    """

    world: World
    exact: dict
    damped: dict
    best_theta: np.ndarray | None = field(default=None, repr=False)
    n_runs: int = 0
    n_diverged: int = 0


@dataclass(frozen=True)
class SearchResult:
    """One actor-critic search for the best policy of a forest (``R_best`` of Fig. 8b).

    Attributes
    ----------
    seed : int
        Root seed of the runs.
    value : float
        Exact reward of ``theta``.
    theta : ndarray
        The run the protocol chose (``"paper"``: the top run with the highest exact reward, or
        the start policy if none reaches it; ``"code"``: the largest final estimate).
    from_runs : bool
        ``theta`` is a run's (False: the start policy was kept).
    n_runs, n_diverged : int
    variant, protocol : str
        The actor-critic variant of the runs and the protocol that chose among them.
    """

    seed: int
    value: float
    theta: np.ndarray = field(repr=False)
    from_runs: bool
    n_runs: int
    n_diverged: int
    variant: str = "natural"
    protocol: str = "paper"


def search_best(pf, reward: np.ndarray, weights, theta0, value0: float, best_of: tuple[int, int, int],
                seed: int = 0, n_jobs: int = -1, label: str = "", variant: str = "natural",
                protocol: str = "paper", max_memory: int | str | None = None) -> SearchResult:
    """The actor-critic search for the best policy of one forest.

    ``best_of = (runs, steps, top)``: ``runs`` runs of ``steps`` steps of the ``variant``
    (``mothfit.refine.actor_critic``; its estimate starts at the variant's default, ``value0`` for
    ``"natural"``, 0 for ``"published"``) from ``theta0`` (exact reward ``value0``), one
    chosen by the ``protocol`` (:func:`mothfit.refine.protocols.select_runs`): ``"paper"`` (default)
    evaluates exactly the ``top`` runs by final estimate and keeps the best, the start policy
    a candidate too; ``"code"`` keeps the largest final estimate, no evaluation in the choice
    (its exact reward is then evaluated to report it). Runs that diverged (non-finite
    estimate or theta) are excluded and counted, with a RuntimeWarning; if all diverged, the
    start policy is kept.
    """
    from ..evaluate.evaluation import evaluate_policy
    from ..refine.actor_critic import ActorCriticConfig, run_many
    from ..refine.protocols import PROTOCOLS, diverged_runs, select_runs

    if protocol not in PROTOCOLS:
        raise InputError(f"--protocol must be one of {list(PROTOCOLS)}. Got {protocol!r} instead.")
    n_runs, steps, top = best_of
    theta0 = np.asarray(theta0, float)
    cfg = ActorCriticConfig(steps=steps, variant=variant)
    runs = run_many(pf, theta0, reward, value0, n_runs, cfg, seed=seed, n_jobs=n_jobs, max_memory=max_memory)
    bad = diverged_runs(runs)
    if bad:
        warnings.warn(f"the search{label}: {len(bad)} of {len(runs)} actor-critic runs "
                      "diverged (non-finite theta); they are excluded", RuntimeWarning, stacklevel=3)
    tags = dict(variant=cfg.variant, protocol=protocol)
    if len(bad) == len(runs):
        return SearchResult(int(seed), float(value0), theta0.copy(), False, len(runs), len(bad), **tags)

    def exact(theta) -> float:
        return evaluate_policy(pf, theta, reward, weights, damped=False).exact

    sel = select_runs(runs, protocol, evaluate=exact, top=top)
    best_exact = sel.best_value if sel.protocol.evaluate else exact(sel.best.theta)
    # the paper protocol counts the start policy as a candidate: it never reports a worse "best"
    if best_exact >= value0 or not sel.protocol.evaluate:
        return SearchResult(int(seed), float(best_exact), np.asarray(sel.best.theta, float), True, len(runs),
                            len(bad), **tags)
    return SearchResult(int(seed), float(value0), theta0.copy(), False, len(runs), len(bad), **tags)


def compare_in_forest(world: World, thetas: dict, names, standardization, best_of: tuple[int, int, int] | None = None,
                      seed: int = 0, n_jobs: int = -1, variant: str = "natural",
                      protocol: str = "paper") -> ForestComparison:
    """Evaluate named policies in an artificial forest, optionally refining the first one.

    Parameters
    ----------
    world : World
        An artificial forest (``make_world("paper:N", data)``): its reward map (Eqs. 9-10) and
        the previous-action weights of Eq. (11).
    thetas : dict of str to array_like
        The policies (same feature names and standardization), e.g. ``{"moth": ..., "AC": ...}``.
    names : sequence of str
        Feature names of theta (``theta.json``'s ``features``).
    standardization : Standardization
    best_of : (runs, steps, top), optional
        Also run the actor-critic in this forest from the FIRST policy (the code: 400 runs of
        5000 steps), evaluate the ``top`` runs by final estimate exactly and report the best
        as policy ``"best"`` (``R_best`` of Fig. 8b); the start policy is a candidate too
        (:func:`search_best`). Runs that diverged are excluded and counted (a RuntimeWarning
        says how many).
    seed, n_jobs : int
        Seed and parallelism of the actor-critic runs.
    variant, protocol : str
        The actor-critic variant of the runs (``"natural"`` or ``"published"``) and how the
        best is chosen (``"paper"``: as above; ``"code"``: the largest final estimate, no
        evaluation in the choice, the start policy no candidate): :func:`search_best`.

    Returns
    -------
    ForestComparison
    """
    from ..evaluate.evaluation import evaluate_policy

    pf, R, weights = world.policy_features(names, standardization), world.reward, world.weights
    exact, damped = {}, {}
    for key, th in thetas.items():
        ev = evaluate_policy(pf, np.asarray(th, float), R, weights)
        exact[key], damped[key] = ev.exact, ev.damped
    best, n_runs, n_bad = None, 0, 0
    if best_of is not None:
        first = next(iter(thetas))
        s = search_best(pf, R, weights, thetas[first], exact[first], best_of, seed, n_jobs, f" ({world.kind})",
                        variant=variant, protocol=protocol)
        best, n_runs, n_bad = s.theta, s.n_runs, s.n_diverged
        if s.from_runs:
            ev = evaluate_policy(pf, best, R, weights)
            exact["best"], damped["best"] = ev.exact, ev.damped
        else:
            exact["best"], damped["best"] = exact[first], damped[first]
    return ForestComparison(world, exact, damped, best, int(n_runs), n_bad)
