"""Refine the moth policy with the LSTD actor-critic and evaluate both (Table 1, Figs 5-6).

Usage::

    python -m mothfit.refine --theta theta.json --runs 1000 --steps 100000 --top 10 --out DIR
                             [--data DIR] [--seed S] [--n-jobs N] [--actor code|paper]
                             [--alpha A] [--beta B] [--f-zero code|paper]

Pipeline (paper, "Refining the moth control policy"):

1. read ``theta.json`` (:mod:`mothfit.theta`) and the data set it names (or ``--data``):
   its forest, grid and samples (the samples give the action frequencies and occupancy of
   Eq. 11);
2. check that the refiner can compute the theta's features (names it supports, in order)
   and that the stored standardization is the one the feature library fits on that data
   set (when it is the data set the theta was fitted on); otherwise exit 2 with a message;
3. build the state-space feature table of the forest at fog 6.6 (all 72 heading bins) and
   the reward map (Eqs. 9-10);
4. evaluate the moth policy exactly (Eq. 11): its average reward is a_0;
5. ``--runs`` independent runs of Algorithm 1 of ``--steps`` steps (threads, seeds
   ``SeedSequence(seed).spawn(runs)``), the ``--top`` runs with the highest final
   average-reward estimate evaluated exactly, the best kept.

Outputs in ``--out``:

``theta.json``        the refined theta, same schema and standardization; ``solver`` is
                      ``"lstd-actor-critic"`` and ``certificates.refinement`` records the
                      provenance (source file, seeds, configuration, rewards)
``runs.csv``          one row per run: run, seed, estimate, seconds, n_singular, theta_<name>
``evaluation.json``   exact and damped average reward of the starting and refined policy,
                      the top runs' exact rewards, forest, reward and actor-critic parameters
``estimates.png``     the average-reward estimate a_k over steps of the top runs
``stationary.npz``    reward map and stationary distributions (for ``analysis/fig_stationary.py``)

Progress goes to stderr; the summary to stdout.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from . import __version__
from ._io import InputError, atomic_path, progress, run_cli, save_figure, write_json, write_table
from .actor_critic import ActorCriticConfig, run_many
from .data import load_dataset
from .evaluate import (
    FOG_EVAL,
    PolicyFeatures,
    action_frequencies,
    empirical_occupancy,
    evaluate_policy,
)
from .reward import RewardConfig, reward_map
from .theta import ThetaFile, load_theta, save_theta

__all__ = ["STD_RTOL", "check_theta", "main"]

#: Relative tolerance when comparing a stored standardization with the recomputed one.
STD_RTOL: float = 1e-6


def _log(msg: str) -> None:
    print(f"refine: {msg}", file=sys.stderr, flush=True)


def check_theta(tf: ThetaFile, src: str, data_dir: Path | None = None, fingerprint: str | None = None):
    """Refuse a theta the refiner cannot use; return its Standardization.

    Raises
    ------
    InputError
        Unsupported feature names; a standardization that does not parse, names other
        features or (for the data set the theta was fitted on) differs from the one the
        feature library fits there.
    """
    from .features import Standardization

    names = tuple(tf.features)
    PolicyFeatures.check_names(names, src)
    std = Standardization.from_dict(tf.standardization) if tf.standardization else None
    if std is None:
        raise InputError(f"{src}: field 'standardization' is empty; the refiner needs the fit's scales")
    if tuple(std.names) != names:
        raise InputError(f"{src}: standardization is for features {list(std.names)}, "
                         f"theta for {list(names)}")
    fitted_fp = str(tf.data.get("fingerprint", ""))
    if data_dir is not None and fingerprint is not None and fitted_fp == fingerprint:
        from .design import load_design

        ref = load_design(data_dir, names).standardization
        for n, s, c, s0, c0 in zip(names, std.shift, std.scale, ref.shift, ref.scale):
            if not (np.isclose(s, s0, rtol=STD_RTOL, atol=1e-12) and np.isclose(c, c0, rtol=STD_RTOL, atol=0)):
                raise InputError(
                    f"{src}: standardization of {n!r} (shift {s:.6g}, scale {c:.6g}) differs from "
                    f"the one the feature library fits on {data_dir} (shift {s0:.6g}, scale {c0:.6g})"
                )
    return std


def _recorded_data_dir(tf: ThetaFile, src: Path) -> Path:
    """The data set theta was fitted on, as recorded in theta.json.

    A theta fitted on the embedded synthetic data set on another machine (or in another
    checkout) names a folder that is not here; its fingerprint still identifies it.
    """
    recorded = tf.data.get("dir")
    if not recorded:
        raise InputError(f"{src}: field 'data' names no data set; pass --data DIR")
    if Path(recorded).is_dir():
        return Path(recorded)
    from .data import fingerprint
    from .synthetic import DEFAULT_DATA_DIR

    if tf.data.get("fingerprint") == fingerprint(DEFAULT_DATA_DIR):
        return DEFAULT_DATA_DIR
    raise InputError(f"{src}: the data folder it was fitted on ({recorded}) is not here; "
                     f"pass --data DIR")


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="python -m mothfit.refine", description=__doc__.splitlines()[0])
    p.add_argument("--theta", required=True, metavar="FILE", help="theta.json of the moth policy")
    p.add_argument("--runs", type=int, default=1000, help="actor-critic runs (default 1000)")
    p.add_argument("--steps", type=int, default=100_000, help="steps per run (default 100000)")
    p.add_argument("--top", type=int, default=10, help="runs evaluated exactly (default 10)")
    p.add_argument("--out", required=True, metavar="DIR", help="output directory")
    p.add_argument("--data", default=None, metavar="DIR",
                   help="forest and samples (default: the data set recorded in theta.json)")
    p.add_argument("--seed", type=int, default=0, help="root seed of the runs (default 0)")
    p.add_argument("--n-jobs", type=int, default=-1, help="parallel threads (default all cores)")
    p.add_argument("--actor", choices=("code", "paper"), default="code",
                   help="actor update rule (default: the published code's)")
    p.add_argument("--alpha", type=float, default=RewardConfig.alpha, help="reward alpha (default 1)")
    p.add_argument("--beta", type=float, default=RewardConfig.beta, help="reward beta (default 1)")
    p.add_argument("--f-zero", choices=("code", "paper"), default="code",
                   help="f(0) = -1 (code, default) or -0.1 (paper)")
    return p


def _plot_estimates(top, steps_per_point: int, path: Path, a0: float) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6.4, 4.0))
    for r in top:
        k = steps_per_point * np.arange(1, r.trace.size + 1)
        ax.plot(k, r.trace, lw=1, label=f"run {r.run}")
    ax.axhline(a0, color="k", ls="--", lw=1, label="moth policy (exact)")
    ax.set_xlabel("step k")
    ax.set_ylabel("average-reward estimate a_k")
    ax.set_title("Actor-critic: average-reward estimate of the top runs", fontsize=10)
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    save_figure(fig, path, dpi=130)


def main(argv: Sequence[str] | None = None) -> int:
    args = _parser().parse_args(argv)
    for name in ("runs", "steps", "top"):
        if getattr(args, name) < 1:
            raise InputError(f"--{name} must be an int >= 1. Got {getattr(args, name)} instead.")
    if args.top > args.runs:
        raise InputError(f"--top ({args.top}) exceeds --runs ({args.runs})")
    t_start = time.perf_counter()
    theta_path = Path(args.theta)
    tf = load_theta(theta_path)
    PolicyFeatures.check_names(tf.features, str(theta_path))  # refuse before any heavy work
    data_dir = args.data or _recorded_data_dir(tf, theta_path)
    ds = load_dataset(data_dir)
    std = check_theta(tf, str(theta_path), Path(ds.data_dir), ds.fingerprint)
    reward_cfg = RewardConfig(alpha=args.alpha, beta=args.beta, f_zero=args.f_zero)
    ac_cfg = ActorCriticConfig(steps=args.steps, actor=args.actor,
                               record_every=max(1, args.steps // 200))
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)

    from .features import state_space_table
    from .samples import samples_from_dataset

    samples = samples_from_dataset(ds)
    weights = action_frequencies(samples["action"].to_numpy())
    occupancy = empirical_occupancy(samples["cell_x"].to_numpy(), samples["cell_y"].to_numpy(), ds.grid)
    _log(f"data {ds.data_dir} ({len(ds.forest)} trees, grid {ds.grid.n_x} x {ds.grid.n_y}, "
         f"{len(samples)} samples)")
    t0 = time.perf_counter()
    _log("building the state-space feature table (fog 6.6, 72 headings) ...")
    table = state_space_table(ds.forest, ds.grid, fog=FOG_EVAL)
    t_table = time.perf_counter() - t0
    _log(f"table {table.nbytes / 2**30:.2f} GiB in {t_table:.1f} s")
    pf = PolicyFeatures.compile(table, tf.features, std)
    R = reward_map(ds.forest, ds.grid, reward_cfg)
    theta0 = tf.theta_array
    ev0 = evaluate_policy(pf, theta0, R, weights, start=occupancy)
    _log(f"moth policy: exact {ev0.exact:.6f}, damped {ev0.damped:.6f} "
         f"({sum(ev0.seconds.values()):.1f} s)")

    t0 = time.perf_counter()
    runs = run_many(pf, theta0, R, ev0.exact, args.runs, ac_cfg, seed=args.seed, n_jobs=args.n_jobs,
                    progress_desc="refine: actor-critic runs")
    t_runs = time.perf_counter() - t0
    rows = pd.DataFrame({"run": [r.run for r in runs], "seed": args.seed,
                         "estimate": [r.estimate for r in runs],
                         "seconds": [r.seconds for r in runs],
                         "n_singular": [r.n_singular for r in runs]})
    for j, n in enumerate(tf.features):
        rows[f"theta_{n}"] = [float(r.theta[j]) for r in runs]
    finite = [r for r in runs if np.isfinite(r.estimate) and np.isfinite(r.theta).all()]
    top = sorted(finite, key=lambda r: -r.estimate)[: args.top]
    if not top:
        raise InputError("every actor-critic run diverged (non-finite theta)")
    top_eval = []
    for r in progress(top, desc="refine: exact evaluation of the top runs"):
        e = evaluate_policy(pf, r.theta, R, weights, start=occupancy, damped=False)
        top_eval.append((e.exact, r))
    best_exact, best = max(top_eval, key=lambda t: t[0])
    ev1 = evaluate_policy(pf, best.theta, R, weights, start=occupancy)
    rows["top"] = rows["run"].isin([r.run for r in top])
    rows["exact"] = np.nan
    for e, r in top_eval:
        rows.loc[rows["run"] == r.run, "exact"] = e
    rows["best"] = rows["run"] == best.run
    write_table(rows, out / "runs.csv")

    provenance = {
        "source_theta": str(theta_path.resolve()),
        "source_solver": tf.solver,
        "source_theta_values": list(tf.theta),
        "method": "LSTD actor-critic (paper Algorithm 1), best of the top runs by exact Eq. (11) reward",
        "runs": args.runs, "steps": args.steps, "top": args.top, "seed": args.seed,
        "best_run": best.run,
        "best_seed_sequence": {"entropy": args.seed, "spawn_key": [best.run]},
        "actor_critic": ac_cfg.to_dict(), "reward": reward_cfg.to_dict(), "fog": FOG_EVAL,
        "reward_exact": {"moth": ev0.exact, "refined": ev1.exact},
        "reward_damped": {"moth": ev0.damped, "refined": ev1.damped},
    }
    certs = {"refinement": provenance, "source_certificates": tf.certificates}
    data = dict(tf.data)
    data.update({"refine_dir": ds.data_dir, "refine_fingerprint": ds.fingerprint})
    refined = ThetaFile(features=tuple(tf.features), theta=tuple(float(t) for t in best.theta),
                        lam=tf.lam, standardization=tf.standardization, solver="lstd-actor-critic",
                        certificates=certs, data=data, mothfit_version=__version__)
    save_theta(refined, out / "theta.json")

    l1 = lambda t: np.abs(t) / np.abs(t).sum() if np.abs(t).sum() > 0 else np.zeros_like(t)  # noqa: E731
    evaluation = {
        "moth": {**ev0.to_dict(), "theta": list(theta0), "percentages": list(l1(theta0))},
        "refined": {**ev1.to_dict(), "theta": list(best.theta), "percentages": list(l1(best.theta)),
                    "run": best.run, "estimate": best.estimate},
        "improvement_exact": ev1.exact / ev0.exact - 1.0 if ev0.exact != 0 else None,
        "features": list(tf.features),
        "top_runs": [{"run": r.run, "estimate": r.estimate, "exact": e} for e, r in top_eval],
        "stationary_method": "sparse direct LU (SuperLU, MMD_AT_PLUS_A) of (T' - I) pi = 0, pi_0 fixed",
        "damped_method": "1000 steps of p <- 0.01 p + 0.99 T'p from 0.99 occupancy + 0.01 uniform",
        "headings": "every 9th bin (0, 9, ..., 63); previous actions by symmetrized empirical frequencies",
        "forest": {"data_dir": ds.data_dir, "fingerprint": ds.fingerprint, "n_trees": len(ds.forest),
                   "grid": ds.grid.to_dict(), "fog": FOG_EVAL},
        "reward": reward_cfg.to_dict(),
        "actor_critic": ac_cfg.to_dict(),
        "runs": args.runs, "seed": args.seed,
        "seconds": {"table": t_table, "runs": t_runs,
                    "per_run_mean": float(np.mean([r.seconds for r in runs])),
                    "total": time.perf_counter() - t_start},
        "mothfit_version": __version__,
    }
    write_json(evaluation, out / "evaluation.json")
    _plot_estimates(top, ac_cfg.record_every, out / "estimates.png", ev0.exact)
    with atomic_path(out / "stationary.npz") as tmp:
        with open(tmp, "wb") as fh:
            np.savez_compressed(fh, reward=R, pi_moth=ev0.pi, pi_refined=ev1.pi,
                                damped_moth=ev0.p_damped, damped_refined=ev1.p_damped)

    print(f"moth policy:    exact {ev0.exact:.4f}  damped {ev0.damped:.4f}")
    print(f"refined policy: exact {ev1.exact:.4f}  damped {ev1.damped:.4f}  (run {best.run}, "
          f"{100 * (ev1.exact / ev0.exact - 1):+.1f}% exact)")
    for n, a, b in zip(tf.features, theta0, best.theta):
        print(f"  {n:10s} {a:10.4f} {b:12.4f}")
    print(f"wrote {out / 'theta.json'}, runs.csv, evaluation.json, estimates.png, stationary.npz")
    return 0


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
