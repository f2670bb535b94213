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

import warnings
from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ._io import InputError
from .grid import CELL_SIDE, FOG_SIM, Grid

__all__ = ["TREE_RADIUS", "EXPERIMENTAL_CELL", "ArtificialForest", "artificial_forest", "tile_trees", "block_density",
           "ForestComparison", "SearchResult", "forest_features", "search_best", "compare_in_forest"]

#: Radius of the artificial trees (m): the mean radius of the experimental forest.
TREE_RADIUS: float = 0.0811
#: Cell widths (m) of the experimental forest's 605 x 599 grid, used by the code's layout.
EXPERIMENTAL_CELL: tuple[float, float] = (0.22966104302524534, 0.2298837936192728)
#: How far (m) copies of the tree are kept beyond the block: the fog distance plus the
#: reward's reach gamma * r = r / sin(pi / 72) (1.86 m for the default tree), rounded up.
_DEFAULT_REACH: float = FOG_SIM + TREE_RADIUS / np.sin(np.pi / 72)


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
    n: int, layout: str = "paper", radius: float = TREE_RADIUS, reach: float = _DEFAULT_REACH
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
        raise InputError(f"The 'n' parameter of artificial_forest must be an int >= 1. Got {n!r} instead.")
    if not (radius > 0 and np.isfinite(radius)):
        raise InputError(f"The 'radius' parameter of artificial_forest must be a float > 0. Got {radius!r} instead.")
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
        raise InputError(f"The 'layout' parameter of artificial_forest must be 'paper' or 'code'. Got {layout!r} instead.")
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


@dataclass(frozen=True)
class ForestComparison:
    """Policies evaluated in one artificial forest.

    Attributes
    ----------
    forest : ArtificialForest
    exact, damped : dict of str to float
        Expected average reward (Eq. 3 on the reduced chain of Eq. 11) of each named policy:
        with the exact stationary distribution, and after the published damped iteration
        started from the uniform distribution (section 9).
    best_theta : ndarray or None
        The best policy found by actor-critic runs in this forest (when asked for): the top
        run with the highest exact reward, or the start policy if none reaches it.
    n_runs, n_diverged : int
        Actor-critic runs made, and those of them that diverged (non-finite estimate or
        theta; excluded, with a RuntimeWarning); 0 when no runs were asked for.
    """

    forest: ArtificialForest
    exact: dict
    damped: dict
    best_theta: np.ndarray | None = field(default=None, repr=False)
    n_runs: int = 0
    n_diverged: int = 0


def forest_features(af: ArtificialForest, names, standardization, reward_config=None, headings=None):
    """The compiled features (fog 6.6, all 72 headings unless ``headings``) and reward map of a forest.

    Returns
    -------
    (PolicyFeatures, ndarray of shape (n_x, n_y))
    """
    from .features import state_space_table
    from .policy_features import PolicyFeatures
    from .reward import RewardConfig, reward_map

    reward_config = RewardConfig() if reward_config is None else reward_config
    table = state_space_table(af.forest, af.grid, fog=FOG_SIM, headings=headings)
    return PolicyFeatures.compile(table, list(names), standardization), reward_map(af.forest, af.grid, reward_config)


@dataclass(frozen=True)
class SearchResult:
    """One actor-critic search for the best policy of a forest (``R_best`` of Fig. 8b).

    Attributes
    ----------
    seed : int
        Root seed of the runs.
    value : float
        Exact reward of ``theta``.
    theta : ndarray
        The run the protocol chose (``"paper"``: the top run with the highest exact reward, or
        the start policy if none reaches it; ``"code"``: the largest final estimate).
    from_runs : bool
        ``theta`` is a run's (False: the start policy was kept).
    n_runs, n_diverged : int
    variant, protocol : str
        The actor-critic variant of the runs and the protocol that chose among them.
    """

    seed: int
    value: float
    theta: np.ndarray = field(repr=False)
    from_runs: bool
    n_runs: int
    n_diverged: int
    variant: str = "natural"
    protocol: str = "paper"


def search_best(pf, reward: np.ndarray, weights, theta0, value0: float, best_of: tuple[int, int, int],
                seed: int = 0, n_jobs: int = -1, label: str = "", variant: str = "natural",
                protocol: str = "paper") -> SearchResult:
    """The actor-critic search for the best policy of one forest.

    ``best_of = (runs, steps, top)``: ``runs`` runs of ``steps`` steps of the ``variant``
    (``mothfit.actor_critic``; its estimate starts at the variant's default, ``value0`` for
    ``"natural"``, 0 for ``"published"``) from ``theta0`` (exact reward ``value0``), one
    chosen by the ``protocol`` (:func:`mothfit.protocols.select_runs`): ``"paper"`` (default)
    evaluates exactly the ``top`` runs by final estimate and keeps the best, the start policy
    a candidate too; ``"code"`` keeps the largest final estimate, no evaluation in the choice
    (its exact reward is then evaluated to report it). Runs that diverged (non-finite
    estimate or theta) are excluded and counted, with a RuntimeWarning; if all diverged, the
    start policy is kept.
    """
    from .actor_critic import ActorCriticConfig, run_many
    from .evaluate import evaluate_policy
    from .protocols import PROTOCOLS, diverged_runs, select_runs

    if protocol not in PROTOCOLS:
        raise InputError(f"The 'protocol' parameter must be one of {list(PROTOCOLS)}. Got {protocol!r} instead.")
    n_runs, steps, top = best_of
    theta0 = np.asarray(theta0, float)
    cfg = ActorCriticConfig(steps=steps, variant=variant)
    runs = run_many(pf, theta0, reward, value0, n_runs, cfg, seed=seed, n_jobs=n_jobs)
    bad = diverged_runs(runs)
    if bad:
        warnings.warn(f"compare_in_forest{label}: {len(bad)} of {len(runs)} actor-critic runs "
                      "diverged (non-finite theta); they are excluded", RuntimeWarning, stacklevel=3)
    tags = dict(variant=cfg.variant, protocol=protocol)
    if len(bad) == len(runs):
        return SearchResult(int(seed), float(value0), theta0.copy(), False, len(runs), len(bad), **tags)

    def exact(theta) -> float:
        return evaluate_policy(pf, theta, reward, weights, damped=False).exact

    sel = select_runs(runs, protocol, evaluate=exact, top=top)
    best_exact = sel.best_value if sel.protocol.evaluate else exact(sel.best.theta)
    # the paper protocol counts the start policy as a candidate: it never reports a worse "best"
    if best_exact >= value0 or not sel.protocol.evaluate:
        return SearchResult(int(seed), float(best_exact), np.asarray(sel.best.theta, float), True, len(runs),
                            len(bad), **tags)
    return SearchResult(int(seed), float(value0), theta0.copy(), False, len(runs), len(bad), **tags)


def compare_in_forest(af: ArtificialForest, thetas: dict, names, standardization, weights,
                      reward_config=None, best_of: tuple[int, int, int] | None = None,
                      seed: int = 0, n_jobs: int = -1, variant: str = "natural",
                      protocol: str = "paper") -> ForestComparison:
    """Evaluate named policies in an artificial forest, optionally refining the first one.

    Parameters
    ----------
    af : ArtificialForest
    thetas : dict of str to array_like
        The policies (same feature names and standardization), e.g. ``{"moth": ..., "AC": ...}``.
    names : sequence of str
        Feature names of theta (``theta.json``'s ``features``).
    standardization : Standardization
    weights : array_like of shape (19,)
        Previous-action distribution of Eq. (11) (``chain.action_frequencies``).
    reward_config : RewardConfig, optional
        The reward of Eqs. (9)-(10); alpha = beta = 1 by default.
    best_of : (runs, steps, top), optional
        Also run the actor-critic in this forest from the FIRST policy (the code: 400 runs of
        5000 steps), evaluate the ``top`` runs by final estimate exactly and report the best
        as policy ``"best"`` (``R_best`` of Fig. 8b); the start policy is a candidate too
        (:func:`search_best`). Runs that diverged are excluded and counted (a RuntimeWarning
        says how many).
    seed, n_jobs : int
        Seed and parallelism of the actor-critic runs.
    variant, protocol : str
        The actor-critic variant of the runs (``"natural"`` or ``"published"``) and how the
        best is chosen (``"paper"``: as above; ``"code"``: the largest final estimate, no
        evaluation in the choice, the start policy no candidate): :func:`search_best`.

    Returns
    -------
    ForestComparison
    """
    from .evaluate import evaluate_policy

    pf, R = forest_features(af, names, standardization, reward_config)
    exact, damped = {}, {}
    for key, th in thetas.items():
        ev = evaluate_policy(pf, np.asarray(th, float), R, weights)
        exact[key], damped[key] = ev.exact, ev.damped
    best, n_runs, n_bad = None, 0, 0
    if best_of is not None:
        first = next(iter(thetas))
        s = search_best(pf, R, weights, thetas[first], exact[first], best_of, seed, n_jobs, f" (n = {af.n})",
                        variant=variant, protocol=protocol)
        best, n_runs, n_bad = s.theta, s.n_runs, s.n_diverged
        if s.from_runs:
            ev = evaluate_policy(pf, best, R, weights)
            exact["best"], damped["best"] = ev.exact, ev.damped
        else:
            exact["best"], damped["best"] = exact[first], damped[first]
    return ForestComparison(af, exact, damped, best, int(n_runs), n_bad)


if __name__ == "__main__":  # python -m mothfit.forests: the command line lives in mothfit.cli.forests
    from mothfit.cli.forests import run

    raise SystemExit(run())
