"""The policies compared three ways: Eq. (11) exact and damped, and the full MDP simulated.

Usage: ``python analysis/study_policies.py [--data DIR] [--starts 3] [--max-iter N] [--max-eval N] [--reuse]``.

1. The policies, in the experimental forest: the paper's Table 1 moth and refined weights
   on the standardization the feature library fits on the data (written to
   ``out/real/study/theta_paper_{moth,refined}.json``; see
   ``analysis/refine_experimental.py``'s ``--table1``); our moth theta ``out/real/theta.json``
   (``python -m mothfit.path --lambdas``); our actor-critic refinement
   ``out/real/refine/theta.json`` (``analysis/refine_experimental.py``); our exact optimum
   ``out/real/exact/theta.json`` from ``python -m mothfit.refine --method exact --theta
   out/real/theta.json --starts K [--max-iter N] [--max-eval N] --out out/real/exact`` (run here unless
   ``--reuse`` finds it made from the same theta with K starts).
2. ``python -m mothfit.evaluate --theta (the five) --data DIR --simulate --out out/real/study``
   (the default simulation budget; skipped with ``--reuse`` when its evaluation.json holds
   these five thetas).
3. The summary ``docs/figures/study_policies.json``, the Fig-6-style figure
   ``docs/figures/study_stationary.png`` (stationary distributions of the reduced chain under
   our moth policy, the actor-critic one and the exact optimum) and from the summary the
   section ``study`` of docs/reproduction.md (``analysis/_reprodoc.py``).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import _reprodoc
import numpy as np
import pandas as pd
from fig_stationary import concentration

from mothfit.core import plotting
from mothfit.core.files import write_json
from mothfit.data.dataset import real_data_dir

ROOT = _reprodoc.ROOT
PAPER = _reprodoc.PAPER
OUT = ROOT / "out" / "real"
#: The policies of the study: key -> label (in the table's order).
POLICIES = {"paper_moth": "paper's moth", "paper_refined": "paper's refined", "moth": "our moth",
            "ac": "our actor-critic", "exact": "our exact optimizer"}
#: The three policies drawn in study_stationary.png.
DRAWN = ("moth", "ac", "exact")


def _paper_theta(data: Path, key: str, path: Path) -> Path:
    """Table 1's ``key`` ("moth" or "refined") weights on the standardization fitted on ``data``."""
    from mothfit.data.dataset import load_dataset
    from mothfit.features import DEFAULT_FEATURES
    from mothfit.fit.design import load_design
    from mothfit.fit.theta import ThetaFile, save_theta

    assert tuple(DEFAULT_FEATURES) == tuple(PAPER["features"])
    ds = load_dataset(data)
    std = load_design(data, DEFAULT_FEATURES).standardization
    tf = ThetaFile(features=DEFAULT_FEATURES, theta=tuple(PAPER[key]), lam=PAPER["lambda"],
                   standardization=std.to_dict(), solver="paper-table-1",
                   certificates={"note": f"Table 1 {key} weights of the paper, on our standardization"},
                   data={"dir": ds.data_dir, "fingerprint": ds.fingerprint})
    save_theta(tf, path)
    return path


def _theta(path: Path) -> list:
    return json.loads(Path(path).read_text())["theta"]


def _exact_is_current(out: Path, moth: Path, starts: int) -> bool:
    try:
        prov = json.loads((out / "theta.json").read_text())["certificates"]["refinement"]
    except (OSError, KeyError, ValueError):
        return False
    return (prov.get("starts") == starts and prov.get("source_theta_values") == _theta(moth)
            and (out / "evaluation.json").is_file() and (out / "runs.csv").is_file())


def _evaluation_is_current(out: Path, files: list[Path]) -> bool:
    try:
        ev = json.loads((out / "evaluation.json").read_text())
    except (OSError, ValueError):
        return False
    pols = ev.get("policies", [])
    return (len(pols) == len(files) and all(p.get("simulated") for p in pols)
            and all(p["theta"] == _theta(f) for p, f in zip(pols, files)))


def _bands(pi: np.ndarray, R: np.ndarray) -> dict:
    """The stationary mass by the reward of the cell: trunks (R < 0), beyond every tree's
    reach (R = 0), the reward ring's best part (R >= 0.5); and the expected reward."""
    pi, R = np.asarray(pi, float), np.asarray(R, float)
    return {"mass_trunk": float(pi[R < 0].sum()), "mass_zero_reward": float(pi[R == 0].sum()),
            "mass_reward_above_half": float(pi[R >= 0.5].sum()), "share_cells_above_half": float((R >= 0.5).mean()),
            "expected_reward": float((pi * R).sum())}


def summarize(files: dict, evaluation: dict, exact_ev: dict, exact_runs: pd.DataFrame, exact_prov: dict,
              ac_ev: dict, stationary, grid, forest, commands: dict) -> dict:
    """The committed summary (docs/figures/study_policies.json)."""
    pols = evaluation["policies"]
    sim0 = pols[0]["simulated"]
    policies = []
    for (key, path), p in zip(files.items(), pols):
        policies.append({"key": key, "label": POLICIES[key], "theta_file": _reprodoc.rel(path),
                         "theta": p["theta"], "exact": p["exact"], "damped": p["damped"],
                         "residual": p["residual"], "gradient_max": float(np.max(np.abs(p["gradient"]))),
                         "simulated": p["simulated"]["mean"], "ci95": p["simulated"]["ci95"]})
    R = stationary["reward"]
    keys = list(files)
    stat = {}
    for key in DRAWN:
        pi = stationary[f"pi_{keys.index(key)}"]
        c = concentration(pi, grid, forest)
        c.pop("total")
        stat[key] = {**c, **_bands(pi, R)}
    starts = [{k: (r[k].item() if hasattr(r[k], "item") else r[k]) for k in
               ("start", "origin", "J0", "J", "pg_norm", "n_iter", "n_eval", "seconds", "converged", "message",
                "n_rejected", "condition", "multiplier", "mu")}
              | {"trace_J": [float(v) for v in str(r["trace_J"]).split(";")]}
              for _, r in exact_runs.iterrows()]
    opt = exact_ev["optimizer"]
    return {
        "commands": commands,
        "features": evaluation["policies"][0]["features"],
        "forest": {"n_trees": evaluation["forest"]["n_trees"], "n_x": evaluation["forest"]["grid"]["n_x"],
                   "n_y": evaluation["forest"]["grid"]["n_y"], "fog": evaluation["fog"],
                   "fingerprint": evaluation["forest"]["fingerprint"]},
        "reward": {k: evaluation["reward"][k] for k in ("alpha", "beta", "f0")},
        "simulation": {k: sim0[k] for k in ("agents", "steps", "burn_in", "seed", "start", "interval")},
        "policies": policies,
        "ac": {"runs": ac_ev.get("runs"), "top": len(ac_ev.get("top_runs", [])), "best_run": ac_ev["refined"]["run"],
               "best_exact": ac_ev["refined"]["exact"], "kept": ac_ev.get("kept", "refined"),
               "top_exact": [t["exact"] for t in ac_ev.get("top_runs", [])]},
        "exact_optimizer": {"starts": starts, "best_start": exact_prov["best_start"], "kept": exact_ev["kept"],
                            "bound": opt["bound"], "max_iter": opt["max_iter"], "pgtol": opt["pgtol"],
                            "fence": opt["fence"], "max_condition": opt["max_condition"], "max_eval": opt["max_eval"],
                            "seconds": exact_ev["seconds"], "moth_exact": exact_ev["moth"]["exact"],
                            "refined_exact": exact_ev["refined"]["exact"], "refined_damped": exact_ev["refined"]["damped"],
                            "theta": exact_ev["refined"]["theta"]},
        "stationary": stat,
        "evaluate_seconds": evaluation["seconds"],
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(real_data_dir()), help="the published data (default: beside the checkout)")
    ap.add_argument("--starts", type=int, default=3, help="starts of the exact optimizer (default 3)")
    ap.add_argument("--max-iter", type=int, default=None, help="L-BFGS-B iterations per start (default the command's)")
    ap.add_argument("--max-eval", type=int, default=None, help="evaluations per start (default no limit)")
    ap.add_argument("--reuse", action="store_true",
                    help="keep out/real/exact and out/real/study when they were made from these thetas")
    ap.add_argument("--figdir", default=str(_reprodoc.FIG_DIR))
    ap.add_argument("--doc", default=str(_reprodoc.DOC))
    args = ap.parse_args(argv)
    py, data = sys.executable, Path(args.data)
    study, exact_out = OUT / "study", OUT / "exact"
    study.mkdir(parents=True, exist_ok=True)
    moth = OUT / "theta.json"
    files = {"paper_moth": _paper_theta(data, "moth", study / "theta_paper_moth.json"),
             "paper_refined": _paper_theta(data, "refined", study / "theta_paper_refined.json"),
             "moth": moth, "ac": OUT / "refine" / "theta.json", "exact": exact_out / "theta.json"}
    for key in ("moth", "ac"):
        if not files[key].is_file():
            raise SystemExit(f"{files[key]} is missing: see the commands at the top of docs/reproduction.md")
    if args.reuse and _exact_is_current(exact_out, moth, args.starts):
        print(f"reusing the exact optimum in {exact_out}", file=sys.stderr)
    else:
        cmd = [py, "-m", "mothfit.refine", "--method", "exact", "--theta", str(moth), "--starts", str(args.starts),
               "--data", str(data), "--out", str(exact_out)]
        subprocess.run(cmd + (["--max-iter", str(args.max_iter)] if args.max_iter else [])
                       + (["--max-eval", str(args.max_eval)] if args.max_eval else []), check=True, cwd=ROOT)
    theta_files = [files[k] for k in POLICIES]
    if args.reuse and _evaluation_is_current(study, theta_files):
        print(f"reusing the evaluation in {study}", file=sys.stderr)
    else:
        subprocess.run([py, "-m", "mothfit.evaluate", "--theta", *map(str, theta_files), "--data", str(data),
                        "--simulate", "--out", str(study)], check=True, cwd=ROOT)

    from mothfit.data.dataset import load_dataset

    evaluation = json.loads((study / "evaluation.json").read_text())
    exact_ev = json.loads((exact_out / "evaluation.json").read_text())
    exact_prov = json.loads((exact_out / "theta.json").read_text())["certificates"]["refinement"]
    ac_ev = json.loads((OUT / "refine" / "evaluation.json").read_text())
    stationary = dict(np.load(study / "stationary.npz"))
    ds = load_dataset(data)
    if ds.fingerprint != evaluation["forest"]["fingerprint"]:
        raise SystemExit(f"--data {data} is not the forest of {study / 'evaluation.json'}")
    grid = ds.grid
    o = exact_prov["optimizer"]
    rel = _reprodoc.rel
    commands = {
        "exact": (f"python -m mothfit.refine --method exact --theta {rel(moth)} --starts {exact_prov['starts']}"
                  f" --max-iter {o['max_iter']}" + (f" --max-eval {o['max_eval']}" if o.get("max_eval") else "")
                  + (f" --fence {o['fence']}" if o.get("fence", "barrier") != "barrier" else "")
                  + f" --out {rel(exact_out)}"),
        "evaluate": (f"python -m mothfit.evaluate --theta {' '.join(rel(f) for f in theta_files)} "
                     f"--data {rel(data)} --simulate --out {rel(study)}"),
    }
    figdir = Path(args.figdir)
    summary = summarize(files, evaluation, exact_ev, pd.read_csv(exact_out / "runs.csv"), exact_prov, ac_ev,
                        stationary, grid, ds.forest, commands)
    write_json(summary, figdir / "study_policies.json")
    keys = list(files)
    pis = [stationary[f"pi_{keys.index(k)}"] for k in DRAWN]
    titles = [f"({chr(97 + i)}) {POLICIES[k]}: exact R = {summary['policies'][keys.index(k)]['exact']:.4f}"
              for i, k in enumerate(DRAWN)]
    fig = plotting.stationary_maps(pis, titles, ds.grid, ds.forest,
                                   suptitle="Stationary distribution of the reduced chain (Eq. 11); trees in black")
    plotting.save(fig, figdir / "study_stationary.png")
    _reprodoc.write("study", figdir, Path(args.doc))
    print(_reprodoc.render("study", figdir))
    print(f"updated {figdir / 'study_policies.json'}, study_stationary.png and the section 'study' of {args.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
