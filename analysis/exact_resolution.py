"""How finely the arithmetic resolves J, its gradient and the fence's gradient at a policy.

Usage: ``python analysis/exact_resolution.py [--data DIR] [--theta out/real/theta.json
out/real/exact/theta.json] [--eps 1e-9] [--repeats 4] [--seed 0] [--bound 100]``.

For each theta file, evaluates the exact Eq. (11) reward J, its gradient and the gradient of
log kappa (``mothfit.evaluate.gradient.average_reward_gradient``) at theta and at ``--repeats`` points
``theta + eps N(0, I)`` (seeded), the points of ``mothfit.refine.newton.certificate_floor``, which
``mothfit.refine --method exact`` reports at its end points. A step of 1e-9 moves J and the gradients by far less than
their rounding, so the spread over the points (the standard deviation, the largest over the
weights) measures the rounding of each quantity at that policy. Beside it: the chain's
conditioning kappa and the margin s = log kappa_max - log kappa to the fence, J's projected
gradient, the KKT residual of the exact optimizer's certificate
(``mothfit.refine.optimize.kkt_residual``) with the least-squares multiplier lambda >= 0 of the
fence (the smallest residual any multiplier gives; a KKT point of the fence needs lambda s
near 0 too), and that residual's own rounding (the spread of ``g - lambda a``). A certificate below that rounding cannot be reached in
double precision. Writes ``docs/figures/exact_resolution.json`` and prints a table; progress
on stderr.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import _reprodoc
import numpy as np

from mothfit.core.files import write_json
from mothfit.data.dataset import real_data_dir

ROOT = _reprodoc.ROOT
OUT = ROOT / "docs" / "figures" / "exact_resolution.json"
DEFAULT_THETAS = (ROOT / "out" / "real" / "theta.json", ROOT / "out" / "real" / "exact" / "theta.json")


def least_squares_multiplier(theta, g, a, bound) -> float:
    """lambda >= 0 minimizing |g - lambda a| over the weights not held at a bound by g."""
    held = np.zeros(theta.size, bool) if bound is None else (
        ((theta >= bound) & (g > 0)) | ((theta <= -bound) & (g < 0)))
    f = ~held
    den = float(a[f] @ a[f])
    return max(0.0, float(g[f] @ a[f]) / den) if den > 0 else 0.0


def resolution(pf, theta, R, weights, eps: float, repeats: int, seed: int, bound) -> dict:
    """J, kappa and the certificate at theta; the spread of each over the points of
    :func:`mothfit.refine.newton.certificate_floor` (``repeats`` within ``eps`` of theta), whose
    floor is the spread of the Lagrangian's gradient."""
    from mothfit.evaluate.gradient import average_reward_gradient
    from mothfit.refine.newton import certificate_floor
    from mothfit.refine.optimize import MAX_CONDITION, kkt_residual

    e0 = average_reward_gradient(pf, theta, R, weights)
    lam = least_squares_multiplier(theta, e0.gradient, e0.log_condition_gradient, bound)
    egs = []

    def gradients(t):  # every point's evaluation kept; theta's already made
        eg = e0 if not egs and np.array_equal(t, theta) else average_reward_gradient(pf, t, R, weights)
        egs.append(eg)
        return eg

    floor = certificate_floor(gradients, theta, lam, eps, repeats, seed)
    spread = lambda X: float(np.max(np.std(np.array(X), axis=0)))  # noqa: E731
    margin = float(np.log(MAX_CONDITION) - np.log(max(e0.condition, 1.0)))
    return {"J": float(e0.value), "condition": float(e0.condition), "margin": margin, "multiplier": lam,
            "gradient_max": float(np.max(np.abs(e0.gradient))),
            "kkt_residual": kkt_residual(theta, e0.gradient, lam, e0.log_condition_gradient, bound),
            "projected_gradient": kkt_residual(theta, e0.gradient, 0.0, None, bound),
            "spread_J": float(np.std([e.value for e in egs])), "spread_gradient": spread([e.gradient for e in egs]),
            "spread_log_condition_gradient": spread([e.log_condition_gradient for e in egs]),
            "spread_lagrangian_gradient": floor}


def main(argv=None) -> int:
    from mothfit.data.dataset import load_dataset
    from mothfit.features import Standardization, state_space_table
    from mothfit.fit.theta import load_theta
    from mothfit.policy.compiled import PolicyFeatures
    from mothfit.refine.optimize import DEFAULT_BOUND, OptimizeConfig
    from mothfit.world.builder import FOG_EVAL, eval_headings, make_world
    from mothfit.world.reward import RewardConfig, reward_map

    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="the experimental data (default the published data)")
    ap.add_argument("--theta", nargs="+", default=[str(p) for p in DEFAULT_THETAS])
    ap.add_argument("--eps", type=float, default=1e-9, help="size of the perturbations (default 1e-9)")
    ap.add_argument("--repeats", type=int, default=4, help="perturbed points per theta (default 4)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--bound", type=float, default=DEFAULT_BOUND, help="the optimizer's box (default 100)")
    args = ap.parse_args(argv)
    data = Path(args.data) if args.data else real_data_dir()
    tfs = [load_theta(p) for p in args.theta]
    ds = load_dataset(data)
    weights = make_world("experimental", ds).weights
    say = lambda msg: print(f"exact_resolution: {msg}", file=sys.stderr, flush=True)  # noqa: E731
    say("building the state-space table (8 headings) ...")
    table = state_space_table(ds.forest, ds.grid, fog=FOG_EVAL, headings=eval_headings())
    R = reward_map(ds.forest, ds.grid, RewardConfig())
    rows = []
    for path, tf in zip(args.theta, tfs):
        pf = PolicyFeatures.compile(table, tf.features, Standardization.from_dict(tf.standardization))
        say(f"{path}: {args.repeats + 1} evaluations ...")
        r = resolution(pf, tf.theta_array, R, weights, args.eps, args.repeats, args.seed, args.bound)
        rows.append({"theta_file": _reprodoc.rel(Path(path)), "theta": list(map(float, tf.theta_array)), **r})
    out = {"eps": args.eps, "repeats": args.repeats, "seed": args.seed, "bound": args.bound,
           "pgtol": OptimizeConfig().pgtol, "policies": rows}
    write_json(out, OUT)
    print("| theta | J | condition | margin s | projected gradient of J | KKT residual (lambda) | spread J "
          "| spread grad J | spread grad log kappa | spread grad Lagrangian |\n"
          "| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |")
    for r in rows:
        print(f"| {r['theta_file']} | {r['J']:.9f} | {r['condition']:.2e} | {r['margin']:.1e} | "
              f"{r['projected_gradient']:.2e} | {r['kkt_residual']:.2e} ({r['multiplier']:.2e}) | "
              f"{r['spread_J']:.1e} | {r['spread_gradient']:.1e} | "
              f"{r['spread_log_condition_gradient']:.1e} | {r['spread_lagrangian_gradient']:.1e} |")
    print(f"wrote {OUT}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
