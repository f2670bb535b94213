"""The cliff at the exact optimizer's end point: J and the conditioning along the gradient.

Usage: ``python analysis/exact_cliff.py [--data DIR] [--theta out/real/exact/theta.json]
[--steps 1e-5,1e-4,3e-4,1e-3,3e-3,1e-2]``.

From the end point theta* of the exact optimizer on the experimental forest
(``python -m mothfit.refine --method exact``, run by ``analysis/study_policies.py``), evaluates
the exact Eq. (11) reward J and the reduced chain's conditioning kappa
(``mothfit.gradient.ExactGradient.condition``) at ``theta* + t g / |g|``, g the gradient of J
there, for each step t (and t = 0). Where kappa jumps by orders of magnitude over a step of
1e-3 the fence ``kappa <= MAX_CONDITION`` is a cliff: a line search cannot approach it
smoothly, and no stationary point of J lies along the climb (``docs/evaluate.md``, "The fence
is a cliff"). Writes ``docs/figures/exact_cliff.json`` and prints the profile; progress on stderr.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np

import _reprodoc
from mothfit._io import write_json
from mothfit.data import real_data_dir

ROOT = _reprodoc.ROOT
OUT = ROOT / "docs" / "figures" / "exact_cliff.json"


def main(argv=None) -> int:
    from mothfit.chain import eval_headings
    from mothfit.data import load_dataset
    from mothfit.evaluate import FOG_EVAL
    from mothfit.features import Standardization, state_space_table
    from mothfit.gradient import average_reward_gradient
    from mothfit.optimize import MAX_CONDITION
    from mothfit.policy_features import PolicyFeatures
    from mothfit.refine import data_inputs
    from mothfit.reward import RewardConfig, reward_map
    from mothfit.theta import load_theta

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="the experimental data (default the published data)")
    ap.add_argument("--theta", default=str(ROOT / "out" / "real" / "exact" / "theta.json"))
    ap.add_argument("--steps", default="1e-5,1e-4,3e-4,1e-3,3e-3,1e-2", help="steps t along g / |g|")
    args = ap.parse_args(argv)
    steps = [0.0] + [float(t) for t in args.steps.split(",")]
    data = Path(args.data) if args.data else real_data_dir()
    tf = load_theta(args.theta)
    ds = load_dataset(data)
    _, weights, _ = data_inputs(ds)
    say = lambda msg: print(f"exact_cliff: {msg}", file=sys.stderr, flush=True)  # noqa: E731
    say("building the state-space table (8 headings) ...")
    table = state_space_table(ds.forest, ds.grid, fog=FOG_EVAL, headings=eval_headings())
    pf = PolicyFeatures.compile(table, tf.features, Standardization.from_dict(tf.standardization))
    R = reward_map(ds.forest, ds.grid, RewardConfig())
    theta = tf.theta_array
    eg = average_reward_gradient(pf, theta, R, weights)
    direction = eg.gradient / np.linalg.norm(eg.gradient)
    rows = []
    for t in steps:
        e = eg if t == 0 else average_reward_gradient(pf, theta + t * direction, R, weights)
        rows.append({"t": t, "J": e.value, "condition": e.condition, "gradient_max": float(np.abs(e.gradient).max())})
        say(f"t {t:.0e}: J {e.value:.6f}, condition {e.condition:.2e}")
    out = {"theta_file": _reprodoc.rel(Path(args.theta)), "theta": list(map(float, theta)),
           "direction": "the gradient of J at theta, normalized", "max_condition": MAX_CONDITION,
           "gradient": list(map(float, eg.gradient)), "profile": rows}
    write_json(out, OUT)
    print("| t | J | condition |\n| ---: | ---: | ---: |")
    for r in rows:
        print(f"| {r['t']:.0e} | {r['J']:.6f} | {r['condition']:.2e} |")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
