"""Paper Fig. 5: (a) the one-step reward over the experimental forest, (b) f for alpha = beta = 1.

Usage: ``python analysis/fig_reward.py [--data DIR] [--out docs/figures]``.  Writes
``fig5a_reward_map.png``, ``fig5b_reward_f.png``, the summary ``fig5_reward.json`` (the reward's
parameters and the range of the map) and from it the section ``fig5`` of docs/reproduction.md
(``analysis/_reprodoc.py``).  The map is centred (axes in metres from the middle of the grid)
as in the paper; the colour is the normalized reward in [-0.1, 1].  ``--data`` defaults to the
published data beside the checkout (``mothfit.data.dataset.real_data_dir()``, ``$MOTHFIT_REAL_DATA``
when set).
"""

from __future__ import annotations

import argparse
from pathlib import Path

import _reprodoc
import numpy as np

from mothfit.core import plotting
from mothfit.core.files import write_json
from mothfit.data.dataset import load_dataset, real_data_dir
from mothfit.world.reward import RewardConfig, reward_map, reward_polynomial

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(real_data_dir()))
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    ap.add_argument("--doc", default=str(_reprodoc.DOC))
    args = ap.parse_args(argv)
    out = Path(args.out)
    ds = load_dataset(args.data)
    cfg = RewardConfig()
    R = reward_map(ds.forest, ds.grid, cfg)
    fig = plotting.reward_map(R, ds.grid, title="Fig 5(a): one-step reward, experimental forest")
    plotting.save(fig, out / "fig5a_reward_map.png")

    f = reward_polynomial(cfg)
    s = np.linspace(0, cfg.gamma * 1.05, 1000)
    fig, ax = plotting.figure(width=5.6, height=3.8)
    ax.plot(s, f(s), color="k")
    ax.plot(s, reward_polynomial(RewardConfig(f_zero="paper"))(s), color="tab:red", ls="--",
            lw=1, label="paper's f(0) = -0.1")
    ax.lines[0].set_label("code's f(0) = -1 (default)")
    ax.axhline(0, color="0.6", lw=0.5)
    for lab, x in (("alpha", cfg.alpha), ("(alpha+gamma)/2", (cfg.alpha + cfg.gamma) / 2), ("gamma", cfg.gamma)):
        ax.axvline(x, color="0.8", lw=0.5)
    ax.set_xlabel("distance / tree radius")
    ax.set_ylabel("f(s)")
    ax.set_title("Fig 5(b): f, alpha = beta = 1, P = 43.5")
    ax.legend(loc="upper left")
    plotting.save(fig, out / "fig5b_reward_f.png")
    cx, cy = ds.grid.centre_x(np.arange(ds.grid.n_x)), ds.grid.centre_y(np.arange(ds.grid.n_y))
    d2 = np.full(R.shape, np.inf)  # smallest (distance / radius)^2 to a tree, per cell
    for x0, y0, r in ds.forest[["x", "y", "r"]].itertuples(index=False):
        d2 = np.minimum(d2, ((cx[:, None] - x0) ** 2 + (cy[None, :] - y0) ** 2) / r ** 2)
    trunk = d2 <= 1.0
    write_json({"alpha": cfg.alpha, "beta": cfg.beta, "peak": cfg.peak, "gamma": cfg.gamma, "f0": cfg.f0,
                "f0_paper": RewardConfig(f_zero="paper").f0, "n_x": ds.grid.n_x, "n_y": ds.grid.n_y,
                "min": float(R.min()), "max": float(R.max()), "share_positive": float((R > 0).mean()),
                "share_zero": float((d2 >= cfg.gamma ** 2).mean()), "share_trunk": float(trunk.mean()),
                "trunk_min": float(R[trunk].min()), "trunk_max": float(R[trunk].max())},
               out / "fig5_reward.json")
    _reprodoc.write("fig5", out, Path(args.doc))
    print(f"wrote {out / 'fig5a_reward_map.png'}, {out / 'fig5b_reward_f.png'}, {out / 'fig5_reward.json'} "
          f"and the section 'fig5' of {args.doc}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
