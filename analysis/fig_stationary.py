"""Paper Fig. 6: stationary distribution of the reduced chain (Eq. 11) under each policy.

Usage: ``python analysis/fig_stationary.py [--refine-out out/real/refine] [--data DIR]
[--out docs/figures]`` reads ``stationary.npz`` and ``evaluation.json`` written by
``python -m mothfit.refine`` and draws (a) the moth policy and (b) the refined policy on a log
colour scale with the trees as black circles (axes in the data's coordinates, metres; the
scale's top the largest probability: ``mothfit.core.plotting.stationary_maps``). Writes
``fig6_stationary.png``, the summary ``fig6_stationary.json`` (how concentrated each
distribution is, and what refined the policy: solver, actor-critic variant and protocol) and from it the section ``fig6`` of docs/reproduction.md
(``analysis/_reprodoc.py``).  ``--data`` (the forest drawn) defaults to the published data
beside the checkout (``mothfit.data.dataset.real_data_dir()``, ``$MOTHFIT_REAL_DATA`` when set) and
must be the data set the refinement ran on.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import _reprodoc
import numpy as np

from mothfit.core import plotting
from mothfit.core.files import write_json
from mothfit.data.dataset import load_dataset, real_data_dir

ROOT = _reprodoc.ROOT


def concentration(pi: np.ndarray, grid, forest) -> dict:
    """How concentrated a stationary distribution (n_x, n_y) is, and how much of it lies
    within the bounding box of the tree centres."""
    pi = np.asarray(pi, float)
    cx, cy = grid.centre_x(np.arange(grid.n_x)), grid.centre_y(np.arange(grid.n_y))
    box = ((cx >= forest["x"].min()) & (cx <= forest["x"].max()))[:, None] & \
          ((cy >= forest["y"].min()) & (cy <= forest["y"].max()))[None, :]
    flat = np.sort(pi.ravel())[::-1]
    return {"top100_mass": float(flat[:100].sum()), "share_above_1e-6": float((pi > 1e-6).mean()),
            "mass_in_forest_box": float(pi[box].sum()), "box_share_cells": float(box.mean()),
            "max_over_uniform": float(pi.max() * pi.size), "total": float(pi.sum())}


def refined_by(ev: dict) -> dict:
    """What made the refined policy of an evaluation.json: ``{"solver": "exact-gradient"}`` for
    ``--method exact``, else the actor-critic's variant and protocol (natural / paper, the only
    ones, for refinements made before they were recorded)."""
    if ev.get("method") == "exact":
        return {"solver": "exact-gradient"}
    ac = ev.get("actor_critic") or {}
    return {"solver": "lstd-actor-critic", "variant": ev.get("variant") or ac.get("variant") or "natural",
            "protocol": (ev.get("protocol") or {}).get("name", "paper")}


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--refine-out", default=str(ROOT / "out" / "real" / "refine"))
    ap.add_argument("--data", default=str(real_data_dir()), help="the published data (default: beside the checkout)")
    ap.add_argument("--out", default=str(_reprodoc.FIG_DIR))
    ap.add_argument("--doc", default=str(_reprodoc.DOC))
    args = ap.parse_args(argv)
    src = Path(args.refine_out)
    st = np.load(src / "stationary.npz")
    ev = json.loads((src / "evaluation.json").read_text())
    ds = load_dataset(args.data)
    if ds.fingerprint != ev["forest"]["fingerprint"]:
        raise SystemExit(f"--data {args.data} is not the data set {src} was refined on "
                         f"({ds.fingerprint} vs {ev['forest']['fingerprint']})")
    titles = [f"{lab}: exact R = {ev[key]['exact']:.4f}"
              for lab, key in (("(a) moth policy", "moth"), ("(b) refined policy", "refined"))]
    fig = plotting.stationary_maps([st["pi_moth"], st["pi_refined"]], titles, ds.grid, ds.forest,
                                   suptitle="Fig 6: stationary distribution of the reduced chain (Eq. 11); trees in black")
    out = Path(args.out)
    plotting.save(fig, out / "fig6_stationary.png")
    summary = {"n_cells": int(ds.grid.n_cells), "refine_out": _reprodoc.rel(src), "refined_by": refined_by(ev)}
    for key in ("moth", "refined"):
        c = concentration(st[f"pi_{key}"], ds.grid, ds.forest)
        summary["box_share_cells"] = c.pop("box_share_cells")
        summary[key] = {"exact": ev[key]["exact"], **c}
    write_json(summary, out / "fig6_stationary.json")
    _reprodoc.write("fig6", out, Path(args.doc))
    print(f"wrote {out / 'fig6_stationary.png'}, {out / 'fig6_stationary.json'} and the section 'fig6' of {args.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
