"""The world a policy flies in, built by one builder: :func:`make_world`.

A :class:`World` gathers what every evaluation, refinement or simulation of a policy needs
besides theta, each computed here once, by one rule:

* the trees that features and reward see (for an artificial forest, the block's tree and its
  periodic copies, :mod:`mothfit.world.layouts`) and the grid the agent lives on (periodic);
* the reward map of Eqs. (9)-(10) (:func:`mothfit.world.reward.reward_map`);
* the previous-action weights of Eq. (11): the symmetrized frequencies ``(f + reverse(f)) / 2``
  of the actions of EVERY sample of the data set (:func:`action_frequencies`;
  ``docs/conventions.md``, section "Eq. (11) weights");
* where agents and the damped iteration start: the data's empirical occupancy in the
  experimental forest, uniform in any other (section 9 of the conventions);
* the fog of every evaluation, :data:`FOG_EVAL` = 6.6 m, and the 8 evaluation headings of
  Eq. (11) (:func:`eval_headings`).

The data set enters through a :class:`DataSource`: its identity (folder, fingerprint) and
the weights, made from its samples by :meth:`DataSource.from_dataset` (the one place the
rule is applied). A worker of another process receives the source as plain values
(:meth:`DataSource.to_dict`) and builds the same world without reading the data again; the
experimental forest itself needs the data set (its trees, grid and occupancy).

:func:`world_recipe` and :func:`world_and_table` rebuild a world and its state-space table
where a sweep's unit runs; :meth:`World.policy_features` compiles a policy's features over it.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from pathlib import Path

import numpy as np
import pandas as pd

from ..core.errors import InputError
from ..core.memory import check_memory
from ..data.dataset import DEFAULT_DATA_DIR, Dataset, load_dataset
from ..data.samples import samples_from_dataset
from ..data.tables import read_obstacles
from ..mdp.grid import FOG_SIM, N_ACTIONS, N_HEADINGS, Grid, GridSpec
from .layouts import artificial_forest
from .reward import RewardConfig, reward_map, reward_map_nbytes

__all__ = ["FOG_EVAL", "EVAL_HEADING_STEP", "World", "DataSource", "make_world", "eval_headings",
           "action_frequencies", "empirical_occupancy", "parse_forest", "world_recipe", "world_and_table"]

#: Fog distance F (m) of every evaluation and simulation (``mothfit.mdp.grid.FOG_SIM``, the paper's 6.6).
FOG_EVAL: float = FOG_SIM
#: Eq. (11) averages over every ``EVAL_HEADING_STEP``-th heading bin (bins 0, 9, ..., 63: 8 of 72).
EVAL_HEADING_STEP: int = 9


def eval_headings(step: int = EVAL_HEADING_STEP) -> np.ndarray:
    """The heading bins Eq. (11) averages over: 0, 9, ..., 63 (section 9)."""
    return np.arange(0, N_HEADINGS, int(step), dtype=np.int64)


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
        raise InputError("no samples to count the actions of (the weights of Eq. 11)")
    if a.min() < 0 or a.max() >= N_ACTIONS:
        raise InputError(f"the samples' actions must lie in 0..{N_ACTIONS - 1}")
    f = np.bincount(a.astype(np.int64), minlength=N_ACTIONS) / a.size
    return (f + f[::-1]) / 2.0 if symmetric else f


def empirical_occupancy(cell_x, cell_y, grid: Grid) -> np.ndarray:
    """Fraction of samples in each cell, flattened as ``cell_x * n_y + cell_y``."""
    c = np.asarray(cell_x, dtype=np.int64) * grid.n_y + np.asarray(cell_y, dtype=np.int64)
    if c.size == 0:
        raise InputError("no samples to count the occupancy of the cells from")
    return np.bincount(c, minlength=grid.n_cells) / c.size


@dataclass(frozen=True)
class DataSource:
    """What a world takes from a data set: its identity and the weights of Eq. (11).

    Attributes
    ----------
    data_dir, fingerprint : str
        The data set (:func:`mothfit.data.load_dataset`).
    weights : tuple of 19 float
        The symmetrized frequencies of the actions of every sample (:func:`action_frequencies`).
    n_samples : int
        The samples they were counted over.
    """

    data_dir: str
    fingerprint: str
    weights: tuple
    n_samples: int

    @classmethod
    def from_dataset(cls, ds: Dataset, samples: pd.DataFrame | None = None) -> "DataSource":
        """The one rule: the weights of Eq. (11) are the symmetrized frequencies of the actions
        of all the data set's samples (``samples`` if given, else made from ``ds``)."""
        s = samples_from_dataset(ds) if samples is None else samples
        w = action_frequencies(s["action"].to_numpy())
        return cls(str(ds.data_dir), str(ds.fingerprint), tuple(float(v) for v in w), int(len(s)))

    @classmethod
    def load(cls, data_dir=None, grid: GridSpec | None = None) -> "DataSource":
        """The source of a data folder (default the embedded synthetic set) on ``grid``."""
        return cls.from_dataset(load_dataset(DEFAULT_DATA_DIR if data_dir is None else data_dir, grid))

    def to_dict(self) -> dict:
        return {"data_dir": self.data_dir, "fingerprint": self.fingerprint, "weights": list(self.weights),
                "n_samples": self.n_samples}

    @classmethod
    def from_dict(cls, d) -> "DataSource":
        return cls(str(d["data_dir"]), str(d["fingerprint"]), tuple(float(v) for v in d["weights"]),
                   int(d["n_samples"]))


@dataclass(frozen=True)
class World:
    """A forest to fly policies in (see the module docstring).

    Attributes
    ----------
    kind : str
        ``"experimental"``, ``"paper:N"``, ``"code:K"`` or ``"obstacles"``.
    grid : Grid
    trees : DataFrame
        x, y, r of every tree features and reward see.
    reward : ndarray of shape (n_x, n_y)
    weights : ndarray of shape (19,)
        Previous-action distribution of Eq. (11).
    occupancy : ndarray of shape (n_cells,) or None
        Empirical occupancy (experimental forest); None where agents start uniformly.
    source : DataSource
        The data set the weights (and the experimental forest) come from.
    reward_config : RewardConfig
    spec : GridSpec
        The cell size and extent the data set's samples were made on (the grid of the
        experimental forest; an artificial forest's grid is its layout's).
    """

    kind: str
    grid: Grid
    trees: pd.DataFrame = field(repr=False)
    reward: np.ndarray = field(repr=False)
    weights: np.ndarray = field(repr=False)
    occupancy: np.ndarray | None = field(repr=False)
    source: DataSource = field(repr=False)
    reward_config: RewardConfig = RewardConfig()
    spec: GridSpec = GridSpec()

    @property
    def data_dir(self) -> str:
        return self.source.data_dir

    @property
    def fingerprint(self) -> str:
        return self.source.fingerprint

    @property
    def start(self) -> str:
        """Where simulated agents and the damped iteration start."""
        return "occupancy" if self.occupancy is not None else "uniform"

    def table(self, headings=None, max_memory=None):
        """The state-space table at fog 6.6: all 72 headings, ``"eval"`` for Eq. (11)'s 8, or bins."""
        from ..features import state_space_table

        hs = eval_headings() if isinstance(headings, str) and headings == "eval" else headings
        return state_space_table(self.trees, self.grid, fog=FOG_EVAL, headings=hs, max_memory=max_memory)

    def policy_features(self, names, standardization, headings=None, table=None, max_memory=None):
        """A policy's compiled features over this world's table (built here unless ``table``).

        ``names`` and ``standardization`` are a theta.json's ``features`` and ``standardization``
        (a :class:`~mothfit.features.Standardization` or its dict); ``headings`` as :meth:`table`.
        """
        from ..features import Standardization
        from ..policy import PolicyFeatures

        std = standardization if isinstance(standardization, Standardization) else Standardization.from_dict(
            standardization)
        table = self.table(headings, max_memory) if table is None else table
        return PolicyFeatures.compile(table, tuple(names), std)

    def describe(self) -> str:
        return (f"{self.kind} forest ({len(self.trees)} trees, grid {self.grid.n_x} x {self.grid.n_y}); "
                f"weights from {self.data_dir}")

    def to_dict(self) -> dict:
        return {"kind": self.kind, "data_dir": self.data_dir, "fingerprint": self.fingerprint,
                "n_trees": int(len(self.trees)), "grid": {**self.grid.to_dict(), "cell_size": self.grid.cell_size},
                "fog": FOG_EVAL, "start": self.start}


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


def _obstacles(obstacles) -> pd.DataFrame:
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
    return trees


def _check_reward_memory(kind: str, g: Grid, max_memory) -> None:
    """Refuse, before it is computed, a reward map (and so a world) that would not fit."""
    hint = {"experimental": "choose a larger --cell-size or a smaller --extent",
            "obstacles": "give an obstacle map over a smaller area"}.get(kind, "choose a smaller forest (paper:N or "
                                                                               "code:K with a smaller N)")
    check_memory(reward_map_nbytes(g), f"the reward map of the {kind} forest ({g.n_x:,} x {g.n_y:,} cells)", hint,
                 max_memory)


def make_world(forest="experimental", data=None, reward: RewardConfig = RewardConfig(),
               grid: GridSpec | None = None, max_memory=None) -> World:
    """The world of ``forest``: its grid, trees, reward map, Eq. (11) weights and start.

    Parameters
    ----------
    forest : "experimental", "paper:N", "code:K", (layout, n), or obstacles
        The experimental forest of ``data``; an artificial forest (:mod:`mothfit.world.layouts`);
        or a user's obstacle map (a frame or a csv/parquet table of x, y, r), on a grid over
        its trees.
    data : path, Dataset or DataSource, optional
        The data set of the weights (and, for the experimental forest, of the trees, grid and
        occupancy). Default the embedded synthetic set.
    reward : RewardConfig
    grid : GridSpec, optional
        The cell size and extent the data set's samples are made on (default the published
        0.23 m cells over the data); the grid of the experimental forest.
    max_memory : int or str, optional
        Limit on the reward map (``--max-memory``; default the memory available), checked
        before it is computed and, for an artificial forest or an obstacle map, before the
        data set is read.

    Raises
    ------
    InputError
        An unknown forest, bad obstacles, or a data set that cannot be read; the
        experimental forest from a :class:`DataSource` alone; a grid whose reward map
        would not fit in memory.
    """
    if isinstance(forest, str) and forest == "experimental":
        if isinstance(data, DataSource):
            raise InputError("the experimental forest needs its data set (a data folder or a loaded one), not only "
                             "the weights of Eq. (11)")
        ds = data if isinstance(data, Dataset) else load_dataset(DEFAULT_DATA_DIR if data is None else data, grid)
        _check_reward_memory("experimental", ds.grid, max_memory)
        samples = samples_from_dataset(ds)
        source = DataSource.from_dataset(ds, samples)
        occupancy = empirical_occupancy(samples["cell_x"].to_numpy(), samples["cell_y"].to_numpy(), ds.grid)
        kind, g, trees = "experimental", ds.grid, ds.forest
    else:
        if isinstance(forest, tuple) or (isinstance(forest, str) and ":" in forest and not Path(forest).is_file()):
            layout, n = parse_forest(forest) if isinstance(forest, str) else forest
            af = artificial_forest(int(n), layout=layout)
            kind, g, trees = f"{layout}:{int(n)}", af.grid, af.forest
        else:
            trees = _obstacles(forest)
            kind, g = "obstacles", Grid.from_points([trees["x"].to_numpy()], [trees["y"].to_numpy()])
        _check_reward_memory(kind, g, max_memory)  # before the data set is read
        if isinstance(data, DataSource):
            source = data
        elif isinstance(data, Dataset):
            source = DataSource.from_dataset(data)
        else:
            source = DataSource.load(data, grid)
        occupancy = None
    return World(kind, g, trees, reward_map(trees, g, reward), np.asarray(source.weights, dtype=np.float64),
                 occupancy, source, reward, GridSpec() if grid is None else grid)


def world_recipe(world: World) -> dict:
    """How a worker rebuilds ``world`` and its 72-heading table (:func:`world_and_table`)."""
    if world.kind == "obstacles":
        raise InputError("an obstacle map is not rebuilt in other processes; run its units in this one "
                         "(--backend threads)")
    grid, rc = world.spec, world.reward_config
    return {"builder": "mothfit.world.builder:world_and_table",
            "args": {"kind": world.kind, "source": world.source.to_dict(),
                     "grid": {"cell_size": grid.cell_size, "extent": None if grid.extent is None else list(grid.extent)},
                     "reward": {f.name: getattr(rc, f.name) for f in fields(rc)}}}


def world_and_table(kind: str, source: dict, grid: dict, reward: dict, headings=None):
    """The world of :func:`world_recipe` and its state-space table (all 72 headings by default).

    Raises
    ------
    InputError
        The data folder holds another data set here than the client's.
    """
    src = DataSource.from_dict(source)
    spec = GridSpec(grid["cell_size"], None if grid["extent"] is None else tuple(grid["extent"]))
    world = make_world(kind, src.data_dir if kind == "experimental" else src, RewardConfig(**reward), spec)
    if world.fingerprint != src.fingerprint:
        raise InputError(f"{src.data_dir}: holds the data set {world.fingerprint} here, not {src.fingerprint}: give "
                         "every worker the same data at the same path")
    return world, world.table(headings)
