"""Visibility geometry: hand-worked cases, the view, the window sums, mirror symmetry."""

from __future__ import annotations

import math

import feature_oracle as oracle
import numpy as np
import pandas as pd
import pytest

from mothfit.core.errors import InputError
from mothfit.features import state_features, states_features
from mothfit.features import visibility as vis
from mothfit.features import visibility_kernels as vk
from mothfit.mdp.grid import Grid

# one cell centred on the origin; the neighbours' centres lie off the grid at +-0.2 m
ONE_CELL = Grid(-0.1, 0.1, -0.1, 0.1, 1, 1)
H = vis.OSD_HALF_EDGES  # h_0 .. h_9; segment 9 + i is [h_{i-1}, h_i], segment 9 is [-h_0, h_0]


def forest(*trees) -> pd.DataFrame:
    return pd.DataFrame(list(trees), columns=["x", "y", "r"], dtype=float)


def osd(trees: pd.DataFrame, heading: int = 0, fog: float = 6.6, name: str = "OSD") -> np.ndarray:
    return state_features(trees, ONE_CELL, 0, 0, heading, 9, fog, [name])[:, 0]


def paper_osd(trees: pd.DataFrame, heading: int = 0, fog: float = 6.6) -> np.ndarray:
    return osd(trees, heading, fog, "OSD[paper]")


SEG = (math.pi / 2) / 19  # width of the paper's equal segments


def test_edges_and_widths():
    assert vis.OSD_EDGES.shape == (20,)
    assert vis.OSD_EDGES[0] == pytest.approx(-math.pi / 2) and vis.OSD_EDGES[-1] == pytest.approx(math.pi / 2)
    np.testing.assert_allclose(vis.OSD_EDGES[9:11], [-0.001, 0.001])
    np.testing.assert_array_equal(vis.OSD_EDGES, -vis.OSD_EDGES[::-1])
    assert vis.RESOLUTION_ANGLE == pytest.approx(math.radians(0.25))


def test_paper_edges():
    E = vis.PAPER_OSD_EDGES
    assert E.shape == (20,) and vis.PAPER_M == 9 and vis.PAPER_FOV == pytest.approx(math.pi / 2)
    assert E[0] == pytest.approx(-math.pi / 4) and E[-1] == pytest.approx(math.pi / 4)
    np.testing.assert_allclose(vis.PAPER_OSD_WIDTHS, SEG, rtol=1e-12)
    np.testing.assert_allclose(E, -E[::-1], atol=1e-15)


def test_paper_one_tree_straight_ahead_covers_the_middle_segments_symmetrically():
    half = math.asin(0.3 / 2.0)  # 0.1506 rad: segments 8-10 fully, 7 and 11 in part
    v = paper_osd(forest((2.0, 0.0, 0.3)))
    expect = np.zeros(19)
    expect[8:11] = 1.0
    expect[7] = expect[11] = (half - 1.5 * SEG) / SEG
    np.testing.assert_allclose(v, expect, atol=1e-12)
    np.testing.assert_allclose(v, v[::-1], atol=1e-12)  # symmetric up to the angles' rounding
    # a small tree straight ahead lies inside the middle segment only
    v = paper_osd(forest((5.0, 0.0, 0.1)))
    expect = np.zeros(19)
    expect[9] = 2 * math.asin(0.1 / 5.0) / SEG
    np.testing.assert_allclose(v, expect, atol=1e-12)
    assert state_features(forest((5.0, 0.0, 0.1)), ONE_CELL, 0, 0, 0, 9, 6.6, ["OSD[paper](0)"])[:, 0].sum() == 1


def test_tree_at_60_degrees_is_outside_the_papers_field_of_view_only():
    b = math.radians(60.0)
    d, r = 3.0, 0.1
    half = math.asin(r / d)
    for sign, seg in ((1, 18), (-1, 0)):
        t = forest((d * math.cos(b), sign * d * math.sin(b), r))
        assert not paper_osd(t).any()
        v = osd(t)  # inside the code's pi-wide field of view: its outermost segment
        expect = np.zeros(19)
        expect[seg] = 2 * half / (math.pi / 2 - H[8])
        np.testing.assert_allclose(v, expect, atol=1e-12)
    # on the paper's field-of-view edge (bearing pi/4) half of the tree is in segment 18
    t = forest((d * math.cos(math.pi / 4), d * math.sin(math.pi / 4), r))
    expect = np.zeros(19)
    expect[18] = half / SEG
    np.testing.assert_allclose(paper_osd(t), expect, atol=1e-12)
    # heading north (bin 18): the tree at 60 degrees is 30 degrees to the right, seen
    v = paper_osd(forest((d * math.cos(b), d * math.sin(b), r)), heading=18)
    assert v.sum() > 0 and not v[9:].any()


def test_one_tree_straight_ahead():
    half = math.asin(0.1 / 5.0)  # 0.0200 rad: covers |a| <= h_3 fully, [h_3, h_4] in part
    v = osd(forest((5.0, 0.0, 0.1)))
    expect = np.zeros(19)
    expect[6:13] = 1.0
    expect[13] = expect[5] = (half - H[3]) / (H[4] - H[3])
    np.testing.assert_allclose(v, expect, atol=1e-12)
    # the same tree seen from heading north sits at -90 degrees: half of segment 0
    v_n = osd(forest((5.0, 0.0, 0.1)), heading=18)
    expect_n = np.zeros(19)
    expect_n[0] = half / (math.pi / 2 - H[8])
    np.testing.assert_allclose(v_n, expect_n, atol=1e-12)


def test_tree_behind_is_not_seen():
    assert not osd(forest((-5.0, 0.0, 0.1))).any()
    assert not osd(forest((-3.0, 0.3, 0.1))).any()


def test_angular_resolution_limit():
    limit = 0.1 / math.sin(math.radians(0.25))  # 22.918 m
    assert not osd(forest((limit * (1 + 1e-9), 0.0, 0.1)), fog=30.0).any()
    d = limit * (1 - 1e-6)
    v = osd(forest((d, 0.0, 0.1)), fog=30.0)
    half = math.asin(0.1 / d)  # just over 0.25 degrees = 0.00436 rad
    expect = np.zeros(19)
    expect[8:11] = 1.0
    expect[11] = expect[7] = (half - H[1]) / (H[2] - H[1])
    np.testing.assert_allclose(v, expect, atol=1e-12)


def test_tree_straddling_a_segment_edge():
    half = 0.006
    d = 5.0
    b = H[3]  # bearing on the edge between segments 12 and 13
    v = osd(forest((d * math.cos(b), d * math.sin(b), d * math.sin(half))))
    expect = np.zeros(19)
    expect[12] = half / (H[3] - H[2])
    expect[13] = half / (H[4] - H[3])
    np.testing.assert_allclose(v, expect, atol=1e-12)


def test_field_of_view_cuts_a_tree_at_its_edge():
    half = math.asin(0.1 / 5.0)
    v = osd(forest((0.0, 5.0, 0.1)))  # bearing +90 degrees: half of it is in the view
    expect = np.zeros(19)
    expect[18] = half / (math.pi / 2 - H[8])
    np.testing.assert_allclose(v, expect, atol=1e-12)


def test_fog_cuts_a_tree_off():
    trees = forest((5.0, 0.0, 0.1))
    assert not osd(trees, fog=5.0).any()  # d < F is strict
    assert not osd(trees, fog=4.9).any()
    assert osd(trees, fog=5.0 + 1e-9)[9] == 1.0


def test_standing_inside_a_tree_is_fully_covered():
    trees = forest((0.05, 0.0, 0.1), (3.0, 0.0, 0.05))
    F = state_features(trees, ONE_CELL, 0, 0, 0, 9, 6.6, ["OSD", "OSD(0)", "OSD(0.1)", "OSD(0.5)", "OSD[paper]",
                                                           "OSD[paper](0)", "OSD[paper](0.1)", "OSD[paper](0.5)"])
    np.testing.assert_array_equal(F, 1.0)
    v = vis.visibility(trees, [0.0], [0.0], 6.6)
    assert v.inside[0] and v.arcs[0].shape == (0, 2)
    np.testing.assert_array_equal(v.view([0]), 1.0)
    # on the rim counts as inside (d <= r); a tree beyond the fog does not
    assert vis.visibility(forest((0.1, 0.0, 0.1)), [0.0], [0.0], 6.6).inside[0]
    assert not vis.visibility(forest((0.05, 0.0, 0.1)), [0.0], [0.0], 0.04).inside[0]


def test_view_of_straight_ahead_tree():
    half = math.asin(0.1 / 5.0)
    v = vis.visibility(forest((5.0, 0.0, 0.1)), [0.0], [0.0], 6.6).view([0])[0]
    expect = np.zeros(36)
    expect[17] = expect[18] = half / math.radians(5.0)
    np.testing.assert_allclose(v, expect, atol=1e-12)
    np.testing.assert_allclose(v, oracle.view(np.array([[5.0, 0.0, 0.1]]), 0.0, 0.0, 0, 6.6), atol=1e-12)


def test_no_tree_in_sight_gives_zero_view_and_zero_flow():
    trees = forest((50.0, 50.0, 0.1))
    assert not vis.visibility(trees, [0.0], [0.0], 6.6).circle.any()
    F = state_features(trees, ONE_CELL, 0, 0, 7, 9, 6.6, ["OSD", "OF"])
    assert not F.any()
    # a tree only the east neighbour sees makes the flow positive for the eastward actions
    near = forest((6.65, 0.0, 0.1))
    of = state_features(near, ONE_CELL, 0, 0, 0, 9, 6.6, ["OSD", "OF"])
    assert not of[:, 0].any() and of[:, 1].max() > 0


def test_wrapping_intervals_across_zero_angle():
    # a tree straddling the absolute angle 0 splits into two arcs on [0, 2 pi)
    v = vis.visibility(forest((5.0, 0.0, 0.5)), [0.0], [0.0], 6.6)
    assert v.arcs[0].shape == (2, 2)
    assert v.arcs[0][0, 0] == 0.0 and v.arcs[0][-1, 1] == pytest.approx(2 * math.pi)
    np.testing.assert_allclose(v.view([0])[0], oracle.view(np.array([[5.0, 0.0, 0.5]]), 0, 0, 0, 6.6),
                               atol=1e-12)


def test_window_sums_equal_direct_sums():
    rng = np.random.default_rng(3)
    c, cn = rng.random(72), rng.random(72)
    c[10:30] = 0.0
    cn[5:40] = 0.0
    out = np.empty(72)
    scratch = [np.empty(72) for _ in range(3)]
    for s in (0, 1, 17, 35, 36, 71):
        vk._window_sq(cn, c, s, out, *scratch)
        for k in range(72):
            m = (k - 18 + np.arange(36)) % 72
            assert out[k] == pytest.approx(np.sum((cn[(m + s) % 72] - c[m]) ** 2), rel=1e-13, abs=0)
    vk._window_sq(c, c, 0, out, *scratch)
    assert not out.any()  # identical views: exactly zero, no cancellation


def test_mirror_symmetry():
    """A forest mirrored about the heading line gives the mirrored OSD; OF up to the
    kernel's sub-sampling asymmetry."""
    rng = np.random.default_rng(11)
    grid = Grid(-2.3, 2.3, -2.3, 2.3, 20, 20)
    for heading, axis in ((0, "y"), (18, "x")):
        for _ in range(5):
            n = 40
            t = pd.DataFrame({"x": rng.uniform(-7, 7, n), "y": rng.uniform(-7, 7, n), "r": rng.uniform(0.04, 0.3, n)})
            # the state sits at cell (9, 9)'s centre; mirror about the line through it
            px, py = float(grid.centre_x(9)), float(grid.centre_y(9))
            m = t.copy()
            if axis == "y":
                m["y"] = 2 * py - t["y"]
            else:
                m["x"] = 2 * px - t["x"]
            a = state_features(t, grid, 9, 9, heading, 9, 6.6, ["OSD", "OF", "OSD[paper]"])
            b = state_features(m, grid, 9, 9, heading, 9, 6.6, ["OSD", "OF", "OSD[paper]"])
            np.testing.assert_allclose(a[:, 0], b[::-1, 0], atol=1e-12)
            np.testing.assert_allclose(a[:, 2], b[::-1, 2], atol=1e-12)
            np.testing.assert_allclose(a[:, 1], b[::-1, 1], atol=0.02 * max(1.0, a[:, 1].max()))


def test_tree_index_validation():
    with pytest.raises(InputError, match="lacks columns"):
        vis.TreeIndex.from_forest(pd.DataFrame({"x": [0.0], "y": [0.0]}))
    with pytest.raises(InputError, match="r must be > 0"):
        vis.TreeIndex.from_forest(forest((0.0, 0.0, 0.0)))
    with pytest.raises(InputError, match="non-finite"):
        vis.TreeIndex.from_forest(forest((np.nan, 0.0, 0.1)))
    # an empty forest sees nothing
    empty = pd.DataFrame({"x": [], "y": [], "r": []}, dtype=float)
    assert not states_features(empty, ONE_CELL, [0], [0], [3], [1], 6.6, ["OSD", "OF"]).any()
