"""Paper Fig. 5: (a) the one-step reward over the experimental forest, (b) f for alpha = beta = 1.

Usage: ``python analysis/fig_reward.py [--data DIR] [--out docs/figures]``.  Writes
``fig5a_reward_map.png`` and ``fig5b_reward_f.png``.  The map is centred (axes in metres from
the middle of the grid) as in the paper; the colour is the normalized reward in [-0.1, 1].
"""

from __future__ import annotations

import argparse
from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from mothfit._io import save_figure  # noqa: E402
from mothfit.data import load_dataset, real_data_dir  # noqa: E402
from mothfit.reward import RewardConfig, reward_map, reward_polynomial  # noqa: E402

ROOT = Path(__file__).resolve().parent.parent


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=str(real_data_dir()))
    ap.add_argument("--out", default=str(ROOT / "docs" / "figures"))
    args = ap.parse_args(argv)
    out = Path(args.out)
    ds = load_dataset(args.data)
    cfg = RewardConfig()
    R = reward_map(ds.forest, ds.grid, cfg)
    g = ds.grid
    cx, cy = (g.x_min + g.x_max) / 2, (g.y_min + g.y_max) / 2
    extent = (g.x_min - cx, g.x_max - cx, g.y_min - cy, g.y_max - cy)

    fig, ax = plt.subplots(figsize=(6.4, 5.6))
    im = ax.imshow(R.T, origin="lower", extent=extent, cmap="viridis", vmin=-0.1, vmax=1.0,
                   interpolation="nearest")
    fig.colorbar(im, ax=ax, label="one-step reward (normalized)")
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.set_title("Fig 5(a): one-step reward, experimental forest")
    fig.tight_layout()
    save_figure(fig, out / "fig5a_reward_map.png", dpi=150)

    f = reward_polynomial(cfg)
    s = np.linspace(0, cfg.gamma * 1.05, 1000)
    fig, ax = plt.subplots(figsize=(5.6, 3.8))
    ax.plot(s, f(s), color="k")
    ax.plot(s, reward_polynomial(RewardConfig(f_zero="paper"))(s), color="tab:red", ls="--",
            lw=1, label="paper's f(0) = -0.1")
    ax.lines[0].set_label("code's f(0) = -1 (default)")
    ax.axhline(0, color="0.6", lw=0.5)
    for lab, x in (("alpha", cfg.alpha), ("(alpha+gamma)/2", (cfg.alpha + cfg.gamma) / 2), ("gamma", cfg.gamma)):
        ax.axvline(x, color="0.8", lw=0.5)
    ax.set_xlabel("distance / tree radius")
    ax.set_ylabel("f(s)")
    ax.set_title("Fig 5(b): f, alpha = beta = 1, P = 43.5", fontsize=10)
    ax.legend(loc="upper left", fontsize=8)
    fig.tight_layout()
    save_figure(fig, out / "fig5b_reward_f.png", dpi=150)
    print(f"wrote {out / 'fig5a_reward_map.png'} and {out / 'fig5b_reward_f.png'}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
