"""Paper Figs 8 and 9: the moth policy and the refined policy in periodic artificial forests.

Fig 8(a): R_moth / R_AC in forests of 4n x 3n m blocks (one tree each), n = 2..20, with
R_AC the policy refined in the experimental forest; exact (Eq. 11) and simulated in the full
MDP (``mothfit.evaluate.simulation``, agents starting uniformly, 95 % intervals).  Fig 8(b): R_moth /
R_best, R_best the forest's best policy two ways: the exact optimizer (``mothfit.refine.optimize``,
L-BFGS-B on the exact J from the moth theta and from the refined theta, the better end point)
and the actor-critic search (400 runs of 5000 steps from the moth policy, the published
artificial-forest script's numbers, the top 10 by final estimate evaluated exactly) repeated
over ``--seeds`` root seeds (mean and min/max). The search's algorithm is ``--variant``
(``natural``, the default, or ``published``; ``mothfit.refine.actor_critic``) and its choice
``--protocol`` (``paper``, the default: the top runs evaluated exactly, the start policy a
candidate too; ``code``: the largest final estimate kept, no evaluation in the choice, with
``--runs`` / ``--top`` then defaulting to the code protocol's 20 / 1).  Fig 9: the 16 x 12 m
forest (n = 4) with the reward's alpha varied (beta = 1) and beta varied (alpha = 1), exact
and simulated.

The computation is the package's: the study of ``python -m mothfit.forests``
(``mothfit.forests.study.study_forests``, units run by ``mothfit.sweep`` on ``--backend``,
default this machine's cores), whose stores and tables go to ``--work`` (``fig8_paper/`` or
``fig8_code/``, ``fig9_alpha/``, ``fig9_beta/``; ``--resume`` continues an interrupted one).
This script only turns its tables into the figures' csv, json and png.

The costs grow with the forest's cells: ``--study-n`` limits the searches and simulations,
``--optimize-n`` the exact optimizer, to a sub-range of ``--n`` (the other forests get the
exact and damped rewards of the two policies only, on an 8-heading table).

Usage::

    python analysis/fig_artificial_forests.py --moth out/real/theta.json \
        --refined out/real/refine/theta.json [--n 2:20] [--study-n 2:20] [--optimize-n 2:20|none]
        [--seeds 3] [--runs 400] [--steps 5000] [--top 10] [--variant natural|published]
        [--protocol paper|code] [--simulate 256:40000|none]
        [--burn-in 20000] [--pgtol 1e-6] [--max-iter 300] [--fence barrier|hold|reject|none]
        [--max-condition K] [--barrier-mu0 MU] [--newton-switch F|none] [--restart-tol F|none] [--hold-margin M] [--layout paper|code] [--figs 8,9]
        [--seed 0] [--data DIR] [--work DIR] [--resume] [--backend loky|threads|dask]
        [--scheduler ADDRESS|local:N] [--n-jobs J]

The committed files come from ``--study-n 2:8 --optimize-n 2:6`` (paper layout) and
``--layout code --figs 8 --optimize-n 2:10`` (docs/reproduction.md, at the top).

Writes ``docs/figures/fig8_artificial_forests.{png,csv,json}`` (``_code`` suffix with
``--layout code``) and ``docs/figures/fig9_reward_parameters.{png,csv,json}`` (always the
paper's layout, n = 4): the csv holds one row per forest, the json the run's settings, the
two policies' weights (with the variant and protocol that refined the second, from its
theta.json; ``natural`` / ``paper`` for refinements made before those were recorded), the
search's variant and protocol and the time taken. Then the sections ``fig8`` / ``fig8_code`` and
``fig9`` of docs/reproduction.md, rendered from those files by ``analysis/_reprodoc.py``.
``R_mean_cells`` is the mean one-step reward over the forest's cells. ``--data`` (the samples
giving the previous-action weights of Eq. 11) defaults to the published data beside the
checkout (``mothfit.data.dataset.real_data_dir()``, ``$MOTHFIT_REAL_DATA`` when set) and must be the
data set the moth theta was fitted on. Progress on stderr.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import _reprodoc
import numpy as np
import pandas as pd

from mothfit.core import plotting
from mothfit.core.errors import run_cli
from mothfit.core.files import write_json, write_table
from mothfit.data.dataset import real_data_dir
from mothfit.evaluate.simulation import parse_budget
from mothfit.features import Standardization
from mothfit.fit.theta import load_theta
from mothfit.forests.measure import STUDY_SIMULATION, ratio_ci95
from mothfit.forests.study import study_forests
from mothfit.forests.units import SEARCH_RUNS, SEARCH_TOP, ForestPlan, parse_range
from mothfit.mdp.grid import FOG_SIM
from mothfit.refine.actor_critic import VARIANTS
from mothfit.refine.optimize import OptimizeConfig
from mothfit.refine.options import fence_config, fence_options
from mothfit.refine.protocols import PROTOCOLS
from mothfit.sweep import add_backend_options, sweep_config
from mothfit.world.builder import DataSource
from mothfit.world.layouts import artificial_forest
from mothfit.world.reward import RewardConfig

ROOT = Path(__file__).resolve().parent.parent
ALPHAS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)
BETAS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0)
DEFAULT_BUDGET = f"{STUDY_SIMULATION.agents}:{STUDY_SIMULATION.steps}"
#: Columns of the study's table that the figures' csv leave out (one layout, Fig 8's reward).
STUDY_ONLY = ("layout", "alpha", "beta")


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _range(text: str) -> list[int]:
    return parse_range(text, "--n", allow_none=True)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moth", default=str(ROOT / "out" / "real" / "theta.json"))
    ap.add_argument("--refined", default=str(ROOT / "out" / "real" / "refine" / "theta.json"))
    ap.add_argument("--n", default="2:20", help="range of n, lo:hi")
    ap.add_argument("--study-n", default=None, help="sub-range of --n with searches and simulations (default all)")
    ap.add_argument("--optimize-n", default=None,
                    help="sub-range of --study-n with the exact optimizer (default all; 'none' for none)")
    ap.add_argument("--seeds", type=int, default=3, help="root seeds of the actor-critic search per forest")
    ap.add_argument("--runs", type=int, default=None, help="runs of a search (default 400; 20 with --protocol code)")
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--top", type=int, default=None,
                    help="final estimates a search chooses from (default 10; 1 with --protocol code)")
    ap.add_argument("--variant", choices=VARIANTS, default="natural",
                    help="the searches' actor-critic: natural (default) or published (mothfit.refine.actor_critic)")
    ap.add_argument("--protocol", choices=tuple(PROTOCOLS), default="paper",
                    help="the searches' choice: paper (default; the top runs evaluated exactly) or code "
                         "(the largest final estimate, no evaluation)")
    ap.add_argument("--pgtol", type=float, default=1e-6, help="the exact optimizer's tolerance on its certificate (KKT residual)")
    ap.add_argument("--max-iter", type=int, default=300, help="the exact optimizer's iterations per start")
    fence_options(ap)
    ap.add_argument("--simulate", default=DEFAULT_BUDGET, help="AGENTS:STEPS of the full-MDP simulation, or none")
    ap.add_argument("--burn-in", type=int, default=STUDY_SIMULATION.burn_in)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    ap.add_argument("--work", default=str(ROOT / "out" / "forests"),
                    help="the studies' stores and tables (python -m mothfit.forests --out), one folder each")
    ap.add_argument("--figs", default="8,9", help="which figures to make: 8, 9 or 8,9")
    ap.add_argument("--layout", choices=("paper", "code"), default="paper",
                    help="artificial forests of Fig 8: the paper's 4n x 3n m blocks (default) or "
                         "the code's 3k x 4k-cell blocks (files get a _code suffix)")
    ap.add_argument("--data", default=str(real_data_dir()), help="the published data (default: beside the checkout)")
    ap.add_argument("--doc", default=str(_reprodoc.DOC), help="the document whose sections are written")
    add_backend_options(ap, n_jobs=True, default="loky", default_help="this machine's cores")
    args = ap.parse_args(argv)
    args.sweep = sweep_config(args, default="loky").kwargs()
    code = PROTOCOLS["code"]
    args.runs = (code.runs if args.protocol == "code" else SEARCH_RUNS) if args.runs is None else args.runs
    args.top = (code.top if args.protocol == "code" else SEARCH_TOP) if args.top is None else args.top
    ns = _range(args.n)
    args.study = ns if args.study_n is None else [n for n in _range(args.study_n) if n in ns]
    args.opt = args.study if args.optimize_n is None else [n for n in _range(args.optimize_n) if n in args.study]
    args.sim = None if args.simulate == "none" else parse_budget(args.simulate, burn_in=args.burn_in, start="uniform")
    args.optimizer = OptimizeConfig(max_iter=args.max_iter, pgtol=args.pgtol, **fence_config(args.fence, args.max_condition, args.barrier_mu0, args.newton_switch, args.restart_tol, args.hold_margin))
    moth, refined = load_theta(args.moth), load_theta(args.refined)
    args.refined_by = refined_by(refined)
    if tuple(moth.features) != tuple(refined.features):
        raise SystemExit(f"{args.refined}: features {refined.features} differ from {args.moth}")
    std = Standardization.from_dict(moth.standardization)
    source = DataSource.load(args.data)
    if source.fingerprint != moth.data.get("fingerprint"):
        raise SystemExit(f"--data {args.data} is not the data set {args.moth} was fitted on "
                         f"({source.fingerprint} vs {moth.data.get('fingerprint')})")
    thetas = {"moth": moth.theta_array, "AC": refined.theta_array}
    args.common = dict(thetas={k: tuple(float(t) for t in v) for k, v in thetas.items()},
                       features=tuple(moth.features), standardization=std.to_dict(),
                       source=source.to_dict())
    out = Path(args.out)

    figs = {f.strip() for f in args.figs.split(",")}
    t0 = time.perf_counter()
    if "8" in figs:
        _fig8(args, ns, moth, thetas, out)
    if "9" in figs:
        _fig9(args, moth, thetas, out)
    _log(f"wrote figures {sorted(figs)} to {out} ({time.perf_counter() - t0:.0f} s)")
    return 0


def _study(args, name: str, plan: ForestPlan):
    """The package's study of ``plan`` (stored and tabled in ``--work``/name)."""
    return study_forests(plan, seed=args.seed, out=Path(args.work) / name, **args.sweep)


def _add_ratios(df: pd.DataFrame) -> pd.DataFrame:
    """Ratios of the csv, with the simulated ratio's 95 % interval (independent agents)."""
    df["moth_over_AC"] = df["R_moth"] / df["R_AC"]
    if "R_best_exact" in df:
        df["moth_over_best_exact"] = df["R_moth"] / df["R_best_exact"]
    if "R_best_AC_mean" in df:
        df["moth_over_best_AC"] = df["R_moth"] / df["R_best_AC_mean"]
    if "R_moth_sim" in df:
        df["moth_over_AC_sim"] = df["R_moth_sim"] / df["R_AC_sim"]
        df["moth_over_AC_sim_ci95"] = [ratio_ci95(a, ca, b, cb) for a, ca, b, cb in
                                       df[["R_moth_sim", "R_moth_sim_ci95", "R_AC_sim", "R_AC_sim_ci95"]].to_numpy()]
    return df


def _fig8(args, ns, moth, thetas, out: Path) -> None:
    t0 = time.perf_counter()
    suffix = "" if args.layout == "paper" else "_code"
    plan = ForestPlan(layout=args.layout, ns=tuple(ns), study_n=tuple(args.study), optimize_n=tuple(args.opt),
                      search=(args.runs, args.steps, args.top), seeds=args.seeds, variant=args.variant,
                      protocol=args.protocol, optimizer=args.optimizer, simulation=args.sim, **args.common)
    tables = _study(args, f"fig8_{args.layout}", plan)
    f8 = tables.forests.drop(columns=list(STUDY_ONLY))
    for r in f8.to_dict("records"):
        _log(f"fig 8: n = {r['n']:2d}: R_moth {r['R_moth']:.4f}  R_AC {r['R_AC']:.4f}  R_best exact "
             f"{r.get('R_best_exact', np.nan):.4f}  AC search {r.get('R_best_AC_mean', np.nan):.4f} "
             f"[{r.get('R_best_AC_min', np.nan):.4f}, {r.get('R_best_AC_max', np.nan):.4f}]")
    write_table(f8, out / f"fig8_artificial_forests{suffix}.csv")
    sim = None if args.sim is None else {"agents": args.sim.agents, "steps": args.sim.steps,
                                         "burn_in": args.sim.burn_in, "start": args.sim.start}
    write_json({**_run_info(args, moth, thetas), "layout": args.layout, "n": [int(f8["n"].min()), int(f8["n"].max())],
                "study_n": _bounds(args.study), "optimize_n": _bounds(args.opt),
                "runs": args.runs, "steps": args.steps, "top": args.top, "seeds": args.seeds, "seed": args.seed,
                "variant": args.variant, "protocol": args.protocol,
                "search_seeds": "seed + n + 1000 j, j = 0.." + str(args.seeds - 1),
                "optimizer": {**args.optimizer.to_dict(), "starts": list(thetas)}, "simulation": sim,
                "tree_radius": artificial_forest(2, layout=args.layout).tree[2],
                "seconds_by_part": tables.seconds_by_part, "seconds": time.perf_counter() - t0},
               out / f"fig8_artificial_forests{suffix}.json")
    _draw_fig8(f8, args.layout, out / f"fig8_artificial_forests{suffix}.png")
    _reprodoc.write("fig8" if args.layout == "paper" else "fig8_code", out, Path(args.doc))


def _bounds(ns) -> list[int] | None:
    return [int(min(ns)), int(max(ns))] if ns else None


def _draw_fig8(f8: pd.DataFrame, layout: str, path: Path) -> None:
    xlabel = "n (block 4n x 3n m)" if layout == "paper" else "k (block 3k x 4k cells)"
    fig, axes = plotting.figure(ncols=3, width=plotting.WIDTH_TWO * 1.3)
    x = f8["n"].to_numpy()
    col = plotting.POLICY_COLOURS
    ax = axes[0]
    ax.plot(x, f8["moth_over_AC"], "o-", color=col["moth"], label="exact (Eq. 11)")
    if "moth_over_AC_sim" in f8:
        s = f8.dropna(subset=["moth_over_AC_sim"])
        ax.errorbar(s["n"] + 0.15, s["moth_over_AC_sim"], yerr=s["moth_over_AC_sim_ci95"], fmt="s", ms=3,
                    color="0.25", capsize=2, label="simulated (95% interval)")
    ax.set_title("(a) R_moth / R_AC (AC refined in the experimental forest)")
    ax.set_ylabel("ratio of expected average rewards")
    ax = axes[1]
    if "moth_over_best_exact" in f8:
        s = f8.dropna(subset=["moth_over_best_exact"])
        ax.plot(s["n"], s["moth_over_best_exact"], "o-", color=col["exact"], label="R_best: exact optimizer")
    if "moth_over_best_AC" in f8:
        s = f8.dropna(subset=["moth_over_best_AC"])
        lo, hi = s["R_moth"] / s["R_best_AC_max"], s["R_moth"] / s["R_best_AC_min"]
        ax.errorbar(s["n"] + 0.15, s["moth_over_best_AC"], yerr=[s["moth_over_best_AC"] - lo, hi - s["moth_over_best_AC"]],
                    fmt="s", ms=3, color=col["best"], capsize=2, label="R_best: AC search, mean (min-max over seeds)")
    ax.set_title("(b) R_moth / R_best (best policy of each forest)")
    ax = axes[2]
    if "R_best_exact" in f8:
        s = f8.dropna(subset=["R_best_exact"])
        ax.plot(s["n"], s["R_best_exact"], "o-", color=col["exact"], label="exact optimizer")
    if "R_best_AC_mean" in f8:
        s = f8.dropna(subset=["R_best_AC_mean"])
        ax.errorbar(s["n"] + 0.15, s["R_best_AC_mean"], fmt="s", ms=3, color=col["best"], capsize=2,
                    yerr=[s["R_best_AC_mean"] - s["R_best_AC_min"], s["R_best_AC_max"] - s["R_best_AC_mean"]],
                    label="AC search, mean (min-max over seeds)")
    ax.plot(x, f8["R_AC"], "-", color=col["refined"], lw=0.8, label="R_AC")
    ax.plot(x, f8["R_moth"], "-", color=col["moth"], lw=0.8, label="R_moth")
    ax.set_title("(c) R_best (exact reward, Eq. 11)")
    ax.set_ylabel("expected average reward")
    for i, ax in enumerate(axes):
        if i < 2:
            ax.axhline(1.0, color="0.5", lw=0.8)
        ax.set_xlabel(xlabel)
        ax.set_xticks(list(x[::2]))
        ax.legend(fontsize=7)
    fig.suptitle("Fig 8: the moth policy in periodic artificial forests")
    plotting.save(fig, path)


def _run_info(args, moth, thetas) -> dict:
    """What the json beside a figure's csv records of the run (no absolute path)."""
    return {"features": list(moth.features), "fog": FOG_SIM, "reward": {"alpha": RewardConfig().alpha,
                                                                         "beta": RewardConfig().beta},
            "moth": {"path": _reprodoc.rel(args.moth), "theta": [float(v) for v in thetas["moth"]]},
            "refined": {"path": _reprodoc.rel(args.refined), "theta": [float(v) for v in thetas["AC"]],
                        **args.refined_by}}


def refined_by(tf) -> dict:
    """What refined a theta.json: its solver, and for the actor-critic its variant and protocol
    (``natural`` / ``paper``, the only ones, for refinements made before they were recorded)."""
    prov = (tf.certificates or {}).get("refinement") or {}
    out = {"solver": tf.solver}
    if tf.solver == "lstd-actor-critic":
        out["variant"] = prov.get("variant") or (prov.get("actor_critic") or {}).get("variant") or "natural"
        out["protocol"] = (prov.get("protocol") or {}).get("name", "paper")
    return out


def _fig9(args, moth, thetas, out: Path) -> None:
    t0 = time.perf_counter()
    af = artificial_forest(4)
    parts = []
    for label, rewards in (("alpha", [(a, RewardConfig.beta) for a in ALPHAS]),
                           ("beta", [(RewardConfig.alpha, b) for b in BETAS])):
        plan = ForestPlan(layout="paper", ns=(af.n,), rewards=tuple(rewards), best=(), simulation=args.sim,
                          **args.common)
        t = _study(args, f"fig9_{label}", plan).forests
        cols = ["alpha", "beta", "R_moth", "R_AC", "R_mean_cells", "R_moth_damped", "R_AC_damped"]
        cols += [c for k in thetas for c in (f"R_{k}_sim", f"R_{k}_sim_ci95") if c in t]
        parts.append(t[cols].assign(vary=label)[["vary", *cols]])
    f9 = _add_ratios(pd.concat(parts, ignore_index=True))
    for row in f9.to_dict("records"):
        _log(f"fig 9: alpha {row['alpha']}, beta {row['beta']}: R_moth/R_AC = {row['R_moth'] / row['R_AC']:.3f}"
             + (f", simulated {row['R_moth_sim'] / row['R_AC_sim']:.3f}" if "R_moth_sim" in row else ""))
    write_table(f9, out / "fig9_reward_parameters.csv")
    w, h = af.block_size
    sim = None if args.sim is None else {"agents": args.sim.agents, "steps": args.sim.steps,
                                         "burn_in": args.sim.burn_in, "start": args.sim.start}
    write_json({**_run_info(args, moth, thetas), "layout": af.layout, "n": af.n, "block_m": f"{w:g} x {h:g}",
                "density": af.density, "simulation": sim, "seed": args.seed,
                "seconds": time.perf_counter() - t0}, out / "fig9_reward_parameters.json")

    _draw_fig9(f9, out / "fig9_reward_parameters.png")
    _reprodoc.write("fig9", out, Path(args.doc))


def _draw_fig9(f9: pd.DataFrame, path: Path) -> None:
    """Fig 9 on a log scale; the simulated ratio only where the simulated R_AC is positive."""
    fig, axes = plotting.figure(ncols=2)
    for ax, (key, other) in zip(axes, (("alpha", "beta"), ("beta", "alpha"))):
        sub = f9[f9["vary"] == key]
        ax.plot(sub[key], sub["moth_over_AC"], "o-", color=plotting.POLICY_COLOURS["moth"], label="exact (Eq. 11)")
        if "moth_over_AC_sim" in sub:
            pos = sub[sub["R_AC_sim"] > 0]
            ax.errorbar(pos[key], pos["moth_over_AC_sim"], yerr=pos["moth_over_AC_sim_ci95"], fmt="s", ms=3,
                        capsize=2, color="0.25", label="simulated (95% interval)")
            neg = sub[sub["R_AC_sim"] <= 0]
            if len(neg):
                ax.plot([], [], " ", label=f"simulated R_AC < 0 at {key} = " + ", ".join(f"{v:g}" for v in neg[key]))
        ax.axhline(1.0, color="0.5", lw=0.8)
        ax.set_yscale("log")
        ax.set_xlabel(key)
        ax.set_title(f"({'a' if key == 'alpha' else 'b'}) vary {key} ({other} = 1)")
        ax.legend(fontsize=7)
    axes[0].set_ylabel("R_moth / R_AC (log scale)")
    fig.suptitle("Fig 9: 16 x 12 m forest, reward parameters varied")
    plotting.save(fig, path)


if __name__ == "__main__":
    raise SystemExit(run_cli(main))
