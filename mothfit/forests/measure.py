"""One artificial forest studied for Figs 8-9: exact rewards, searches, the exact optimum, simulation.

:func:`study_forest` measures the moth policy and the policy refined in the experimental
forest in one periodic artificial forest (``mothfit.forests``) four ways:

* **exact**: the expected average reward of the reduced chain (Eq. 11) and the published
  damped iteration from the uniform distribution (``mothfit.evaluate``);
* **AC search**: the actor-critic search for the forest's best policy, ``R_best`` of
  Fig. 8b (runs from the moth theta in a variant, ``"natural"`` by default, and one chosen by
  a protocol, by default ``"paper"``: the top runs by final estimate evaluated exactly;
  :func:`mothfit.forests.compare.search_best`), repeated with several root seeds, so that its spread
  over seeds measures how noisy a search it is;
* **exact optimum**: L-BFGS-B on the exact J with its exact gradient (``mothfit.refine.optimize``),
  started from every named policy (the moth theta and the refined one); ``R_best_exact`` is
  the better end point, each start's end point is kept;
* **simulated**: the full-MDP Monte Carlo (``mothfit.evaluate.simulation``, agents starting uniformly
  over the block), of the named policies and of the exact optimum, with 95 % intervals.

Seeds: search ``j`` of the forest of size ``n`` uses the root seed ``seed + n + 1000 j``
(:func:`search_seeds`; ``j = 0`` is the single search of the earlier Fig 8), policy ``i``'s
simulation the seed :func:`simulation_seed` ``(seed, n, i)``; every stream is independent.
The functions return plain results. The study of many forests, cut into units that run
anywhere (:mod:`mothfit.forests.units`) and gathered into tables (:mod:`mothfit.forests.study`),
is ``python -m mothfit.forests``; drawing is ``analysis/fig_artificial_forests.py``'s.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import numpy as np

from ..evaluate.simulation import Simulation, SimulationConfig, simulate
from ..refine.optimize import ExactOptimum, OptimizeConfig, optimize_exact
from ..world.builder import World, parse_forest
from .compare import SearchResult, search_best

__all__ = ["STUDY_SIMULATION", "ForestStudy", "search_seeds", "simulation_seed", "ratio_ci95", "study_policies",
           "study_forest"]

#: Simulation budget of the study (agents starting uniformly over the block).
STUDY_SIMULATION = SimulationConfig(agents=256, steps=40_000, burn_in=20_000, start="uniform")


def search_seeds(seed: int, n: int, k: int) -> list[int]:
    """Root seeds of the ``k`` actor-critic searches of forest ``n``: ``seed + n + 1000 j``."""
    return [int(seed) + int(n) + 1000 * j for j in range(int(k))]


def simulation_seed(seed: int, n: int, i: int) -> int:
    """Seed of the simulation of policy ``i`` in forest ``n`` (independent of every other)."""
    return int(np.random.SeedSequence((int(seed), int(n), int(i), 0x5117)).generate_state(1, np.uint32)[0])


def ratio_ci95(a: float, ca: float, b: float, cb: float) -> float:
    """95 % half-width of a / b from independent estimates a +- ca and b +- cb (delta method)."""
    if not (a != 0 and b != 0):
        return float("nan")
    return float(abs(a / b) * np.hypot(ca / a, cb / b))


@dataclass(frozen=True)
class ForestStudy:
    """The measurements of one forest (``mothfit.forests.measure``'s module docstring).

    Attributes
    ----------
    names : tuple of str
        The policies, in order: the first one starts the searches.
    exact, damped : dict of str to float
        Exact reward (Eq. 11) and damped iteration of each named policy.
    searches : tuple of SearchResult
        The actor-critic searches, one per root seed.
    optimum : ExactOptimum or None
        The exact optimizer, one start per named policy (in order).
    simulated : dict of str to Simulation
        The named policies and ``"best_exact"`` (the optimum's theta), when simulated.
    seconds : dict
    """

    names: tuple
    exact: dict
    damped: dict
    searches: tuple = ()
    optimum: ExactOptimum | None = field(default=None, repr=False)
    simulated: dict = field(default_factory=dict, repr=False)
    seconds: dict = field(default_factory=dict)

    @property
    def search_values(self) -> np.ndarray:
        return np.array([s.value for s in self.searches], float)

    @property
    def best_exact(self):
        """The optimizer's best start (a ``StartResult``), None without the optimizer."""
        return None if self.optimum is None else self.optimum.best

    def row(self, features) -> dict:
        """Plain columns of the forest's csv row (rewards, spreads, intervals, the optimum's theta)."""
        out = {}
        for k in self.names:
            out[f"R_{k}"] = self.exact[k]
        for k in self.names:
            out[f"R_{k}_damped"] = self.damped[k]
        if self.searches:
            v = self.search_values
            out.update({"R_best_AC_mean": float(v.mean()), "R_best_AC_sd": float(v.std(ddof=1)) if v.size > 1 else 0.0,
                        "R_best_AC_min": float(v.min()), "R_best_AC_max": float(v.max())})
            out.update({f"R_best_AC_seed{j}": float(x) for j, x in enumerate(v)})
            out["search_runs_kept_start"] = int(sum(not s.from_runs for s in self.searches))
            out["search_diverged"] = int(sum(s.n_diverged for s in self.searches))
        if self.optimum is not None:
            b = self.optimum.best
            out["R_best_exact"] = b.value
            for k, s in zip(self.names, self.optimum.starts):
                out[f"R_best_exact_from_{k}"] = s.value
                out[f"pg_from_{k}"] = s.pg_norm
                out[f"iterations_from_{k}"] = int(s.n_iter)
            out["best_exact_start"] = self.names[b.start]
            out["best_exact_converged"] = bool(b.converged)
            out.update({f"best_exact_{f}": float(t) for f, t in zip(features, b.theta)})
        for k, s in self.simulated.items():
            out[f"R_{k}_sim"], out[f"R_{k}_sim_ci95"] = s.mean, s.ci95
        return out


def study_policies(pf, reward: np.ndarray, thetas: dict, weights, *, search: tuple[int, int, int] | None = None,
                   seeds=(), optimize: OptimizeConfig | None = None, simulation: SimulationConfig | None = None,
                   sim_seeds=(), simulate_best: bool = True, n_jobs: int = -1, label: str = "",
                   log: Callable[[str], None] | None = None, variant: str = "natural",
                   protocol: str = "paper") -> ForestStudy:
    """:class:`ForestStudy` of named policies on compiled features ``pf`` and reward map ``reward``.

    Parameters
    ----------
    pf : PolicyFeatures
        Over all 72 headings when ``simulation`` is given.
    thetas : dict of str to array_like
        The named policies; the first starts the searches.
    search : (runs, steps, top), optional
        The actor-critic search (:func:`mothfit.forests.compare.search_best`), once per seed of ``seeds``.
    optimize : OptimizeConfig, optional
        Run the exact optimizer from every named policy.
    simulation : SimulationConfig, optional
        Simulate every named policy (and the exact optimum when ``simulate_best``), policy
        ``i`` with the seed ``sim_seeds[i]`` (the optimum's is the last).
    n_jobs : int
        Threads of the searches (the simulation and the gradient use numba's).
    label : str
        Names the forest in warnings and log lines.
    variant, protocol : str
        The searches' actor-critic variant and protocol (:func:`mothfit.forests.compare.search_best`).
    """
    from ..evaluate.evaluation import evaluate_policy

    say = log or (lambda _msg: None)
    names = tuple(thetas)
    thetas = {k: np.asarray(v, float) for k, v in thetas.items()}
    seconds, t0 = {}, time.perf_counter()
    exact, damped = {}, {}
    for k, th in thetas.items():
        ev = evaluate_policy(pf, th, reward, weights)
        exact[k], damped[k] = ev.exact, ev.damped
    seconds["exact"] = time.perf_counter() - t0
    first = names[0]
    searches: list[SearchResult] = []
    t0 = time.perf_counter()
    for s in seeds if search is not None else ():
        searches.append(search_best(pf, reward, weights, thetas[first], exact[first], search, seed=s,
                                    n_jobs=n_jobs, label=f" ({label})", variant=variant, protocol=protocol))
    seconds["search"] = time.perf_counter() - t0
    if searches:
        say(f"{label}: AC search R_best over {len(searches)} seeds "
            + ", ".join(f"{s.value:.4f}" for s in searches) + f" ({seconds['search']:.0f} s)")
    opt = None
    if optimize is not None:
        t0 = time.perf_counter()
        opt = optimize_exact(pf, [thetas[k] for k in names], reward, weights, optimize,
                             log=lambda m: say(f"{label}: exact optimizer {m}"))
        seconds["optimize"] = time.perf_counter() - t0
    sims: dict[str, Simulation] = {}
    if simulation is not None:
        t0 = time.perf_counter()
        todo = [(k, thetas[k]) for k in names] + ([("best_exact", opt.best.theta)] if simulate_best and opt else [])
        if len(sim_seeds) < len(todo):
            raise ValueError(f"{len(todo)} simulations need as many seeds; got {len(sim_seeds)}")
        for (k, th), sd in zip(todo, sim_seeds):
            sims[k] = simulate(pf, th, reward, weights, simulation, seed=int(sd))
        seconds["simulate"] = time.perf_counter() - t0
        say(f"{label}: simulated " + ", ".join(f"{k} {s.mean:.4f} +- {s.ci95:.4f}" for k, s in sims.items())
            + f" ({seconds['simulate']:.0f} s)")
    return ForestStudy(names, exact, damped, tuple(searches), opt, sims, seconds)


def study_forest(world: World, thetas: dict, features, standardization, *,
                 search: tuple[int, int, int] | None = None, n_seeds: int = 0, optimize: OptimizeConfig | None = None,
                 simulation: SimulationConfig | None = None, seed: int = 0, n_jobs: int = -1,
                 log: Callable[[str], None] | None = None, variant: str = "natural",
                 protocol: str = "paper") -> ForestStudy:
    """:func:`study_policies` in the artificial forest ``world`` (``make_world("paper:N", data)``),
    seeds from ``seed`` and the forest's size n.

    Builds the forest's features once (fog 6.6, all 72 headings) for every measurement: the
    searches use :func:`search_seeds` ``(seed, n, n_seeds)``, the simulations
    :func:`simulation_seed` ``(seed, n, i)``; ``variant`` and ``protocol`` are the searches'.
    """
    layout, n = parse_forest(world.kind)
    t0 = time.perf_counter()
    pf = world.policy_features(features, standardization)
    table_s = time.perf_counter() - t0
    st = study_policies(pf, world.reward, thetas, world.weights, search=search, seeds=search_seeds(seed, n, n_seeds),
                        optimize=optimize, simulation=simulation,
                        sim_seeds=[simulation_seed(seed, n, i) for i in range(len(thetas) + 1)],
                        n_jobs=n_jobs, label=f"{layout} {'k' if layout == 'code' else 'n'} = {n}", log=log,
                        variant=variant, protocol=protocol)
    st.seconds["table"] = table_s
    return st
