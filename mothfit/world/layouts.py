"""Periodic artificial forests (paper, "Policy performance in new artificial forests").

An artificial forest tiles one elementary block with a single tree.  The agent lives in one
block with a periodic boundary; the trees of neighbouring blocks that are within sight (fog)
or within reach of the reward count for features and reward, so the forest frame returned
here holds the block's tree and its copies on the block lattice.

Two layouts (``reference-conventions.md`` section 10):

``"paper"`` (default)
    block of 4n x 3n square metres, tree of radius 0.0811 m (the experimental forest's mean)
    at (1, 1) m; the block is cut into ceil(side / 0.23) cells per axis.
``"code"``
    block of 3k x 4k cells of the experimental forest's cell widths (0.22966 x 0.22988 m),
    the tree at the centre of cell (0, 0).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ..core.errors import InputError
from ..mdp.grid import CELL_SIDE, FOG_SIM, Grid

__all__ = ["TREE_RADIUS", "EXPERIMENTAL_CELL", "DEFAULT_REACH", "ArtificialForest", "artificial_forest", "tile_trees",
           "block_density"]


#: Radius of the artificial trees (m): the mean radius of the experimental forest.
TREE_RADIUS: float = 0.0811


#: Cell widths (m) of the experimental forest's 605 x 599 grid, used by the code's layout.
EXPERIMENTAL_CELL: tuple[float, float] = (0.22966104302524534, 0.2298837936192728)


#: How far (m) copies of the tree are kept beyond the block: the fog distance plus the
#: reward's reach gamma * r = r / sin(pi / 72) (1.86 m for the default tree), rounded up.
DEFAULT_REACH: float = FOG_SIM + TREE_RADIUS / np.sin(np.pi / 72)


@dataclass(frozen=True)
class ArtificialForest:
    """One periodic artificial forest.

    Attributes
    ----------
    n : int
        Size parameter (n of the 4n x 3n block, or k of the 3k x 4k-cell block).
    layout : str
        ``"paper"`` or ``"code"``.
    grid : Grid
        The grid of one block, from (0, 0) to the block's far corner; the agent wraps around it.
    forest : DataFrame
        Columns x, y, r: the block's tree and its copies within ``reach`` of the block.
    tree : tuple of float
        (x, y, r) of the block's own tree.
    """

    n: int
    layout: str
    grid: Grid
    forest: pd.DataFrame = field(repr=False)
    tree: tuple[float, float, float]

    @property
    def block_size(self) -> tuple[float, float]:
        return (self.grid.x_max - self.grid.x_min, self.grid.y_max - self.grid.y_min)

    @property
    def density(self) -> float:
        """Trees per square metre."""
        w, h = self.block_size
        return 1.0 / (w * h)


def artificial_forest(
    n: int, layout: str = "paper", radius: float = TREE_RADIUS, reach: float = DEFAULT_REACH
) -> ArtificialForest:
    """Build the periodic artificial forest of size ``n``.

    Parameters
    ----------
    n : int
        n >= 1: the block is 4n x 3n m (``"paper"``) or 3n x 4n cells (``"code"``).
    layout : {"paper", "code"}
    radius : float
        Tree radius (m).
    reach : float
        Copies of the tree are kept out to this distance (m) beyond the block.

    Returns
    -------
    ArtificialForest
    """
    if not (isinstance(n, (int, np.integer)) and n >= 1):
        raise InputError(f"an artificial forest's n (paper:N, code:K, --n) must be an int >= 1. Got {n!r} instead.")
    if not (radius > 0 and np.isfinite(radius)):
        raise InputError(f"an artificial forest's tree radius must be a float > 0. Got {radius!r} instead.")
    if layout == "paper":
        w, h = 4.0 * n, 3.0 * n
        grid = Grid.from_extent(0.0, w, 0.0, h, CELL_SIDE)
        tx, ty = 1.0, 1.0
    elif layout == "code":
        cw, ch = EXPERIMENTAL_CELL
        w, h = 3 * n * cw, 4 * n * ch
        grid = Grid(0.0, w, 0.0, h, 3 * n, 4 * n)
        tx, ty = float(grid.centre_x(0)), float(grid.centre_y(0))
    else:
        raise InputError(f"--layout must be 'paper' or 'code'. Got {layout!r} instead.")
    forest = tile_trees(pd.DataFrame({"x": [tx], "y": [ty], "r": [float(radius)]}), w, h, reach)
    return ArtificialForest(int(n), layout, grid, forest, (tx, ty, float(radius)))


def tile_trees(trees: pd.DataFrame, width: float, height: float, reach: float) -> pd.DataFrame:
    """Copies of a block's trees on the periodic lattice, out to ``reach`` beyond the block.

    Parameters
    ----------
    trees : DataFrame
        Columns x, y, r: the trees of one block [0, width) x [0, height).
    width, height : float
        Block size (m): the lattice periods.
    reach : float
        Keep the copies whose centres lie within this distance (m) of the block's rectangle.

    Returns
    -------
    DataFrame
        Columns x, y, r; the block's own trees come first.
    """
    ax = int(np.ceil(reach / width)) + 1
    ay = int(np.ceil(reach / height)) + 1
    ii, jj = np.meshgrid(np.arange(-ax, ax + 1), np.arange(-ay, ay + 1), indexing="ij")
    shift = np.stack([ii.ravel(), jj.ravel()], axis=1)
    shift = shift[np.argsort((shift != 0).any(axis=1), kind="stable")]  # (0, 0) first
    tx = np.asarray(trees["x"], float)
    ty = np.asarray(trees["y"], float)
    tr = np.asarray(trees["r"], float)
    x = (tx[None, :] + width * shift[:, :1]).ravel()
    y = (ty[None, :] + height * shift[:, 1:]).ravel()
    r = np.broadcast_to(tr, (len(shift), tr.size)).ravel()
    near = (x > -reach) & (x < width + reach) & (y > -reach) & (y < height + reach)
    return pd.DataFrame({"x": x[near], "y": y[near], "r": r[near]}).reset_index(drop=True)


def block_density(n: int, layout: str = "paper") -> float:
    """Trees per square metre of the forest of size ``n`` (1/48 for the paper's n = 2)."""
    return artificial_forest(n, layout, reach=0.0).density
