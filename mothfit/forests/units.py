"""The units of a forest study (Figs 8-9): small records, the functions that run them.

A :class:`ForestPlan` holds the settings of a study of named policies in periodic
artificial forests (:mod:`mothfit.forests.measure`'s measurements) and cuts it into independent
units for :func:`mothfit.sweep.run_sweep`; for each forest ``n`` of the layout and each
reward ``(alpha, beta)``:

* ``policy`` ``i`` (:class:`ForestUnit`): the exact and damped reward of policy ``i`` and, in
  a studied forest with a simulation budget, its simulation;
* ``search`` ``j``: the actor-critic search ``j`` from the first policy (best ``ac``);
* ``optimize`` ``i``: the exact optimizer from policy ``i`` (best ``exact``);

and, once those are done, :class:`OptimumUnit`: the simulation of a forest's exact optimum
(it carries the optimum's theta). A unit is a few plain numbers: the worker builds the
forest's state-space table itself (:func:`mothfit.sweep.worker_cache`, once per process and
forest); the sweep's common parameters (:meth:`ForestPlan.params`) carry the policies'
thetas, their features and standardization and the data source of the previous-action
weights of Eq. (11) (:class:`mothfit.world.DataSource`: a worker reads no data).

Seeds are those of :mod:`mothfit.forests.measure`, from the sweep's root seed (``seed.entropy``
of the unit's SeedSequence): search ``j`` of forest ``n`` has the root seed
``seed + n + 1000 j`` (:func:`~mothfit.forests.measure.search_seeds`), the simulation of policy
``i`` the seed :func:`~mothfit.forests.measure.simulation_seed` ``(seed, n, i)`` (the optimum's
``i`` is the number of policies): the numbers are the earlier study's, whatever ran where.
The tables are :mod:`mothfit.forests.study`'s.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from ..core.errors import InputError
from ..evaluate.simulation import SimulationConfig
from ..refine.optimize import OptimizeConfig
from ..sweep import worker_cache
from ..sweep.units import canonical
from ..world.builder import DataSource, make_world
from ..world.reward import RewardConfig
from .measure import search_seeds, simulation_seed

__all__ = ["BEST", "SEARCH_RUNS", "SEARCH_TOP", "ForestUnit", "OptimumUnit", "ForestPlan", "forest_unit",
           "optimum_unit", "parse_range"]

#: Runs and top of a search under the paper protocol: the published artificial-forest
#: script's 400 runs, the top 10 evaluated (``reference-conventions.md`` section 8).
SEARCH_RUNS, SEARCH_TOP = 400, 10
#: What ``best`` may hold: the exact optimizer, the actor-critic search.
BEST = ("exact", "ac")


@dataclass(frozen=True)
class ForestUnit:
    """One unit of the study: a task in one forest under one reward.

    Attributes
    ----------
    task : {"policy", "search", "optimize"}
    layout : str
    n : int
        The forest's size (n of the paper's 4n x 3n m blocks, k of the code's 3k x 4k cells).
    alpha, beta : float
        The reward's parameters (Eqs. 9-10).
    index : int
        The policy (``policy``, ``optimize``) or the search (``search``).
    headings : {"all", "eval"}
        The table it needs: all 72 headings, or the 8 of Eq. (11).
    simulate : bool
        ``policy``: also simulate it.
    """

    task: str
    layout: str
    n: int
    alpha: float
    beta: float
    index: int
    headings: str
    simulate: bool


@dataclass(frozen=True)
class OptimumUnit:
    """The simulation of one forest's exact optimum (its theta, the best end point)."""

    layout: str
    n: int
    alpha: float
    beta: float
    theta: tuple


@dataclass(frozen=True)
class ForestPlan:
    """The settings of a forest study (``python -m mothfit.forests``).

    Attributes
    ----------
    layout : {"paper", "code"}
    ns : tuple of int
        The forests.
    thetas : dict of str to tuple of float
        The named policies, in order (the first starts the searches).
    features : tuple of str
    standardization : dict
        ``Standardization.to_dict()`` of the policies' features.
    source : dict
        The data set of the previous-action weights of Eq. (11)
        (:meth:`mothfit.world.DataSource.to_dict`: its folder, fingerprint and weights).
    study_n : tuple of int
        The forests (of ``ns``) with searches, optimizer and simulation (on the 72-heading
        table when any of them is asked for); the others get exact and damped rewards only.
    optimize_n : tuple of int
        The forests (of ``study_n``) with the exact optimizer.
    rewards : tuple of (alpha, beta)
    best : tuple of str
        Of :data:`BEST`.
    search : (runs, steps, top)
    seeds : int
        Searches per forest.
    variant, protocol : str
        The searches' actor-critic variant and protocol (:func:`mothfit.forests.compare.search_best`).
    optimizer : OptimizeConfig
    simulation : SimulationConfig or None
    """

    layout: str
    ns: tuple
    thetas: dict
    features: tuple
    standardization: dict
    source: dict
    study_n: tuple = None
    optimize_n: tuple = None
    rewards: tuple = ((1.0, 1.0),)
    best: tuple = BEST
    search: tuple = (400, 5000, 10)
    seeds: int = 3
    variant: str = "natural"
    protocol: str = "paper"
    optimizer: OptimizeConfig = field(default_factory=OptimizeConfig)
    simulation: SimulationConfig | None = None

    def __post_init__(self):
        ns = tuple(int(n) for n in self.ns)
        study = ns if self.study_n is None else tuple(n for n in ns if n in set(self.study_n))
        opt = study if self.optimize_n is None else tuple(n for n in study if n in set(self.optimize_n))
        object.__setattr__(self, "ns", ns)
        object.__setattr__(self, "study_n", study)
        object.__setattr__(self, "optimize_n", opt if "exact" in self.best else ())
        object.__setattr__(self, "rewards", tuple((float(a), float(b)) for a, b in self.rewards))
        bad = [b for b in self.best if b not in BEST]
        if bad:
            raise InputError(f"--best takes {' and/or '.join(BEST)}, or none. Got {bad} instead.")
        if not self.thetas or not ns:
            raise InputError("a forest study needs policies (--policies) and forests (--n)")

    @property
    def names(self) -> tuple:
        return tuple(self.thetas)

    def headings(self, n: int) -> str:
        """``"all"`` where a search, the optimizer or a simulation may run, else ``"eval"``."""
        return "all" if n in self.study_n and (self.best or self.simulation is not None) else "eval"

    def units(self) -> list[ForestUnit]:
        """The units, forest by forest (neighbours share a table), then reward, then task."""
        out = []
        for n in self.ns:
            h, studied = self.headings(n), n in self.study_n
            for a, b in self.rewards:
                unit = lambda task, i, sim=False: ForestUnit(task, self.layout, n, a, b, i, h, sim)  # noqa: E731
                out += [unit("policy", i, studied and self.simulation is not None) for i in range(len(self.thetas))]
                if studied and "ac" in self.best:
                    out += [unit("search", j) for j in range(int(self.seeds))]
                if n in self.optimize_n:
                    out += [unit("optimize", i) for i in range(len(self.thetas))]
        return out

    def params(self) -> dict:
        """The sweep's common parameters (the manifest's: a resumed sweep must have the same)."""
        sim = self.simulation
        return {"features": list(self.features), "standardization": self.standardization,
                "thetas": {k: [float(t) for t in v] for k, v in self.thetas.items()},
                "source": dict(self.source),
                "search": dict(zip(("runs", "steps", "top"), map(int, self.search))) if "ac" in self.best else None,
                "variant": self.variant, "protocol": self.protocol,
                "optimizer": self.optimizer.to_dict() if self.optimize_n else None,
                "simulation": None if sim is None else {"agents": int(sim.agents), "steps": int(sim.steps),
                                                        "burn_in": int(sim.burn_in), "start": sim.start}}


def _world(unit, features, standardization, source, max_memory=None):
    """The unit's world (its forest under its reward, the source's Eq. (11) weights) and the
    policy's compiled features there: the table is built once per worker process and forest
    (refused beyond ``max_memory``, default the memory available)."""
    world = make_world((unit.layout, int(unit.n)), DataSource.from_dict(source),
                       RewardConfig(alpha=unit.alpha, beta=unit.beta))
    key = ("forest-features", unit.layout, int(unit.n), unit.headings, tuple(features), canonical(standardization))
    t0 = time.perf_counter()
    pf = worker_cache(key, lambda: world.policy_features(features, standardization,
                                                         headings=None if unit.headings == "all" else "eval",
                                                         max_memory=max_memory))
    return world, pf, time.perf_counter() - t0


def _simulation(pf, theta, R, weights, simulation, seed, max_memory=None):
    from ..evaluate.simulation import simulate

    cfg = SimulationConfig(**simulation)
    return simulate(pf, np.asarray(theta, float), R, weights, cfg, seed=int(seed), max_memory=max_memory)


def forest_unit(unit: ForestUnit, seed: np.random.SeedSequence, *, features, standardization, thetas, source,
                search=None, variant="natural", protocol="paper", optimizer=None, simulation=None,
                max_memory=None) -> dict:
    """Run one :class:`ForestUnit` (the sweep's function; ``seed.entropy`` is the root seed).

    ``max_memory`` (``--max-memory``; default the memory available) bounds the unit's large
    arrays: the table, the simulation's state scores, the searches' runs.

    Returns
    -------
    dict
        ``policy``: exact, damped (sim_mean, sim_ci95); ``search``: value, from_runs, n_runs,
        n_diverged, seed, theta; ``optimize``: value0, value, pg_norm, n_iter, n_eval,
        converged, message, theta, condition, multiplier, n_rejected; and the seconds of the
        table (0 when the worker had it) and of the work.
    """
    import numba

    from ..evaluate.evaluation import evaluate_policy
    from ..refine.optimize import optimize_exact
    from .compare import search_best

    root = int(seed.entropy)
    world, pf, t_table = _world(unit, features, standardization, source, max_memory)
    R, w = world.reward, world.weights
    names = list(thetas)
    t0 = time.perf_counter()
    out: dict[str, Any] = {}
    if unit.task == "policy":
        th = np.asarray(thetas[names[unit.index]], float)
        ev = evaluate_policy(pf, th, R, w)
        out.update(exact=ev.exact, damped=ev.damped)
        if unit.simulate:
            t1 = time.perf_counter()
            sim = _simulation(pf, th, R, w, simulation, simulation_seed(root, unit.n, unit.index), max_memory)
            out.update(sim_mean=sim.mean, sim_ci95=sim.ci95, seconds_simulate=time.perf_counter() - t1)
    elif unit.task == "search":
        th0 = np.asarray(thetas[names[0]], float)
        value0 = evaluate_policy(pf, th0, R, w, damped=False).exact
        s_seed = search_seeds(root, unit.n, unit.index + 1)[unit.index]
        var = "k" if unit.layout == "code" else "n"
        s = search_best(pf, R, w, th0, value0, (search["runs"], search["steps"], search["top"]), seed=s_seed, n_jobs=numba.get_num_threads(),
                        label=f" ({unit.layout} {var} = {unit.n})", variant=variant, protocol=protocol,
                        max_memory=max_memory)
        out.update(value=s.value, from_runs=bool(s.from_runs), n_runs=s.n_runs, n_diverged=s.n_diverged,
                   seed=s.seed, theta=[float(t) for t in s.theta])
    elif unit.task == "optimize":
        r = optimize_exact(pf, [np.asarray(thetas[names[unit.index]], float)], R, w,
                           OptimizeConfig(**{k: v for k, v in optimizer.items() if k != "method"})).starts[0]
        out.update(value0=r.value0, value=r.value, pg_norm=r.pg_norm, n_iter=r.n_iter, n_eval=r.n_eval,
                   converged=bool(r.converged), message=r.message, theta=[float(t) for t in r.theta],
                   condition=r.condition, multiplier=r.multiplier, n_rejected=r.n_rejected, n_newton=r.n_newton)
    else:
        raise ValueError(f"a forest study has no task {unit.task!r}")
    out.update(seconds_table=t_table, seconds=time.perf_counter() - t0)
    return out


def optimum_unit(unit: OptimumUnit, seed: np.random.SeedSequence, *, features, standardization, source,
                 simulation, n_policies: int, max_memory=None) -> dict:
    """Simulate one forest's exact optimum (seed ``simulation_seed(seed, n, n_policies)``)."""
    spec = ForestUnit("simulate", unit.layout, unit.n, unit.alpha, unit.beta, 0, "all", True)
    world, pf, t_table = _world(spec, features, standardization, source, max_memory)
    t0 = time.perf_counter()
    sim = _simulation(pf, unit.theta, world.reward, world.weights, simulation,
                      simulation_seed(int(seed.entropy), unit.n, n_policies), max_memory)
    return {"sim_mean": sim.mean, "sim_ci95": sim.ci95, "seconds_table": t_table,
            "seconds_simulate": time.perf_counter() - t0}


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
