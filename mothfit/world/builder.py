"""The world a policy is evaluated in: a forest, its grid, reward map and Eq. (11) weights.

A :class:`World` gathers what every evaluation of a policy needs besides theta: the trees
that features and reward see (for an artificial forest, the block's tree and its periodic
copies), the grid the agent lives on (periodic), the reward map of Eqs. (9)-(10), the
previous-action weights of Eq. (11) (the symmetrized action frequencies of the data set)
and where agents start (the data's empirical occupancy in the experimental forest, uniform in
an artificial one, section 10 of the conventions). It builds the state-space feature table
on demand. :func:`experimental_world` and :func:`forest_world` make one from a data folder.

:func:`simulate_policies` runs the full-MDP simulation (:func:`mothfit.evaluate.simulation.simulate`) of
several policies in a world as one sweep (:func:`mothfit.sweep.run_sweep`) of chunks of agents
(:class:`AgentChunk`): agents ``first .. first + agents - 1`` of a policy, whose agent means
concatenate to the whole simulation's bit for bit; a worker of another process rebuilds the
world and its table from a recipe (:func:`world_recipe`, :func:`world_and_table`).
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields

import numpy as np
import pandas as pd

from ..core.errors import InputError
from ..data.dataset import load_dataset
from .layouts import artificial_forest
from ..mdp.grid import Grid, GridSpec
from .reward import RewardConfig, reward_map
from ..data.samples import samples_from_dataset
from pathlib import Path
from ..data.dataset import DEFAULT_DATA_DIR
from ..data.tables import read_obstacles
from ..mdp.grid import FOG_SIM, N_ACTIONS, N_HEADINGS

__all__ = ["FOG_EVAL", "EVAL_HEADING_STEP", "World", "eval_headings", "action_frequencies",
           "empirical_occupancy", "data_weights", "parse_forest", "experimental_world", "forest_world",
           "obstacle_world", "world_recipe", "world_and_table"]


@dataclass(frozen=True)
class World:
    """A forest to evaluate policies in.

    Attributes
    ----------
    kind : str
        ``"experimental"``, ``"paper:N"`` or ``"code:K"``.
    grid : Grid
    trees : DataFrame
        x, y, r of every tree features and reward see.
    reward : ndarray of shape (n_x, n_y)
    weights : ndarray of shape (19,)
        Previous-action distribution of Eq. (11).
    occupancy : ndarray of shape (n_cells,) or None
        Empirical occupancy (experimental forest), None for an artificial forest.
    data_dir, fingerprint : str
        The data set the weights (and the experimental forest) come from.
    """

    kind: str
    grid: Grid
    trees: pd.DataFrame = field(repr=False)
    reward: np.ndarray = field(repr=False)
    weights: np.ndarray = field(repr=False)
    occupancy: np.ndarray | None = field(repr=False)
    data_dir: str
    fingerprint: str
    reward_config: RewardConfig = RewardConfig()

    @property
    def start(self) -> str:
        """Where simulated agents and the damped iteration start."""
        return "occupancy" if self.occupancy is not None else "uniform"

    def table(self, headings=None, max_memory=None):
        """The state-space table at fog 6.6: all 72 headings, or ``"eval"`` for Eq. (11)'s 8."""
        from ..features import state_space_table

        hs = eval_headings() if isinstance(headings, str) and headings == "eval" else headings
        return state_space_table(self.trees, self.grid, fog=FOG_EVAL, headings=hs, max_memory=max_memory)

    def describe(self) -> str:
        return (f"{self.kind} forest ({len(self.trees)} trees, grid {self.grid.n_x} x {self.grid.n_y}); "
                f"weights from {self.data_dir}")

    def to_dict(self) -> dict:
        return {"kind": self.kind, "data_dir": self.data_dir, "fingerprint": self.fingerprint,
                "n_trees": int(len(self.trees)), "grid": {**self.grid.to_dict(), "cell_size": self.grid.cell_size},
                "fog": FOG_EVAL,
                "start": self.start}


def parse_forest(spec: str) -> tuple[str, int]:
    """``paper:N`` or ``code:K`` -> (layout, size)."""
    layout, _, n = str(spec).partition(":")
    try:
        size = int(n)
    except ValueError:
        size = 0
    if layout not in ("paper", "code") or size < 1:
        raise InputError(f"--forest takes paper:N or code:K with an int >= 1. Got {spec!r} instead.")
    return layout, size


def _data_weights(data_dir, grid: GridSpec | None = None):
    ds = load_dataset(data_dir, grid)
    samples = samples_from_dataset(ds)
    return ds, samples, action_frequencies(samples["action"].to_numpy())


def experimental_world(data_dir, reward_config: RewardConfig = RewardConfig(),
                       grid: GridSpec | None = None) -> World:
    """The experimental forest of a data folder, with its weights and occupancy.

    ``grid`` sets the cell size and extent (default: the published 0.23 m cells over the data).
    """
    ds, samples, w = _data_weights(data_dir, grid)
    occ = empirical_occupancy(samples["cell_x"].to_numpy(), samples["cell_y"].to_numpy(), ds.grid)
    return World("experimental", ds.grid, ds.forest, reward_map(ds.forest, ds.grid, reward_config), w, occ,
                 str(ds.data_dir), str(ds.fingerprint), reward_config)


def forest_world(spec: tuple[str, int] | str, data_dir, reward_config: RewardConfig = RewardConfig()) -> World:
    """An artificial forest (``mothfit.forests``), with the weights of a data folder."""
    layout, n = parse_forest(spec) if isinstance(spec, str) else spec
    ds, _, w = _data_weights(data_dir)
    af = artificial_forest(n, layout=layout)
    return World(f"{layout}:{n}", af.grid, af.forest, reward_map(af.forest, af.grid, reward_config), w, None,
                 str(ds.data_dir), str(ds.fingerprint), reward_config)


def world_recipe(world: World, grid: GridSpec | None = None) -> dict:
    """How a worker rebuilds ``world`` and its 72-heading table (:func:`world_and_table`)."""
    grid = GridSpec() if grid is None else grid
    rc = world.reward_config
    return {"builder": "mothfit.world.builder:world_and_table",
            "args": {"kind": world.kind, "data_dir": world.data_dir, "fingerprint": world.fingerprint,
                     "grid": {"cell_size": grid.cell_size, "extent": None if grid.extent is None else list(grid.extent)},
                     "reward": {f.name: getattr(rc, f.name) for f in fields(rc)}}}


def world_and_table(kind: str, data_dir: str, fingerprint: str, grid: dict, reward: dict):
    """The world of :func:`world_recipe` and its state-space table over all 72 headings.

    Raises
    ------
    InputError
        The data folder holds another data set here than the client's.
    """
    cfg = RewardConfig(**reward)
    spec = GridSpec(grid["cell_size"], None if grid["extent"] is None else tuple(grid["extent"]))
    world = experimental_world(data_dir, cfg, spec) if kind == "experimental" else forest_world(kind, data_dir, cfg)
    if world.fingerprint != fingerprint:
        raise InputError(f"{data_dir}: holds the data set {world.fingerprint} here, not {fingerprint}: give every "
                         "worker the same data at the same path")
    return world, world.table()




#: Heading bins of Eq. (11): every 9th bin (0, 9, ..., 63; the code's 1, 10, ..., 64).
EVAL_HEADING_STEP: int = 9


def eval_headings(step: int = EVAL_HEADING_STEP) -> np.ndarray:
    """Heading bins averaged over in Eq. (11): ``0, step, 2 step, ...`` below 72."""
    return np.arange(0, N_HEADINGS, step, dtype=np.int64)


def action_frequencies(actions, symmetric: bool = True) -> np.ndarray:
    """Empirical action frequencies f (19,), symmetrized ``(f + reverse(f)) / 2`` (section 9).

    Parameters
    ----------
    actions : array_like of int
        The samples' ``action`` column (0..18).
    symmetric : bool
        Return the symmetrized frequencies (the default, as Eq. 11 uses them).
    """
    a = np.asarray(actions).ravel()
    if a.size == 0:
        raise InputError("action_frequencies: no actions")
    if a.min() < 0 or a.max() >= N_ACTIONS:
        raise InputError(f"action_frequencies: actions must lie in 0..{N_ACTIONS - 1}")
    f = np.bincount(a.astype(np.int64), minlength=N_ACTIONS) / a.size
    return (f + f[::-1]) / 2.0 if symmetric else f


def empirical_occupancy(cell_x, cell_y, grid: Grid) -> np.ndarray:
    """Fraction of samples in each cell, flattened as ``cell_x * n_y + cell_y``."""
    c = np.asarray(cell_x, dtype=np.int64) * grid.n_y + np.asarray(cell_y, dtype=np.int64)
    if c.size == 0:
        raise InputError("empirical_occupancy: no samples")
    return np.bincount(c, minlength=grid.n_cells) / c.size


#: Fog distance F (m) used for every evaluation (``grid.FOG_SIM``, the paper's 6.6).
FOG_EVAL: float = FOG_SIM


def data_weights(data_dir) -> tuple:
    """The weights of Eq. (11) of a data set: the action frequencies of its samples that have a
    previous action (``load_design(data).y``'s), with the data set."""
    ds = load_dataset(data_dir)
    s = samples_from_dataset(ds)
    return action_frequencies(s.loc[s["prev_action"] >= 0, "action"].to_numpy(np.int64)), ds


def obstacle_world(obstacles, data_dir=None, reward_config: RewardConfig = RewardConfig()) -> World:
    """A user's obstacle map (frame or csv/parquet table of x, y, r) on a grid over its trees,
    with the action frequencies of a data folder (default the synthetic set) as weights."""
    if isinstance(obstacles, (str, Path)):
        trees = read_obstacles(obstacles)
    else:
        df = pd.DataFrame(obstacles)
        missing = [c for c in ("x", "y", "r") if c not in df.columns]
        if missing:
            raise InputError(f"obstacles: missing column '{missing[0]}' (expected x, y, r)")
        trees = df[["x", "y", "r"]].astype(float).reset_index(drop=True)
    if len(trees) < 1 or not np.isfinite(trees.to_numpy()).all() or (trees["r"] <= 0).any():
        raise InputError("obstacles: need at least one tree, finite x, y, r and every r > 0")
    grid = Grid.from_points([trees["x"].to_numpy()], [trees["y"].to_numpy()])
    ds = load_dataset(DEFAULT_DATA_DIR if data_dir is None else data_dir)
    w = action_frequencies(samples_from_dataset(ds)["action"].to_numpy())
    return World("obstacles", grid, trees, reward_map(trees, grid, reward_config), w, None,
                 ds.data_dir, ds.fingerprint, reward_config)
