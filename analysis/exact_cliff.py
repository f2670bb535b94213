"""The exact optimizer's end point: J and the conditioning along the gradient, two solves.

Usage: ``python analysis/exact_cliff.py [--data DIR] [--theta docs/figures/exact_cliff_theta.json]
[--steps 1e-5,1e-4,3e-4,1e-3,3e-3,1e-2]``.

From the end point theta* of an exact optimization on the experimental forest (the study's of
``analysis/study_policies.py`` when its solves still fixed cell 0, kept in
``docs/figures/exact_cliff_theta.json``), evaluates
the exact Eq. (11) reward J and the reduced chain's conditioning kappa
(``mothfit.evaluate.gradient.ExactGradient.condition``) at ``theta* + t g / |g|``, g the gradient of J
there, for each step t (and t = 0), twice: with the stationary solve fixing cell 0 (as every
solve did before ``mothfit.evaluate.stationary`` chose the fixed cell), and fixing the cell of the
largest pi at theta*. The first shows a cliff (J falls to about 0.01, the residual
``||pi T - pi||_1`` rises to 1e-8) that the second does not: the cliff was the solve's, not the
chain's (``docs/evaluate.md``). Writes ``docs/figures/exact_cliff.json`` and prints the
profile; progress on stderr.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _reprodoc
import numpy as np
import scipy.sparse as sp

from mothfit.core.files import write_json
from mothfit.data.dataset import real_data_dir

ROOT = _reprodoc.ROOT
OUT = ROOT / "docs" / "figures" / "exact_cliff.json"


def main(argv=None) -> int:
    from mothfit.data.dataset import load_dataset
    from mothfit.evaluate.gradient import average_reward_gradient
    from mothfit.features import Standardization, state_space_table
    from mothfit.fit.theta import load_theta
    from mothfit.policy.compiled import PolicyFeatures
    from mothfit.refine.optimize import MAX_CONDITION
    from mothfit.world.builder import FOG_EVAL, eval_headings, make_world
    from mothfit.world.reward import RewardConfig, reward_map

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="the experimental data (default the published data)")
    ap.add_argument("--theta", default=str(ROOT / "docs" / "figures" / "exact_cliff_theta.json"))
    ap.add_argument("--steps", default="1e-5,1e-4,3e-4,1e-3,3e-3,1e-2", help="steps t along g / |g|")
    args = ap.parse_args(argv)
    steps = [0.0] + [float(t) for t in args.steps.split(",")]
    data = Path(args.data) if args.data else real_data_dir()
    tf = load_theta(args.theta)
    ds = load_dataset(data)
    weights = make_world("experimental", ds).weights
    say = lambda msg: print(f"exact_cliff: {msg}", file=sys.stderr, flush=True)  # noqa: E731
    say("building the state-space table (8 headings) ...")
    table = state_space_table(ds.forest, ds.grid, fog=FOG_EVAL, headings=eval_headings())
    pf = PolicyFeatures.compile(table, tf.features, Standardization.from_dict(tf.standardization))
    R = reward_map(ds.forest, ds.grid, RewardConfig())
    theta = tf.theta_array
    eg = average_reward_gradient(pf, theta, R, weights)
    direction = eg.gradient / np.linalg.norm(eg.gradient)
    import mothfit.evaluate.gradient as gradient
    import mothfit.evaluate.stationary as stationary

    heavy = int(np.argmax(eg.pi))
    rows = []
    plain = gradient.stationary_solve
    for t in steps:
        row = {"t": t}
        for tag, pin in (("cell0", 0), ("heavy", heavy)):
            if tag == "cell0":  # the solve as it was: cell 0 fixed, nothing checked
                gradient.stationary_solve = lambda T, shape=None, pin=0: stationary._pinned_solve(
                    sp.csr_matrix(T), (sp.csr_matrix(T).T - sp.identity(T.shape[0], format="csr")).tocsc(), shape, 0)[0]
            e = average_reward_gradient(pf, theta + t * direction, R, weights, pin=pin)
            gradient.stationary_solve = plain
            row.update({f"J_{tag}": e.value, f"condition_{tag}": e.condition, f"residual_{tag}": e.residual})
            say(f"t {t:.0e}, fixing {tag}: J {e.value:.6f}, condition {e.condition:.2e}, residual {e.residual:.1e}")
        rows.append(row)
    out = {"theta_file": _reprodoc.rel(Path(args.theta)), "theta": list(map(float, theta)), "heavy_cell": heavy,
           "direction": "the gradient of J at theta, normalized", "max_condition": MAX_CONDITION,
           "gradient": list(map(float, eg.gradient)), "profile": rows}
    write_json(out, OUT)
    print("| t | J (cell 0 fixed) | condition | residual | J (heaviest cell fixed) | condition | residual |\n"
          "| ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        print(f"| {r['t']:.0e} | {r['J_cell0']:.6f} | {r['condition_cell0']:.2e} | {r['residual_cell0']:.1e} | "
              f"{r['J_heavy']:.7f} | {r['condition_heavy']:.2e} | {r['residual_heavy']:.1e} |")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
