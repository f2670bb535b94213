"""The command line of the forest study (Figs 8-9): ``python -m mothfit.forests``.

Usage::

    python -m mothfit.forests --policies moth.json refined.json --out DIR
        [--layout paper|code] [--n 2:20] [--study-n LO:HI|none] [--optimize-n LO:HI|none]
        [--best exact ac | --best exact | --best ac | --best none] [--runs R] [--steps T]
        [--top K] [--seeds J] [--variant natural|published] [--protocol paper|code]
        [--pgtol P] [--max-iter N] [--fence barrier|hold|reject|none] [--max-condition K] [--barrier-mu0 MU]
        [--newton-switch F|none] [--restart-tol F|none] [--hold-margin M]
        [--simulate AGENTS:STEPS|none] [--burn-in B]
        [--alpha A [A ...]] [--beta B [B ...]] [--seed S] [--data DIR] [--cell-size 0.23]
        [--max-memory SIZE] [--no-cache]
        [--resume] [--backend loky|threads|dask] [--scheduler ADDRESS|local:N] [--n-jobs J]

Measures named policies (``--policies [NAME=]FILE ...``; bare files are named ``moth``,
``AC``, then by their file names) in the periodic artificial forests ``--n`` of ``--layout``
(:mod:`mothfit.forests`) under every reward ``(alpha, beta)`` of ``--alpha`` x ``--beta``
(default 1 x 1): exact and damped rewards of Eq. (11); in the forests of ``--study-n``
(default all) the best policy two ways (``--best``): the actor-critic search, ``--seeds``
searches of ``--runs`` runs of ``--steps`` steps from the first policy (``R_best_AC``; seeds
``seed + n + 1000 j``), and the exact optimizer (L-BFGS-B, then SQP steps holding the fence, from every policy, in the forests
of ``--optimize-n``, default all studied); and the full-MDP simulation of every policy and of
the exact optimum (``--simulate``, agents starting uniformly). The previous-action weights
of Eq. (11) come from ``--data`` (default the data set the first policy was fitted on, which
it must be). The defaults are those of the paper's Fig 8 (``analysis/fig_artificial_forests.py``);
``--top`` is at most ``--runs`` unless given (``--runs 8`` keeps the top 8).

The artificial forests have the paper's 0.23 m cells (:mod:`mothfit.world.layouts`):
``--cell-size`` takes that size only, and a policy fitted on other cells is refused (it is
evaluated in the forest of its data, ``python -m mothfit.evaluate --data``). ``--max-memory``
bounds the largest arrays of a unit (its forest's state-space table, the simulation, the
runs of a search; default the memory available), checked for the largest forest before any
file is read; each worker process holds its own.

The units (a forest, a reward, a policy or a search: a few numbers) run through
:func:`mothfit.sweep.run_sweep` on ``--backend`` (default loky: this machine's cores); each
worker builds the state-space tables it needs. ``DIR`` holds the sweep's store (``sweep.json``,
``sweep.jsonl``, ``optimum/``; ``--resume`` continues an interrupted study) and, once every
unit is done, the tables ``forests.csv`` (one row per forest and reward), ``searches.csv``,
``optimizer.csv`` and the settings ``forests.json`` (:mod:`mothfit.forests.study`), written
atomically. Progress on stderr, one summary line per forest on stdout. Exit status 0, or 2
on bad input.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Sequence

from ..core.errors import InputError, run_cli
from ..core.files import add_overwrite_option, claim_output_dir
from ..core.memory import add_max_memory_option
from ..data.cache import add_cache_option, apply_cache_option
from ..evaluate.simulation import parse_budget
from ..forests.measure import STUDY_SIMULATION
from ..forests.study import check_study, check_study_memory, plan_from_files, study_forests
from ..forests.units import BEST, SEARCH_RUNS, SEARCH_TOP, parse_range
from ..mdp.grid import CELL_SIDE, grid_options
from ..refine.actor_critic import VARIANTS
from ..refine.optimize import OptimizeConfig
from ..refine.options import fence_config, fence_options
from ..refine.protocols import PROTOCOLS, search_counts
from ..world.reward import RewardConfig
from ._options import backend_config, backend_options, refuse_held_sweep, root_seed

__all__ = ["main", "run", "policy_names"]

#: Names of bare ``--policies`` files, in order.
DEFAULT_NAMES = ("moth", "AC")


def _log(msg: str) -> None:
    print(f"forests: {msg}", file=sys.stderr, flush=True)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m mothfit.forests",
                                description="Policies in periodic artificial forests (paper Figs 8-9), as a sweep.")
    p.add_argument("--policies", nargs="+", required=True, metavar="[NAME=]FILE",
                   help="theta.json files (same features and standardization); the first starts the searches")
    p.add_argument("--out", required=True, metavar="DIR", help="output folder: the sweep's store and the tables")
    p.add_argument("--layout", choices=("paper", "code"), default="paper",
                   help="the paper's 4n x 3n m blocks (default) or the code's 3k x 4k-cell blocks")
    p.add_argument("--n", default="2:20", help="the forests: LO:HI, N or N1,N2,... (default 2:20)")
    p.add_argument("--study-n", default=None, metavar="RANGE",
                   help="forests with searches, optimizer and simulation (default all of --n; 'none')")
    p.add_argument("--optimize-n", default=None, metavar="RANGE",
                   help="forests with the exact optimizer (default all of --study-n; 'none')")
    p.add_argument("--best", nargs="+", default=list(BEST), metavar="exact|ac|none",
                   help="R_best by the exact optimizer and/or the actor-critic search (default both)")
    p.add_argument("--runs", type=int, default=None,
                   help=f"runs of a search (default {SEARCH_RUNS}; {PROTOCOLS['code'].runs} with --protocol code)")
    p.add_argument("--steps", type=int, default=5000, help="steps per run (default 5000)")
    p.add_argument("--top", type=int, default=None,
                   help=f"final estimates a search chooses from (default {SEARCH_TOP}, at most --runs; 1 with "
                        "--protocol code)")
    p.add_argument("--seeds", type=int, default=3, help="searches per forest (default 3)")
    p.add_argument("--variant", choices=VARIANTS, default="natural",
                   help="the searches' actor-critic (default %(default)s)")
    p.add_argument("--protocol", choices=tuple(PROTOCOLS), default="paper",
                   help="the searches' choice of run (default %(default)s)")
    p.add_argument("--pgtol", type=float, default=1e-6,
                   help="the exact optimizer's tolerance on its certificate (KKT residual; default %(default)g)")
    p.add_argument("--max-iter", type=int, default=300,
                   help="the exact optimizer's iterations per start (default %(default)s)")
    fence_options(p)
    p.add_argument("--simulate", default=f"{STUDY_SIMULATION.agents}:{STUDY_SIMULATION.steps}",
                   metavar="AGENTS:STEPS|none", help="the full-MDP simulation (default %(default)s)")
    p.add_argument("--burn-in", type=int, default=STUDY_SIMULATION.burn_in,
                   help="steps discarded per agent (default %(default)s)")
    p.add_argument("--alpha", type=float, nargs="+", default=[RewardConfig.alpha], help="reward alphas (default 1)")
    p.add_argument("--beta", type=float, nargs="+", default=[RewardConfig.beta], help="reward betas (default 1)")
    p.add_argument("--seed", type=int, default=0, help="root seed of the searches and simulations (default 0)")
    p.add_argument("--data", default=None, metavar="DIR",
                   help="the data set of the weights of Eq. (11) (default: the first policy's)")
    p.add_argument("--cell-size", default=None, metavar="METRES",
                   help=f"side of the grid cells: the artificial forests have {CELL_SIDE:g} m cells (default "
                        f"{CELL_SIDE:g}; another size is refused)")
    add_max_memory_option(p)
    add_cache_option(p)
    add_overwrite_option(p)
    backend_options(p, "loky", "this machine's cores", n_jobs=True)
    return p


def policy_names(specs: Sequence[str]) -> list[tuple[str, Path]]:
    """``[NAME=]FILE`` -> (name, path): bare files are ``moth``, ``AC``, then their stems."""
    out: list[tuple[str, Path]] = []
    for i, spec in enumerate(specs):
        name, sep, path = str(spec).partition("=")
        if not sep:
            name, path = (DEFAULT_NAMES[i] if i < len(DEFAULT_NAMES) else Path(spec).stem), spec
        if not name.isidentifier() or not path:
            raise InputError(f"--policies takes [NAME=]FILE with NAME a word (letters, digits, _). Got {spec!r}.")
        if name in {n for n, _ in out} or name in ("best", "best_exact"):
            raise InputError(f"--policies: the name {name!r} is taken; give NAME=FILE")
        out.append((name, Path(path)))
    return out


def _plan(args) -> dict:
    """The checked options (everything but the files), before any is read."""
    ns = parse_range(args.n, "--n")
    study = ns if args.study_n is None else parse_range(args.study_n, "--study-n", allow_none=True)
    opt = None if args.optimize_n is None else parse_range(args.optimize_n, "--optimize-n", allow_none=True)
    best = tuple(dict.fromkeys(args.best))
    if best == ("none",):
        best = ()
    elif not set(best) <= set(BEST):
        raise InputError(f"--best takes exact, ac (or both), or none. Got {' '.join(args.best)!r} instead.")
    defaults = PROTOCOLS["code"] if args.protocol == "code" else None
    runs, top = search_counts(args.runs, args.top, defaults.runs if defaults else SEARCH_RUNS,
                              defaults.top if defaults else SEARCH_TOP)  # --top at most --runs unless given
    for name, v in (("steps", args.steps), ("max-iter", args.max_iter)):
        if v < 1:
            raise InputError(f"--{name} must be an int >= 1. Got {v} instead.")
    if args.seeds < 0:
        raise InputError(f"--seeds must be an int >= 0. Got {args.seeds} instead.")
    if not grid_options(args).is_default:  # the layouts fix their cells (world.layouts)
        raise InputError(f"--cell-size {args.cell_size}: the artificial forests have {CELL_SIDE:g} m cells, the "
                         "paper's; a policy fitted on other cells is evaluated in the forest of its data "
                         "(python -m mothfit.evaluate --data)")
    rewards = tuple((a, b) for a in args.alpha for b in args.beta)
    for a, b in rewards:
        RewardConfig(alpha=a, beta=b)  # refused here: alpha, beta > 0 and gamma > alpha
    sim = None if args.simulate == "none" else parse_budget(args.simulate, burn_in=args.burn_in, start="uniform")
    return dict(layout=args.layout, ns=tuple(ns), study_n=tuple(study), optimize_n=None if opt is None else tuple(opt),
                rewards=rewards, best=best, search=(runs, args.steps, top), seeds=args.seeds, variant=args.variant,
                protocol=args.protocol, optimizer=OptimizeConfig(max_iter=args.max_iter, pgtol=args.pgtol,
                                                                  **fence_config(args.fence, args.max_condition, args.barrier_mu0,
                                                                                args.newton_switch, args.restart_tol,
                                                                                args.hold_margin)),
                simulation=sim)


def main(argv: Sequence[str] | None = None) -> int:
    """Run the forest study of the arguments; write its tables into ``--out``."""
    args = _parser().parse_args(argv)
    args.seed = root_seed(args.seed)  # before any data is read
    settings = _plan(args)
    config = backend_config(args, "loky")
    names = policy_names(args.policies)
    apply_cache_option(args)
    out = claim_output_dir(args.out, "forests", inputs=[("--policies", f) for _, f in names],
                           overwrite=args.overwrite, resume=config.resume)
    refuse_held_sweep(out, config.resume)
    check_study_memory(settings["layout"], settings["ns"], settings["study_n"], settings["best"],
                       settings["simulation"], args.max_memory)  # the largest forest's table, before any file is read
    t0 = time.perf_counter()
    plan, info = plan_from_files(names, args.data, **settings)
    check_study(plan, seed=args.seed, out=out, resume=config.resume)  # a refusal before any table is built
    _log(f"{len(plan.units())} units: {len(plan.ns)} {plan.layout} forests x {len(plan.rewards)} reward(s), "
         f"{len(names)} policies, best {' and '.join(plan.best) or 'none'}; on {config.describe()}")
    tables = study_forests(plan, seed=args.seed, out=out, info=info, max_memory=args.max_memory,
                           **config.kwargs())
    print("\n".join(tables.report(plan, out, time.perf_counter() - t0)))
    return 0


def run(argv: Sequence[str] | None = None) -> int:
    """:func:`main` with bad input turned into one line on stderr and exit status 2."""
    return run_cli(main, argv)
