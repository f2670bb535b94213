"""The design matrix of the sparse logistic regression (paper Eqs. 5-7).

:func:`load_design` reads a data folder, builds the state-action samples
(:mod:`mothfit.samples`), computes the raw features of every sample that has a previous
action (:func:`mothfit.features.sample_features`, each at its trial's fog), fits the
published standardization and returns everything the fitting code needs in one frozen
:class:`Design`. Sample 0 has no previous action and, as in the reference, no features: on
the published data 38,214 samples give 38,213 rows.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from functools import lru_cache
from pathlib import Path
from typing import Sequence

import numpy as np
import pandas as pd

from ..core.errors import InputError
from ..data.dataset import DEFAULT_DATA_DIR, load_dataset
from ..data.samples import SampleConfig, check_previous_action, samples_from_dataset
from ..features import Standardization, check_names, sample_features
from ..mdp.grid import Grid, GridSpec

__all__ = ["Design", "load_design"]


@dataclass(frozen=True)
class Design:
    """Features and labels of the data samples.

    Attributes
    ----------
    F : ndarray of float64, shape (n, 19, p)
        Standardized features phi(x_i, u) (read-only).
    raw : ndarray of float64, shape (n, 19, p)
        Raw features (read-only).
    y : ndarray of int64, shape (n,)
        Chosen actions (0..18).
    prev_action : ndarray of int64, shape (n,)
    names : tuple of str
        Feature names, the last axis of ``F``.
    moth : ndarray of int64, shape (n,)
    trial : ndarray of int64, shape (n,)
        Global trial id (0-based, file order).
    samples : DataFrame
        The rows used (samples with a previous action), columns of
        :data:`mothfit.data.samples.SAMPLE_COLUMNS` plus ``sample`` (0-based row of the full
        sample table; also the index).
    standardization : Standardization
    fingerprint : str
        Of the data folder.
    data_dir : str
    grid : Grid
    forest : DataFrame
    n_samples_total : int
        Samples before dropping the ones without a previous action.
    """

    F: np.ndarray = field(repr=False)
    raw: np.ndarray = field(repr=False)
    y: np.ndarray = field(repr=False)
    prev_action: np.ndarray = field(repr=False)
    names: tuple[str, ...]
    moth: np.ndarray = field(repr=False)
    trial: np.ndarray = field(repr=False)
    samples: pd.DataFrame = field(repr=False)
    standardization: Standardization
    fingerprint: str
    data_dir: str
    grid: Grid
    forest: pd.DataFrame = field(repr=False)
    n_samples_total: int = 0

    @property
    def n_samples(self) -> int:
        return int(self.y.shape[0])

    @property
    def n_features(self) -> int:
        return len(self.names)


def load_design(
    data_dir: str | Path | None = None,
    features: Sequence[str] | None = None,
    cross_trials: bool = True,
    *,
    standardization: Standardization | None = None,
    grid: GridSpec | None = None,
) -> Design:
    """Build the design matrix of a data folder.

    Parameters
    ----------
    data_dir : path, optional
        Folder with ``forest.mat`` and ``moth-N-speed-2.mat``; None = the embedded synthetic
        data set (:data:`mothfit.data.dataset.DEFAULT_DATA_DIR`).
    features : sequence of str, optional
        Feature names or set names (:data:`mothfit.features.FEATURE_SETS`: ``"table1"``,
        ``"paper"``), expanded in order; default the paper's Table 1 set.
    cross_trials : bool
        Chain samples across trial boundaries as the published code does (section 3).
    standardization : Standardization, optional
        Apply this stored standardization instead of fitting one (it must cover the names).
    grid : GridSpec, optional
        Cell size and extent of the grid (default: the published 0.23 m cells over the data,
        :func:`mothfit.data.dataset.load_dataset`).

    Returns
    -------
    Design
        Memoized per folder (and its files' modification times), features and options; the
        arrays are read-only.

    Raises
    ------
    InputError
        Unknown feature names (the message lists the valid ones and the set names), a missing
        or bad folder.
    """
    names = check_names(features)
    if data_dir is None:
        data_dir = DEFAULT_DATA_DIR
    data_dir = Path(data_dir).resolve()
    if not data_dir.is_dir():
        raise InputError(f"{data_dir}: no such data folder")
    # the files a data folder is read from, .mat or tables (mothfit.data), with their mtimes
    files = [p for pattern in ("*.mat", "trajectories.*", "obstacles.*", "source.json")
             for p in data_dir.glob(pattern)]
    key = tuple(sorted((p.name, p.stat().st_mtime_ns, p.stat().st_size) for p in files))
    spec = None if grid is None or grid.is_default else grid
    return _load_design_cached(str(data_dir), key, names, bool(cross_trials), standardization, spec)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.ascontiguousarray(a)
    a.setflags(write=False)
    return a


@lru_cache(maxsize=8)
def _cached(data_dir: str, key: tuple, names: tuple, cross_trials: bool, grid: GridSpec | None) -> tuple:
    ds = load_dataset(data_dir, grid)
    config = SampleConfig(cross_trials=cross_trials)
    samples = samples_from_dataset(ds, config)
    check_previous_action(samples, ds, config)  # what the cell size did, when no sample has one
    n_total = len(samples)
    used = samples.loc[samples["prev_action"] >= 0].copy()
    used.insert(0, "sample", used.index.to_numpy(np.int64))
    used.index = pd.Index(used["sample"].to_numpy(), name=None)
    raw = _readonly(sample_features(used, ds.forest, names, ds.grid))
    return ds, used, raw, n_total


def _load_design_cached(data_dir, key, names, cross_trials, standardization, grid=None):
    ds, used, raw, n_total = _cached(data_dir, key, names, cross_trials, grid)
    if standardization is None:
        std = Standardization.fit(raw, names)
    else:
        std = standardization.select(names)
    F = _readonly(std.apply(raw))
    return Design(
        F=F,
        raw=raw,
        y=_readonly(used["action"].to_numpy(np.int64)),
        prev_action=_readonly(used["prev_action"].to_numpy(np.int64)),
        names=names,
        moth=_readonly(used["moth"].to_numpy(np.int64)),
        trial=_readonly(used["trial"].to_numpy(np.int64)),
        samples=used.copy(),
        standardization=std,
        fingerprint=ds.fingerprint,
        data_dir=ds.data_dir,
        grid=ds.grid,
        forest=ds.forest.copy(),
        n_samples_total=n_total,
    )
