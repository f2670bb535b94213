"""Paper Figs 8 and 9: the moth policy and the refined policy in periodic artificial forests.

Fig 8(a): R_moth / R_AC in forests of 4n x 3n m blocks (one tree each), n = 2..20, with
R_AC the policy refined in the experimental forest.  Fig 8(b): R_moth / R_best, R_best the
best of actor-critic runs started at the moth policy in each forest (the code: 400 runs of
5000 steps, the top 10 by final estimate evaluated exactly).  Fig 9: the 16 x 12 m forest
(n = 4) with the reward's alpha varied (beta = 1) and beta varied (alpha = 1).

Rewards are the exact expected average rewards of the reduced chain (Eq. 11); the published
damped iteration (from the uniform distribution here) is written to the csv beside them.

Usage::

    python analysis/fig_artificial_forests.py --moth out/real/theta.json \
        --refined out/real/refine/theta.json [--n 2:20] [--runs 400] [--steps 5000] [--top 10]
        [--layout paper|code] [--figs 8,9] [--data DIR]

Writes ``docs/figures/fig8_artificial_forests.{png,csv,json}`` (``_code`` suffix with
``--layout code``) and ``docs/figures/fig9_reward_parameters.{png,csv,json}`` (always the
paper's layout, n = 4): the csv holds one row per forest, the json the run's settings, the
two policies' weights and the time taken. Then the sections ``fig8`` / ``fig8_code`` and
``fig9`` of docs/reproduction.md, rendered from those files by ``analysis/_reprodoc.py``.
``R_mean_cells`` is the mean one-step reward over the forest's cells. ``--data`` (the samples
giving the previous-action weights of Eq. 11) defaults to the published data beside the
checkout (``mothfit.data.real_data_dir()``, ``$MOTHFIT_REAL_DATA`` when set) and must be the
data set the moth theta was fitted on. Progress on stderr.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import pandas as pd

import _reprodoc
from mothfit import plotting
from mothfit._io import write_json, write_table
from mothfit.data import real_data_dir
from mothfit.design import load_design
from mothfit.evaluate import action_frequencies
from mothfit.features import Standardization
from mothfit.forests import artificial_forest, compare_in_forest
from mothfit.grid import FOG_SIM
from mothfit.reward import RewardConfig, reward_map
from mothfit.theta import load_theta

ROOT = Path(__file__).resolve().parent.parent
ALPHAS = (0.5, 1.0, 1.5, 2.0, 2.5, 3.0, 3.5, 4.0)
BETAS = (0.25, 0.5, 0.75, 1.0, 1.5, 2.0)


def _log(msg: str) -> None:
    print(msg, file=sys.stderr, flush=True)


def _range(text: str) -> list[int]:
    lo, hi = (int(v) for v in text.split(":"))
    return list(range(lo, hi + 1))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--moth", default=str(ROOT / "out" / "real" / "theta.json"))
    ap.add_argument("--refined", default=str(ROOT / "out" / "real" / "refine" / "theta.json"))
    ap.add_argument("--n", default="2:20", help="range of n, lo:hi")
    ap.add_argument("--runs", type=int, default=400)
    ap.add_argument("--steps", type=int, default=5000)
    ap.add_argument("--top", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    ap.add_argument("--figs", default="8,9", help="which figures to make: 8, 9 or 8,9")
    ap.add_argument("--layout", choices=("paper", "code"), default="paper",
                    help="artificial forests of Fig 8: the paper's 4n x 3n m blocks (default) or "
                         "the code's 3k x 4k-cell blocks (files get a _code suffix)")
    ap.add_argument("--data", default=str(real_data_dir()), help="the published data (default: beside the checkout)")
    ap.add_argument("--doc", default=str(_reprodoc.DOC), help="the document whose sections are written")
    args = ap.parse_args(argv)
    moth, refined = load_theta(args.moth), load_theta(args.refined)
    if tuple(moth.features) != tuple(refined.features):
        raise SystemExit(f"{args.refined}: features {refined.features} differ from {args.moth}")
    std = Standardization.from_dict(moth.standardization)
    design = load_design(args.data)
    if design.fingerprint != moth.data.get("fingerprint"):
        raise SystemExit(f"--data {args.data} is not the data set {args.moth} was fitted on "
                         f"({design.fingerprint} vs {moth.data.get('fingerprint')})")
    weights = action_frequencies(design.y)
    thetas = {"moth": moth.theta_array, "AC": refined.theta_array}
    out = Path(args.out)

    figs = {f.strip() for f in args.figs.split(",")}
    t0 = time.perf_counter()
    if "8" in figs:
        _fig8(args, moth, thetas, std, weights, out, t0)
    if "9" in figs:
        _fig9(args, moth, thetas, std, weights, out)
    _log(f"wrote figures {sorted(figs)} to {out} ({time.perf_counter() - t0:.0f} s)")
    return 0


def _fig8(args, moth, thetas, std, weights, out: Path, t0: float) -> None:
    rows = []
    suffix = "" if args.layout == "paper" else "_code"
    for n in _range(args.n):
        af = artificial_forest(n, layout=args.layout)
        c = compare_in_forest(af, thetas, moth.features, std, weights,
                              best_of=(args.runs, args.steps, args.top), seed=args.seed + n)
        w, h = af.block_size
        rows.append({"n": n, "block_m": f"{w:.2f} x {h:.2f}", "density": af.density,
                     "cells": af.grid.n_cells,
                     "R_mean_cells": float(reward_map(af.forest, af.grid, RewardConfig()).mean()),
                     **{f"R_{k}": v for k, v in c.exact.items()},
                     **{f"R_{k}_damped": v for k, v in c.damped.items()},
                     **{f"best_{name}": float(v) for name, v in zip(moth.features, c.best_theta)}})
        r = rows[-1]
        _log(f"fig 8: n = {n:2d}: R_moth {r['R_moth']:.4f}  R_AC {r['R_AC']:.4f}  "
             f"R_best {r['R_best']:.4f}  ({time.perf_counter() - t0:.0f} s)")
    f8 = pd.DataFrame(rows)
    f8["moth_over_AC"] = f8["R_moth"] / f8["R_AC"]
    f8["moth_over_best"] = f8["R_moth"] / f8["R_best"]
    write_table(f8, out / f"fig8_artificial_forests{suffix}.csv")
    write_json({**_run_info(args, moth, thetas), "layout": args.layout, "n": [int(f8["n"].min()), int(f8["n"].max())],
                "runs": args.runs, "steps": args.steps, "top": args.top, "seed": args.seed,
                "tree_radius": artificial_forest(2, layout=args.layout).tree[2],
                "seconds": time.perf_counter() - t0}, out / f"fig8_artificial_forests{suffix}.json")
    xlabel = "n (block 4n x 3n m)" if args.layout == "paper" else "k (block 3k x 4k cells)"
    ticks = list(f8["n"][::2])
    fig = plotting.ratio_panels([
        {"x": f8["n"], "series": {"R_moth / R_AC": f8["moth_over_AC"]}, "xlabel": xlabel, "xticks": ticks,
         "ylabel": "ratio of expected average rewards",
         "title": "(a) R_moth / R_AC (AC refined in the experimental forest)"},
        {"x": f8["n"], "series": {"R_moth / R_best": f8["moth_over_best"]}, "xlabel": xlabel, "xticks": ticks,
         "title": "(b) R_moth / R_best (best AC policy of each forest)"},
    ], suptitle="Fig 8: the moth policy in periodic artificial forests (exact stationary rewards)")
    plotting.save(fig, out / f"fig8_artificial_forests{suffix}.png")
    _reprodoc.write("fig8" if args.layout == "paper" else "fig8_code", out, Path(args.doc))


def _run_info(args, moth, thetas) -> dict:
    """What the json beside a figure's csv records of the run (no absolute path)."""
    return {"features": list(moth.features), "fog": FOG_SIM, "reward": {"alpha": RewardConfig().alpha,
                                                                         "beta": RewardConfig().beta},
            "moth": {"path": _reprodoc.rel(args.moth), "theta": [float(v) for v in thetas["moth"]]},
            "refined": {"path": _reprodoc.rel(args.refined), "theta": [float(v) for v in thetas["AC"]]}}


def _fig9(args, moth, thetas, std, weights, out: Path) -> None:
    rows = []
    t0 = time.perf_counter()
    af = artificial_forest(4)
    for label, configs in (("alpha", [RewardConfig(alpha=a) for a in ALPHAS]),
                           ("beta", [RewardConfig(beta=b) for b in BETAS])):
        for cfg in configs:
            c = compare_in_forest(af, thetas, moth.features, std, weights, reward_config=cfg)
            rows.append({"vary": label, "alpha": cfg.alpha, "beta": cfg.beta,
                         "R_moth": c.exact["moth"], "R_AC": c.exact["AC"],
                         "R_mean_cells": float(reward_map(af.forest, af.grid, cfg).mean()),
                         "R_moth_damped": c.damped["moth"], "R_AC_damped": c.damped["AC"]})
            _log(f"fig 9: alpha {cfg.alpha}, beta {cfg.beta}: R_moth/R_AC = "
                 f"{rows[-1]['R_moth'] / rows[-1]['R_AC']:.3f}")
    f9 = pd.DataFrame(rows)
    f9["moth_over_AC"] = f9["R_moth"] / f9["R_AC"]
    write_table(f9, out / "fig9_reward_parameters.csv")
    w, h = af.block_size
    write_json({**_run_info(args, moth, thetas), "layout": af.layout, "n": af.n, "block_m": f"{w:g} x {h:g}",
                "density": af.density, "seconds": time.perf_counter() - t0}, out / "fig9_reward_parameters.json")

    panels = []
    for key, other in (("alpha", "beta"), ("beta", "alpha")):
        sub = f9[f9["vary"] == key]
        panels.append({"x": sub[key], "series": {"R_moth / R_AC": sub["moth_over_AC"]}, "xlabel": key,
                       "title": f"({'a' if key == 'alpha' else 'b'}) vary {key} ({other} = 1)"})
    panels[0]["ylabel"] = "R_moth / R_AC"
    fig = plotting.ratio_panels(panels, suptitle="Fig 9: 16 x 12 m forest, reward parameters varied "
                                                 "(exact stationary rewards)")
    plotting.save(fig, out / "fig9_reward_parameters.png")
    _reprodoc.write("fig9", out, Path(args.doc))


if __name__ == "__main__":
    raise SystemExit(main())
