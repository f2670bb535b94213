"""Benchmark: full-MDP simulation, the exact gradient and the exact optimizer (experimental forest).

Usage: ``python analysis/bench_evaluate.py [--data DIR] [--theta theta.json] [--no-optimize] [--max-eval N]
[--runs hold,barrier:1e-2:restart,reject] [--pgtol G]``.
Times, in one run on this machine:

* the Monte Carlo of the full MDP (``mothfit.evaluate.simulation``): agent-steps per second of the
  compiled, parallel simulation against plain numpy stepping the same agents (vectorized
  over agents, a Python loop over steps), and the default budget's interval for the moth
  policy (goal: narrower than 1 % of the mean);
* one exact gradient of the Eq. (11) average reward (``mothfit.evaluate.gradient``) against one exact
  evaluation (``evaluate_policy``, no damped iteration) (goal: under 2x), and its derivative
  pass along h against forming the whole dT (one pass per move) and contracting it;
* the exact optimization (L-BFGS-B from the moth theta, ``mothfit.refine.optimize``) with the fence
  on the conditioning held (ours, the default: the barrier's first stage, then SQP steps
  holding it) against the log barrier's stages and the rejection of the points beyond it
  (the rivals), each with the same budget of evaluations (goal: a stationary point, certified,
  in under 10 minutes), and the seconds each took to pass the exact J of our
  actor-critic-refined theta (``docs/figures/study_policies.json``), the paper's refiner.

Writes the section ``evaluate`` of docs/benchmarks.md. The moth theta is Table 1's on the
standardization the feature library fits on the data, unless --theta is given.
"""

from __future__ import annotations

import argparse
import os
import sys
import time
from pathlib import Path

import numba
import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _benchdoc import machine, update_section  # noqa: E402

import mothfit.policy.kms as kms
from mothfit.data.dataset import real_data_dir
from mothfit.evaluate.chain import _neighbours, reduced_chain
from mothfit.evaluate.evaluation import evaluate_policy
from mothfit.evaluate.gradient import average_reward_gradient, chain_and_derivative, derivative_along
from mothfit.evaluate.simulation import SimulationConfig, _state_scores, simulate
from mothfit.evaluate.stationary import lu_backend, stationary_solve
from mothfit.features import DEFAULT_FEATURES, Standardization
from mothfit.fit.design import load_design
from mothfit.fit.theta import load_theta
from mothfit.mdp.kernel import MOVE_DX, MOVE_DY, transition_kernel
from mothfit.policy.compiled import PolicyFeatures, history_terms
from mothfit.refine.actor_critic import _move_cdf
from mothfit.refine.optimize import RESTART_TOL, OptimizeConfig, describe_rejections, optimize_exact
from mothfit.world.builder import make_world

TABLE1_MOTH = np.array([0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546])


def numpy_reference(pf, theta, R, w, occ, n_agents, steps, seed=0):
    """The same stepping in plain numpy: vectorized over agents, a Python loop over steps."""
    rng = np.random.default_rng(seed)
    g = pf.grid
    coef = pf.coef(theta)
    H, G = history_terms(pf, coef)
    E = np.empty((g.n_x, g.n_y, 72, 19), dtype=np.float32)
    _state_scores(pf.osd, pf.of, pf.heading_index, pf.kinds, pf.thresholds, coef, pf.energy, True, E)
    cdf = _move_cdf(transition_kernel())
    c = np.searchsorted(np.cumsum(occ) / occ.sum(), rng.random(n_agents))
    cx, cy = np.divmod(np.minimum(c, g.n_cells - 1), g.n_y)
    h = rng.integers(0, 72, n_agents)
    up = np.searchsorted(np.cumsum(w), rng.random(n_agents)).clip(0, 18)
    total = np.zeros(n_agents)
    for _ in range(steps):
        p = E[cx, cy, h] * G[up]
        cp = np.cumsum(p, axis=1)
        u = (cp < rng.random(n_agents)[:, None] * cp[:, -1:]).sum(axis=1).clip(0, 18)
        idx = (cdf[h, u] < rng.random(n_agents)[:, None]).sum(axis=1).clip(0, 287)
        d, h = np.divmod(idx, 72)
        cx, cy, up = (cx + MOVE_DX[d]) % g.n_x, (cy + MOVE_DY[d]) % g.n_y, u
        total += R[cx, cy]
    return total / steps


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(real_data_dir()))
    ap.add_argument("--theta", default=None)
    ap.add_argument("--no-optimize", action="store_true", help="skip the exact optimization")
    ap.add_argument("--max-eval", type=int, default=40,
                    help="evaluations (J and gradient) of each optimization (default 40)")
    ap.add_argument("--runs", default="hold,barrier:1e-2:restart,reject",
                    help="the fences compared: hold (the default), a barrier with its first weight mu_0, "
                         "':restart' for L-BFGS-B's restarts (default %(default)s)")
    ap.add_argument("--pgtol", type=float, default=OptimizeConfig.pgtol,
                    help="the certificate at which an optimization stops (default %(default)g)")
    args = ap.parse_args(argv)
    load0 = os.getloadavg()[0]
    world = make_world("experimental", args.data)
    if args.theta:
        tf = load_theta(args.theta)
        names, theta, std = tuple(tf.features), tf.theta_array, Standardization.from_dict(tf.standardization)
    else:
        names, theta = DEFAULT_FEATURES, TABLE1_MOTH
        std = load_design(args.data, names).standardization
    t0 = time.perf_counter()
    table = world.table()
    print(f"table {time.perf_counter() - t0:.1f} s", flush=True)
    pf = PolicyFeatures.compile(table, names, std)
    R, w, occ = world.reward, world.weights, world.occupancy
    threads = numba.get_num_threads()

    # ---- simulation speed
    simulate(pf, theta, R, w, SimulationConfig(agents=4, steps=10, burn_in=0), occupancy=occ)  # compile
    cfg = SimulationConfig(agents=2048, steps=50_000, burn_in=0)
    s = simulate(pf, theta, R, w, cfg, occupancy=occ, seed=1)
    rate = cfg.agent_steps / s.seconds
    n_ref, steps_ref = 2048, 300
    t0 = time.perf_counter()
    numpy_reference(pf, theta, R, w, occ, n_ref, steps_ref)
    rate_np = n_ref * steps_ref / (time.perf_counter() - t0)
    print(f"simulation: {rate:.3g} agent-steps/s ({s.seconds:.1f} s for {cfg.agent_steps:.2g}); numpy {rate_np:.3g}", flush=True)
    default = simulate(pf, theta, R, w, SimulationConfig(), occupancy=occ, seed=0)
    print(f"default budget: {default.mean:.5f} +- {default.ci95:.5f} ({default.seconds:.1f} s)", flush=True)

    # ---- gradient against evaluation
    ev_table = world.table(headings="eval")
    pfe = PolicyFeatures.compile(ev_table, names, std)
    evaluate_policy(pfe, theta, R, w, damped=False)
    average_reward_gradient(pfe, theta, R, w)  # warm-up (compile)
    t_ev = min(_timed(lambda: evaluate_policy(pfe, theta, R, w, damped=False)) for _ in range(2))
    t_gr = min(_timed(lambda: average_reward_gradient(pfe, theta, R, w)) for _ in range(2))
    eg = average_reward_gradient(pfe, theta, R, w)
    print(f"evaluation {t_ev:.1f} s, gradient {t_gr:.1f} s ({eg.seconds})", flush=True)
    # the rival of the derivative pass along h: the whole dT (one pass per move), then contracted
    hn = eg.h.ravel()[_neighbours(pfe.grid)]
    t_dt = min(_timed(lambda: np.einsum("cd,cdj->j", hn, chain_and_derivative(pfe, theta, w)[1] * eg.pi.reshape(-1, 1, 1)))
               for _ in range(2))
    t_along = min(_timed(lambda: eg.pi.ravel() @ derivative_along(pfe, theta, w, hn)) for _ in range(2))
    d_grad = float(np.abs(np.einsum("c,cd,cdj->j", eg.pi.ravel(), hn, chain_and_derivative(pfe, theta, w)[1])
                          - eg.gradient).max() / np.abs(eg.gradient).max())

    # ---- the evaluation's pass: History's sums by the recursions against the direct sums
    t_kms = min(_timed(lambda: reduced_chain(pfe, theta, w)) for _ in range(3))
    span, kms.KMS_SPAN = kms.KMS_SPAN, -1.0  # every sum formed directly
    try:
        T_direct = reduced_chain(pfe, theta, w)  # compile
        t_direct = min(_timed(lambda: reduced_chain(pfe, theta, w)) for _ in range(3))
    finally:
        kms.KMS_SPAN = span
    d_T = float(abs(reduced_chain(pfe, theta, w) - T_direct).max())
    print(f"chain pass: recursions {t_kms:.2f} s, direct {t_direct:.2f} s, max |dT| {d_T:.1e}", flush=True)

    # ---- the stationary solve: the torus ordering against SuperLU's minimum degree
    T = eg.chain
    t_torus = min(_timed(lambda: stationary_solve(T, pfe.grid.shape, lu="superlu")) for _ in range(2))
    t_mmd = min(_timed(lambda: stationary_solve(T, lu="superlu")) for _ in range(2))
    d_pi = float(np.abs(stationary_solve(T, pfe.grid.shape, lu="superlu").pi - stationary_solve(T, lu="superlu").pi).max())
    print(f"LU: torus {t_torus:.1f} s, minimum degree {t_mmd:.1f} s, max |d pi| {d_pi:.1e}", flush=True)

    # ---- exact optimization
    opt_rows = ["| exact optimization from the moth theta (L-BFGS-B) | not run (--no-optimize) | | |"]
    if not args.no_optimize:
        opt_rows = []
        j_ac = _ac_reference()
        for run in [r.strip() for r in args.runs.split(",") if r.strip()]:
            fence, *rest = run.split(":")
            mu0 = next((x for x in rest if x != "restart"), None)
            t0 = time.perf_counter()
            hold = fence == "hold"  # its first stage hands over at restart_tol's gain
            cfg_opt = OptimizeConfig(max_eval=args.max_eval, fence=fence, pgtol=args.pgtol,
                                     restart_tol=RESTART_TOL if "restart" in rest or hold else None,
                                     **({"barrier_mu0": float(mu0)} if mu0 else {}))
            tag = (f"hold: barrier mu_0 {cfg_opt.barrier_mu0:.0e} until gains below {RESTART_TOL:.0e}, then SQP "
                   f"steps holding it {cfg_opt.hold_margin:g} inside" if hold else
                   f"barrier, mu_0 {cfg_opt.barrier_mu0:.0e}" if fence == "barrier" else fence)
            tag += f", restarts at gains below {RESTART_TOL:.0e}" if cfg_opt.restart_tol and not hold else ""
            print(f"exact optimization, fence {tag}, at most {cfg_opt.max_eval} evaluations", flush=True)
            opt = optimize_exact(pfe, [theta], R, w, cfg_opt, log=print, progress=print)
            t_opt = time.perf_counter() - t0
            b = opt.best
            passed = np.flatnonzero(b.trace_value > j_ac) if j_ac is not None else np.array([])
            to_ac = (f"; J of the AC-refined theta ({j_ac:.4f}) passed after {b.trace_seconds[passed[0]]:.0f} s"
                     if passed.size else "" if j_ac is None else f"; J of the AC-refined theta ({j_ac:.4f}) not passed")
            in_time = b.trace_seconds <= 600.0
            at_600 = f"; J {b.trace_value[in_time][-1]:.4f} at 600 s" if b.trace_seconds[-1] > 600.0 else ""
            opt_rows.append(
                f"| exact optimization from the moth theta (L-BFGS-B, bound {cfg_opt.bound:g}, fence {tag} at "
                f"condition {cfg_opt.max_condition:.0e}, at most {cfg_opt.max_eval} evaluations) | {t_opt:.0f} s | "
                f"{b.n_iter} iterations ({b.n_newton} held-fence or Newton steps, {b.n_restarts} restart{'' if b.n_restarts == 1 else 's'}), {b.n_eval} gradients ({describe_rejections(b.n_rejected, b.n_untrusted)}); J "
                f"{b.value0:.4f} -> {b.value:.4f} (end condition {b.condition:.1e}), certificate {b.pg_norm:.1e} "
                f"({b.message}){to_ac}{at_600} | goal: a stationary point in < 600 s; "
                f"{'reached' if b.converged else 'not reached (no convergence)'} (certificate goal {cfg_opt.pgtol:g}) |")
    opt_row = "\n".join(opt_rows)

    body = f"""## evaluate: full-MDP simulation, exact gradient, exact optimizer (`analysis/bench_evaluate.py`)

Machine: {machine()}; numba threads {threads}; stationary solves by {lu_backend(pfe.grid.n_cells)} (`mothfit.evaluate.stationary.lu_backend`); load average {load0:.1f} at the start,
{os.getloadavg()[0]:.1f} at the end (other jobs share the cores: times are upper bounds). Experimental forest ({world.grid.n_x} x {world.grid.n_y}
cells), moth policy ({'--theta' if args.theta else 'Table 1 weights on our standardization'}).

| what | ours | rival | ratio / note |
| --- | ---: | ---: | --- |
| simulation, agent-steps per second ({cfg.agents} agents x {cfg.steps:,} steps) | {rate:.3g} | {rate_np:.3g} (plain numpy, {n_ref} agents x {steps_ref} steps) | {rate / rate_np:.0f}x; 10^9 agent-steps in {1e9 / rate:.0f} s (goal < 180 s) |
| default budget ({default.config.agents} agents x {default.config.steps:,} steps + {default.config.burn_in:,} burn-in) | {default.seconds:.1f} s | | {default.mean:.5f} +- {default.ci95:.5f}: interval {100 * default.ci95 / default.mean:.2f}% of the mean (goal < 1%) |
| one exact evaluation (reduced chain + sparse LU) | {t_ev:.1f} s | | |
| its reduced chain (Eq. 11): History's sums by the r^\\|u - u'\\| recursions (`mothfit.policy.kms`) | {t_kms:.2f} s | {t_direct:.2f} s (the same compiled pass forming every 19 x 19 sum) | {t_direct / t_kms:.1f}x; max difference in T {d_T:.1e} |
| one exact gradient (the evaluation's pass + LU, Poisson solve, derivative pass along h, conditioning's adjoint) | {t_gr:.1f} s | | {t_gr / t_ev:.2f}x an evaluation (goal < 2x); chain {eg.seconds['chain']:.2f} s, LU {eg.seconds['stationary']:.2f} s, Poisson {eg.seconds['adjoint']:.2f} s, derivative {eg.seconds['derivative']:.2f} s, conditioning {eg.seconds['condition']:.2f} s |
| its derivative: dT contracted with h in the pass (`mothfit.evaluate.gradient.derivative_along`) | {t_along:.2f} s | {t_dt:.2f} s (the whole dT, one pass per move, then contracted) | {t_dt / t_along:.1f}x; gradients differ by {d_grad:.1e} relative |
| stationary solve (SuperLU): LU with the torus's nested dissection, no pivoting | {t_torus:.1f} s | {t_mmd:.1f} s (SuperLU, minimum degree on A + A') | {t_mmd / t_torus:.1f}x; max difference in pi {d_pi:.1e} |
{opt_row}
"""
    update_section("evaluate", body)
    print(body)
    return 0


def _ac_reference() -> float | None:
    """The exact J of our actor-critic-refined theta, from the study's figure data (or None)."""
    import json

    path = Path(__file__).resolve().parents[1] / "docs" / "figures" / "study_policies.json"
    if not path.exists():
        return None
    rows = {p["key"]: p for p in json.loads(path.read_text())["policies"]}
    return float(rows["ac"]["exact"]) if "ac" in rows else None


def _timed(f) -> float:
    t0 = time.perf_counter()
    f()
    return time.perf_counter() - t0


if __name__ == "__main__":
    raise SystemExit(main())
