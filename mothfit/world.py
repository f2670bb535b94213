"""The world a policy is evaluated in: a forest, its grid, reward map and Eq. (11) weights.

A :class:`World` gathers what every evaluation of a policy needs besides theta: the trees
that features and reward see (for an artificial forest, the block's tree and its periodic
copies), the grid the agent lives on (periodic), the reward map of Eqs. (9)-(10), the
previous-action weights of Eq. (11) (the symmetrized action frequencies of the data set)
and where agents start (the data's empirical occupancy in the experimental forest, uniform in
an artificial one, section 10 of the conventions). It builds the state-space feature table
on demand. :func:`experimental_world` and :func:`forest_world` make one from a data folder.

:func:`simulate_policies` runs the full-MDP simulation (:func:`mothfit.simulate.simulate`) of
several policies in a world as one sweep (:func:`mothfit.sweep.run_sweep`) of chunks of agents
(:class:`AgentChunk`): agents ``first .. first + agents - 1`` of a policy, whose agent means
concatenate to the whole simulation's bit for bit; a worker of another process rebuilds the
world and its table from a recipe (:func:`world_recipe`, :func:`world_and_table`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields, replace
from functools import partial

import numpy as np
import pandas as pd

from ._io import InputError
from .chain import action_frequencies, empirical_occupancy, eval_headings
from .data import load_dataset
from .evaluate import FOG_EVAL
from .forests import artificial_forest
from .grid import Grid, GridSpec
from .reward import RewardConfig, reward_map
from .samples import samples_from_dataset

__all__ = ["World", "parse_forest", "experimental_world", "forest_world", "AgentChunk", "world_recipe",
           "world_and_table", "simulate_chunk", "simulate_policies"]


@dataclass(frozen=True)
class World:
    """A forest to evaluate policies in.

    Attributes
    ----------
    kind : str
        ``"experimental"``, ``"paper:N"`` or ``"code:K"``.
    grid : Grid
    trees : DataFrame
        x, y, r of every tree features and reward see.
    reward : ndarray of shape (n_x, n_y)
    weights : ndarray of shape (19,)
        Previous-action distribution of Eq. (11).
    occupancy : ndarray of shape (n_cells,) or None
        Empirical occupancy (experimental forest), None for an artificial forest.
    data_dir, fingerprint : str
        The data set the weights (and the experimental forest) come from.
    """

    kind: str
    grid: Grid
    trees: pd.DataFrame = field(repr=False)
    reward: np.ndarray = field(repr=False)
    weights: np.ndarray = field(repr=False)
    occupancy: np.ndarray | None = field(repr=False)
    data_dir: str
    fingerprint: str
    reward_config: RewardConfig = RewardConfig()

    @property
    def start(self) -> str:
        """Where simulated agents and the damped iteration start."""
        return "occupancy" if self.occupancy is not None else "uniform"

    def table(self, headings=None, max_memory=None):
        """The state-space table at fog 6.6: all 72 headings, or ``"eval"`` for Eq. (11)'s 8."""
        from .features import state_space_table

        hs = eval_headings() if isinstance(headings, str) and headings == "eval" else headings
        return state_space_table(self.trees, self.grid, fog=FOG_EVAL, headings=hs, max_memory=max_memory)

    def describe(self) -> str:
        return (f"{self.kind} forest ({len(self.trees)} trees, grid {self.grid.n_x} x {self.grid.n_y}); "
                f"weights from {self.data_dir}")

    def to_dict(self) -> dict:
        return {"kind": self.kind, "data_dir": self.data_dir, "fingerprint": self.fingerprint,
                "n_trees": int(len(self.trees)), "grid": {**self.grid.to_dict(), "cell_size": self.grid.cell_size},
                "fog": FOG_EVAL,
                "start": self.start}


def parse_forest(spec: str) -> tuple[str, int]:
    """``paper:N`` or ``code:K`` -> (layout, size)."""
    layout, _, n = str(spec).partition(":")
    try:
        size = int(n)
    except ValueError:
        size = 0
    if layout not in ("paper", "code") or size < 1:
        raise InputError(f"--forest takes paper:N or code:K with an int >= 1. Got {spec!r} instead.")
    return layout, size


def _data_weights(data_dir, grid: GridSpec | None = None):
    ds = load_dataset(data_dir, grid)
    samples = samples_from_dataset(ds)
    return ds, samples, action_frequencies(samples["action"].to_numpy())


def experimental_world(data_dir, reward_config: RewardConfig = RewardConfig(),
                       grid: GridSpec | None = None) -> World:
    """The experimental forest of a data folder, with its weights and occupancy.

    ``grid`` sets the cell size and extent (default: the published 0.23 m cells over the data).
    """
    ds, samples, w = _data_weights(data_dir, grid)
    occ = empirical_occupancy(samples["cell_x"].to_numpy(), samples["cell_y"].to_numpy(), ds.grid)
    return World("experimental", ds.grid, ds.forest, reward_map(ds.forest, ds.grid, reward_config), w, occ,
                 str(ds.data_dir), str(ds.fingerprint), reward_config)


def forest_world(spec: tuple[str, int] | str, data_dir, reward_config: RewardConfig = RewardConfig()) -> World:
    """An artificial forest (``mothfit.forests``), with the weights of a data folder."""
    layout, n = parse_forest(spec) if isinstance(spec, str) else spec
    ds, _, w = _data_weights(data_dir)
    af = artificial_forest(n, layout=layout)
    return World(f"{layout}:{n}", af.grid, af.forest, reward_map(af.forest, af.grid, reward_config), w, None,
                 str(ds.data_dir), str(ds.fingerprint), reward_config)


@dataclass(frozen=True)
class AgentChunk:
    """A unit of :func:`simulate_policies`: agents ``first .. first + agents - 1`` of policy ``policy``."""

    policy: int
    first: int
    agents: int


def world_recipe(world: World, grid: GridSpec | None = None) -> dict:
    """How a worker rebuilds ``world`` and its 72-heading table (:func:`world_and_table`)."""
    grid = GridSpec() if grid is None else grid
    rc = world.reward_config
    return {"builder": "mothfit.world:world_and_table",
            "args": {"kind": world.kind, "data_dir": world.data_dir, "fingerprint": world.fingerprint,
                     "grid": {"cell_size": grid.cell_size, "extent": None if grid.extent is None else list(grid.extent)},
                     "reward": {f.name: getattr(rc, f.name) for f in fields(rc)}}}


def world_and_table(kind: str, data_dir: str, fingerprint: str, grid: dict, reward: dict):
    """The world of :func:`world_recipe` and its state-space table over all 72 headings.

    Raises
    ------
    InputError
        The data folder holds another data set here than the client's.
    """
    cfg = RewardConfig(**reward)
    spec = GridSpec(grid["cell_size"], None if grid["extent"] is None else tuple(grid["extent"]))
    world = experimental_world(data_dir, cfg, spec) if kind == "experimental" else forest_world(kind, data_dir, cfg)
    if world.fingerprint != fingerprint:
        raise InputError(f"{data_dir}: holds the data set {world.fingerprint} here, not {fingerprint}: give every "
                         "worker the same data at the same path")
    return world, world.table()


def simulate_chunk(unit: AgentChunk, seed, *, world, policies, config, here=None, n_jobs=None,
                   max_memory=None) -> dict:
    """Simulate one chunk of agents (the sweep's function): ``{"agent_means", "seconds"}``.

    ``here`` is ``(world, table)`` in the caller's process; elsewhere the recipe ``world``
    builds them (:func:`mothfit.sweep.worker_build`). The simulation's root seed is the
    sweep's (``seed.entropy``): agent ``i`` draws from ``(seed, i)`` alone.
    """
    from .features import Standardization
    from .policy_features import PolicyFeatures
    from .simulate import SimulationConfig, simulate
    from .sweep import worker_build

    w, table = here if here is not None else worker_build(world)
    pol = policies[unit.policy]
    pf = PolicyFeatures.compile(table, tuple(pol["features"]), Standardization.from_dict(pol["standardization"]))
    cfg = SimulationConfig(**{**config, "agents": int(unit.agents)})
    sim = simulate(pf, np.asarray(pol["theta"], float), w.reward, w.weights, cfg, occupancy=w.occupancy,
                   seed=int(seed.entropy), n_jobs=n_jobs, max_memory=max_memory, first_agent=int(unit.first))
    return {"agent_means": sim.agent_means, "seconds": sim.seconds}


def simulate_policies(world: World, table, policies, config, seed: int = 0, *, recipe: dict | None = None,
                      chunk_agents: int | None = None, n_jobs: int | None = None, backend: str = "serial",
                      scheduler=None, store=None, resume: bool = False, max_memory=None, progress: bool = True):
    """The full-MDP simulation of each policy in ``world``, as a sweep of chunks of agents.

    Parameters
    ----------
    world, table : World and its 72-heading state-space table
    policies : sequence of (features, standardization dict, theta)
    config : SimulationConfig
        The budget; its start is the world's (occupancy, or uniform in an artificial forest).
    seed : int
        The simulation's root seed, every policy's (as :func:`mothfit.evaluate.assess`).
    chunk_agents : int, optional
        Agents per unit (default all: one unit per policy).
    n_jobs : int, optional
        ``serial``: numba's threads of each simulation; ``threads`` / ``loky``: workers.
    backend, scheduler, store, resume
        Of :func:`mothfit.sweep.run_sweep`; ``loky`` (several workers) and ``dask`` workers
        rebuild the world from ``recipe`` (:func:`world_recipe`).

    Returns
    -------
    list of Simulation
        Equal bit for bit to ``simulate(...)`` of all the agents at once, whatever the chunks.
    """
    from .simulate import Z_95, Simulation
    from .sweep import run_sweep
    from .sweep.shared import in_process

    cfg = replace(config, start=world.start)
    n, size = int(cfg.agents), int(chunk_agents or cfg.agents)
    units = [AgentChunk(i, f, min(size, n - f)) for i in range(len(policies)) for f in range(0, n, size)]
    here = in_process(backend, n_jobs, len(units))
    if not here and recipe is None:
        raise InputError(f"simulate_policies: --backend {backend} runs in other processes, which need recipe=")
    fn = partial(simulate_chunk, here=(world, table) if here else None, max_memory=max_memory,
                 n_jobs=(n_jobs if backend == "serial" else 1) if here else None)
    params = {"world": recipe, "config": {"agents": n, "steps": int(cfg.steps), "burn_in": int(cfg.burn_in),
                                          "start": cfg.start},
              "policies": [{"features": list(f), "standardization": dict(s), "theta": [float(t) for t in th]}
                           for f, s, th in policies]}
    rows = run_sweep(fn, units, seed=seed, params=params, name="simulation", backend=backend, n_jobs=n_jobs,
                     scheduler=scheduler, store=store, resume=resume, progress=progress).to_dict("records")
    out = []
    for i in range(len(policies)):
        mine = sorted((r for r in rows if r["policy"] == i), key=lambda r: r["first"])
        means = np.concatenate([np.asarray(r["agent_means"], dtype=np.float64) for r in mine])
        sd = float(means.std(ddof=1)) if means.size > 1 else float("nan")
        out.append(Simulation(float(means.mean()), Z_95 * sd / np.sqrt(means.size), means, cfg, int(seed),
                              float(sum(r["seconds"] for r in mine))))
    return out
