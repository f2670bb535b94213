"""The one-step reward of Eqs. (9)-(10) (conventions section 7)."""

import math

import numpy as np
import pandas as pd
import pytest

from mothfit.core.errors import InputError
from mothfit.mdp.grid import Grid
from mothfit.world.reward import PEAK, RewardConfig, reward_map, reward_polynomial


@pytest.mark.parametrize("f_zero", ["code", "paper"])
@pytest.mark.parametrize("alpha,beta", [(1.0, 1.0), (2.0, 1.0), (1.0, 0.5), (1.5, 2.0)])
def test_polynomial_meets_the_eight_conditions(f_zero, alpha, beta):
    cfg = RewardConfig(alpha=alpha, beta=beta, f_zero=f_zero)
    f = reward_polynomial(cfg)
    g = beta / math.sin(math.pi / 72)
    assert cfg.gamma == pytest.approx(g, rel=1e-15)
    a = alpha
    f0 = -1.0 if f_zero == "code" else -0.1
    values = {0.0: f0, a: 0.0, (a + g) / 2: PEAK, 0.95 * (g - a) + a: 0.5, g: 0.0}
    for s, v in values.items():
        assert abs(float(f(s, clip=False)) - v) < 1e-9, (s, v)
    for s in (0.0, (a + g) / 2, g):
        assert abs(float(f.derivative(s))) < 1e-9, s
    assert len(f.coef) == 8


def test_polynomial_signs_alpha_beta_one():
    """Paper: f <= 0 on [0, alpha], f >= 0 on [alpha, gamma], f = 0 past gamma."""
    f = reward_polynomial(RewardConfig())
    s = np.linspace(0, 1, 200)
    assert (f(s) <= 1e-12).all()
    s = np.linspace(1, RewardConfig().gamma, 500)
    assert (f(s) >= -1e-12).all()
    assert (f(np.array([23.0, 30.0, 100.0])) == 0).all()


def _one_tree(n=21, side=0.23, r=0.08):
    grid = Grid(0.0, n * side, 0.0, n * side, n, n)
    c = (n // 2 + 0.5) * side
    return grid, pd.DataFrame({"x": [c], "y": [c], "r": [r]})


def test_map_single_tree_matches_direct_formula():
    grid, forest = _one_tree()
    cfg = RewardConfig()
    f = reward_polynomial(cfg)
    R, raw = reward_map(forest, grid, cfg, return_raw=True)
    X, Y = np.meshgrid(grid.centre_x(np.arange(grid.n_x)), grid.centre_y(np.arange(grid.n_y)), indexing="ij")
    d = np.hypot(X - forest.x[0], Y - forest.y[0]) / forest.r[0]
    np.testing.assert_allclose(raw, f(d), atol=1e-12)
    expected = f(d) / np.abs(f(d)).max()
    expected[d < 1] = 0.1 * f(d[d < 1])
    np.testing.assert_allclose(R, expected, atol=1e-12)
    assert R.max() == pytest.approx(1.0)
    assert R.min() >= -0.1 - 1e-12
    # the tree's own cell (its centre) is inside the trunk: 0.1 f(0) = -0.1
    assert R[grid.n_x // 2, grid.n_y // 2] == pytest.approx(-0.1)


def test_paper_f_zero_gives_the_same_inside_range():
    grid, forest = _one_tree()
    R = reward_map(forest, grid, RewardConfig(f_zero="paper"))
    assert R[grid.n_x // 2, grid.n_y // 2] == pytest.approx(-0.1)
    assert R.max() == pytest.approx(1.0) and R.min() >= -0.1 - 1e-12


def test_periodic_equals_replicated_trees():
    """A periodic tile counts lattice images: the same as replicating the trees by hand."""
    n_x, n_y, side = 9, 7, 0.23
    grid = Grid(0.0, n_x * side, 0.0, n_y * side, n_x, n_y)
    base = pd.DataFrame({"x": [0.3, 1.2], "y": [0.4, 1.1], "r": [0.08, 0.06]})
    cfg = RewardConfig(periodic=True)
    R_per = reward_map(base, grid, cfg)
    reach = cfg.gamma * base.r.max()
    kx = int(np.ceil(reach / (n_x * side))) + 1
    ky = int(np.ceil(reach / (n_y * side))) + 1
    reps = [base.assign(x=base.x + i * n_x * side, y=base.y + j * n_y * side)
            for i in range(-kx, kx + 1) for j in range(-ky, ky + 1)]
    R_rep = reward_map(pd.concat(reps, ignore_index=True), grid, RewardConfig(periodic=False))
    np.testing.assert_allclose(R_per, R_rep, atol=1e-12)


def test_bad_config_and_forest_are_refused():
    with pytest.raises(InputError, match="alpha"):
        RewardConfig(alpha=-1)
    with pytest.raises(InputError, match="--f-zero"):
        RewardConfig(f_zero="matlab")
    grid, forest = _one_tree()
    with pytest.raises(InputError, match="radii"):
        reward_map(forest.assign(r=-1.0), grid)
    with pytest.raises(InputError, match="columns"):
        reward_map(pd.DataFrame({"x": [0.0]}), grid)


@pytest.mark.realdata
def test_experimental_forest_range(real_dataset):
    R = reward_map(real_dataset.forest, real_dataset.grid)
    assert R.shape == real_dataset.grid.shape
    assert R.max() == pytest.approx(1.0)
    assert -0.1 - 1e-12 <= R.min() < 0
