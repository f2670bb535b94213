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
(reward, pi_i, damped_i) and ``stationary.png`` (Fig 6 style); all of it is
:func:`mothfit.evaluate.job.evaluate_theta_files`'s work.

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
from typing import Sequence

from ..core.errors import run_cli
from ..core.files import add_overwrite_option, claim_output_dir
from ..core.memory import add_max_memory_option
from ..data.cache import add_cache_option, apply_cache_option
from ..evaluate.job import EvaluateJob, evaluate_theta_files
from ..evaluate.simulation import DEFAULT_AGENTS, DEFAULT_BURN_IN, DEFAULT_STEPS, parse_budget
from ..mdp.grid import add_grid_options, grid_options
from ..world.reward import RewardConfig
from ._options import backend_config, backend_options, root_seed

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
    add_overwrite_option(p)
    backend_options(p, "serial", "one simulation per policy in this process, on --n-jobs numba threads")
    return p


def main(argv: Sequence[str] | None = None) -> int:
    """Evaluate the theta files; print a table, write the outputs. Exit 0, or 2 on bad input."""
    args = _parser().parse_args(argv)
    args.seed = root_seed(args.seed)  # before any data is read
    budget = None if args.simulate is None else parse_budget(args.simulate, burn_in=args.burn_in)
    sweep = backend_config(args, "serial")
    job = EvaluateJob(thetas=tuple(args.theta), data=args.data, forest=args.forest, grid=grid_options(args),
                      reward=RewardConfig(alpha=args.alpha, beta=args.beta, f_zero=args.f_zero), simulation=budget,
                      seed=args.seed, n_jobs=args.n_jobs, chunk_agents=args.chunk_agents, max_memory=args.max_memory,
                      backend=sweep.backend, scheduler=sweep.scheduler, resume=sweep.resume)
    apply_cache_option(args)
    out = claim_output_dir(args.out, "evaluate", inputs=[("--theta", t) for t in args.theta],
                           overwrite=args.overwrite, resume=sweep.resume)
    print("\n".join(evaluate_theta_files(job, out, log=_log).report()))
    return 0


def run(argv: Sequence[str] | None = None) -> int:
    """:func:`main` with bad input turned into one line on stderr and exit status 2."""
    return run_cli(main, argv)
