"""The world a policy is evaluated in: a forest, its grid, reward map and Eq. (11) weights.

A :class:`World` gathers what every evaluation of a policy needs besides theta: the trees
that features and reward see (for an artificial forest, the block's tree and its periodic
copies), the grid the agent lives on (periodic), the reward map of Eqs. (9)-(10), the
previous-action weights of Eq. (11) (the symmetrized action frequencies of the data set)
and where agents start (the data's empirical occupancy in the experimental forest, uniform in
an artificial one, section 10 of the conventions). It builds the state-space feature table
on demand. :func:`experimental_world` and :func:`forest_world` make one from a data folder.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pandas as pd

from ._io import InputError
from .chain import action_frequencies, empirical_occupancy, eval_headings
from .data import load_dataset
from .evaluate import FOG_EVAL
from .forests import artificial_forest
from .grid import Grid, GridSpec
from .reward import RewardConfig, reward_map
from .samples import samples_from_dataset

__all__ = ["World", "parse_forest", "experimental_world", "forest_world"]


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
        from .features import state_space_table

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
