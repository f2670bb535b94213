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
the protocol's (:data:`mothfit.refine.protocols.PROTOCOLS`: 1000 / 10, 20 / 1). ``--method exact`` climbs the
exact Eq. (11) reward by L-BFGS-B (:func:`mothfit.refine.exact_refine.refine_exact`), keeping the
reduced chain's conditioning below ``--max-condition`` (default 1e10) by a log barrier
(``--fence barrier``, default; ``reject``: the points beyond it rejected; ``none``), from the theta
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
the exact evaluation of Eq. 11) and writes in ``--out``:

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
import time
from pathlib import Path
from typing import Sequence

import numpy as np
from joblib import effective_n_jobs

from .. import __version__
from ..core import plotting
from ..core.errors import InputError, run_cli
from ..core.memory import add_max_memory_option, check_memory
from ..core.files import atomic_path, prepare_output_dir, write_json, write_table
from ..refine.actor_critic import A0_RULES, VARIANTS, ActorCriticConfig, run_nbytes
from ..data.dataset import load_dataset
from ..world.builder import FOG_EVAL
from ..features import table_nbytes
from ..data.cache import add_cache_option, apply_cache_option
from ..mdp.grid import N_HEADINGS, add_grid_options, grid_options
from ..policy.compiled import PolicyFeatures
from ..refine.optimize import DEFAULT_BOUND, OptimizeConfig
from ..refine.protocols import PROTOCOLS
from ..fit.theta import check_theta, recorded_data_dir
from ..refine.protocols import diverged_runs
from ..refine.ac_refine import refine_policy
from ..world.reward import RewardConfig
from ..evaluate.stationary import describe_solve
from ..fit.theta import ThetaFile, check_grid, grid_record, load_theta, save_theta
from ._options import backend_config, backend_options, fresh_store, warnings_as_lines
from ..refine.options import bound as _bound
from ..refine.options import fence_config, fence_options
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
                    "L-BFGS-B on the exact Eq. 11 reward) and evaluate both (Table 1, Figs 5-6).")
    p.add_argument("--theta", required=True, metavar="FILE", help="theta.json of the moth policy")
    p.add_argument("--method", choices=("ac", "exact"), default="ac",
                   help="ac: the LSTD actor-critic (paper Algorithm 1, default); exact: L-BFGS-B on "
                        "the exact Eq. (11) reward with its exact gradient")
    p.add_argument("--runs", type=int, default=None,
                   help="--method ac: actor-critic runs (default the protocol's: paper 1000, code 20)")
    p.add_argument("--steps", type=int, default=None, help="--method ac: steps per run (default 100000)")
    p.add_argument("--top", type=int, default=None,
                   help="--method ac: highest final estimates the run is chosen from (default the protocol's: "
                        "paper 10, evaluated exactly; code 1)")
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
                   help=f"--method exact: L-BFGS-B iterations per start (default {OptimizeConfig.max_iter})")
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
    backend_options(p, "threads", "they share the table built here, --n-jobs of them")
    return p


def _l1(t) -> np.ndarray:
    """Table-1 shares |theta_j| / ||theta||_1."""
    t = np.abs(np.asarray(t, dtype=float))
    return t / t.sum() if t.sum() > 0 else np.zeros_like(t)


def _labels(ac_cfg: ActorCriticConfig, res) -> dict:
    """What made a refinement: variant, a0 (label and the value the runs started from), protocol."""
    a0_value = res.runs[0].a0 if res.runs else float("nan")
    return {"variant": ac_cfg.variant, "a0": ac_cfg.a0, "a0_value": a0_value, "protocol": res.protocol.to_dict()}


def _inputs(args, n_headings: int):
    """Output folder, start time, theta file, data set, checked standardization, reward config."""
    spec = grid_options(args)  # a bad --cell-size / --extent is refused before anything is written
    apply_cache_option(args)
    out = prepare_output_dir(args.out)
    t_start = time.perf_counter()
    theta_path = Path(args.theta)
    tf = load_theta(theta_path)
    PolicyFeatures.check_names(tf.features, str(theta_path))  # refuse before any heavy work
    data_dir = args.data or recorded_data_dir(tf, theta_path)
    ds = load_dataset(data_dir, spec)
    check_grid(tf, str(theta_path), ds.grid, ds.fingerprint, ds.data_dir)  # the fit's grid, or refused
    g = ds.grid
    check_memory(table_nbytes(g, n_headings), f"the state-space table ({g.n_x} x {g.n_y} cells, "
                 f"{n_headings} headings)", "use a smaller forest (--data)", max_memory=args.max_memory)
    std = check_theta(tf, str(theta_path), Path(ds.data_dir), ds.fingerprint, grid=spec)
    reward_cfg = RewardConfig(alpha=args.alpha, beta=args.beta, f_zero=args.f_zero)
    return out, t_start, theta_path, tf, ds, std, reward_cfg


def _save_refined(tf: ThetaFile, theta, solver: str, kept_moth: bool, provenance: dict, ds, out: Path) -> None:
    """theta.json of the kept policy: the source's schema, provenance in certificates.refinement."""
    certs = {"refinement": provenance, "source_certificates": tf.certificates}
    data = dict(tf.data)
    data.update({"refine_dir": ds.data_dir, "refine_fingerprint": ds.fingerprint})
    refined = ThetaFile(features=tuple(tf.features), theta=tuple(float(t) for t in theta),
                        lam=tf.lam, standardization=tf.standardization,
                        solver=tf.solver if kept_moth else solver,
                        certificates=certs, data=data, mothfit_version=__version__,
                        grid=grid_record(ds.grid))
    save_theta(refined, out / "theta.json")


def _save_stationary(out: Path, reward, ev0, ev1) -> None:
    with atomic_path(out / "stationary.npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, reward=reward, pi_moth=ev0.pi, pi_refined=ev1.pi,
                                damped_moth=ev0.p_damped, damped_refined=ev1.p_damped)


def main(argv: Sequence[str] | None = None) -> int:
    """Refine ``--theta`` (``--method ac`` or ``exact``) and write the five outputs into ``--out``."""
    args = _parser().parse_args(argv)
    mine, other = (_AC_DEFAULTS, _EXACT_DEFAULTS) if args.method == "ac" else (_EXACT_DEFAULTS, _AC_DEFAULTS)
    for name in other:
        if getattr(args, name) is not None:
            raise InputError(f"--{name.replace('_', '-')} applies to --method "
                             f"{'exact' if args.method == 'ac' else 'ac'} only, not --method {args.method}")
    for name, default in mine.items():
        if getattr(args, name) is None:
            setattr(args, name, default)
    config = backend_config(args, "threads")
    if args.method == "exact":
        if config.backend != "threads" or config.resume:
            raise InputError("--backend, --scheduler and --resume apply to --method ac (its runs), not --method exact")
        return _main_exact(args)
    for name in ("runs", "top"):
        if getattr(args, name) is None:
            setattr(args, name, getattr(PROTOCOLS[args.protocol], name))
    for name in ("runs", "steps", "top"):
        if getattr(args, name) < 1:
            raise InputError(f"--{name} must be an int >= 1. Got {getattr(args, name)} instead.")
    if args.top > args.runs:
        raise InputError(f"--top ({args.top}) exceeds --runs ({args.runs})")
    out, t_start, theta_path, tf, ds, std, reward_cfg = _inputs(args, N_HEADINGS)
    ac_cfg = ActorCriticConfig(steps=args.steps, actor=args.actor, variant=args.variant, a0=args.a0,
                               record_every=max(1, args.steps // 200))
    check_memory(run_nbytes(ac_cfg, len(tf.features), args.runs, effective_n_jobs(args.n_jobs)),
                 f"the actor-critic buffers ({args.runs} runs of {args.steps} steps)",
                 "fewer --runs or fewer --steps", max_memory=args.max_memory)

    fresh_store(out, config.resume, _log, "runs")
    with warnings_as_lines(_log):  # warnings (diverged runs, moth kept) as refine: lines
        res = refine_policy(ds, tf.features, tf.theta_array, std, args.runs, args.top, ac_cfg,
                            reward_cfg, seed=args.seed, n_jobs=args.n_jobs, max_memory=args.max_memory, log=_log,
                            protocol=args.protocol, backend=config.backend, scheduler=config.scheduler,
                            store=out, resume=config.resume)
    ev0, ev1, best, theta0 = res.moth, res.refined, res.best, res.theta0
    kept_moth = res.kept == "moth"
    reason = (f"no refined run reached the moth policy's exact Eq. (11) reward (best run "
              f"{best.run}: {ev1.exact:.6g} < {ev0.exact:.6g})")
    note = f"{reason}; the moth theta is kept" if kept_moth else None
    write_table(res.runs_frame(), out / "runs.csv")

    provenance = {
        "source_theta": str(theta_path.resolve()),
        "source_solver": tf.solver,
        "source_theta_values": list(tf.theta),
        "method": f"LSTD actor-critic (paper Algorithm 1, {ac_cfg.variant} variant), "
                  + ("best of the top runs by exact Eq. (11) reward" if res.protocol.evaluate else
                     "the run of largest final estimate (no evaluation in the choice)"),
        **_labels(ac_cfg, res),
        "runs": args.runs, "steps": args.steps, "top": args.top, "seed": args.seed,
        "best_run": best.run,
        "best_seed_sequence": {"entropy": args.seed, "spawn_key": [best.run]},
        "actor_critic": ac_cfg.to_dict(), "reward": reward_cfg.to_dict(), "fog": FOG_EVAL,
        "reward_exact": {"moth": ev0.exact, "refined": ev1.exact},
        "reward_damped": {"moth": ev0.damped, "refined": ev1.damped},
        "kept": res.kept, "n_diverged": res.n_diverged,
        **({"note": note} if kept_moth else {}),
    }
    _save_refined(tf, res.theta, "lstd-actor-critic", kept_moth, provenance, ds, out)
    evaluation = {
        "moth": {**ev0.to_dict(), "theta": list(theta0), "percentages": list(_l1(theta0))},
        "refined": {**ev1.to_dict(), "theta": list(best.theta), "percentages": list(_l1(best.theta)),
                    "run": best.run, "estimate": best.estimate},
        "improvement_exact": ev1.exact / ev0.exact - 1.0 if ev0.exact != 0 else None,
        "kept": res.kept, "kept_theta": list(res.theta), "n_diverged": res.n_diverged,
        "diverged_runs": [res.runs[i].run for i in diverged_runs(res.runs)],
        **({"note": note} if kept_moth else {}),
        "features": list(tf.features),
        "top_runs": [{"run": r.run, "estimate": r.estimate, "exact": e if res.protocol.evaluate else None}
                     for e, r in res.top],
        "stationary_method": describe_solve(ds.grid.n_cells),
        "damped_method": "1000 steps of p <- 0.01 p + 0.99 T'p from 0.99 occupancy + 0.01 uniform",
        "headings": "every 9th bin (0, 9, ..., 63); previous actions by symmetrized empirical frequencies",
        "forest": {"data_dir": ds.data_dir, "fingerprint": ds.fingerprint, "n_trees": len(ds.forest),
                   "grid": ds.grid.to_dict(), "fog": FOG_EVAL},
        "reward": reward_cfg.to_dict(),
        "actor_critic": ac_cfg.to_dict(), **_labels(ac_cfg, res),
        "runs": args.runs, "seed": args.seed,
        "seconds": {"table": res.seconds["table"], "runs": res.seconds["runs"],
                    "per_run_mean": float(np.mean([r.seconds for r in res.runs])),
                    "total": time.perf_counter() - t_start},
        "mothfit_version": __version__,
    }
    write_json(evaluation, out / "evaluation.json")
    top = [r for _, r in res.top]
    fig = plotting.estimates([r.trace for r in top], [f"run {r.run}" for r in top],
                             ac_cfg.record_every, reference=ev0.exact)
    plotting.save(fig, out / "estimates.png")
    _save_stationary(out, res.reward, ev0, ev1)

    print(f"moth policy:    exact {ev0.exact:.4f}  damped {ev0.damped:.4f}")
    print(f"{'best run:' if kept_moth else 'refined policy:':15s} exact {ev1.exact:.4f}  damped "
          f"{ev1.damped:.4f}  (run {best.run}, {100 * (ev1.exact / ev0.exact - 1):+.1f}% exact)")
    if res.n_diverged:
        print(f"{res.n_diverged} of {args.runs} runs diverged (non-finite theta); they are excluded")
    for n, a, b in zip(tf.features, theta0, best.theta):
        print(f"  {n:10s} {a:10.4f} {b:12.4f}")
    if kept_moth:
        print(f"kept the moth policy, not the refined one: {reason}; theta.json holds the moth "
              f"theta (solver {tf.solver!r} unchanged)")
    elif res.protocol.evaluate:
        print("kept the refined policy (exact reward >= the moth policy's)")
    else:
        print(f"kept the run of largest final estimate (protocol {res.protocol.name!r}: no evaluation in "
              f"the choice; exact reward {'>=' if ev1.exact >= ev0.exact else '<'} the moth policy's)")
    print(f"actor-critic: variant {ac_cfg.variant}, estimate from a0 = {ac_cfg.a0} ({res.runs[0].a0:.6g}), "
          f"protocol {res.protocol.name} ({args.runs} runs, top {args.top})")
    print(f"wrote {out / 'theta.json'}, runs.csv, evaluation.json, estimates.png, stationary.npz")
    return 0


def _main_exact(args) -> int:
    """``--method exact``: L-BFGS-B on the exact Eq. (11) reward; the same outputs as ``ac``."""
    import numba

    from ..core.files import read_table
    from ..refine.exact_refine import ac_run_starts, refine_exact

    k = _count("starts", args.starts)
    max_eval = None if args.max_eval is None else _count("max-eval", args.max_eval)
    if max_eval == 1:
        raise InputError("--max-eval must be an int >= 2 (the start is one evaluation). Got '1' instead.")
    cfg = OptimizeConfig(max_iter=_count("max-iter", args.max_iter), bound=_bound(args.bound), max_eval=max_eval,
                         **fence_config(args.fence, args.max_condition, args.barrier_mu0, args.newton_switch,
                                       args.restart_tol, args.hold_margin))
    if args.ac_runs is not None and k < 2:
        raise InputError(f"--ac-runs gives the starts after the first: it needs --starts K >= 2. Got {k}.")
    runs_csv = read_table(args.ac_runs) if args.ac_runs is not None else None
    out, t_start, theta_path, tf, ds, std, reward_cfg = _inputs(args, 8)
    ac = None if runs_csv is None else ac_run_starts(runs_csv, tf.features, k - 1, str(args.ac_runs))
    numba.set_num_threads(max(1, min(effective_n_jobs(args.n_jobs), numba.config.NUMBA_NUM_THREADS)))
    with warnings_as_lines(_log):  # the moth-kept warning as a refine: line
        res = refine_exact(ds, tf.features, tf.theta_array, std, k, ac, cfg, reward_cfg, seed=args.seed,
                           max_memory=args.max_memory, log=_log)
    a0, a1, best, theta0 = res.moth, res.refined, res.best, res.theta0
    ev0, ev1 = a0.evaluation, a1.evaluation
    kept_moth = res.kept == "moth"
    origin = res.origins[best.start]
    reason = (f"no exact optimum reached the moth policy's exact Eq. (11) reward (best start "
              f"{best.start}, {origin}: {ev1.exact:.6g} < {ev0.exact:.6g})")
    note = f"{reason}; the moth theta is kept" if kept_moth else None
    write_table(res.runs_frame(), out / "runs.csv")
    starts = [{"start": r.start, "origin": o, "J0": r.value0, "J": r.value, "pg_norm": r.pg_norm,
               "condition": r.condition, "multiplier": r.multiplier,
               "n_iter": r.n_iter, "n_eval": r.n_eval, "converged": r.converged, "seconds": r.seconds,
               "message": r.message} for r, o in zip(res.optimum.starts, res.origins)]
    provenance = {
        "source_theta": str(theta_path.resolve()), "source_solver": tf.solver,
        "source_theta_values": list(tf.theta),
        "method": "exact: L-BFGS-B (scipy) on the exact Eq. (11) reward with its exact gradient "
                  "(mothfit.evaluate.gradient), the best end point of the starts",
        "starts": k, "start_origins": list(res.origins),
        "ac_runs": None if args.ac_runs is None else str(Path(args.ac_runs).resolve()),
        "seed": args.seed, "bound": cfg.bound, "optimizer": cfg.to_dict(),
        "best_start": best.start, "best_origin": origin, "pg_norm": best.pg_norm,
        "condition": best.condition, "multiplier": best.multiplier, "mu": best.mu,
        "converged": best.converged, "n_iter": best.n_iter,
        "reward": reward_cfg.to_dict(), "fog": FOG_EVAL,
        "reward_exact": {"moth": ev0.exact, "refined": ev1.exact},
        "reward_damped": {"moth": ev0.damped, "refined": ev1.damped},
        "kept": res.kept, **({"note": note} if kept_moth else {}),
    }
    _save_refined(tf, res.theta, "exact-gradient", kept_moth, provenance, ds, out)
    n_eval = sum(r.n_eval for r in res.optimum.starts)
    evaluation = {
        "method": "exact",
        "moth": {**ev0.to_dict(), "theta": list(theta0), "percentages": list(_l1(theta0)),
                 "gradient": list(a0.gradient)},
        "refined": {**ev1.to_dict(), "theta": list(best.theta), "percentages": list(_l1(best.theta)),
                    "gradient": list(a1.gradient), "start": best.start, "origin": origin,
                    "pg_norm": best.pg_norm, "certificate_floor": res.floors[best.start],
                    "converged": best.converged, "n_iter": best.n_iter},
        "improvement_exact": ev1.exact / ev0.exact - 1.0 if ev0.exact != 0 else None,
        "kept": res.kept, "kept_theta": list(res.theta), **({"note": note} if kept_moth else {}),
        "features": list(tf.features),
        "starts": starts,
        "stationary_method": describe_solve(ds.grid.n_cells),
        "damped_method": "1000 steps of p <- 0.01 p + 0.99 T'p from 0.99 occupancy + 0.01 uniform",
        "headings": "every 9th bin (0, 9, ..., 63); previous actions by symmetrized empirical frequencies",
        "forest": {"data_dir": ds.data_dir, "fingerprint": ds.fingerprint, "n_trees": len(ds.forest),
                   "grid": ds.grid.to_dict(), "fog": FOG_EVAL},
        "reward": reward_cfg.to_dict(),
        "optimizer": cfg.to_dict(), "ac_runs": provenance["ac_runs"], "seed": args.seed,
        "seconds": {"table": res.seconds["table"], "optimize": res.seconds["optimize"],
                    "per_evaluation_mean": res.seconds["optimize"] / max(n_eval, 1),
                    "certificate_floor": res.seconds["certificate_floor"],
                    "total": time.perf_counter() - t_start},
        "mothfit_version": __version__,
    }
    write_json(evaluation, out / "evaluation.json")
    fig = plotting.traces([r.trace_value for r in res.optimum.starts],
                          [f"start {r.start} ({o})" for r, o in zip(res.optimum.starts, res.origins)],
                          reference=ev0.exact)
    plotting.save(fig, out / "traces.png")
    _save_stationary(out, res.reward, ev0, ev1)

    print(f"moth policy:    exact {ev0.exact:.4f}  damped {ev0.damped:.4f}")
    print(f"{'best start:' if kept_moth else 'exact optimum:':15s} exact {ev1.exact:.4f}  damped "
          f"{ev1.damped:.4f}  (start {best.start}, {origin}, {100 * (ev1.exact / ev0.exact - 1):+.1f}% exact, "
          f"certificate (KKT residual) {best.pg_norm:.1e}, {'converged' if best.converged else 'not converged'})")
    for r, o in zip(res.optimum.starts, res.origins):
        print(f"  start {r.start} ({o}): J {r.value0:.4f} -> {r.value:.4f} in {r.n_iter} iterations, "
              f"{r.n_eval} evaluations, {r.seconds:.0f} s, certificate {r.pg_norm:.1e}")
    for n, a, b in zip(tf.features, theta0, best.theta):
        print(f"  {n:10s} {a:10.4f} {b:12.4f}")
    if kept_moth:
        print(f"kept the moth policy, not the exact optimum: {reason}; theta.json holds the moth "
              f"theta (solver {tf.solver!r} unchanged)")
    else:
        print("kept the exact optimum (exact reward >= the moth policy's)")
    print(f"wrote {out / 'theta.json'}, runs.csv, evaluation.json, traces.png, stationary.npz")
    return 0


def run(argv: Sequence[str] | None = None) -> int:
    """:func:`main` with bad input turned into one line on stderr and exit status 2."""
    return run_cli(main, argv)
