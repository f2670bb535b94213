"""The paper's figure conventions, and the figures the tools draw, in one family.

Every figure of the project, from a command-line tool or from ``analysis/``, is made with
these helpers, so that all of them share one look:

* one style (:data:`STYLE`): 9 pt text, 10 pt titles, no top and right spines, light grid,
  constrained layout (titles, suptitles and colour bars never overlap);
* one width per layout: :data:`WIDTH_ONE` for a single panel, :data:`WIDTH_TWO` for two;
* one colour per feature (:func:`feature_colour`) and per policy (:data:`POLICY_COLOURS`),
  the same in every figure;
* maps of the forest with the trees drawn as black circles: the reward on ``viridis`` over
  [-0.1, 1], in metres from the centre of the grid (as the paper's Fig 5); stationary
  distributions in the data's coordinates (the grid's extent, the trees where the data puts
  them) on a log ``magma`` scale whose top is the largest probability drawn;
* the chosen lambda as a dotted black line (Figs 3-4);
* every file written atomically (:func:`save`), png at :data:`DPI`, or any suffix given.

The figure functions take plain arrays and return the matplotlib figure; :func:`save`
writes it. matplotlib is imported on first use, with the non-interactive Agg backend.
"""

from __future__ import annotations

import os
from pathlib import Path
from typing import Sequence

import numpy as np

from .files import atomic_path

__all__ = [
    "STYLE", "WIDTH_ONE", "WIDTH_TWO", "DPI", "POLICY_COLOURS", "pyplot", "figure", "save",
    "feature_colour", "map_extent", "draw_trees", "nll_path", "coef_path", "reward_map",
    "stationary_maps", "feature_histograms", "features_by_action", "estimates", "traces", "ratio_panels",
]

#: matplotlib rc parameters shared by every figure.
STYLE: dict = {
    "font.size": 9, "axes.titlesize": 10, "axes.labelsize": 9, "legend.fontsize": 8,
    "xtick.labelsize": 8, "ytick.labelsize": 8, "axes.spines.top": False,
    "axes.spines.right": False, "axes.grid": True, "grid.color": "0.9", "grid.linewidth": 0.5,
    "lines.linewidth": 1.2, "lines.markersize": 3, "figure.dpi": 100, "savefig.bbox": "tight",
    "figure.constrained_layout.use": True,
}
#: Width (inches) of a one-panel and a two-panel figure.
WIDTH_ONE, WIDTH_TWO = 5.5, 11.0
#: Resolution of raster files.
DPI: int = 150
#: Colour of each policy compared in the paper's figures.
POLICY_COLOURS: dict = {"moth": "tab:blue", "refined": "tab:orange", "best": "tab:green",
                        "exact": "tab:red"}
#: Colour of each feature (the registry's order; unknown names cycle through the rest).
_FEATURE_ORDER = ("OSD", "OSD(0)", "OSD(0.1)", "OSD(0.5)", "OF", "History", "Energy",
                  "Energy(logistic)", "Energy(gauss)", "OF(Eq4)")
_PALETTE = ("0.45", "tab:purple", "tab:pink", "tab:brown", "tab:blue", "tab:red", "tab:green",
            "tab:olive", "tab:cyan", "tab:orange")
#: Reward colour range of Fig 5 (the normalized reward lies in [-0.1, 1]).
REWARD_RANGE = (-0.1, 1.0)
#: Trees are drawn at least this radius (m), so that thin trunks stay visible on a map.
MIN_TREE_RADIUS: float = 0.15


def pyplot():
    """matplotlib.pyplot with the Agg backend and :data:`STYLE` applied."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    plt.rcParams.update(STYLE)
    return plt


def figure(ncols: int = 1, nrows: int = 1, width: float | None = None, height: float | None = None,
           squeeze: bool = True, **kw):
    """A styled ``(fig, axes)``: width :data:`WIDTH_ONE` (one column) or :data:`WIDTH_TWO`."""
    plt = pyplot()
    w = width if width is not None else (WIDTH_ONE if ncols == 1 else WIDTH_TWO)
    h = height if height is not None else 0.72 * w / ncols * nrows + (0.4 if ncols > 1 else 0.0)
    return plt.subplots(nrows, ncols, figsize=(w, h), squeeze=squeeze, **kw)


def save(fig, path: str | os.PathLike, formats: Sequence[str] | None = None, dpi: int = DPI) -> list[Path]:
    """Write ``fig`` atomically and close it.

    ``path`` with a suffix is written in that format; with ``formats`` (e.g. ``("png",
    "pdf")``) ``path`` is a stem and one file per format is written. Returns the paths.
    """
    plt = pyplot()
    path = Path(path)
    targets = [path.with_suffix("." + f) for f in formats] if formats else [path]
    try:
        for target in targets:
            with atomic_path(target) as tmp:
                fig.savefig(tmp, dpi=dpi, format=target.suffix.lstrip(".") or "png")
    finally:
        plt.close(fig)
    return targets


def feature_colour(name: str) -> str:
    """The colour of a feature, the same in every figure."""
    if name in _FEATURE_ORDER:
        return _PALETTE[_FEATURE_ORDER.index(name)]
    return _PALETTE[sum(map(ord, name)) % len(_PALETTE)]


def map_extent(grid) -> tuple[tuple[float, float, float, float], tuple[float, float]]:
    """``imshow`` extent of a grid in metres from its centre, and that centre (x, y)."""
    cx, cy = (grid.x_min + grid.x_max) / 2, (grid.y_min + grid.y_max) / 2
    return (grid.x_min - cx, grid.x_max - cx, grid.y_min - cy, grid.y_max - cy), (cx, cy)


def draw_trees(ax, forest, centre=(0.0, 0.0), min_radius: float = MIN_TREE_RADIUS) -> None:
    """Trees (frame with x, y, r) as black circles, shifted by ``-centre``."""
    from matplotlib.collections import PatchCollection
    from matplotlib.patches import Circle

    circles = [Circle((x - centre[0], y - centre[1]), max(r, min_radius))
               for x, y, r in zip(forest["x"], forest["y"], forest["r"])]
    ax.add_collection(PatchCollection(circles, facecolor="none", edgecolor="k", lw=0.4))


def _map_axes(ax, extent) -> None:
    ax.set_xlim(extent[0], extent[1])
    ax.set_ylim(extent[2], extent[3])
    ax.set_xlabel("x (m)")
    ax.set_ylabel("y (m)")
    ax.grid(False)


# --------------------------------------------------------------------------- Figs 3-4
def nll_path(lambdas, train_nll, val_nll, best_lambda: float, title: str = "",
             labels: Sequence[str] = ("training", "validation")):
    """Paper Fig. 3: training and validation mean NLL against lambda (``labels``: which samples)."""
    fig, ax = figure()
    ax.semilogx(lambdas, train_nll, "o-", label=labels[0])
    ax.semilogx(lambdas, val_nll, "s-", label=labels[1])
    ax.axvline(best_lambda, ls=":", color="k", label=f"chosen lambda = {best_lambda:.3g}")
    ax.set_xlabel("lambda")
    ax.set_ylabel("mean negative log-likelihood")
    ax.set_title(title or "Sparse logistic regression")
    ax.legend()
    return fig


def coef_path(lambdas, coefs, names: Sequence[str], best_lambda: float, title: str = "",
              refit=None, refit_label: str = "refit"):
    """Paper Fig. 4: each theta_j (rows of ``coefs``) against lambda, the chosen lambda marked.

    ``refit`` (one theta, optional) is drawn as open circles at the chosen lambda, labelled
    ``refit_label`` (e.g. the reported theta, refitted on other samples than the path's); the
    legend then stands right of the axes, the figure wider by as much.
    """
    fig, ax = figure() if refit is None else figure(width=WIDTH_ONE + 2.0, height=0.72 * WIDTH_ONE)
    for j, name in enumerate(names):
        ax.semilogx(lambdas, coefs[j], "-", color=feature_colour(name), label=name)
    ax.axvline(best_lambda, ls=":", color="k")
    if refit is not None:
        refit = np.asarray(refit, dtype=float)
        ax.scatter(np.full(refit.size, best_lambda), refit, s=30, facecolors="none", edgecolors="k", zorder=3,
                   label=refit_label)
    ax.axhline(0, color="0.7", lw=0.5)
    ax.set_xlabel("lambda")
    ax.set_ylabel("theta")
    ax.set_title(title or "Regularization path")
    ax.legend(**({"loc": "upper left", "bbox_to_anchor": (1.01, 1.0)} if refit is not None else {}))
    return fig


# --------------------------------------------------------------------------- Figs 5-6
def reward_map(R: np.ndarray, grid, title: str = "one-step reward"):
    """Paper Fig. 5(a): the reward map R (n_x, n_y) over the forest."""
    extent, _ = map_extent(grid)
    fig, ax = figure(width=6.4, height=5.6)
    im = ax.imshow(np.asarray(R).T, origin="lower", extent=extent, cmap="viridis",
                   vmin=REWARD_RANGE[0], vmax=REWARD_RANGE[1], interpolation="nearest")
    fig.colorbar(im, ax=ax, label="one-step reward (normalized)")
    _map_axes(ax, extent)
    ax.set_title(title)
    return fig


#: Floor of the log colour scale of stationary distributions.
PI_FLOOR: float = 1e-12


def stationary_maps(pis: Sequence[np.ndarray], titles: Sequence[str], grid, forest, suptitle: str = ""):
    """Paper Fig. 6: stationary distributions (n_x, n_y) side by side on one log scale.

    The axes are the data's coordinates (metres; the grid's extent x_min..x_max, y_min..y_max;
    the trees where the data puts them). The colour scale runs up to the largest probability
    of all panels, and down to the smallest positive one (at least :data:`PI_FLOOR`, at most a
    tenth of the largest, so that a nearly uniform distribution still spans a decade).
    Returns the figure.
    """
    from matplotlib.colors import LogNorm

    extent = (grid.x_min, grid.x_max, grid.y_min, grid.y_max)
    pis = [np.asarray(p, dtype=float) for p in pis]
    positive = [p[p > 0] for p in pis if (p > 0).any()]
    hi = max(float(p.max()) for p in positive) if positive else 10 * PI_FLOOR
    lo = min(max(min(float(p.min()) for p in positive), PI_FLOOR) if positive else PI_FLOOR, hi / 10)
    n = len(pis)
    fig, axes = figure(ncols=n, width=6.0 * n, height=5.4, squeeze=False)
    im = None
    for ax, pi, title in zip(axes[0], pis, titles):
        im = ax.imshow(np.maximum(pi, lo).T, origin="lower", extent=extent, cmap="magma",
                       norm=LogNorm(vmin=lo, vmax=hi), interpolation="nearest")
        draw_trees(ax, forest)
        _map_axes(ax, extent)
        ax.set_xlabel("x (m, the data's coordinates)")
        ax.set_ylabel("y (m, the data's coordinates)")
        ax.set_title(title)
    fig.colorbar(im, ax=list(axes[0]), shrink=0.85,
                 label=f"stationary probability (log scale, {lo:.1e} to the largest, {hi:.2e})")
    if suptitle:
        fig.suptitle(suptitle)
    return fig


# --------------------------------------------------------------------------- feature audit
def _panel_grid(p: int):
    ncol = min(p, 4)
    nrow = int(np.ceil(p / ncol))
    fig, axes = figure(ncols=ncol, nrows=nrow, width=3.2 * ncol, height=2.6 * nrow, squeeze=False)
    for ax in list(axes.flat)[p:]:
        ax.set_visible(False)
    return fig, axes


def feature_histograms(raw: np.ndarray, names: Sequence[str], heavy_tailed: Sequence[str] = ("OF(Eq4)",)):
    """Histogram (log counts) of each raw feature over all (sample, action) pairs.

    Features named in ``heavy_tailed`` are shown over their central 98 %.
    """
    fig, axes = _panel_grid(len(names))
    for i, name in enumerate(names):
        ax = axes.flat[i]
        v = raw[..., i].ravel()
        v = v[np.isfinite(v)]
        if name in heavy_tailed and v.size:
            lo, hi = np.percentile(v, [1, 99])
            v = v[(v >= lo) & (v <= hi)]
        ax.hist(v, bins=50, color=feature_colour(name))
        ax.set_yscale("log")
        ax.set_title(name)
    fig.suptitle("Raw feature values over all (sample, action) pairs")
    return fig


def features_by_action(raw: np.ndarray, names: Sequence[str], median_of: Sequence[str] = ("OF(Eq4)",)):
    """Mean (median for ``median_of``) of each raw feature over samples, against the action."""
    fig, axes = _panel_grid(len(names))
    a = np.arange(raw.shape[1])
    for i, name in enumerate(names):
        ax = axes.flat[i]
        v = raw[..., i]
        stat, label = (np.nanmedian, "median") if name in median_of else (np.nanmean, "mean")
        ax.plot(a, stat(v, axis=0), ".-", color=feature_colour(name), label=f"{label} over samples")
        ax.set_title(name)
        ax.set_xticks([0, a.size // 2, a.size - 1])
        ax.set_xlabel("action")
    axes.flat[0].legend(fontsize=7)
    fig.suptitle(f"Feature over the {a.size} actions (0 = hardest negative turn)")
    return fig


# --------------------------------------------------------------------------- refinement
def estimates(traces: Sequence[np.ndarray], labels: Sequence[str], steps_per_point: int,
              reference: float | None = None, reference_label: str = "moth policy (exact)"):
    """Actor-critic average-reward estimates a_k against the step k, one line per run."""
    fig, ax = figure(width=6.4, height=4.0)
    for trace, label in zip(traces, labels):
        trace = np.asarray(trace)
        ax.plot(steps_per_point * np.arange(1, trace.size + 1), trace, lw=1, label=label)
    if reference is not None:
        ax.axhline(reference, color="k", ls="--", lw=1, label=reference_label)
    ax.set_xlabel("step k")
    ax.set_ylabel("average-reward estimate a_k")
    ax.set_title("Actor-critic: average-reward estimate of the top runs")
    ax.legend(fontsize=7, ncol=2)
    return fig


def traces(values: Sequence[np.ndarray], labels: Sequence[str], reference: float | None = None,
           reference_label: str = "moth policy (exact)", xlabel: str = "L-BFGS-B iteration",
           ylabel: str = "exact average reward J (Eq. 11)", title: str = "Exact optimizer: J of each start"):
    """Values against their index (0 = the start), one line per trace: J over the iterations."""
    fig, ax = figure(width=6.4, height=4.0)
    for trace, label in zip(values, labels):
        trace = np.asarray(trace)
        ax.plot(np.arange(trace.size), trace, ".-", lw=1, label=label)
    if reference is not None:
        ax.axhline(reference, color="k", ls="--", lw=1, label=reference_label)
    ax.set_xlabel(xlabel)
    ax.set_ylabel(ylabel)
    ax.set_title(title)
    ax.legend(fontsize=7)
    return fig


# --------------------------------------------------------------------------- Figs 8-9
def ratio_panels(panels: Sequence[dict], suptitle: str = ""):
    """Panels of reward ratios against a forest or reward parameter (Figs 8-9).

    Each panel is a dict with ``x`` (values), ``series`` (label -> y values), ``xlabel``,
    ``title`` and optionally ``ylabel`` and ``xticks``; a grey line marks the ratio 1.
    """
    fig, axes = figure(ncols=len(panels), squeeze=False)
    for ax, panel in zip(axes[0], panels):
        for label, y in panel["series"].items():
            ax.plot(panel["x"], y, "o-", label=label)
        ax.axhline(1.0, color="0.5", lw=0.8)
        ax.set_xlabel(panel["xlabel"])
        ax.set_title(panel["title"])
        if "ylabel" in panel:
            ax.set_ylabel(panel["ylabel"])
        if "xticks" in panel:
            ax.set_xticks(panel["xticks"])
        if len(panel["series"]) > 1:
            ax.legend()
    if suptitle:
        fig.suptitle(suptitle)
    return fig
