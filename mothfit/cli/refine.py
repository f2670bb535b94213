"""The command line of the refinement: ``python -m mothfit.refine``.

Usage::

    python -m mothfit.refine --theta theta.json --runs 1000 --steps 100000 --top 10 --out DIR
                             [--data DIR] [--seed S] [--n-jobs N] [--actor code|paper]
                             [--variant natural|published] [--protocol paper|code] [--a0 zero|damped|exact]
                             [--alpha A] [--beta B] [--f-zero code|paper] [--max-memory SIZE]
                             [--cell-size METRES] [--extent=XMIN:XMAX:YMIN:YMAX] [--no-cache]
                             [--resume] [--backend threads|loky|dask] [--scheduler ADDRESS|local:N]
    python -m mothfit.refine --method exact --theta theta.json --out DIR [--starts K]
                             [--ac-runs RUNS_CSV] [--bound B|none] [--max-iter N] [--max-eval N]
                             [--fence barrier|hold|reject|none] [--max-condition K] [--barrier-mu0 MU] [...]

``--method ac`` (the default, the paper's) is described below: ``--variant natural`` (default,
climbs) or ``published`` (the step-4 script's timing), ``--a0`` the estimate's start (default
the variant's: ``exact``, ``zero``), ``--protocol paper`` (default; the ``--top`` highest final
estimates evaluated exactly, the best kept) or ``code`` (the largest final estimate kept, no
evaluation in the choice, not even against the moth policy); ``--runs`` / ``--top`` default to
the protocol's (:data:`mothfit.refine.protocols.PROTOCOLS`: 1000 / 10, 20 / 1; ``--top`` at most
``--runs`` unless given). ``--method exact`` climbs the
exact Eq. (11) reward (:func:`mothfit.refine.exact_refine.refine_exact`) by L-BFGS-B, then SQP
steps holding the reduced chain's conditioning ``--hold-margin`` inside ``--max-condition``
(default 1e10; ``--fence hold``, the default; ``barrier``: a log barrier to the end;
``reject``: the points beyond it rejected; ``none``), from the theta
and K - 1 more starts (perturbations of it, seeded by ``--seed``, or the best K - 1 runs of an
earlier ``--method ac`` refinement's runs.csv), and writes the same five kinds of output:
theta.json (``solver = "exact-gradient"``), evaluation.json, runs.csv (one row per start,
with its traces of J and of the certificate: the KKT residual, the projected gradient norm
where the fence does not bind), traces.png (J against the
iteration) and stationary.npz; the kept-moth rule is the same.

Checks the arguments and the output folder before anything is read; reads ``theta.json``
(:mod:`mothfit.fit.theta`) and the data set it names (or ``--data``); checks the theta
(:func:`mothfit.fit.theta.check_theta`) and the memory of the state-space feature table
before it is built; then runs :func:`mothfit.refine.ac_refine.refine_policy` (paper Algorithm 1 and
the exact evaluation of Eq. 11) and writes in ``--out`` (all of it is
:func:`mothfit.refine.job.refine_theta_file`'s work):

``theta.json``        the refined theta, same schema and standardization; ``solver`` is
                      ``"lstd-actor-critic"`` and ``certificates.refinement`` records the
                      provenance (source file, seeds, configuration, rewards).  If no run
                      reaches the moth policy's exact Eq. (11) reward, the moth theta is
                      kept: same theta and ``solver``, ``certificates.refinement.kept`` is
                      ``"moth"`` with a note (and the command says so on stdout and stderr)
``runs.csv``          one row per run: run, seed, variant, a0, protocol, estimate, seconds,
                      n_singular, diverged, theta_<name>, top, exact, best
``evaluation.json``   exact and damped average reward of the starting policy and of the best
                      run (``"refined"``), which one was kept (``"kept"``), the number of
                      diverged runs (``"n_diverged"``), the top runs' exact rewards, forest,
                      reward and actor-critic parameters; ``variant``, ``a0``, ``a0_value``
                      and ``protocol`` (also in ``certificates.refinement``)
``estimates.png``     the average-reward estimate a_k over steps of the top runs
``stationary.npz``    reward map and stationary distributions (for ``analysis/fig_stationary.py``)

``sweep.json``, ``sweep.jsonl`` the runs' store (:func:`mothfit.sweep.run_sweep`): one line per
                      finished run; ``--resume`` continues an interrupted refinement (the
                      same options, or refused); without it an earlier store is replaced

The runs go through :func:`mothfit.refine.actor_critic.run_many`: ``--backend threads`` (default)
shares the table built here between ``--n-jobs`` threads; ``loky`` (processes of this machine)
and ``dask`` (``--scheduler``, ``docs/cluster.md``) workers build the table themselves from
the data folder (at the same path), once per process; the runs' results are the same bit for
bit. Progress goes to stderr, with one line for runs that diverged (non-finite theta; they are
excluded); the summary to stdout. Exit status 0, or 2 on bad input.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

from ..core.errors import InputError, run_cli
from ..core.files import add_overwrite_option, claim_output_dir
from ..core.memory import add_max_memory_option
from ..data.cache import add_cache_option, apply_cache_option
from ..mdp.grid import add_grid_options, grid_options
from ..refine.actor_critic import A0_RULES, VARIANTS, ActorCriticConfig
from ..refine.job import RefineJob, refine_theta_file
from ..refine.optimize import DEFAULT_BOUND, OptimizeConfig
from ..refine.options import bound as _bound
from ..refine.options import fence_config, fence_options
from ..refine.protocols import PROTOCOLS, search_counts
from ..world.reward import RewardConfig
from ._options import backend_config, backend_options, root_seed
from ._options import count as _count

#: Defaults of the options of one method only (None in the parser, to tell them apart).
_AC_DEFAULTS = {"protocol": "paper", "variant": "natural", "a0": None, "runs": None, "steps": 100_000,
                "top": None, "actor": "code"}  # runs, top: the protocol's; a0: the variant's
_EXACT_DEFAULTS = {"starts": "1", "ac_runs": None, "bound": str(DEFAULT_BOUND), "max_iter": str(OptimizeConfig.max_iter),
                   "max_eval": None, "fence": None, "max_condition": None, "barrier_mu0": None,
                   "newton_switch": None, "restart_tol": None}

__all__ = ["main", "run"]


def _log(msg: str) -> None:
    print(f"refine: {msg}", file=sys.stderr, flush=True)


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="python -m mothfit.refine",
        description="Refine the moth policy with the LSTD actor-critic (or, --method exact, by "
                    "L-BFGS-B, then SQP steps holding the conditioning fence, on the exact Eq. 11 "
                    "reward) and evaluate both (Table 1, Figs 5-6).")
    p.add_argument("--theta", required=True, metavar="FILE", help="theta.json of the moth policy")
    p.add_argument("--method", choices=("ac", "exact"), default="ac",
                   help="ac: the LSTD actor-critic (paper Algorithm 1, default); exact: L-BFGS-B, then "
                        "SQP steps holding the conditioning fence, on the exact Eq. (11) reward with its "
                        "exact gradient")
    p.add_argument("--runs", type=int, default=None,
                   help="--method ac: actor-critic runs (default the protocol's: paper 1000, code 20)")
    p.add_argument("--steps", type=int, default=None, help="--method ac: steps per run (default 100000)")
    p.add_argument("--top", type=int, default=None,
                   help="--method ac: highest final estimates the run is chosen from (default the protocol's: "
                        "paper 10, evaluated exactly; code 1; at most --runs)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--data", default=None, metavar="DIR",
                   help="forest and samples (default: the data set recorded in theta.json)")
    p.add_argument("--seed", type=int, default=0,
                   help="root seed of the runs, or of the perturbed starts of --method exact (default 0)")
    p.add_argument("--n-jobs", type=int, default=-1, help="parallel workers of threads or loky (default all cores)")
    p.add_argument("--actor", choices=("code", "paper"), default=None,
                   help="--method ac: actor update rule (default: the published code's)")
    p.add_argument("--variant", choices=VARIANTS, default=None,
                   help="--method ac: natural (default; the critic with the current trace, climbs) or "
                        "published (the step-4 script's timing)")
    p.add_argument("--protocol", choices=tuple(PROTOCOLS), default=None,
                   help="--method ac: paper (default; top runs by final estimate evaluated exactly, the "
                        "best kept) or code (the largest final estimate kept, no evaluation)")
    p.add_argument("--a0", choices=A0_RULES, default=None,
                   help="--method ac: start of the average-reward estimate: 0, or the moth policy's "
                        "damped or exact Eq. (11) reward (default: exact for natural, zero for published)")
    p.add_argument("--starts", default=None, metavar="K",
                   help="--method exact: K starts, the theta and K - 1 more (default 1)")
    p.add_argument("--ac-runs", default=None, metavar="RUNS_CSV",
                   help="--method exact: the K - 1 extra starts are the best runs of this runs.csv of "
                        "a --method ac refinement (by exact reward, then estimate), not perturbations")
    p.add_argument("--bound", default=None, metavar="B",
                   help=f"--method exact: box |theta_j| <= B (default {DEFAULT_BOUND:g}; 'none': no box)")
    p.add_argument("--max-iter", default=None, metavar="N",
                   help=f"--method exact: iterations per start, L-BFGS-B's and SQP steps (default {OptimizeConfig.max_iter})")
    p.add_argument("--max-eval", default=None, metavar="N",
                   help="--method exact: evaluations of J and its gradient per start (default no limit)")
    fence_options(p, "--method exact: ")
    p.add_argument("--alpha", type=float, default=RewardConfig.alpha, help="reward alpha (default 1)")
    p.add_argument("--beta", type=float, default=RewardConfig.beta, help="reward beta (default 1)")
    p.add_argument("--f-zero", choices=("code", "paper"), default="code",
                   help="f(0) = -1 (code, default) or -0.1 (paper)")
    add_max_memory_option(p)
    add_grid_options(p)
    add_cache_option(p)
    add_overwrite_option(p)
    backend_options(p, "threads", "they share the table built here, --n-jobs of them")
    return p


def _method_options(args) -> dict:
    """The options of ``--method`` as :class:`RefineJob` fields; the other method's refused."""
    mine, other = (_AC_DEFAULTS, _EXACT_DEFAULTS) if args.method == "ac" else (_EXACT_DEFAULTS, _AC_DEFAULTS)
    for name in other:
        if getattr(args, name) is not None:
            raise InputError(f"--{name.replace('_', '-')} applies to --method "
                             f"{'exact' if args.method == 'ac' else 'ac'} only, not --method {args.method}")
    for name, default in mine.items():
        if getattr(args, name) is None:
            setattr(args, name, default)
    if args.method == "exact":
        max_eval = None if args.max_eval is None else _count("max-eval", args.max_eval)
        if max_eval == 1:
            raise InputError("--max-eval must be an int >= 2 (the start is one evaluation). Got '1' instead.")
        fence = fence_config(args.fence, args.max_condition, args.barrier_mu0, args.newton_switch, args.restart_tol,
                             args.hold_margin)
        return {"starts": _count("starts", args.starts), "ac_runs": None if args.ac_runs is None else Path(args.ac_runs),
                "optimizer": OptimizeConfig(max_iter=_count("max-iter", args.max_iter), bound=_bound(args.bound),
                                            max_eval=max_eval, **fence)}
    protocol = PROTOCOLS[args.protocol]
    runs, top = search_counts(args.runs, args.top, protocol.runs, protocol.top)  # --top at most --runs unless given
    if args.steps < 1:
        raise InputError(f"--steps must be an int >= 1. Got {args.steps} instead.")
    return {"runs": runs, "top": top, "protocol": args.protocol,
            "actor_critic": ActorCriticConfig(steps=args.steps, actor=args.actor, variant=args.variant, a0=args.a0,
                                              record_every=max(1, args.steps // 200))}


def main(argv: Sequence[str] | None = None) -> int:
    """Refine ``--theta`` (``--method ac`` or ``exact``) and write the five outputs into ``--out``."""
    args = _parser().parse_args(argv)
    args.seed = root_seed(args.seed)  # before any data is read
    sweep = backend_config(args, "threads")
    if args.method == "exact" and (sweep.backend != "threads" or sweep.resume):
        raise InputError("--backend, --scheduler and --resume apply to --method ac (its runs), not --method exact")
    job = RefineJob(theta=Path(args.theta), method=args.method, data=args.data, grid=grid_options(args),
                    reward=RewardConfig(alpha=args.alpha, beta=args.beta, f_zero=args.f_zero), seed=args.seed,
                    n_jobs=args.n_jobs, max_memory=args.max_memory, backend=sweep.backend,
                    scheduler=sweep.scheduler, resume=sweep.resume, **_method_options(args))
    apply_cache_option(args)
    out = claim_output_dir(args.out, "refine", inputs=[("--theta", args.theta), ("--ac-runs", args.ac_runs)],
                           overwrite=args.overwrite, resume=sweep.resume)
    outcome = refine_theta_file(job, out, log=_log)  # its warnings: one line each (run_cli)
    print("\n".join(outcome.report()))
    return 0


def run(argv: Sequence[str] | None = None) -> int:
    """:func:`main` with bad input turned into one line on stderr and exit status 2."""
    return run_cli(main, argv)
