"""Small periodic test forests shared by the evaluation and actor-critic tests.

``periodic_forest(nx, ny)`` with its defaults (0.23 m cells, the tree's reward reach of
1.8 m wider than the tile) gives a reward of 0.4-1 in nearly every cell: every policy scores
alike there.  :func:`varied_forest` uses 1 m cells, so the tile is wider than the tree's
reward ring: the reward runs from 0 (half the cells) to 1, and a policy that steers by the
optic flow toward the tree (:data:`TOWARD`) or away from it (:data:`AWAY`) scores clearly
differently from the moth policy (the spreads are measured in the tests that use them).
"""

import numpy as np
import pandas as pd

from mothfit.features import DEFAULT_FEATURES, Standardization
from mothfit.mdp.grid import Grid
from mothfit.world.layouts import tile_trees

#: The paper's Table 1 moth weights, on the test standardization STD.
MOTH = np.array([0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546])
STD = Standardization(DEFAULT_FEATURES, (0.5, 0.5, 0.5, 0.9, 4.5, 0.5), (1.0, 1.0, 1.0, 0.5, 3.5, 0.3))
#: Steering by optic flow only: toward the high optic flow of a near tree, or away from it.
TOWARD = np.array([0.0, 0.0, 0.0, 2.0, 0.0, 0.0])
AWAY = -TOWARD
#: The tree of :func:`varied_forest` (x, y, r in m).
VARIED_TREE = (1.3, 1.2, 0.08)


def periodic_forest(nx, ny, tree=(0.4, 0.3, 0.08), reach=8.6, side=0.23):
    """One tile of nx x ny cells of a periodic forest with one tree, its copies within reach."""
    grid = Grid(0.0, nx * side, 0.0, ny * side, nx, ny)
    base = pd.DataFrame({"x": [tree[0]], "y": [tree[1]], "r": [tree[2]]})
    return grid, tile_trees(base, nx * side, ny * side, reach), base


def varied_forest(nx, ny):
    """A tile of nx x ny cells of 1 m with one tree (:data:`VARIED_TREE`): reward 0 to 1."""
    return periodic_forest(nx, ny, VARIED_TREE, side=1.0)


def small_case():
    """The exact optimizer's test problem: the 7 x 5 periodic forest with a 3 cm tree (reward 0
    to 0.93), its policy features over the evaluation headings, its reward map and a symmetric
    set of action frequencies (seeded): ``(pf, reward, weights)``."""
    from mothfit.features import state_space_table
    from mothfit.policy.compiled import PolicyFeatures
    from mothfit.world.builder import eval_headings
    from mothfit.world.reward import RewardConfig, reward_map

    grid, trees, _ = periodic_forest(7, 5, (0.4, 0.3, 0.03))
    table = state_space_table(trees, grid, fog=6.6, headings=eval_headings())
    w = np.random.default_rng(0).dirichlet(np.ones(19))
    return PolicyFeatures.compile(table, DEFAULT_FEATURES, STD), reward_map(trees, grid, RewardConfig()), (w + w[::-1]) / 2
