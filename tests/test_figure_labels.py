"""The figures say what they show, in the data's coordinates and on the data's scale.

* ``stationary.png`` (:func:`mothfit.core.plotting.stationary_maps`): the axes span the grid
  in the data's coordinates (not centred on zero), the trees stand where the data puts them,
  and the colour scale's top is the largest probability drawn (a small forest's nearly
  uniform distribution is not drawn mostly dark on a scale running far above it);
* Fig 4 of ``python -m mothfit.path`` and of ``analysis/fig_regularization_path.py``: the
  title names the samples the path was fitted on, the legend the samples of the reported
  theta (the refit on all samples), Fig 3's legend the samples of each curve.
"""

from __future__ import annotations

import json
import shutil
import sys
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from design_stub import GeneratorDesign

import mothfit.fit.estimation as estimate_module
from mothfit.cli.evaluate import main as evaluate_main
from mothfit.core import plotting
from mothfit.data.dataset import DEFAULT_DATA_DIR, load_dataset
from mothfit.fit.design import load_design
from mothfit.fit.estimation import EstimateConfig, estimate
from mothfit.fit.synthetic import make_logit_problem
from mothfit.fit.theta import ThetaFile, save_theta
from mothfit.mdp.grid import Grid
from mothfit.world.builder import make_world

ROOT = Path(__file__).resolve().parents[1]
MOTH = (0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546)
#: A grid off centre, as the experimental forest's (x from -77 to 62 m).
GRID = Grid(-77.0, 62.0, -40.0, 55.0, 28, 19, cell_size=5.0)
TREES = pd.DataFrame({"x": [-70.0, 10.0, 55.0], "y": [-35.0, 5.0, 50.0], "r": [1.0, 1.0, 1.0]})


def _tree_centres(ax) -> np.ndarray:
    (trees,) = ax.collections
    return np.array([(lambda b: (b.min + b.max) / 2)(p.get_extents()) for p in trees.get_paths()])


def test_stationary_axes_are_the_data_coordinates_and_the_top_is_the_largest_probability():
    rng = np.random.default_rng(0)
    near_uniform = 1 + 0.2 * rng.random(GRID.shape)          # a small forest: max / min < 2
    near_uniform /= near_uniform.sum()
    spread = np.exp(-15 * rng.random(GRID.shape))              # several decades, above the floor
    spread /= spread.sum()
    fig = plotting.stationary_maps([near_uniform, spread], ["(a)", "(b)"], GRID, TREES)
    for ax in fig.axes[:2]:
        assert ax.get_xlim() == (GRID.x_min, GRID.x_max) and ax.get_ylim() == (GRID.y_min, GRID.y_max)
        (im,) = ax.images
        assert tuple(im.get_extent()) == (GRID.x_min, GRID.x_max, GRID.y_min, GRID.y_max)
        np.testing.assert_allclose(_tree_centres(ax), TREES[["x", "y"]].to_numpy(), atol=1e-6)
        assert "data's coordinates" in ax.get_xlabel()
        # one scale for both panels: up to the largest probability, down to the smallest positive one
        assert im.norm.vmax == max(near_uniform.max(), spread.max())
        assert im.norm.vmin == spread.min()
    plotting.pyplot().close(fig)
    # alone, the nearly uniform distribution spans one decade up to its largest value, not beyond
    fig = plotting.stationary_maps([near_uniform], ["(a)"], GRID, TREES)
    (im,) = fig.axes[0].images
    assert im.norm.vmax == near_uniform.max() and im.norm.vmin == pytest.approx(near_uniform.max() / 10)
    plotting.pyplot().close(fig)


def test_stationary_png_of_a_small_forest(tmp_path, monkeypatch):
    """``python -m mothfit.evaluate --forest paper:2``: the figure it saves, read before it is saved."""
    d, ds = load_design(DEFAULT_DATA_DIR), load_dataset(DEFAULT_DATA_DIR)
    theta = tmp_path / "moth.json"
    save_theta(ThetaFile(features=tuple(d.standardization.names), theta=MOTH, lam=0.0,
                         standardization=d.standardization.to_dict(), solver="test",
                         data={"dir": ds.data_dir, "fingerprint": ds.fingerprint}), theta)
    saved, save = [], plotting.save
    monkeypatch.setattr(plotting, "save", lambda fig, path, **kw: (saved.append(fig), save(fig, path, **kw))[1])
    out = tmp_path / "ev"
    assert evaluate_main(["--theta", str(theta), "--forest", "paper:2", "--out", str(out)]) == 0
    (fig,) = saved
    grid = make_world("paper:2", DEFAULT_DATA_DIR).grid
    ax = fig.axes[0]
    assert ax.get_xlim() == (grid.x_min, grid.x_max) and ax.get_ylim() == (grid.y_min, grid.y_max)
    with np.load(out / "stationary.npz") as st:
        assert ax.images[0].norm.vmax == st["pi_0"].max()
    assert (out / "stationary.png").stat().st_size > 0


def _texts(ax) -> str:
    return " ".join([ax.get_title(), *(t.get_text() for t in ax.get_legend().get_texts())])


@pytest.mark.parametrize("cv, path_on", [("split:0.8", "on the training split (400 of 500 samples)"),
                                         ("kfold:2", "on all 500 samples")])
def test_fig4_says_which_samples_the_path_and_the_reported_theta_were_fitted_on(monkeypatch, cv, path_on):
    p = make_logit_problem(500, np.array(MOTH), seed=2, groups=10)
    d = GeneratorDesign(p.F, p.y, ("OSD", "OSD(0)", "OSD(0.5)", "OF", "History", "Energy"), p.moth, p.trial)
    monkeypatch.setattr(estimate_module, "load_design", lambda data, features, grid=None: d)
    fit = estimate(EstimateConfig(lambdas=np.array([0.1, 0.01]), cv=cv, n_jobs=1, backend="threads", check="none"))
    fig3, fig4 = fit.figures()
    assert path_on in fig4.axes[0].get_title()
    assert "reported theta:\nrefit on all 500 samples" in _texts(fig4.axes[0])
    # the open circles are the reported theta at the chosen lambda
    (circles,) = fig4.axes[0].collections
    np.testing.assert_array_equal(circles.get_offsets()[:, 1], fit.final.theta)
    np.testing.assert_array_equal(circles.get_offsets()[:, 0], fit.cv.best_lambda)
    text3 = _texts(fig3.axes[0])
    assert (("training (400 samples)" in text3 and "validation (100 held-out samples)" in text3) if cv == "split:0.8"
            else ("training (mean over 2 folds)" in text3 and "held-out folds, 500 samples" in text3))
    for fig in (fig3, fig4):
        plotting.pyplot().close(fig)


def test_the_committed_fig4_is_drawn_with_its_samples_named(tmp_path):
    """``analysis/fig_regularization_path.py --redraw``: Figs 3-4 of the committed moth_fit.json."""
    sys.path.insert(0, str(ROOT / "analysis"))
    import fig_regularization_path as script

    committed = ROOT / "docs" / "figures" / "moth_fit.json"
    shutil.copy(committed, tmp_path / "moth_fit.json")
    fit = json.loads(committed.read_text())
    n = fit["data"]["n_samples"]
    n_train = int(round(0.8 * n)) if fit["cv"]["spec"] == "split:0.8" else None
    fig3, fig4 = script.redraw(tmp_path)
    title = f"Fig 4: Regularization path on the training split ({n_train:,} of {n:,} samples)"
    assert fig4.axes[0].get_title() == title
    assert f"reported theta:\nrefit on all {n:,} samples" in _texts(fig4.axes[0])
    assert (tmp_path / "fig4_theta.png").is_file() and (tmp_path / "fig3_nll.pdf").is_file()
