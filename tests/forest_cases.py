"""Small periodic test forests shared by the evaluation and actor-critic tests."""

import numpy as np
import pandas as pd

from mothfit.features import DEFAULT_FEATURES, Standardization
from mothfit.forests import tile_trees
from mothfit.grid import Grid

#: The paper's Table 1 moth weights, on the test standardization STD.
MOTH = np.array([0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546])
STD = Standardization(DEFAULT_FEATURES, (0.5, 0.5, 0.5, 0.9, 4.5, 0.5), (1.0, 1.0, 1.0, 0.5, 3.5, 0.3))


def periodic_forest(nx, ny, tree=(0.4, 0.3, 0.08), reach=8.6):
    """One tile of nx x ny cells of a periodic forest with one tree, its copies within reach."""
    side = 0.23
    grid = Grid(0.0, nx * side, 0.0, ny * side, nx, ny)
    base = pd.DataFrame({"x": [tree[0]], "y": [tree[1]], "r": [tree[2]]})
    return grid, tile_trees(base, nx * side, ny * side, reach), base
