"""Quantizers of the grid, headings and actions (reference conventions sections 1-2)."""

import numpy as np
import pytest

from mothfit.mdp import grid as G
from mothfit.mdp.grid import Grid


def test_constants():
    assert G.CELL_SIDE == 0.23
    assert G.ACTION_EDGES.shape == (20,)
    assert G.ACTION_EDGES[0] == pytest.approx(-0.6) and G.ACTION_EDGES[-1] == pytest.approx(0.6)
    assert G.ACTION_EDGES[9] == pytest.approx(-0.001) and G.ACTION_EDGES[10] == pytest.approx(0.001)
    assert np.all(np.diff(G.ACTION_EDGES) > 0)
    # log-spaced away from zero
    g = G.ACTION_EDGES[10:]
    assert np.allclose(np.diff(np.log(g)), np.log(600) / 9)
    assert G.ACTION_CENTRES[9] == 0.0
    assert np.allclose(G.ACTION_CENTRES, -G.ACTION_CENTRES[::-1])


def test_kernel_edges_nest_the_centres():
    e = G.KERNEL_ACTION_EDGES
    assert e.shape == (20,) and e[0] == -0.6 and e[-1] == 0.6
    assert np.all(e[:-1] < G.ACTION_CENTRES) and np.all(G.ACTION_CENTRES < e[1:])
    assert np.allclose(e, -e[::-1])


def test_action_edges_and_saturation():
    e = G.ACTION_EDGES
    # a value on a boundary belongs to the action above it
    assert np.array_equal(G.action_of_control(e[:-1]), np.arange(19))
    assert G.action_of_control(e[-1]) == 18
    assert G.action_of_control(np.nextafter(e[1], -np.inf)) == 0
    assert G.action_of_control(0.0) == 9
    assert G.action_of_control(-0.001) == 9 and G.action_of_control(np.nextafter(-0.001, -1)) == 8
    assert G.action_of_control(0.001) == 10
    # beyond +-0.6 the end actions
    assert np.array_equal(G.action_of_control([-5.0, -0.6000001, 0.6, 7.0]), [0, 0, 18, 18])
    assert np.array_equal(G.action_of_control(G.ACTION_CENTRES), np.arange(19))
    with pytest.raises(ValueError, match="NaN"):
        G.action_of_control([0.1, np.nan])


def test_heading_bins_and_wrap():
    deg = np.array([0.0, 2.4999, 2.5, -2.5, -2.5001, 357.4999, 357.5, 360.0, 715.0, -180.0, 180.0])
    k = G.heading_bin(np.deg2rad(deg))
    assert k.tolist() == [0, 0, 1, 0, 71, 71, 0, 0, 71, 36, 36]
    assert np.allclose(np.rad2deg(G.heading_centre(np.arange(72))), 5 * np.arange(72))
    # every bin centre maps to itself
    assert np.array_equal(G.heading_bin(G.heading_centre(np.arange(72))), np.arange(72))
    w = np.rad2deg(G.wrap_angle(np.deg2rad(np.array([-2.5, 357.5, -3.0, 720.0]))))
    assert np.allclose(w, [-2.5, -2.5, 357.0, 0.0])


def test_grid_from_extent_and_cells():
    g = Grid.from_extent(0.0, 2.3, -1.0, 0.0)
    assert g.shape == (10, 5)  # 2.3 / 0.23 = 10, 1 / 0.23 -> ceil 4.35 = 5
    assert g.width_x == pytest.approx(0.23) and g.width_y == pytest.approx(0.2)
    assert g.cell_x([0.0, 0.2299, 0.23, 2.3, -1.0, 99.0]).tolist() == [0, 0, 1, 9, 0, 9]
    assert g.cell_y([-1.0, 0.0, -0.79, -0.81]).tolist() == [0, 4, 1, 0]
    q = np.arange(10)
    assert np.array_equal(g.cell_x(g.centre_x(q)), q)
    with pytest.raises(ValueError, match="x_max > x_min"):
        Grid(1.0, 0.0, 0.0, 1.0, 1, 1)


def test_grid_from_points_ignores_nan():
    g = Grid.from_points([np.array([0.0, np.nan, 1.0])], [np.array([0.0, 5.0, np.nan])])
    assert (g.x_min, g.x_max, g.y_min, g.y_max) == (0.0, 1.0, 0.0, 5.0)


@pytest.mark.realdata
def test_real_grid(real_dataset):
    g = real_dataset.grid
    assert g.shape == (605, 599)
    assert g.x_min == pytest.approx(-77.225, abs=1e-3) and g.x_max == pytest.approx(61.720, abs=1e-3)
    assert g.y_min == pytest.approx(-81.246, abs=1e-3) and g.y_max == pytest.approx(56.454, abs=1e-3)
    assert g.width_x < 0.23 and g.width_y < 0.23
