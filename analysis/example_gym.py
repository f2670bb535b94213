"""Example: fly the moth policy through the Gymnasium environment, check it against the simulator.

Usage::

    python analysis/example_gym.py [--theta theta.json] [--data DIR] [--agents 64] [--steps 2000]
        [--burn-in 500] [--gym-agents 256] [--seed 0] [--out out/example_gym]

1. The policy: ``--theta`` (a theta.json of ``python -m mothfit.path``), by default the
   policy that generated the embedded synthetic data set (``mothfit/data/synthetic/theta_true.json``:
   ``theta_design`` on the standardization ``load_design`` fits there), written to
   ``OUT/theta.json``.
2. ``python -m mothfit.evaluate --theta OUT/theta.json --data DIR --simulate AGENTS:STEPS
   --burn-in B --out OUT/evaluate`` measures its average reward in the full MDP (compiled
   Monte Carlo): a mean and a 95 % interval over independent agents.
3. The same policy flies in ``gymnasium.make("mothfit/Forest-v0", observation="features",
   theta=...)``: each of ``--gym-agents`` episodes starts with ``reset(seed=...)``, draws
   each action from mu(u | x) = softmax(obs @ theta) (the observation is the 19 x p
   standardized feature matrix), discards the first B rewards and averages the next STEPS;
   the episode ends by ``truncated`` (``max_episode_steps`` = B + STEPS).

It prints both estimates and whether the environment's mean lies within the simulator's
95 % interval (exit status 0 if so, 1 if not), and writes ``OUT/example_gym.json``. The
environment is a Python loop (about 0.1 ms a step); the default budget runs in about a minute.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

import mothfit.env  # noqa: F401  (registers mothfit/Forest-v0)
from mothfit.data.dataset import DEFAULT_DATA_DIR, load_dataset
from mothfit.evaluate.simulation import Z_95
from mothfit.fit.design import load_design
from mothfit.fit.theta import ThetaFile, load_theta, save_theta

ROOT = Path(__file__).resolve().parent.parent


def default_theta(out: Path) -> Path:
    """The synthetic set's generating policy as a theta.json (on the design's standardization)."""
    doc = json.loads((DEFAULT_DATA_DIR / "theta_true.json").read_text())
    names = tuple(doc["names"])
    std = load_design(DEFAULT_DATA_DIR, names).standardization
    tf = ThetaFile(features=names, theta=tuple(float(doc["theta_design"][n]) for n in names), lam=0.0,
                   standardization=std.to_dict(), solver="synthetic (theta_true.json: theta_design)",
                   data={"dir": str(DEFAULT_DATA_DIR), "fingerprint": load_dataset(DEFAULT_DATA_DIR).fingerprint})
    path = out / "theta.json"
    save_theta(tf, path)
    return path


def simulate_cli(theta: Path, data: Path, agents: int, steps: int, burn_in: int, seed: int, out: Path) -> dict:
    cmd = [sys.executable, "-m", "mothfit.evaluate", "--theta", str(theta), "--data", str(data),
           "--simulate", f"{agents}:{steps}", "--burn-in", str(burn_in), "--seed", str(seed),
           "--out", str(out / "evaluate")]
    print("$ python " + " ".join(cmd[1:]), flush=True)
    subprocess.run(cmd, check=True, stdout=subprocess.DEVNULL)
    pol = json.loads((out / "evaluate" / "evaluation.json").read_text())["policies"][0]
    return {"command": "python " + " ".join(cmd[1:]), "mean": pol["simulated"]["mean"],
            "ci95": pol["simulated"]["ci95"], "exact": pol["exact"]}


def fly(theta: Path, data: Path, agents: int, steps: int, burn_in: int, seed: int) -> dict:
    """Average reward of the policy in the environment, one episode per agent."""
    tf = load_theta(theta)
    th = tf.theta_array
    env = gym.make("mothfit/Forest-v0", data=data, observation="features", theta=tf,
                   max_episode_steps=burn_in + steps)
    rng = np.random.default_rng(seed)
    means = np.empty(agents)
    t0 = time.perf_counter()
    for i in range(agents):
        obs, _ = env.reset(seed=seed * 1_000_003 + i)
        total, k, truncated = 0.0, 0, False
        while not truncated:
            s = obs @ th
            p = np.exp(s - s.max())
            u = int(np.searchsorted(np.cumsum(p), rng.random() * p.sum(), side="right"))
            obs, r, terminated, truncated, _ = env.step(min(u, 18))
            assert not terminated  # a continuing task
            k += 1
            if k > burn_in:
                total += r
        means[i] = total / steps
    seconds = time.perf_counter() - t0
    env.close()
    return {"mean": float(means.mean()), "ci95": float(Z_95 * means.std(ddof=1) / np.sqrt(agents)),
            "agents": agents, "steps": steps, "burn_in": burn_in, "seconds": seconds,
            "steps_per_second": agents * (steps + burn_in) / seconds}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--theta", type=Path, default=None, help="theta.json (default: the synthetic set's policy)")
    ap.add_argument("--data", type=Path, default=DEFAULT_DATA_DIR, help="data folder (default: the synthetic set)")
    ap.add_argument("--agents", type=int, default=64, help="agents of the simulator (default 64)")
    ap.add_argument("--steps", type=int, default=2000, help="steps averaged per agent (default 2000)")
    ap.add_argument("--burn-in", type=int, default=500, help="steps discarded per agent (default 500)")
    ap.add_argument("--gym-agents", type=int, default=256, help="episodes in the environment (default 256)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", type=Path, default=ROOT / "out" / "example_gym")
    args = ap.parse_args(argv)
    args.out.mkdir(parents=True, exist_ok=True)
    theta = args.theta if args.theta is not None else default_theta(args.out)
    sim = simulate_cli(theta, args.data, args.agents, args.steps, args.burn_in, args.seed, args.out)
    print(f"simulator (mothfit.evaluate --simulate): {sim['mean']:.5f} +- {sim['ci95']:.5f} "
          f"(exact Eq. 11 value {sim['exact']:.5f})")
    env = fly(theta, args.data, args.gym_agents, args.steps, args.burn_in, args.seed)
    print(f"environment (mothfit/Forest-v0, {env['agents']} episodes): {env['mean']:.5f} +- {env['ci95']:.5f} "
          f"({env['seconds']:.0f} s, {env['steps_per_second']:.0f} steps/s)")
    inside = abs(env["mean"] - sim["mean"]) <= sim["ci95"]
    z = (env["mean"] - sim["mean"]) / np.hypot(env["ci95"] / Z_95, sim["ci95"] / Z_95)
    print(f"the environment's mean is {'within' if inside else 'OUTSIDE'} the simulator's 95 % interval "
          f"[{sim['mean'] - sim['ci95']:.5f}, {sim['mean'] + sim['ci95']:.5f}]; difference {z:+.2f} "
          "standard errors")
    doc = {"theta": str(theta), "data": str(args.data), "simulator": sim, "environment": env,
           "within_interval": bool(inside), "z": float(z)}
    (args.out / "example_gym.json").write_text(json.dumps(doc, indent=2) + "\n")
    print(f"wrote {args.out / 'example_gym.json'}")
    return 0 if inside else 1


if __name__ == "__main__":
    raise SystemExit(main())
