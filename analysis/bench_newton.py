"""Benchmark: the exact optimizer's Newton stage against L-BFGS-B alone (experimental forest).

Usage: ``python analysis/bench_newton.py [--data DIR] [--max-eval 60] [--mu0 1e-3]``.

Both runs start from the exact optimizer's end point of the study (``docs/figures/
study_policies.json``, policy ``exact``: 200 evaluations of L-BFGS-B, not certified) and run
the barrier stages from mu_0 (default 1e-3, the stage the study ended in) down to 1e-6 with the
same budget of evaluations of J and its gradient: with the hand-over to projected
trust-region Newton steps (``mothfit.refine.newton``, ``newton_switch=NEWTON_SWITCH``) and with
L-BFGS-B alone (the default ``OptimizeConfig``, the rival). Reports for each the J and
certificate (KKT residual) reached, evaluations, seconds, and the seconds and evaluations at
which each barrier stage reached its tolerance (from the progress lines), with their ratio.

Writes the section ``newton`` of docs/benchmarks.md; progress lines go to stdout.
"""

from __future__ import annotations

import argparse
import json
import os
import re
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _benchdoc import machine, update_section  # noqa: E402

from mothfit.data.dataset import real_data_dir
from mothfit.fit.design import load_design
from mothfit.policy.compiled import PolicyFeatures
from mothfit.refine.optimize import NEWTON_SWITCH, OptimizeConfig, describe_rejections, optimize_exact
from mothfit.world.builder import make_world

STUDY = Path(__file__).resolve().parents[1] / "docs" / "figures" / "study_policies.json"
_LINE = re.compile(r"^stage (\d+), mu (\S+), .*KKT residual (\S+), .* (\d+) evaluations .*, (\d+) s$")


def _stage_ends(lines: list[str], cfg: OptimizeConfig) -> dict[int, tuple[float, int, float]]:
    """For each barrier stage whose certificate reached its tolerance (max(pgtol, 1e-2 mu),
    ``mothfit.refine.optimize``): (seconds, evaluations, certificate) at its first line below it."""
    out = {}
    for line in lines:
        m = _LINE.match(line)
        if m:
            k, mu, kkt, n, t = int(m[1]), float(m[2]), float(m[3]), int(m[4]), float(m[5])
            if k not in out and kkt <= max(cfg.pgtol, 1e-2 * mu):
                out[k] = (t, n, kkt)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(real_data_dir()))
    ap.add_argument("--max-eval", type=int, default=60, help="evaluations of each run (default 60)")
    ap.add_argument("--mu0", type=float, default=1e-3, help="first barrier weight (default 1e-3)")
    args = ap.parse_args(argv)
    study = json.loads(STUDY.read_text())
    names = tuple(study["features"])
    start = np.array(next(p for p in study["policies"] if p["key"] == "exact")["theta"], dtype=float)
    load0 = os.getloadavg()[0]
    world = make_world("experimental", args.data)
    std = load_design(args.data, names).standardization
    pf = PolicyFeatures.compile(world.table(headings="eval"), names, std)
    R, w = world.reward, world.weights
    rows, ends = [], []
    for label, switch in (("L-BFGS-B, then Newton (ours)", NEWTON_SWITCH), ("L-BFGS-B alone (default)", None)):
        cfg = OptimizeConfig(max_eval=args.max_eval, barrier_mu0=args.mu0, newton_switch=switch)
        print(f"{label}: at most {cfg.max_eval} evaluations, mu_0 {cfg.barrier_mu0:g}", flush=True)
        lines: list[str] = []
        t0 = time.perf_counter()
        r = optimize_exact(pf, [start], R, w, cfg, log=print,
                           progress=lambda line: (lines.append(line), print(line, flush=True))).best
        secs = time.perf_counter() - t0
        end = _stage_ends(lines, cfg)
        ends.append(end)
        stages = "; ".join(f"stage {k} (mu {args.mu0 / 10 ** (k - 1):.0e}) at {t:.0f} s, {n} evaluations" for k, (t, n, _) in
                           sorted(end.items())) or "none"
        rows.append(f"| {label} | {secs:.0f} s | {r.n_iter} iterations ({r.n_newton} Newton), {r.n_eval} gradients "
                    f"({describe_rejections(r.n_rejected, r.n_untrusted)}) | J {r.value0:.5f} -> {r.value:.5f}, "
                    f"certificate {r.trace_pg[0]:.1e} -> {r.pg_norm:.1e} (mu {r.mu:.0e}, condition {r.condition:.1e}; "
                    f"{r.message}) | {stages} |")
    ratios = [f"stage {k}: {ends[1][k][0] / ends[0][k][0]:.2f}x" if k in ends[0] and k in ends[1] else
              f"stage {k}: {'ours only' if k in ends[0] else 'L-BFGS-B only'}" for k in sorted(set(ends[0]) | set(ends[1]))]
    body = f"""## newton: the exact optimizer's Newton stage against L-BFGS-B alone (`analysis/bench_newton.py`)

Machine: {machine()}; numba threads {numba.get_num_threads()}; load average {load0:.1f} at the start,
{os.getloadavg()[0]:.1f} at the end. Experimental forest ({world.grid.n_x} x {world.grid.n_y} cells). Both runs
start from the study's exact end point (`docs/figures/study_policies.json`, `exact`) with the barrier's stages
from mu_0 = {args.mu0:g} to 1e-6 and at most {args.max_eval} evaluations of J and its gradient.

| run | seconds | work | reached | barrier stages at their tolerance (max(pgtol, 1e-2 mu)) |
| --- | ---: | --- | --- | --- |
{chr(10).join(rows)}

Seconds to finish each stage, L-BFGS-B alone over ours: {'; '.join(ratios) or 'no stage finished'}.
"""
    update_section("newton", body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
