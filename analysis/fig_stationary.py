"""Paper Fig. 6: stationary distribution of the reduced chain (Eq. 11) under each policy.

Usage: ``python analysis/fig_stationary.py --refine-out out/real/refine [--out docs/figures]``
reads ``stationary.npz`` and ``evaluation.json`` written by ``python -m mothfit.refine`` and
draws (a) the moth policy and (b) the refined policy on a log colour scale with the trees
as black circles (axes in metres, centred on the grid). Writes ``fig6_stationary.png``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402
from matplotlib.collections import PatchCollection  # noqa: E402
from matplotlib.colors import LogNorm  # noqa: E402
from matplotlib.patches import Circle  # noqa: E402

from mothfit._io import save_figure  # noqa: E402
from mothfit.data import load_dataset  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--refine-out", default=str(ROOT / "out" / "real" / "refine"))
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    args = ap.parse_args(argv)
    src = Path(args.refine_out)
    st = np.load(src / "stationary.npz")
    ev = json.loads((src / "evaluation.json").read_text())
    ds = load_dataset(ev["forest"]["data_dir"])
    g = ds.grid
    cx, cy = (g.x_min + g.x_max) / 2, (g.y_min + g.y_max) / 2
    extent = (g.x_min - cx, g.x_max - cx, g.y_min - cy, g.y_max - cy)
    pis = [st["pi_moth"], st["pi_refined"]]
    lo = max(min(float(p[p > 0].min()) for p in pis), 1e-12)
    hi = max(float(p.max()) for p in pis)
    fig, axes = plt.subplots(1, 2, figsize=(12, 5.4))
    for ax, pi, lab, key in zip(axes, pis, ("(a) moth policy", "(b) refined policy"), ("moth", "refined")):
        im = ax.imshow(np.maximum(pi, lo).T, origin="lower", extent=extent, cmap="magma",
                       norm=LogNorm(vmin=lo, vmax=hi), interpolation="nearest")
        trees = [Circle((x - cx, y - cy), max(r, 0.15)) for x, y, r in
                 zip(ds.forest.x, ds.forest.y, ds.forest.r)]
        ax.add_collection(PatchCollection(trees, facecolor="none", edgecolor="k", lw=0.4))
        ax.set_title(f"{lab}: exact R = {ev[key]['exact']:.4f}", fontsize=10)
        ax.set_xlim(extent[0], extent[1])
        ax.set_ylim(extent[2], extent[3])
        ax.set_xlabel("x (m)")
        ax.set_ylabel("y (m)")
    fig.colorbar(im, ax=axes, label="stationary probability (log scale)", shrink=0.85)
    fig.suptitle("Fig 6: stationary distribution of the reduced chain (Eq. 11); trees in black")
    out = Path(args.out)
    save_figure(fig, out / "fig6_stationary.png", dpi=130)
    print(f"wrote {out / 'fig6_stationary.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
