"""State-action samples of the MDP from the 60 Hz trajectories (conventions section 3).

Rows are quantized to grid cells and every run of consecutive rows that stays in one cell
becomes one sample: heading = circular mean of the rows' headings, position and torque =
means, fog = the first row's, and control = the SUM of the rows' controls (the control
accumulated while in the cell).  The merged heading and the summed control are then
quantized (``grid.heading_bin``, ``grid.action_of_control``).  Sample i's state is
(cell_i, heading_i), its label action_i and its previous action action_{i-1}.

Two ways to treat trial boundaries (``SampleConfig.cross_trials``):

* ``True`` (the published code, default): runs are merged and previous actions chained
  across trial and moth boundaries alike; only the very first sample lacks a previous action.
* ``False``: every trial starts a new run and its first sample has no previous action.

The table (:func:`make_samples`) has the columns

===========  ===============================================================
moth         moth id of the run's first row
trial        global trial index of the run's first row
fog          fog_max of the run's first row (visibility distance F, m)
cell_x       0-based cell column
cell_y       0-based cell row
heading_bin  0..71, the bin of the circular-mean heading
action       0..18, the action of the summed control
prev_action  action of the previous sample; -1 where there is none
x, y         mean position (m)
heading      circular-mean heading (rad)
control      summed control
torque       mean yaw torque
n_rows       number of 60 Hz rows merged
===========  ===============================================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pandas as pd

from ..core.errors import InputError
from ..mdp.grid import Grid, action_of_control, heading_bin
from .dataset import Dataset

__all__ = ["SAMPLE_COLUMNS", "SampleConfig", "make_samples", "samples_from_dataset", "check_previous_action"]

SAMPLE_COLUMNS: tuple[str, ...] = (
    "moth", "trial", "fog", "cell_x", "cell_y", "heading_bin", "action", "prev_action",
    "x", "y", "heading", "control", "torque", "n_rows",
)


@dataclass(frozen=True)
class SampleConfig:
    """How trajectories become samples.

    Attributes
    ----------
    cross_trials : bool
        Merge runs and chain previous actions across trial boundaries (published code).
    last_run_quirk : bool
        Copy the published code's quirk of dividing the LAST run's summed control by its
        length (it changes one sample's action). Off by default.
    """

    cross_trials: bool = True
    last_run_quirk: bool = False


def make_samples(rows: pd.DataFrame, grid: Grid, config: SampleConfig = SampleConfig()) -> pd.DataFrame:
    """Merge 60 Hz rows into state-action samples (section 3).

    Parameters
    ----------
    rows : DataFrame
        Columns moth, trial, fog_max, x, y, heading, control, torque, in time order
        (``Dataset.rows``); rows holding NaN must already be dropped.
    grid : Grid
        The state-space grid.
    config : SampleConfig

    Returns
    -------
    DataFrame
        One row per sample, columns :data:`SAMPLE_COLUMNS`.
    """
    need = ("moth", "trial", "fog_max", "x", "y", "heading", "control", "torque")
    missing = [c for c in need if c not in rows.columns]
    if missing:
        raise InputError(f"the trajectory rows lack columns {missing}")
    if len(rows) == 0:
        raise InputError("no rows of trajectories to make samples from")
    x = rows["x"].to_numpy(float)
    y = rows["y"].to_numpy(float)
    h = rows["heading"].to_numpy(float)
    u = rows["control"].to_numpy(float)
    trial = rows["trial"].to_numpy(np.int64)
    if not (np.isfinite(x).all() and np.isfinite(y).all() and np.isfinite(h).all() and np.isfinite(u).all()):
        raise InputError("the trajectory rows hold NaN or inf; drop them first (loading a data folder does)")
    cx, cy = grid.cell_x(x), grid.cell_y(y)

    new_run = np.ones(len(rows), dtype=bool)
    new_run[1:] = (cx[1:] != cx[:-1]) | (cy[1:] != cy[:-1])
    trial_start = np.ones(len(rows), dtype=bool)
    trial_start[1:] = trial[1:] != trial[:-1]
    if not config.cross_trials:
        new_run |= trial_start
    starts = np.flatnonzero(new_run)
    n_rows = np.diff(np.append(starts, len(rows)))

    def run_sum(v: np.ndarray) -> np.ndarray:
        return np.add.reduceat(v, starts)

    control = run_sum(u)
    if config.last_run_quirk:
        control[-1] /= n_rows[-1]
    heading = np.arctan2(run_sum(np.sin(h)), run_sum(np.cos(h)))
    action = action_of_control(control)
    prev = np.empty_like(action)
    prev[0] = -1
    prev[1:] = action[:-1]
    if not config.cross_trials:
        prev[trial_start[starts]] = -1
    first = lambda col: rows[col].to_numpy()[starts]  # noqa: E731
    return pd.DataFrame({
        "moth": first("moth").astype(np.int64),
        "trial": first("trial").astype(np.int64),
        "fog": first("fog_max").astype(float),
        "cell_x": cx[starts],
        "cell_y": cy[starts],
        "heading_bin": heading_bin(heading),
        "action": action,
        "prev_action": prev,
        "x": run_sum(x) / n_rows,
        "y": run_sum(y) / n_rows,
        "heading": heading,
        "control": control,
        "torque": run_sum(rows["torque"].to_numpy(float)) / n_rows,
        "n_rows": n_rows.astype(np.int64),
    })


def samples_from_dataset(dataset: Dataset, config: SampleConfig = SampleConfig()) -> pd.DataFrame:
    """:func:`make_samples` on a loaded data set, on its own grid."""
    return make_samples(dataset.rows, dataset.grid, config)


def check_previous_action(samples: pd.DataFrame, dataset: Dataset, config: SampleConfig = SampleConfig()) -> None:
    """Refuse samples of which none has a previous action, saying what the cell size did.

    A sample is a run of consecutive rows in one cell, so cells as large as the flights
    leave one run (one per trial when runs do not cross trials), and only a run after
    another has a previous action. Cells smaller than the largest extent along x or y of
    the rows (of one trial's rows, when runs do not cross trials) always split it: a cell
    size under that works.

    Raises
    ------
    InputError
        One line naming the data folder, the cell size, the samples it made and the sizes
        that work.
    """
    if (samples["prev_action"].to_numpy() >= 0).any():
        return
    rows, g = dataset.rows, dataset.grid
    by = np.zeros(len(rows), dtype=np.int64) if config.cross_trials else rows["trial"].to_numpy(np.int64)
    ext = pd.DataFrame({"by": by, "x": rows["x"].to_numpy(float), "y": rows["y"].to_numpy(float)}).groupby("by")
    span = float((ext.max() - ext.min()).to_numpy().max()) if len(rows) else 0.0
    whose = "the flights'" if config.cross_trials else "one trial's"
    n = len(samples)
    raise InputError(f"{dataset.data_dir}: --cell-size {g.cell_size:g} leaves no sample with a previous action: a "
                     f"sample is a run of consecutive rows in one cell, and the {g.n_x} x {g.n_y} cells of "
                     f"{g.cell_size:g} m make {n} sample{'s' if n != 1 else ''} of the {len(rows)} rows"
                     f"{'' if config.cross_trials else ', one per trial'}; a cell size under {span:.4g} m ({whose} "
                     "largest extent along x or y) makes several")
