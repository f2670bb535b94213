"""The command line of the evaluator: ``python -m mothfit.evaluate``.

Usage::

    python -m mothfit.evaluate --theta A.json [B.json ...]
        [--data DIR | --forest paper:N | --forest code:K] [--alpha A] [--beta B]
        [--f-zero code|paper] [--simulate [AGENTS:STEPS]] [--burn-in B] [--seed S]
        [--n-jobs J] [--out DIR] [--max-memory SIZE]
        [--cell-size METRES] [--extent=XMIN:XMAX:YMIN:YMAX] [--no-cache]
        [--chunk-agents N] [--resume] [--backend loky|threads|dask] [--scheduler ADDRESS|local:N]

Evaluates every policy three ways in one forest: the exact expected average reward of the
reduced chain of Eq. (11), the published damped iteration, and (``--simulate``) a Monte
Carlo of the full MDP (``mothfit.evaluate.simulation``), with the exact gradient of Eq. (11)'s average
reward (``mothfit.evaluate.gradient``). The forest is the experimental one of ``--data`` (default: the
data set the first theta was fitted on) or an artificial one (``mothfit.forests``); the
action frequencies of Eq. (11) always come from the data set. The state-space table is built
once for all theta files. The grid of the experimental forest is built with ``--cell-size``
and ``--extent`` (defaults: the published 0.23 m, the data's bounding box); a theta fitted on
another grid is refused (:func:`mothfit.fit.theta.check_grid`), and so is one whose cell size is
not the 0.23 m of an artificial forest. Writes in ``--out``: ``evaluation.json``, ``stationary.npz``
(reward, pi_i, damped_i) and ``stationary.png`` (Fig 6 style).

The simulation is a sweep (:func:`mothfit.evaluate.agents.simulate_policies`) of chunks of
``--chunk-agents`` agents of each policy, whose agent means concatenate to the whole
simulation's bit for bit. Without ``--backend``, one unit per policy runs here on ``--n-jobs``
numba threads (as one call of :func:`mothfit.evaluate.simulation.simulate`); ``--backend loky|threads``
spreads chunks (default 1/8 of the agents) over ``--n-jobs`` workers, ``dask`` over a cluster
(its workers build the world and its table themselves, from the data folder at the same path).
The finished chunks are kept in ``--out`` (``sweep.json``, ``sweep.jsonl``): ``--resume``
continues an interrupted simulation; without it they are replaced.
"""

from __future__ import annotations

import argparse
import sys
import time
from dataclasses import replace
from pathlib import Path
from typing import Sequence

import numpy as np

from .. import __version__
from ..core import plotting
from ..core.errors import InputError, run_cli
from ..core.memory import add_max_memory_option, check_memory
from ..core.files import atomic_path, prepare_output_dir, write_json
from ..data.cache import add_cache_option, apply_cache_option
from ..world.builder import FOG_EVAL
from ..evaluate.evaluation import assess_policy
from ..features import table_nbytes
from ..mdp.grid import CELL_SIDE, N_HEADINGS, add_grid_options, grid_options
from ..fit.theta import check_theta, recorded_data_dir
from ..world.reward import RewardConfig
from ..evaluate.simulation import DEFAULT_AGENTS, DEFAULT_BURN_IN, DEFAULT_STEPS, parse_budget, simulation_nbytes
from ..fit.theta import check_grid, load_theta
from ..refine.optimize import MAX_CONDITION

#: Rounding unit of float64: the relative error of each entry of the chain.
EPS = float(np.finfo(float).eps)
from ..world.builder import experimental_world, forest_world, parse_forest, world_recipe
from ..evaluate.agents import simulate_policies
from ._options import backend_config, backend_options, fresh_store

__all__ = ["main", "run"]

#: Default output folder.
DEFAULT_OUT = "out/evaluate"


def _log(msg: str) -> None:
    print(f"evaluate: {msg}", file=sys.stderr, flush=True)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m mothfit.evaluate",
                                description="Evaluate policies (theta.json files) three ways in one forest.")
    p.add_argument("--theta", nargs="+", required=True, metavar="FILE", help="theta.json files")
    where = p.add_mutually_exclusive_group()
    where.add_argument("--data", default=None, metavar="DIR",
                       help="the experimental forest of this data folder (default: the first theta's data set)")
    where.add_argument("--forest", default=None, metavar="LAYOUT:N",
                       help="an artificial forest: paper:N (blocks of 4N x 3N m) or code:K (3K x 4K cells)")
    p.add_argument("--alpha", type=float, default=RewardConfig.alpha, help="reward alpha (default 1)")
    p.add_argument("--beta", type=float, default=RewardConfig.beta, help="reward beta (default 1)")
    p.add_argument("--f-zero", choices=("code", "paper"), default="code",
                   help="f(0) = -1 (code, default) or -0.1 (paper)")
    p.add_argument("--simulate", nargs="?", const="", default=None, metavar="AGENTS:STEPS",
                   help=f"also simulate the full MDP (bare: the default budget, {DEFAULT_AGENTS} agents x "
                        f"{DEFAULT_STEPS} steps)")
    p.add_argument("--burn-in", type=int, default=DEFAULT_BURN_IN,
                   help=f"steps per agent discarded (default {DEFAULT_BURN_IN})")
    p.add_argument("--seed", type=int, default=0, help="root seed of the simulation (default 0)")
    p.add_argument("--n-jobs", type=int, default=None,
                   help="threads of the simulation, or workers of --backend (default all cores)")
    p.add_argument("--chunk-agents", type=int, default=None, metavar="N",
                   help="agents per unit of the simulation (default all without --backend, else 1/8 of them)")
    p.add_argument("--out", default=DEFAULT_OUT, metavar="DIR", help=f"output folder (default {DEFAULT_OUT})")
    add_max_memory_option(p)
    add_grid_options(p)
    add_cache_option(p)
    backend_options(p, "serial", "one simulation per policy in this process, on --n-jobs numba threads")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Evaluate the theta files; print a table, write the outputs. Exit 0, or 2 on bad input."""
    args = _parser().parse_args(argv)
    budget = None if args.simulate is None else parse_budget(args.simulate, burn_in=args.burn_in)
    if args.n_jobs is not None and args.n_jobs < 1:
        raise InputError(f"--n-jobs must be an int >= 1. Got {args.n_jobs} instead.")
    if args.chunk_agents is not None and args.chunk_agents < 1:
        raise InputError(f"--chunk-agents must be an int >= 1. Got {args.chunk_agents} instead.")
    config = backend_config(args, "serial")
    chunk = args.chunk_agents
    if budget is not None and chunk is None and config.backend != "serial":
        chunk = max(1, -(-budget.agents // 8))
    reward_cfg = RewardConfig(alpha=args.alpha, beta=args.beta, f_zero=args.f_zero)
    spec = parse_forest(args.forest) if args.forest else None
    grid = grid_options(args)
    if spec is not None and (args.cell_size is not None or args.extent is not None):
        raise InputError(f"--cell-size and --extent set the grid of the experimental forest (--data); "
                         f"--forest {args.forest} has its own grid of {CELL_SIDE:g} m cells")
    apply_cache_option(args)
    out = prepare_output_dir(args.out)
    t_start = time.perf_counter()
    files = [Path(t) for t in args.theta]
    tfs = [load_theta(f) for f in files]
    for tf, f in zip(tfs, files):
        check_theta(tf, str(f))  # features the evaluator computes, a standardization for them
    data_dir = args.data if args.data is not None else recorded_data_dir(tfs[0], files[0])
    world = (experimental_world(data_dir, reward_cfg, grid) if spec is None
             else forest_world(spec, data_dir, reward_cfg))
    hint = None if spec is None else (f"an artificial forest (--forest) has {CELL_SIDE:g} m cells; "
                                      "evaluate this theta in the forest of its data (--data)")
    for tf, f in zip(tfs, files):  # the fit's grid (an artificial forest: its cell size), or refused
        check_grid(tf, str(f), world.grid, world.fingerprint if spec is None else None, world.data_dir, hint)
    if spec is None:
        for tf, f in zip(tfs, files):
            check_theta(tf, str(f), Path(world.data_dir), world.fingerprint, grid=grid)
    headings = None if budget is not None else "eval"
    n_h = N_HEADINGS if budget is not None else 8
    check_memory(table_nbytes(world.grid, n_h), f"the state-space table ({world.grid.n_x} x {world.grid.n_y} "
                 f"cells, {n_h} headings)", "evaluate in a smaller forest", args.max_memory)
    if budget is not None:
        check_memory(simulation_nbytes(world.grid, budget.agents) + table_nbytes(world.grid, n_h),
                     "the state-space table and the simulation's state scores",
                     "simulate a smaller forest or drop --simulate", args.max_memory)
    _log(f"{world.describe()}; building the state-space table ({n_h} headings) ...")
    t0 = time.perf_counter()
    table = world.table(headings=headings, max_memory=args.max_memory)
    _log(f"table {table.nbytes / 1e9:.2f} GB in {time.perf_counter() - t0:.1f} s")
    reports = []
    for i, (tf, f) in enumerate(zip(tfs, files)):
        rep = assess_policy(world, table, tf, max_memory=args.max_memory)
        reports.append(rep)
        _log(f"{i + 1}/{len(files)} {f}: exact {rep.evaluation.exact:.5f}, damped {rep.evaluation.damped:.5f}")
        if not rep.condition <= MAX_CONDITION:
            _log(f"warning: {f}: the reduced chain is ill-conditioned (condition {rep.condition:.1e} > "
                 f"{MAX_CONDITION:.0e}): its exact value is determined only to about "
                 f"{min(rep.condition * EPS, 1.0):.0e}; see docs/evaluate.md")
    if budget is not None:
        fresh_store(out, config.resume, _log, "chunks of agents")
        sims = simulate_policies(world, table, [(tf.features, tf.standardization, tf.theta) for tf in tfs], budget,
                                 args.seed, recipe=world_recipe(world, grid), chunk_agents=chunk, n_jobs=args.n_jobs,
                                 backend=config.backend, scheduler=config.scheduler, store=out,
                                 resume=config.resume, max_memory=args.max_memory)
        for i, (rep, sim, f) in enumerate(zip(reports, sims, files)):
            rep.evaluation.seconds["simulated"] = sim.seconds
            reports[i] = replace(rep, simulated=sim)
            _log(f"{i + 1}/{len(files)} {f}: simulated {sim.mean:.5f} +- {sim.ci95:.5f}")

    doc = {"forest": world.to_dict(), "reward": reward_cfg.to_dict(), "fog": FOG_EVAL,
           "policies": [dict(theta_file=str(f), **rep.to_dict()) for f, rep in zip(files, reports)],
           "seconds": time.perf_counter() - t_start, "mothfit_version": __version__}
    write_json(doc, out / "evaluation.json")
    with atomic_path(out / "stationary.npz") as tmp:
        with open(tmp, "wb") as fh:
            arrays = {"reward": world.reward}
            for i, rep in enumerate(reports):
                arrays[f"pi_{i}"] = rep.evaluation.pi
                arrays[f"damped_{i}"] = rep.evaluation.p_damped
            np.savez_compressed(fh, **arrays)
    titles = [f"({chr(97 + i)}) {f.name}: exact R = {rep.evaluation.exact:.4f}" for i, (f, rep) in
              enumerate(zip(files, reports))]
    fig = plotting.stationary_maps([rep.evaluation.pi for rep in reports], titles, world.grid, world.trees,
                                   suptitle="Stationary distribution of the reduced chain (Eq. 11); trees in black")
    plotting.save(fig, out / "stationary.png")

    width = max(len(str(f)) for f in files)
    head = f"{'theta':<{width}}  {'exact':>9}  {'damped':>9}  {'|gradient|':>10}"
    if budget is not None:
        head += f"  {'simulated':>9}  {'ci95':>8}"
    print(f"forest: {world.describe()}; reward alpha {reward_cfg.alpha}, beta {reward_cfg.beta}")
    print(head)
    for f, rep in zip(files, reports):
        row = (f"{str(f):<{width}}  {rep.evaluation.exact:>9.5f}  {rep.evaluation.damped:>9.5f}  "
               f"{np.max(np.abs(rep.gradient)):>10.3e}")
        if rep.simulated is not None:
            row += f"  {rep.simulated.mean:>9.5f}  {rep.simulated.ci95:>8.5f}"
        print(row)
    print(f"wrote {out / 'evaluation.json'}, stationary.npz, stationary.png "
          f"({time.perf_counter() - t_start:.1f} s)")
    return 0


def run(argv: Sequence[str] | None = None) -> int:
    """:func:`main` with bad input turned into one line on stderr and exit status 2."""
    return run_cli(main, argv)
