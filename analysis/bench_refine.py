"""Benchmark: one actor-critic run and one exact evaluation on the experimental forest.

Usage: ``python analysis/bench_refine.py [--data DIR] [--theta theta.json]``.  Builds the
full state-space table (fog 6.6, 72 headings; timed too), then times

* one run of Algorithm 1 of 100,000 steps (numba, after compilation), against a plain
  Python/numpy reference of the same loop run for 2,000 steps (per-step ratio);
* one exact evaluation of the reduced chain of Eq. (11) over all 362,000 cells (chain, sparse
  direct solve, damped iteration), the chain against a numpy reference (scipy softmax over
  the 19 x 19 (previous action, action) scores) on 20,000 cells, extrapolated.

Writes the section ``refine`` of docs/benchmarks.md.  Uses the moth theta of Table 1 on the
standardization the feature library fits on the data, unless --theta is given.
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np
from scipy.special import softmax

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _benchdoc import machine, update_section  # noqa: E402

from mothfit.data.dataset import load_dataset, real_data_dir
from mothfit.data.samples import samples_from_dataset
from mothfit.evaluate.evaluation import evaluate_policy
from mothfit.features import DEFAULT_FEATURES, Standardization, state_space_table
from mothfit.fit.design import load_design
from mothfit.fit.theta import load_theta
from mothfit.mdp.kernel import MOVE_DX, MOVE_DY, transition_kernel
from mothfit.policy.compiled import PolicyFeatures
from mothfit.refine.actor_critic import ActorCriticConfig, _move_cdf, run_actor_critic
from mothfit.world.builder import action_frequencies, empirical_occupancy, eval_headings
from mothfit.world.reward import reward_map

TABLE1_MOTH = np.array([0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546])


def python_reference_run(pf, theta0, R, a0, steps, seed=0):
    """Algorithm 1 (code's rules) written plainly: numpy per step, Python loop over steps."""
    rng = np.random.default_rng(seed)
    P = transition_kernel().reshape(72, 19, 288)
    cfg = ActorCriticConfig()
    cx, cy, h, up = rng.integers(pf.grid.n_x), rng.integers(pf.grid.n_y), rng.integers(72), 0
    theta = theta0.copy()
    p = theta.size

    def feats(cx, cy, h, up):
        F = pf.raw([cx], [cy], [h], [up])[0] / pf.scale
        mu = softmax(F @ theta)
        return F, mu

    F, mu = feats(cx, cy, h, up)
    u = rng.choice(19, p=mu)
    psi = F[u] - mu @ F
    z, b, A, a = np.zeros(p), np.zeros(p), np.eye(p), a0
    for k in range(1, steps + 1):
        idx = rng.choice(288, p=P[h, u])
        d, h = divmod(idx, 72)
        cx, cy, up = (cx + MOVE_DX[d]) % pf.grid.n_x, (cy + MOVE_DY[d]) % pf.grid.n_y, u
        g = R[cx, cy]
        F, mu = feats(cx, cy, h, up)
        u = rng.choice(19, p=mu)
        psi_n = F[u] - mu @ F
        zeta = 1 / (k + 1)
        z = cfg.rho * z + psi
        b = b + zeta * ((g - a) * z - b)
        A = A + zeta * (np.outer(z, psi_n - psi) - A)
        a += zeta * (g - a)
        r = -np.linalg.solve(A, b)
        gam = min(1.0, cfg.D / np.linalg.norm(r))
        eta = cfg.eta_first if k <= 1 else cfg.c / (k * np.log(k))
        theta = theta + eta * gam * (psi_n @ psi_n) * r
        psi = psi_n
    return theta


def numpy_reference_chain(pf, theta, w, cells):
    """P(d | c) of Eq. (11) for some cells with scipy softmax (no compiled loop)."""
    P = transition_kernel()
    hs = eval_headings()
    K = P[hs].sum(axis=3)
    cx, cy = np.divmod(cells, pf.grid.n_y)
    out = np.zeros((cells.size, 4))
    for i, h in enumerate(hs):
        for up in range(19):
            raw = pf.raw(cx, cy, np.full(cells.size, h), np.full(cells.size, up))
            mu = softmax(raw @ pf.coef(theta), axis=1)
            out += w[up] * mu @ K[i] / len(hs)
    return out


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(real_data_dir()))
    ap.add_argument("--theta", default=None)
    args = ap.parse_args(argv)
    ds = load_dataset(args.data)
    if args.theta:
        tf = load_theta(args.theta)
        names, theta = tuple(tf.features), tf.theta_array
        std = Standardization.from_dict(tf.standardization)
    else:
        names, theta = DEFAULT_FEATURES, TABLE1_MOTH
        std = load_design(args.data, names).standardization
    t0 = time.perf_counter()
    table = state_space_table(ds.forest, ds.grid)
    t_table = time.perf_counter() - t0
    print(f"table: {t_table:.1f} s ({table.nbytes / 2**30:.2f} GiB)", flush=True)
    pf = PolicyFeatures.compile(table, names, std)
    R = reward_map(ds.forest, ds.grid)
    s = samples_from_dataset(ds)
    w = action_frequencies(s["action"].to_numpy())
    occ = empirical_occupancy(s["cell_x"].to_numpy(), s["cell_y"].to_numpy(), ds.grid)

    evaluate_policy(pf, theta, R, w, start=occ)  # warm-up (numba cache load)
    t0 = time.perf_counter()
    ev = evaluate_policy(pf, theta, R, w, start=occ)
    t_eval = time.perf_counter() - t0
    cells = np.random.default_rng(0).choice(ds.grid.n_cells, 20_000, replace=False)
    t0 = time.perf_counter()
    numpy_reference_chain(pf, theta, w, cells)
    t_np_chain = (time.perf_counter() - t0) * ds.grid.n_cells / cells.size
    print(f"evaluation: {t_eval:.1f} s ({ev.seconds}); numpy chain (extrapolated) {t_np_chain:.1f} s", flush=True)

    cfg = ActorCriticConfig(steps=100_000)
    cdf = _move_cdf(transition_kernel())
    run_actor_critic(pf, theta, R, ev.exact, ActorCriticConfig(steps=10), _cdf=cdf)  # warm-up
    times = [run_actor_critic(pf, theta, R, ev.exact, cfg, seed=i, _cdf=cdf).seconds for i in range(5)]
    t_run = float(np.median(times))
    n_ref = 2000
    t0 = time.perf_counter()
    python_reference_run(pf, theta, R, ev.exact, n_ref)
    t_ref = (time.perf_counter() - t0) * cfg.steps / n_ref
    print(f"actor-critic run of 1e5 steps: {t_run:.3f} s (median of 5); python reference {t_ref:.1f} s", flush=True)

    body = f"""## refine: actor-critic run and exact evaluation (`analysis/bench_refine.py`)

Machine: {machine()}. Experimental forest ({ds.grid.n_x} x {ds.grid.n_y} = {ds.grid.n_cells:,} cells,
{len(ds.forest)} trees), moth policy of Table 1.

| what | seconds | reference | ratio |
| --- | ---: | --- | ---: |
| state-space table (fog 6.6, 72 headings, {table.nbytes / 2**30:.2f} GiB; feature library) | {t_table:.1f} | | |
| one actor-critic run, 100,000 steps (numba, median of 5) | {t_run:.3f} | plain Python/numpy loop, {t_ref:.0f} s (2,000 steps, extrapolated) | {t_ref / t_run:.0f}x |
| one exact evaluation, all cells: total | {t_eval:.1f} | | |
| &nbsp;&nbsp;reduced chain of Eq. (11) (numba, parallel over cells) | {ev.seconds['chain']:.1f} | numpy + scipy softmax, {t_np_chain:.0f} s (20,000 cells, extrapolated) | {t_np_chain / ev.seconds['chain']:.0f}x |
| &nbsp;&nbsp;stationary distribution (sparse LU), residual {ev.residual:.1e} | {ev.seconds['stationary']:.1f} | | |
| &nbsp;&nbsp;published damped iteration (1000 sparse products) | {ev.seconds['damped']:.1f} | | |

Targets of issue 5: one run < 1 s, one evaluation < 60 s.
"""
    update_section("refine", body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
