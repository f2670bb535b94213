"""Refine the moth policy in the experimental forest and fill in Table 1 / Figs 5-6.

Usage: ``python analysis/refine_experimental.py [--data DIR] [--theta out/real/theta.json]
[--runs 1000] [--steps 100000] [--top 10] [--seed 0] [--variant natural|published]
[--protocol paper|code] [--a0 zero|damped|exact] [--out out/real/refine] [--reuse]``
(``--variant``, ``--protocol``, ``--a0`` are passed to the refine command when given; its
defaults, natural / paper / the variant's, otherwise).

1. The moth theta: ``--theta`` if given; else ``out/real/theta.json`` from
   ``python -m mothfit.path --lambdas --data DIR --bootstrap 200 --out out/real`` (run here
   if missing, unless ``--table1``); with ``--table1`` the paper's Table 1 moth weights on
   the standardization the feature library fits on the data (written to
   ``out/real/theta_table1.json``).
2. ``python -m mothfit.refine`` with the given runs and steps (skipped with ``--reuse`` when
   ``--out`` already holds a refinement of the same theta with the same settings).
3. Fig 6 and its section (``analysis/fig_stationary.py``), the summary
   ``docs/figures/refine_experimental.json`` of ``evaluation.json``, and from it the section
   ``refined`` of docs/reproduction.md (``analysis/_reprodoc.py``).

``--data`` defaults to the published data beside the checkout (``mothfit.data.dataset.real_data_dir()``,
``$MOTHFIT_REAL_DATA`` when set).
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
from pathlib import Path

import _reprodoc
import numpy as np

from mothfit.core.files import write_json
from mothfit.data.dataset import real_data_dir

ROOT = _reprodoc.ROOT
PAPER = _reprodoc.PAPER
#: Keys of evaluation.json this summary reads; other scalar keys are passed on as "extra".
_KNOWN = {"moth", "refined", "improvement_exact", "features", "top_runs", "stationary_method",
          "damped_method", "headings", "forest", "reward", "actor_critic", "runs", "seed",
          "seconds", "mothfit_version", "kept", "kept_theta", "n_diverged", "diverged_runs", "note",
          "variant", "a0", "a0_value", "protocol"}


def _table1_theta(data: Path, path: Path) -> Path:
    from mothfit.data.dataset import load_dataset
    from mothfit.features import DEFAULT_FEATURES
    from mothfit.fit.design import load_design
    from mothfit.fit.theta import ThetaFile, save_theta

    ds = load_dataset(data)
    std = load_design(data, DEFAULT_FEATURES).standardization
    tf = ThetaFile(features=DEFAULT_FEATURES, theta=tuple(PAPER["moth"]), lam=PAPER["lambda"],
                   standardization=std.to_dict(), solver="paper-table-1",
                   certificates={"note": "Table 1 moth weights of the paper (8 moths)"},
                   data={"dir": ds.data_dir, "fingerprint": ds.fingerprint})
    save_theta(tf, path)
    return path


def _same_run(out: Path, theta: Path, args) -> bool:
    """Whether ``out`` already holds a refinement of ``theta`` with these settings."""
    try:
        ev = json.loads((out / "evaluation.json").read_text())
        prov = json.loads((out / "theta.json").read_text())["certificates"]["refinement"]
        src = json.loads(theta.read_text())["theta"]
    except (OSError, KeyError, ValueError):
        return False
    ac = ev["actor_critic"]
    variant = ac.get("variant", "natural")
    same_ac = (variant == (args.variant or "natural") and (ev.get("protocol") or {}).get("name", "paper")
               == (args.protocol or "paper") and (args.a0 is None or ac.get("a0") == args.a0))
    return (same_ac and ev.get("runs") == args.runs and ev.get("seed") == args.seed
            and ac.get("steps") == args.steps and prov.get("top") == args.top
            and np.allclose(prov.get("source_theta_values", []), src, rtol=0, atol=0))


def _n_diverged(ev: dict, out: Path | None) -> int | None:
    """Runs whose final estimate or theta is not finite: recorded by the refine command, or
    counted in its runs.csv (outputs of a version that did not record it)."""
    if ev.get("n_diverged") is not None:
        return int(ev["n_diverged"])
    if out is None or not (out / "runs.csv").is_file():
        return None
    import pandas as pd

    runs = pd.read_csv(out / "runs.csv")
    th = runs[[c for c in runs if c.startswith("theta_")]].to_numpy(float)
    return int((~(np.isfinite(runs["estimate"].to_numpy(float)) & np.isfinite(th).all(axis=1))).sum())


def summarize(ev: dict, command: dict, out: Path | None = None) -> dict:
    """The small committed summary of ``evaluation.json`` (docs/figures/refine_experimental.json).

    ``refined`` is the best run (by exact reward of the top runs); ``kept`` says which policy
    the refine command wrote to its theta.json (``"moth"`` when no run reached the moth
    policy's exact reward) and ``kept_theta`` that theta."""
    pol = lambda e, extra: {"theta": e["theta"], "percentages": e["percentages"], "exact": e["exact"],  # noqa: E731
                            "damped": e["damped"], "residual": e["residual"], **{k: e.get(k) for k in extra}}
    g = ev["forest"]["grid"]
    return {
        "command": command,
        "features": ev["features"],
        "moth": pol(ev["moth"], ()),
        "refined": pol(ev["refined"], ("run", "estimate")),
        "kept": ev.get("kept", "refined"),
        "kept_theta": ev.get("kept_theta", ev["moth"]["theta"] if ev.get("kept") == "moth" else ev["refined"]["theta"]),
        "n_diverged": _n_diverged(ev, out),
        "top_runs": [{"run": t["run"], "estimate": t["estimate"], "exact": t["exact"]} for t in ev["top_runs"]],
        "forest": {"n_trees": ev["forest"]["n_trees"], "n_x": g["n_x"], "n_y": g["n_y"], "fog": ev["forest"]["fog"],
                   "fingerprint": ev["forest"]["fingerprint"]},
        "reward": {k: ev["reward"][k] for k in ("alpha", "beta", "peak", "f0", "gamma")},
        "actor_critic": {k: ev["actor_critic"][k] for k in ("actor", "steps", "variant", "a0")
                         if k in ev["actor_critic"]},  # variant, a0: recorded since they have names
        **({"protocol": ev["protocol"]} if "protocol" in ev else {}),
        "seconds": {k: ev["seconds"][k] for k in ("table", "runs", "per_run_mean")},
        "extra": {k: v for k, v in ev.items() if k not in _KNOWN and isinstance(v, (int, float, str, bool))},
    }


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(real_data_dir()), help="the published data (default: beside the checkout)")
    ap.add_argument("--runs", type=int, default=1000)
    ap.add_argument("--steps", type=int, default=100_000)
    ap.add_argument("--top", type=int, default=10)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--theta", default=None)
    ap.add_argument("--variant", choices=("natural", "published"), default=None)
    ap.add_argument("--protocol", choices=("paper", "code"), default=None)
    ap.add_argument("--a0", choices=("zero", "damped", "exact"), default=None)
    ap.add_argument("--table1", action="store_true", help="start from the paper's Table 1 moth weights")
    ap.add_argument("--out", default=str(ROOT / "out" / "real" / "refine"))
    ap.add_argument("--reuse", action="store_true",
                    help="keep the refinement already in --out if it was made from this theta with these settings")
    ap.add_argument("--figdir", default=str(_reprodoc.FIG_DIR), help="Fig 6 and the data files (docs/figures)")
    ap.add_argument("--doc", default=str(_reprodoc.DOC))
    args = ap.parse_args(argv)
    py, data, out = sys.executable, Path(args.data), Path(args.out)
    if args.theta:
        theta = Path(args.theta)
    elif args.table1:
        theta = _table1_theta(data, ROOT / "out" / "real" / "theta_table1.json")
    else:
        theta = ROOT / "out" / "real" / "theta.json"
        if not theta.exists():
            subprocess.run([py, "-m", "mothfit.path", "--lambdas", "--data", str(data), "--bootstrap", "200",
                            "--out", str(ROOT / "out" / "real")], check=True, cwd=ROOT)
    ac = {k: getattr(args, k) for k in ("variant", "protocol", "a0") if getattr(args, k) is not None}
    ac_opts = [a for k, v in ac.items() for a in (f"--{k}", v)]
    if args.reuse and _same_run(out, theta, args):
        print(f"reusing the refinement in {out}", file=sys.stderr)
    else:
        subprocess.run([py, "-m", "mothfit.refine", "--theta", str(theta), "--runs", str(args.runs),
                        "--steps", str(args.steps), "--top", str(args.top), "--seed", str(args.seed),
                        *ac_opts, "--out", str(out)], check=True, cwd=ROOT)
    subprocess.run([py, str(ROOT / "analysis" / "fig_stationary.py"), "--refine-out", str(out),
                    "--out", args.figdir, "--doc", args.doc], check=True, cwd=ROOT)
    ev = json.loads((out / "evaluation.json").read_text())
    command = {"theta": _reprodoc.rel(theta), "runs": args.runs, "steps": args.steps, "top": args.top,
               "seed": args.seed, **ac, "out": _reprodoc.rel(out)}
    figdir = Path(args.figdir)
    write_json(summarize(ev, command, out), figdir / "refine_experimental.json")
    _reprodoc.write("refined", figdir, Path(args.doc))
    print(_reprodoc.render("refined", figdir))
    print(f"updated {figdir / 'refine_experimental.json'} and the section 'refined' of {args.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
