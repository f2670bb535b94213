"""The actor-critic as published beside the one that climbs, measured against the exact gradient.

Usage: ``python analysis/ac_variants.py [--data DIR] [--theta out/real/theta.json] [--seeds 50]
[--kmax 100000] [--runs 1000] [--random-eval 8] [--code-groups 3] [--n-jobs 2]
[--out out/ac_variants] [--doc docs/refine.md] [--render-only]``.

Writes the section ``ac-variants`` of docs/refine.md (``analysis/_benchdoc.update_section``)
and keeps everything it measured in ``--out/results.json`` (``--render-only`` re-renders the
section from it). Three measurements (issue 11):

(a) the critic's direction: the actor frozen (c = eta_1 = 0) at the moth theta, the cosine
    between the actor's step direction after k steps (r for ``variant="natural"``, -r for
    ``"published"``) and the exact gradient of the Eq. (11) reward (``mothfit.evaluate.gradient``),
    for log-spaced k up to ``--kmax``, over ``--seeds`` runs of each variant; in the
    experimental forest (the real data) and in two small periodic forests of
    ``tests/forest_cases.py``, where it is also compared with the gradient of the full chain
    (central differences of ``full_chain_average_reward``, h = 1e-4);
(b) the outcome: ``--runs`` live runs of each variant from the moth theta (seed 0); the exact
    Eq. (11) reward of a random subset of their final thetas, of the paper protocol's top 10
    (by final estimate) and of the code protocol's pick in the first ``--code-groups``
    disjoint groups of 20 runs; the simulated (full-MDP) reward of the protocols' picks.  The
    natural variant's runs are those of ``out/real/refine/runs.csv`` (the refinement behind
    docs/figures/refine_experimental.json) when 21 of them re-run here reproduce it bit for
    bit; otherwise they are run again;
(c) Table 1's refined column re-made with the published variant and the code protocol (runs
    0-19 of seed 0), beside the paper's refined weights and our natural variant's.
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT / "tests"))  # forest_cases: the small periodic forests

import _benchdoc  # noqa: E402
import _reprodoc  # noqa: E402

from mothfit.refine.actor_critic import ActorCriticConfig, RunResult, run_actor_critic, run_many
from mothfit.refine.protocols import select_runs

DOC = ROOT / "docs" / "refine.md"
SECTION = "ac-variants"
VARIANTS = ("natural", "published")
GROUP = 20  # runs of the code protocol


def log(msg: str) -> None:
    print(f"[{time.strftime('%H:%M:%S')}] {msg}", file=sys.stderr, flush=True)


def ks(kmax: int) -> np.ndarray:
    n = int(round(4 * np.log10(kmax))) + 1  # four a decade from k = 10
    return np.unique(np.round(np.logspace(1, np.log10(kmax), n - 4)).astype(np.int64))


def cos_table(D: np.ndarray, g: np.ndarray) -> dict:
    """Cosines of directions D (runs, k, p) with g: mean, sd, quartiles and share > 0 per k."""
    n = np.linalg.norm(D, axis=-1) * np.linalg.norm(g)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = (D @ g) / n
    return {"mean": np.nanmean(c, 0).tolist(), "sd": np.nanstd(c, 0).tolist(),
            "q25": np.nanpercentile(c, 25, 0).tolist(), "q75": np.nanpercentile(c, 75, 0).tolist(),
            "positive": np.mean(c > 0, 0).tolist(), "cos": c.tolist()}


def frozen_directions(pf, theta, R, seeds: int, K: np.ndarray, n_jobs: int) -> dict:
    out = {}
    for v in VARIANTS:
        cfg = ActorCriticConfig(steps=int(K[-1]), c=0.0, eta_first=0.0, variant=v, a0="zero",
                                record_every=int(K[-1]))
        t0 = time.perf_counter()
        runs = run_many(pf, theta, R, 0.0, seeds, cfg, seed=0, n_jobs=n_jobs, record_at=K)
        out[v] = {"D": np.array([r.record_direction for r in runs]), "seconds": time.perf_counter() - t0}
    return out


# ------------------------------------------------------------------------ small forests
def small_forests(args, K) -> dict:
    from forest_cases import MOTH, STD, periodic_forest, varied_forest

    from mothfit.evaluate.gradient import average_reward_gradient
    from mothfit.evaluate.mdp_chain import full_chain_average_reward
    from mothfit.features import DEFAULT_FEATURES, state_space_table
    from mothfit.policy.compiled import PolicyFeatures
    from mothfit.world.builder import action_frequencies
    from mothfit.world.reward import RewardConfig, reward_map

    res = {}
    for name, (grid, forest, base) in (("varied_forest(5, 3)", varied_forest(5, 3)),
                                       ("periodic_forest(5, 4, (0.4, 0.3, 0.03))",
                                        periodic_forest(5, 4, (0.4, 0.3, 0.03)))):
        t0 = time.perf_counter()
        pf = PolicyFeatures.compile(state_space_table(forest, grid), DEFAULT_FEATURES, STD)
        R = reward_map(base, grid, RewardConfig(periodic=True))
        g = average_reward_gradient(pf, MOTH, R, action_frequencies(np.arange(19)))
        h = 1e-4
        J = lambda t: full_chain_average_reward(pf, t, R)[0]  # noqa: E731
        gf = np.array([(J(MOTH + h * e) - J(MOTH - h * e)) / (2 * h) for e in np.eye(MOTH.size)])
        dirs = frozen_directions(pf, MOTH, R, args.seeds, K, args.n_jobs)
        res[name] = {"cells": [grid.n_x, grid.n_y], "reward_range": [float(R.min()), float(R.max())],
                     "J_reduced": g.value, "J_full": J(MOTH), "grad_reduced": g.gradient.tolist(),
                     "grad_full": gf.tolist(),
                     "cos_reduced_full": float(g.gradient @ gf / np.linalg.norm(g.gradient) / np.linalg.norm(gf)),
                     **{v: {"reduced": cos_table(d["D"], g.gradient), "full": cos_table(d["D"], gf),
                            "seconds": d["seconds"]} for v, d in dirs.items()},
                     "seconds": time.perf_counter() - t0}
        log(f"{name}: natural cos(k_max) {res[name]['natural']['reduced']['mean'][-1]:.3f}, "
            f"published {res[name]['published']['reduced']['mean'][-1]:.3f}")
    return res


# ------------------------------------------------------------------------ experimental forest
class Evaluator:
    """Exact Eq. (11) rewards of final thetas, cached in ``path`` by key."""

    def __init__(self, pf, R, w, occ, path: Path):
        self.pf, self.R, self.w, self.occ, self.path = pf, R, w, occ, path
        self.cache = json.loads(path.read_text()) if path.exists() else {}
        self.seconds = []

    def __call__(self, key: str, theta) -> float:
        from mothfit.evaluate.evaluation import evaluate_policy

        if key not in self.cache:
            t0 = time.perf_counter()
            self.cache[key] = evaluate_policy(self.pf, theta, self.R, self.w, start=self.occ, damped=False).exact
            self.seconds.append(time.perf_counter() - t0)
            self.path.write_text(json.dumps(self.cache, indent=1))
            log(f"exact {key}: {self.cache[key]:.6f} ({self.seconds[-1]:.1f} s)")
        return self.cache[key]


def natural_runs(pf, theta, R, a0, n_runs, n_jobs, out: Path) -> tuple[list, dict]:
    """The natural runs of out/real/refine if 21 re-runs reproduce them bit for bit, else new."""
    import pandas as pd

    ref = ROOT / "out" / "real" / "refine"
    info = {"source": "run here"}
    try:
        ev = json.loads((ref / "evaluation.json").read_text())
        csv = pd.read_csv(ref / "runs.csv")
        src = json.loads((ref / "theta.json").read_text())["certificates"]["refinement"]["source_theta_values"]
        same = (ev["runs"] == n_runs and ev["seed"] == 0 and ev["actor_critic"]["steps"] == 100_000
                and ev["actor_critic"]["actor"] == "code" and ev["actor_critic"].get("variant", "natural") == "natural"
                and np.array_equal(np.asarray(src, float), theta))
    except (OSError, KeyError, ValueError):
        same = False
    if same:
        names = [c for c in csv if c.startswith("theta_")]
        check = list(range(GROUP)) + [int(csv.loc[csv["best"], "run"].iloc[0])]
        cfg = ActorCriticConfig()
        t0 = time.perf_counter()
        again = run_many(pf, theta, R, a0, GROUP, cfg, seed=0, n_jobs=n_jobs)
        again += [run_actor_critic(pf, theta, R, a0, cfg, seed=0, run=i) for i in check[GROUP:]]
        ok = all(np.array_equal(r.theta, csv.loc[i, names].to_numpy(float))
                 and r.estimate == float(csv.loc[i, "estimate"]) for r, i in zip(again, check))
        info = {"source": str(ref.relative_to(ROOT)), "reproduced": check if ok else [],
                "check_seconds": time.perf_counter() - t0, "mismatch": not ok}
        log(f"natural runs of {ref}: {len(check)} re-run, {'bit for bit' if ok else 'MISMATCH'}")
        if ok:
            runs = [RunResult(int(r["run"]), 0, r[names].to_numpy(float), float(r["estimate"]),
                                   np.array([]), float(r["seconds"]), int(r["n_singular"]), variant="natural")
                    for _, r in csv.iterrows()]
            info["exact_top"] = {int(r["run"]): float(r["exact"]) for _, r in csv.iterrows() if r["top"]}
            return runs, info
    t0 = time.perf_counter()
    runs = run_many(pf, theta, R, a0, n_runs, ActorCriticConfig(), seed=0, n_jobs=n_jobs)
    info["seconds"] = time.perf_counter() - t0
    return runs, info


def _published_runs(pf, theta, R, args, path: Path) -> list:
    """``--runs`` published runs (seed 0), kept in ``path`` for a re-run of this script."""
    cfg = ActorCriticConfig(variant="published")
    if path.exists():
        z = np.load(path)
        if z["theta0"].tobytes() == np.asarray(theta, float).tobytes() and z["run"].size == args.runs:
            log(f"published runs reused from {path}")
            return [RunResult(int(i), 0, t, float(e), np.array([]), float(sec), int(n), variant="published", a0=0.0)
                    for i, t, e, sec, n in zip(z["run"], z["theta"], z["estimate"], z["seconds"], z["n_singular"])]
    runs = run_many(pf, theta, R, 0.0, args.runs, cfg, seed=0, n_jobs=args.n_jobs)
    np.savez(path, theta0=np.asarray(theta, float), run=[r.run for r in runs], theta=np.array([r.theta for r in runs]),
             estimate=[r.estimate for r in runs], seconds=[r.seconds for r in runs],
             n_singular=[r.n_singular for r in runs])
    return runs


def experimental(args, K, out: Path) -> dict:
    from mothfit.data.dataset import load_dataset
    from mothfit.evaluate.evaluation import evaluate_policy
    from mothfit.evaluate.gradient import average_reward_gradient
    from mothfit.evaluate.simulation import SimulationConfig, simulate
    from mothfit.features import Standardization, state_space_table
    from mothfit.fit.theta import load_theta
    from mothfit.policy.compiled import PolicyFeatures
    from mothfit.world.builder import FOG_EVAL, make_world
    from mothfit.world.reward import RewardConfig, reward_map

    res: dict = {"seconds": {}}
    tf = load_theta(args.theta)
    theta = tf.theta_array
    ds = load_dataset(args.data)
    world = make_world("experimental", ds)
    w, occ = world.weights, world.occupancy
    t0 = time.perf_counter()
    table = state_space_table(ds.forest, ds.grid, fog=FOG_EVAL)
    res["seconds"]["table"] = time.perf_counter() - t0
    log(f"table {table.nbytes / 2**30:.2f} GiB in {res['seconds']['table']:.0f} s")
    pf = PolicyFeatures.compile(table, tf.features, Standardization.from_dict(tf.standardization))
    R = reward_map(ds.forest, ds.grid, RewardConfig())
    t0 = time.perf_counter()
    moth = evaluate_policy(pf, theta, R, w, start=occ)
    grad = average_reward_gradient(pf, theta, R, w)
    res["seconds"]["moth_evaluation_and_gradient"] = time.perf_counter() - t0
    res["moth"] = {"theta": theta.tolist(), "exact": moth.exact, "damped": moth.damped,
                   "gradient": grad.gradient.tolist(), "J_gradient_pass": grad.value}
    log(f"moth exact {moth.exact:.6f} damped {moth.damped:.6f} |grad| {np.linalg.norm(grad.gradient):.3e}")

    # (a) the critic's direction, actor frozen at the moth theta
    dirs = frozen_directions(pf, theta, R, args.seeds, K, args.n_jobs)
    res["direction"] = {v: {**cos_table(d["D"], grad.gradient), "seconds": d["seconds"]} for v, d in dirs.items()}
    (out / "direction_experimental.json").write_text(json.dumps({"k": K.tolist(), "moth": res["moth"],
                                                                  "direction": res["direction"]}))
    log(f"direction: natural {res['direction']['natural']['mean'][-1]:.3f}, "
        f"published {res['direction']['published']['mean'][-1]:.3f}")

    # (b) the outcome
    runs, res["natural_source"] = natural_runs(pf, theta, R, moth.exact, args.runs, args.n_jobs, out)
    t0 = time.perf_counter()
    pub = _published_runs(pf, theta, R, args, out / "published_runs.npz")
    res["seconds"]["published_runs"] = time.perf_counter() - t0
    log(f"{args.runs} published runs in {res['seconds']['published_runs']:.0f} s")
    all_runs = {"natural": runs, "published": pub}
    ev = Evaluator(pf, R, w, occ, out / "exact_cache.json")
    for run, e in res["natural_source"].get("exact_top", {}).items():  # the refine command's values
        ev.cache.setdefault(f"natural:{run}", e)
    rng = np.random.default_rng(20261214)
    res["outcome"] = {}
    t0 = time.perf_counter()
    for v, rr in all_runs.items():
        est = np.array([r.estimate for r in rr])
        th = np.array([r.theta for r in rr])
        by_id = {id(r.theta): r.run for r in rr}
        exact = lambda t, v=v, by_id=by_id: ev(f"{v}:{by_id[id(t)]}", t)  # noqa: E731
        paper = select_runs(rr, "paper", evaluate=exact, top=args.top)
        code = []
        for gi in range(args.code_groups):
            s = select_runs(rr[gi * GROUP:(gi + 1) * GROUP], "code")
            code.append({"group": gi, "runs": [gi * GROUP, (gi + 1) * GROUP - 1], "run": s.best.run,
                         "estimate": s.best.estimate, "exact": exact(s.best.theta)})
        sub = sorted(rng.choice(len(rr), size=min(args.random_eval, len(rr)), replace=False).tolist())
        random_exact = [exact(rr[i].theta) for i in sub]
        res["outcome"][v] = {
            "n_runs": len(rr), "n_diverged": paper.n_diverged,
            "estimate": {"mean": float(np.nanmean(est)), "q": np.nanpercentile(est, [0, 10, 25, 50, 75, 90, 100]).tolist()},
            "theta_norm_median": float(np.nanmedian(np.linalg.norm(th, axis=1))),
            "paper": {"best_run": paper.best.run, "best_exact": paper.best_value, "best_estimate": paper.best.estimate,
                      "top": [{"run": r.run, "estimate": r.estimate, "exact": x} for x, r in paper.top]},
            "code": code,
            "random": {"runs": sub, "exact": random_exact, "estimate": [float(est[i]) for i in sub]},
        }
        log(f"{v}: paper pick {paper.best.run} exact {paper.best_value:.4f}; code picks "
            f"{[round(c['exact'], 4) for c in code]}; random median {np.median(random_exact):.4f}")
    res["seconds"]["exact_evaluations"] = time.perf_counter() - t0
    res["exact_eval_seconds"] = ev.seconds

    # the picks in detail: damped value and the simulated (full-MDP) reward
    sim_cfg = SimulationConfig(agents=args.sim_agents, steps=args.sim_steps, burn_in=args.sim_burn_in)
    picks = {"moth": theta}
    for v in VARIANTS:
        o = res["outcome"][v]
        picks[f"{v}/paper"] = all_runs[v][o["paper"]["best_run"]].theta
        picks[f"{v}/code"] = all_runs[v][o["code"][0]["run"]].theta
    res["picks"] = {}
    t0 = time.perf_counter()
    for name, th in picks.items():
        e = evaluate_policy(pf, th, R, w, start=occ)
        s = simulate(pf, th, R, w, sim_cfg, occupancy=occ, seed=0)
        res["picks"][name] = {"theta": np.asarray(th).tolist(), "exact": e.exact, "damped": e.damped,
                              "simulated": s.mean, "ci95": s.ci95, "sim_seconds": s.seconds}
        log(f"{name}: exact {e.exact:.4f} damped {e.damped:.4f} simulated {s.mean:.4f} +- {s.ci95:.4f}")
    res["simulation"] = {"agents": sim_cfg.agents, "steps": sim_cfg.steps, "burn_in": sim_cfg.burn_in,
                         "start": sim_cfg.start, "seed": 0}
    res["seconds"]["picks"] = time.perf_counter() - t0
    return res


# ------------------------------------------------------------------------ rendering
def _pm(t: dict, i: int) -> str:
    return f"{t['mean'][i]:+.2f} ± {t['sd'][i]:.2f} ({t['positive'][i]:.0%})"


def _rows_k(K, every: int = 2):
    idx = list(range(0, len(K), every))
    if idx[-1] != len(K) - 1:
        idx.append(len(K) - 1)
    return idx


def render(res: dict) -> str:
    K = res["k"]
    ex = res.get("experimental")
    sm = res["small"]
    L = [f"Written by `{' '.join(['python analysis/ac_variants.py', res['argv']]).strip()}` "
         f"({res['date']}; {res['machine']}; {res['seconds_total'] / 60:.0f} min in all). "
         f"Raw numbers: `{res.get('out', 'out/ac_variants')}/results.json`.", ""]
    # (a)
    L += ["**(a) The critic's direction.** The actor frozen at the moth theta (c = eta_1 = 0; both "
          "variants then fly the same paths from the same uniforms), the cosine between the actor's "
          "step direction after k steps (r for the natural variant, -r for the published one, whose "
          "actor steps against r) and the exact gradient of the Eq. (11) reward: mean ± sd over "
          f"{res['seeds']} runs (seed 0), and in brackets the share of runs with a positive cosine.", ""]
    if ex is not None:
        d = ex["direction"]
        g = np.array(ex["moth"]["gradient"])
        L += [f"Experimental forest (the moth theta of `{res['theta']}`; exact J = "
              f"{ex['moth']['exact']:.4f}, |grad J| = {np.linalg.norm(g):.3g}):", "",
              "| k | natural | published |", "|---:|---|---|"]
        L += [f"| {K[i]:,} | {_pm(d['natural'], i)} | {_pm(d['published'], i)} |" for i in _rows_k(K)]
        L += [""]
    for name, f in sm.items():
        L += [f"`{name}` ({f['cells'][0]} x {f['cells'][1]} cells, reward {f['reward_range'][0]:.2f} to "
              f"{f['reward_range'][1]:.2f}; |grad J| = {np.linalg.norm(f['grad_reduced']):.2g} by Eq. 11, "
              f"{np.linalg.norm(f['grad_full']):.2g} by the full chain, cosine between the two gradients "
              f"{f['cos_reduced_full']:.2f}):", "",
              "| k | natural vs Eq. 11 | natural vs full chain | published vs Eq. 11 | published vs full chain |",
              "|---:|---|---|---|---|"]
        L += [f"| {K[i]:,} | {_pm(f['natural']['reduced'], i)} | {_pm(f['natural']['full'], i)} | "
              f"{_pm(f['published']['reduced'], i)} | {_pm(f['published']['full'], i)} |" for i in _rows_k(K)]
        L += [""]
    if ex is None:
        return "\n".join(L)
    # (b)
    o = ex["outcome"]
    m = ex["moth"]["exact"]
    L += ["**(b) The outcome in the experimental forest.** "
          f"{o['natural']['n_runs']} live runs of each variant from the moth theta (seed 0, 100000 steps, "
          "actor rule code; the natural variant's estimate starts at the moth's exact value, the "
          "published one's at 0). Natural runs: "
          + (f"those of `{ex['natural_source']['source']}` (made before the variants had names; runs "
             f"{', '.join(map(str, ex['natural_source']['reproduced']))} re-run here reproduce them bit for bit)"
             if ex["natural_source"].get("reproduced") else "run here")
          + f". Exact Eq. (11) reward evaluated for: a random subset of {len(o['natural']['random']['runs'])} "
          f"final thetas of each variant, the paper protocol's top {len(o['natural']['paper']['top'])} by final estimate, and the code "
          f"protocol's pick in each of the first {len(o['natural']['code'])} disjoint groups of 20 runs "
          f"(runs 0-19, 20-39, ...). Moth policy: exact {m:.4f}.", "",
          "| | natural | published |", "|---|---|---|"]

    def row(label, fn):
        L.append(f"| {label} | {fn(o['natural'])} | {fn(o['published'])} |")

    row("diverged runs", lambda x: str(x["n_diverged"]))
    row("final estimate: median [10%, 90%]", lambda x: f"{x['estimate']['q'][3]:.3f} [{x['estimate']['q'][1]:.3f}, {x['estimate']['q'][5]:.3f}]")
    row("median ‖theta‖ (final)", lambda x: f"{x['theta_norm_median']:.1f}")
    row("exact, random subset: median [min, max]", lambda x: (lambda e: f"{np.median(e):.4f} [{min(e):.4f}, {max(e):.4f}]")(x["random"]["exact"]))
    row("random subset: share above the moth", lambda x: f"{np.mean(np.array(x['random']['exact']) > m):.0%}")
    row("paper protocol: exact of the top runs (by final estimate, highest first)", lambda x: ", ".join(f"{t['exact']:.3f}" for t in x["paper"]["top"]))
    row("paper protocol: kept run, exact", lambda x: f"run {x['paper']['best_run']}: **{x['paper']['best_exact']:.4f}**")
    row("code protocol: kept run, exact, per group of 20", lambda x: ", ".join(f"{c['run']}: {c['exact']:.4f}" for c in x["code"]))
    L += ["", f"The kept policies, evaluated three ways (simulated: {ex['simulation']['agents']} agents of "
          f"{ex['simulation']['steps']:,} steps after a burn-in of {ex['simulation']['burn_in']:,}, started from "
          "the data's occupancy, mean ± 95 % interval; code protocol: group 0, runs 0-19):", "",
          "| policy | exact (Eq. 11) | damped (published) | simulated (full MDP) |", "|---|---:|---:|---:|"]
    for name, pk in ex["picks"].items():
        L.append(f"| {name} | {pk['exact']:.4f} | {pk['damped']:.4f} | {pk['simulated']:.4f} ± {pk['ci95']:.4f} |")
    # (c)
    feats = _reprodoc.PAPER["features"]
    nat = json.loads((ROOT / "docs" / "figures" / "refine_experimental.json").read_text())["refined"]
    pubc = np.array(ex["picks"]["published/code"]["theta"])
    pubp = np.array(ex["picks"]["published/paper"]["theta"])
    share = lambda t: np.abs(t) / np.abs(t).sum()  # noqa: E731
    cols = [("paper, refined (Table 1)", np.array(_reprodoc.PAPER["refined"]), _reprodoc.PAPER["reward_refined"], None),
            ("published + code protocol (20 runs)", pubc, ex["picks"]["published/code"]["damped"], ex["picks"]["published/code"]["exact"]),
            ("published + paper protocol", pubp, ex["picks"]["published/paper"]["damped"], ex["picks"]["published/paper"]["exact"]),
            ("natural + paper protocol (refine_experimental.json)", np.array(nat["theta"]), nat["damped"], nat["exact"])]
    L += ["", "**(c) Table 1's refined column re-made** with the published variant and the code protocol "
          "(the step-4 script: 20 runs, the largest final estimate kept), beside the paper's refined "
          "weights and ours; theta (share |theta_j| / ||theta||_1).", "",
          "| feature | " + " | ".join(c[0] for c in cols) + " |", "|---|" + "---:|" * len(cols)]
    for j, fname in enumerate(feats):
        L.append(f"| {fname} | " + " | ".join(f"{c[1][j]:.2f} ({share(c[1])[j]:.0%})" for c in cols) + " |")
    L.append("| reward, damped (the paper's evaluation) | " + " | ".join(f"{c[2]:.4f}" for c in cols) + " |")
    L.append("| reward, exact (Eq. 11) | " + " | ".join("—" if c[3] is None else f"{c[3]:.4f}" for c in cols) + " |")
    L += ["", f"Moth policy: damped {ex['moth']['damped']:.4f}, exact {ex['moth']['exact']:.4f} (paper: "
          f"{_reprodoc.PAPER['reward_moth']}).", "",
          "Machine time: " + ", ".join(f"{k.replace('_', ' ')} {v:.0f} s" for k, v in ex["seconds"].items())
          + f"; one exact evaluation {np.median(ex['exact_eval_seconds']) if ex['exact_eval_seconds'] else float('nan'):.0f} s (median)."]
    return "\n".join(L)


def main(argv=None) -> int:
    from mothfit.data.dataset import real_data_dir

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(real_data_dir()))
    ap.add_argument("--theta", default=str(ROOT / "out" / "real" / "theta.json"))
    ap.add_argument("--seeds", type=int, default=50, help="frozen runs per variant for (a)")
    ap.add_argument("--kmax", type=int, default=100_000)
    ap.add_argument("--runs", type=int, default=1000, help="live runs per variant for (b)")
    ap.add_argument("--top", type=int, default=10, help="the paper protocol's top runs (by final estimate)")
    ap.add_argument("--random-eval", type=int, default=8, help="final thetas per variant evaluated at random")
    ap.add_argument("--code-groups", type=int, default=3, help="groups of 20 runs whose code-protocol pick is evaluated")
    ap.add_argument("--sim-agents", type=int, default=512)
    ap.add_argument("--sim-steps", type=int, default=50_000)
    ap.add_argument("--sim-burn-in", type=int, default=10_000)
    ap.add_argument("--n-jobs", type=int, default=2)
    ap.add_argument("--small-only", action="store_true", help="skip the experimental forest")
    ap.add_argument("--skip-small", action="store_true", help="skip the small forests (a dry run)")
    ap.add_argument("--out", default=str(ROOT / "out" / "ac_variants"))
    ap.add_argument("--doc", default=str(DOC))
    ap.add_argument("--render-only", action="store_true", help="re-render the section from --out/results.json")
    args = ap.parse_args(argv)
    out = Path(args.out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "results.json"
    if args.render_only:
        res = json.loads(path.read_text())
    else:
        t0 = time.perf_counter()
        K = ks(args.kmax)
        res = {"argv": " ".join(sys.argv[1:] if argv is None else argv), "k": K.tolist(), "seeds": args.seeds,
               "theta": _reprodoc.rel(Path(args.theta)), "machine": _benchdoc.machine(),
               "date": time.strftime("%Y-%m-%d"), "out": _reprodoc.rel(out)}
        res["small"] = {} if args.skip_small else small_forests(args, K)
        path.write_text(json.dumps(res))
        if not args.small_only:
            res["experimental"] = experimental(args, K, out)
        res["seconds_total"] = time.perf_counter() - t0
        path.write_text(json.dumps(res))
    if "seconds_total" not in res:
        res["seconds_total"] = float("nan")
    body = render(res)
    _benchdoc.update_section(SECTION, body, doc=Path(args.doc))
    print(body)
    print(f"updated the section {SECTION!r} of {args.doc}", file=sys.stderr)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
