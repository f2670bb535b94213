"""The full-MDP simulation of several policies in a world, as one sweep of chunks of agents.

:func:`simulate_policies` runs :func:`mothfit.evaluate.simulation.simulate` for each policy
through :func:`mothfit.sweep.run_sweep`, cut into :class:`AgentChunk` units (agents ``first
.. first + agents - 1`` of one policy). A chunk's agent means concatenate to the whole
simulation's bit for bit, so the result does not depend on the chunking, the backend or a
resume; a worker of another process rebuilds the world and its table from a recipe
(:func:`mothfit.world.builder.world_recipe`).
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from functools import partial

import numpy as np

from ..core.errors import InputError
from ..world.builder import World

__all__ = ["AgentChunk", "simulate_chunk", "simulate_policies"]


@dataclass(frozen=True)
class AgentChunk:
    """A unit of :func:`simulate_policies`: agents ``first .. first + agents - 1`` of policy ``policy``."""

    policy: int
    first: int
    agents: int


def simulate_chunk(unit: AgentChunk, seed, *, world, policies, config, here=None, n_jobs=None,
                   max_memory=None) -> dict:
    """Simulate one chunk of agents (the sweep's function): ``{"agent_means", "seconds"}``.

    ``here`` is ``(world, table)`` in the caller's process; elsewhere the recipe ``world``
    builds them (:func:`mothfit.sweep.worker_build`). The simulation's root seed is the
    sweep's (``seed.entropy``): agent ``i`` draws from ``(seed, i)`` alone.
    """
    from ..sweep import worker_build
    from .simulation import SimulationConfig, simulate

    w, table = here if here is not None else worker_build(world)
    pol = policies[unit.policy]
    pf = w.policy_features(pol["features"], pol["standardization"], table=table)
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
        The simulation's root seed, every policy's (as :func:`mothfit.evaluate.evaluation.assess`).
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
    from ..evaluate.simulation import Z_95, Simulation
    from ..sweep import run_sweep
    from ..sweep.shared import in_process

    cfg = replace(config, start=world.start)
    n, size = int(cfg.agents), int(chunk_agents or cfg.agents)
    units = [AgentChunk(i, f, min(size, n - f)) for i in range(len(policies)) for f in range(0, n, size)]
    here = in_process(backend, n_jobs, len(units))
    if not here and recipe is None:
        raise InputError(f"--backend {backend} simulates in other processes, which rebuild the world from a "
                         "recipe: pass recipe=")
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
