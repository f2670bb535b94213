"""Refine the moth policy in the experimental forest and fill in Table 1 / Figs 5-6.

Usage: ``python analysis/refine_experimental.py [--runs 1000] [--steps 100000] [--top 10]
[--theta out/real/theta.json] [--out out/real/refine] [--seed 0]``.

1. The moth theta: ``--theta`` if given; else ``out/real/theta.json`` from
   ``python -m mothfit.path --data /work/shared/moth_navigation/raw --out out/real`` (run here
   if missing, unless ``--table1``); with ``--table1`` the paper's Table 1 moth weights on
   the standardization the feature library fits on the data (written to
   ``out/real/theta_table1.json``).
2. ``python -m mothfit.refine`` with the given runs and steps.
3. Fig 6 (``analysis/fig_stationary.py``) and the section "Refined policy (Table 1,
   Figs 5-6)" of docs/reproduction.md (replaced in place if present).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
DATA = Path("/work/shared/moth_navigation/raw")
DOC = ROOT / "docs" / "reproduction.md"
SECTION = "## Refined policy (Table 1, Figs 5-6)"
PAPER = {"moth": [0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546],
         "refined": [1.2590, 38.8491, -8.6711, 66.5153, -9.2061, 15.7742],
         "reward_moth": 0.1006, "reward_refined": 0.1668}


def _table1_theta(path: Path) -> Path:
    from mothfit.data import load_dataset
    from mothfit.design import load_design
    from mothfit.features import DEFAULT_FEATURES
    from mothfit.theta import ThetaFile, save_theta

    ds = load_dataset(DATA)
    std = load_design(DATA, DEFAULT_FEATURES).standardization
    tf = ThetaFile(features=DEFAULT_FEATURES, theta=tuple(PAPER["moth"]), lam=0.0053,
                   standardization=std.to_dict(), solver="paper-table-1",
                   certificates={"note": "Table 1 moth weights of the paper (8 moths)"},
                   data={"dir": ds.data_dir, "fingerprint": ds.fingerprint})
    save_theta(tf, path)
    return path


def _section(ev: dict, args, theta_src: str) -> str:
    names = ev["features"]
    m, r = ev["moth"], ev["refined"]
    rows = []
    for j, n in enumerate(names):
        pm = PAPER["moth"][j] if j < len(PAPER["moth"]) else float("nan")
        pr = PAPER["refined"][j] if j < len(PAPER["refined"]) else float("nan")
        rows.append(f"| {n} | {pm:.4f} | {m['theta'][j]:.4f} ({m['percentages'][j]:.3f}) | "
                    f"{pr:.4f} | {r['theta'][j]:.4f} ({r['percentages'][j]:.3f}) |")
    gain = 100 * (r["exact"] / m["exact"] - 1)
    gain_d = 100 * (r["damped"] / m["damped"] - 1)
    return f"""{SECTION}

Written by `analysis/refine_experimental.py` (`python -m mothfit.refine --theta {theta_src}
--runs {args.runs} --steps {args.steps} --top {args.top} --seed {args.seed}`; the paper ran 1000 runs of
100,000 steps). Moth theta: `{theta_src}`. Data: 6 moths (the paper had 8), forest of
{ev['forest']['n_trees']} trees, grid {ev['forest']['grid']['n_x']} x {ev['forest']['grid']['n_y']}, fog 6.6,
reward alpha = beta = 1, P = 43.5, f(0) = -1 (the code's). Actor rule: the code's
(theta += eta Gamma ||psi||^2 r), critic r = -A^{{-1}} b.

| feature | paper moth | ours moth (share) | paper refined | ours refined (share) |
| --- | ---: | ---: | ---: | ---: |
{chr(10).join(rows)}

| expected average reward (Eq. 3 on the reduced chain, Eq. 11) | paper | ours, exact stationary | ours, published damped iteration |
| --- | ---: | ---: | ---: |
| moth policy | 0.1006 | {m['exact']:.4f} | {m['damped']:.4f} |
| refined policy | 0.1668 | {r['exact']:.4f} | {r['damped']:.4f} |
| increase | "more than 60%" (+65.8%) | {gain:+.1f}% | {gain_d:+.1f}% |

The best of the top {args.top} runs by final estimate (run {r['run']}, estimate {r['estimate']:.4f}) was kept;
the top runs' exact rewards: {', '.join(f"{t['exact']:.4f}" for t in ev['top_runs'])}.
Stationary residuals ||pi T - pi||_1: moth {m['residual']:.1e}, refined {r['residual']:.1e}.
Timing: table {ev['seconds']['table']:.0f} s, {args.runs} runs {ev['seconds']['runs']:.0f} s
(mean {ev['seconds']['per_run_mean']:.3f} s per run).

Figures: Fig 5(a) `figures/fig5a_reward_map.png` (the reward over the experimental forest:
rings of positive reward around the trees, the trunk cells at -0.1; the paper's map looks
the same), Fig 5(b) `figures/fig5b_reward_f.png` (f for alpha = beta = 1, rising from
f(0) = -1 through 0 at one radius to 43.5 at (alpha + gamma) / 2 and back to 0 at
gamma = 22.9 radii), Fig 6 `figures/fig6_stationary.png` (stationary distributions on a log
scale with the trees; the paper reports the refined policy's as less smooth and more
concentrated near high-reward areas), and the estimates of the top runs in
`out/real/refine/estimates.png` (not committed).
"""


def _write_section(text: str) -> None:
    if DOC.exists():
        doc = DOC.read_text()
        if SECTION in doc:
            start = doc.index(SECTION)
            nxt = doc.find("\n## ", start + len(SECTION))
            doc = doc[:start] + text.rstrip() + "\n" + (doc[nxt:] if nxt >= 0 else "")
        else:
            doc = doc.rstrip() + "\n\n" + text
    else:
        doc = "# Reproduction\n\n" + text
    tmp = DOC.with_suffix(".md.tmp")
    tmp.write_text(doc)
    tmp.replace(DOC)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--top", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--theta", default=None)
    ap.add_argument("--table1", action="store_true", help="start from the paper's Table 1 moth weights")
    ap.add_argument("--out", default=str(ROOT / "out" / "real" / "refine"))
    args = ap.parse_args(argv)
    py = sys.executable
    if args.theta:
        theta = Path(args.theta)
    elif args.table1:
        theta = _table1_theta(ROOT / "out" / "real" / "theta_table1.json")
    else:
        theta = ROOT / "out" / "real" / "theta.json"
        if not theta.exists():
            subprocess.run([py, "-m", "mothfit.path", "--data", str(DATA), "--out",
                            str(ROOT / "out" / "real")], check=True, cwd=ROOT)
    subprocess.run([py, "-m", "mothfit.refine", "--theta", str(theta), "--runs", str(args.runs),
                    "--steps", str(args.steps), "--top", str(args.top), "--seed", str(args.seed),
                    "--out", args.out], check=True, cwd=ROOT)
    subprocess.run([py, str(ROOT / "analysis" / "fig_stationary.py"), "--refine-out", args.out],
                   check=True, cwd=ROOT)
    ev = json.loads((Path(args.out) / "evaluation.json").read_text())
    try:
        src = str(theta.resolve().relative_to(ROOT))
    except ValueError:
        src = str(theta)
    _write_section(_section(ev, args, src))
    print(f"updated {DOC}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
