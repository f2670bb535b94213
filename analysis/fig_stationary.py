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

import numpy as np

from mothfit import plotting
from mothfit.data import load_dataset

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
    titles = [f"{lab}: exact R = {ev[key]['exact']:.4f}"
              for lab, key in (("(a) moth policy", "moth"), ("(b) refined policy", "refined"))]
    fig = plotting.stationary_maps([st["pi_moth"], st["pi_refined"]], titles, ds.grid, ds.forest,
                                   suptitle="Fig 6: stationary distribution of the reduced chain (Eq. 11); trees in black")
    out = Path(args.out)
    plotting.save(fig, out / "fig6_stationary.png")
    print(f"wrote {out / 'fig6_stationary.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
