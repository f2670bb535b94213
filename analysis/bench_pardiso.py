"""Benchmark: the stationary solve's sparse LU, PARDISO (extra ``[pardiso]``) against SuperLU.

Usage: ``python analysis/bench_pardiso.py [--data DIR] [--repeat N]``.
Times, in one run on this machine, on the experimental forest (605 x 599 cells) for two
policies, the moth policy (Table 1 weights on our standardization) and the study's exact end
point (``docs/figures/study_policies.json``, ``exact``; conditioning about 5e9, whose solve
fixing cell 0 is redone at its heaviest cell):

* ``stationary_solve`` with SuperLU (ours before: the torus's nested dissection, no pivoting)
  against PARDISO: its first call (the analysis of the pattern, then the numbers) and later
  calls (the numbers only, the analysis reused), best of ``--repeat``;
* one exact gradient (``average_reward_gradient``) each way, and how far pi, J and the
  gradient of the two agree (relative to J's resolution there, condition x 1e-16).

Writes the section ``pardiso`` of docs/benchmarks.md. Needs MKL (``pip install 'mothfit[pardiso]'``).
"""

from __future__ import annotations

import argparse
import json
import os
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _benchdoc import machine, update_section  # noqa: E402

from mothfit.data.dataset import real_data_dir
from mothfit.evaluate import pardiso
from mothfit.evaluate.chain import reduced_chain
from mothfit.evaluate.gradient import average_reward_gradient
from mothfit.evaluate.stationary import stationary_solve
from mothfit.features import DEFAULT_FEATURES
from mothfit.fit.design import load_design
from mothfit.policy.compiled import PolicyFeatures
from mothfit.world.builder import make_world

TABLE1_MOTH = np.array([0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546])
STUDY = Path(__file__).resolve().parents[1] / "docs" / "figures" / "study_policies.json"


def _timed(f):
    t0 = time.perf_counter()
    out = f()
    return time.perf_counter() - t0, out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="real data folder (default ../shared/moth_navigation/raw)")
    ap.add_argument("--repeat", type=int, default=3, help="timed solves of each kind (default 3)")
    args = ap.parse_args(argv)
    if not pardiso.available():
        print(f"bench_pardiso: {pardiso.EXTRA_MESSAGE}", file=sys.stderr)
        return 2
    data = args.data or real_data_dir()
    load0 = os.getloadavg()[0]
    world = make_world("experimental", data)
    std = load_design(data, DEFAULT_FEATURES).standardization
    pf = PolicyFeatures.compile(world.table(headings="eval"), DEFAULT_FEATURES, std)
    R, w = world.reward, world.weights
    policies = {"moth": TABLE1_MOTH}
    if STUDY.exists():
        rows = {p["key"]: p for p in json.loads(STUDY.read_text())["policies"]}
        if "exact" in rows:
            policies["exact end point"] = np.array(rows["exact"]["theta"], dtype=float)
    average_reward_gradient(pf, TABLE1_MOTH, R, w, pin=0)  # compile

    lines = []
    for name, theta in policies.items():
        T = reduced_chain(pf, theta, w)
        shape = pf.grid.shape
        t_sup = min(_timed(lambda: stationary_solve(T, shape, lu="superlu"))[0] for _ in range(args.repeat))
        pardiso._CACHE.clear()  # the first call analyses the pattern(s)
        t_first, par = _timed(lambda: stationary_solve(T, shape, lu="pardiso"))
        t_par = min(_timed(lambda: stationary_solve(T, shape, lu="pardiso"))[0] for _ in range(args.repeat))
        sup = stationary_solve(T, shape, lu="superlu")
        g_sup, eg_s = _timed(lambda: average_reward_gradient(pf, theta, R, w, lu="superlu"))
        g_par, eg_p = _timed(lambda: average_reward_gradient(pf, theta, R, w, lu="pardiso"))
        resolution = eg_s.condition * 1e-16
        d_pi = float(np.abs(par.pi - sup.pi).max())
        d_j = abs(eg_p.value - eg_s.value)
        d_g = float(np.abs(eg_p.gradient - eg_s.gradient).max() / np.abs(eg_s.gradient).max())
        print(f"{name}: SuperLU {t_sup:.2f} s, PARDISO first {t_first:.2f} s, later {t_par:.2f} s; "
              f"gradient {g_sup:.1f} s vs {g_par:.1f} s; |d pi| {d_pi:.1e}, |d J| {d_j:.1e}", flush=True)
        lines.append(
            f"| {name} (condition {eg_s.condition:.1e}, {'one solve' if sup.pin == 0 else 'solve redone at cell ' + str(sup.pin)}) "
            f"| {t_sup:.2f} s | {t_first:.2f} s / {t_par:.2f} s | {t_sup / t_par:.1f}x | "
            f"{g_sup:.1f} s -> {g_par:.1f} s ({g_sup / g_par:.2f}x; passes {eg_p.seconds['chain'] + eg_p.seconds['derivative']:.1f} s) | "
            f"pi {d_pi:.1e}; J {d_j:.1e} (resolution {resolution:.0e}); gradient {d_g:.1e} relative; residuals "
            f"{sup.residual:.1e} / {par.residual:.1e} |")
    body = f"""## pardiso: the stationary solve's LU, MKL PARDISO against SuperLU (`analysis/bench_pardiso.py`)

Machine: {machine()}; MKL from the `mkl` wheel (extra `[pardiso]`); load average {load0:.1f} at the start,
{os.getloadavg()[0]:.1f} at the end. Experimental forest ({pf.grid.n_x} x {pf.grid.n_y} cells). SuperLU: the torus's
nested dissection without pivoting (the default without the extra); PARDISO: METIS ordering,
analysis once per pattern (first call), then the numbers only (later calls, best of {args.repeat}).

| policy | SuperLU solve | PARDISO first / later | ratio (later) | one exact gradient, SuperLU -> PARDISO | largest differences |
| --- | ---: | ---: | ---: | --- | --- |
{chr(10).join(lines)}
"""
    update_section("pardiso", body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
