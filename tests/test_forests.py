"""Periodic artificial forests (section 10)."""

import numpy as np
import pytest

from mothfit._io import InputError
from mothfit.forests import artificial_forest, block_density
from mothfit.grid import FOG_SIM


@pytest.mark.parametrize("n", [2, 4, 20])
def test_paper_layout_block_and_copies(n):
    af = artificial_forest(n)
    assert af.block_size == (4.0 * n, 3.0 * n)
    assert af.grid.width_x <= 0.23 and af.grid.width_y <= 0.23
    f = af.forest
    # the lattice of copies is exactly the block's tree shifted by whole blocks
    kx = (f["x"] - 1.0) / (4.0 * n)
    ky = (f["y"] - 1.0) / (3.0 * n)
    assert np.allclose(kx, np.round(kx)) and np.allclose(ky, np.round(ky))
    assert len(f.drop_duplicates()) == len(f)
    # every point of the block sees every tree copy within the fog distance
    gx, gy = np.meshgrid(af.grid.centre_x(np.arange(af.grid.n_x)), af.grid.centre_y(np.arange(af.grid.n_y)))
    for px, py in [(gx.min(), gy.min()), (gx.max(), gy.max()), (gx.min(), gy.max())]:
        ii, jj = np.meshgrid(np.arange(-10, 11), np.arange(-10, 11))
        lx, ly = 1.0 + 4.0 * n * ii.ravel(), 1.0 + 3.0 * n * jj.ravel()
        need = np.hypot(lx - px, ly - py) < FOG_SIM + 2.0
        have = set(zip(np.round(f["x"], 9), np.round(f["y"], 9)))
        assert all((round(a, 9), round(b, 9)) in have for a, b in zip(lx[need], ly[need]))


def test_densities_of_figure_8():
    assert block_density(2) == pytest.approx(1 / 48)
    assert block_density(6) == pytest.approx(1 / 432)


def test_code_layout():
    af = artificial_forest(3, layout="code")
    assert af.grid.shape == (9, 12)
    assert af.tree[0] == pytest.approx(af.grid.width_x / 2) and af.tree[1] == pytest.approx(af.grid.width_y / 2)


def test_bad_parameters():
    with pytest.raises(InputError, match="'n' parameter of artificial_forest must be an int >= 1. Got 0"):
        artificial_forest(0)
    with pytest.raises(InputError, match="'layout'"):
        artificial_forest(2, layout="hex")
    with pytest.raises(InputError, match="'radius'"):
        artificial_forest(2, radius=-1.0)


def test_compare_in_forest_evaluates_and_refines():
    from forest_cases import MOTH, STD

    from mothfit.evaluate import evaluate_policy
    from mothfit.features import DEFAULT_FEATURES, state_space_table
    from mothfit.forests import compare_in_forest
    from mothfit.policy_features import PolicyFeatures
    from mothfit.reward import reward_map

    af = artificial_forest(1)
    w = np.full(19, 1 / 19)
    other = MOTH * np.array([1, 1, -1, 1, 0.5, 1])
    c = compare_in_forest(af, {"moth": MOTH, "other": other}, DEFAULT_FEATURES, STD, w,
                          best_of=(8, 2000, 3), seed=1, n_jobs=1)
    pf = PolicyFeatures.compile(state_space_table(af.forest, af.grid), list(DEFAULT_FEATURES), STD)
    direct = evaluate_policy(pf, MOTH, reward_map(af.forest, af.grid), w)
    assert c.exact["moth"] == pytest.approx(direct.exact, rel=1e-12)
    assert c.damped["moth"] == pytest.approx(direct.damped, rel=1e-12)
    assert set(c.exact) == {"moth", "other", "best"}
    assert c.exact["best"] >= c.exact["moth"]  # the start policy is always a candidate
    assert c.best_theta.shape == MOTH.shape
