"""The synthetic default data set: a forest and moths flying a known Boltzmann policy.

``python -m mothfit.synthetic`` writes the embedded set, the package data ``mothfit/data/synthetic``
(:func:`mothfit.data.dataset.default_data_dir`), again bit for bit (seeded), into a new folder:

* ``forest.mat``: a random forest with the experimental forest's tree density (1000 trees
  over its 113.3 x 114.2 m bounding box) and radii (uniform over its 0.036 - 0.125 m range),
  on a 100 x 100-cell square; two of the trees sit exactly on the corners of the square so
  that the grid :func:`mothfit.data.dataset.load_dataset` re-derives (from trees and positions) is
  exactly the grid simulated on;
* ``moth-N-speed-2.mat``, N = 1..6: five trials each, one per fog level of the paper
  (fog_min 0.83, 3.33, 6.67, 13.33, 26.67; fog_max, the visibility distance F, twice that as
  in the published data), in the loader's compact layout (a scalar struct of column vectors);
* ``theta_true.json``: the generating theta, feature names and standardization, and the same
  policy expressed on the standardization :func:`mothfit.fit.design.load_design` fits on these
  files (``theta_design``; only the scales differ, shifts cancel in the softmax).

One chain of MDP steps is flown through all trials and moths in file order (so the samples
chained across trials, as the published code does, are exactly the simulated steps): at
each step the features of the state (:func:`mothfit.features.states_features`, the trial's
fog), standardized with a fixed standardization, give the policy of Eq. (2); an action is
drawn, the agent moves with the project's kernel (:func:`mothfit.mdp.kernel.step_agents`, a
periodic grid) and one 60 Hz-format row is written per step: position = cell centre,
heading = heading-bin centre, yaw_control = -(the action's centre), so every row
re-quantizes to the simulated state and action and consecutive rows never share a cell.
"""

from __future__ import annotations

import io
import json
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import scipy.io

from ..core.errors import InputError
from ..core.files import atomic_path
from ..data.dataset import DEFAULT_DATA_DIR
from ..features import Standardization, check_names, states_features
from ..mdp.grid import ACTION_CENTRES, DT, N_ACTIONS, N_HEADINGS, Grid, heading_centre
from ..mdp.kernel import step_agents, transition_kernel
from ..policy.boltzmann import policy

__all__ = [
    "DEFAULT_DATA_DIR",
    "SEED", "LogitProblem", "make_logit_problem",
    "THETA_TRUE",
    "SyntheticConfig",
    "generate",
    "write_dataset",
]

#: Seed of every random draw of the generator.
SEED: int = 20260613
#: The paper's Table 1 moth policy (standardized scale): the generating theta.
THETA_TRUE: dict[str, float] = {
    "OSD": 0.0, "OSD(0)": -0.0817, "OSD(0.5)": 0.1234, "OF": 0.7644, "History": -1.1349,
    "Energy": 0.7546,
}
#: Trees per square metre of the experimental forest (1000 trees, 113.28 x 114.18 m box).
TREE_DENSITY: float = 1000.0 / (113.277 * 114.185)
#: Range of the experimental forest's tree radii (m); radii are drawn uniformly in it.
RADIUS_RANGE: tuple[float, float] = (0.0358, 0.1254)
#: The paper's fog levels (fog_min of each trial).
FOG_LEVELS: tuple[float, ...] = (5 / 6, 10 / 3, 20 / 3, 40 / 3, 80 / 3)
#: fog_max / fog_min in the published data; fog_max is the visibility distance F.
FOG_MAX_RATIO: float = 2.0
#: Cell side (m) of the synthetic grid: just under 0.23 so that ceil(extent / 0.23) = n.
CELL_WIDTH: float = 0.2297
_HEADER = b"MATLAB 5.0 MAT-file, written by mothfit.synthetic (deterministic header)"


class SyntheticConfig:
    """Size of the synthetic data set (module constants; change them to make another)."""

    n_cells: int = 100  # cells per axis
    n_moths: int = 6
    steps_per_trial: int = 100
    n_pilot: int = 4000  # random states behind the generating standardization


def _grid(cfg: type[SyntheticConfig]) -> Grid:
    side = cfg.n_cells * CELL_WIDTH
    return Grid(0.0, side, 0.0, side, cfg.n_cells, cfg.n_cells)


def make_forest(rng: np.random.Generator, grid: Grid) -> pd.DataFrame:
    """Uniform random trees at the experimental density; two pin the grid's corners."""
    area = (grid.x_max - grid.x_min) * (grid.y_max - grid.y_min)
    n = int(round(TREE_DENSITY * area))
    x = rng.uniform(grid.x_min, grid.x_max, n)
    y = rng.uniform(grid.y_min, grid.y_max, n)
    x[:2] = (grid.x_min, grid.x_max)
    y[:2] = (grid.y_min, grid.y_max)
    r = rng.uniform(*RADIUS_RANGE, n)
    return pd.DataFrame({"x": x, "y": y, "r": r})


def _pilot_standardization(rng, forest, grid, names, cfg) -> Standardization:
    n = cfg.n_pilot
    fogs = np.asarray(FOG_LEVELS) * FOG_MAX_RATIO
    raw = states_features(forest, grid, rng.integers(0, grid.n_x, n), rng.integers(0, grid.n_y, n),
                          rng.integers(0, N_HEADINGS, n), rng.integers(0, N_ACTIONS, n),
                          fogs[rng.integers(0, fogs.size, n)], names)
    return Standardization.fit(raw, names)


def generate(cfg: type[SyntheticConfig] = SyntheticConfig, seed: int = SEED) -> dict:
    """Simulate the data set in memory (``seed``: the default one gives the committed set).

    Returns
    -------
    dict
        ``forest`` (frame), ``grid``, ``steps`` (frame: moth, trial, fog_min, fog_max,
        cell_x, cell_y, heading_bin, action, prev_action per row), ``names``, ``theta``,
        ``standardization`` (the generating one).
    """
    rng = np.random.default_rng(seed)
    grid = _grid(cfg)
    forest = make_forest(rng, grid)
    names = check_names(tuple(THETA_TRUE))
    theta = np.array([THETA_TRUE[n] for n in names])
    std = _pilot_standardization(rng, forest, grid, names, cfg)
    kernel = transition_kernel()
    cx = np.array([rng.integers(0, grid.n_x)])
    cy = np.array([rng.integers(0, grid.n_y)])
    hk = np.array([rng.integers(0, N_HEADINGS)])
    prev = N_ACTIONS // 2
    rows = []
    for m in range(cfg.n_moths):
        for t, fog_min in enumerate(FOG_LEVELS):
            fog = fog_min * FOG_MAX_RATIO
            for _ in range(cfg.steps_per_trial):
                F = std.apply(states_features(forest, grid, cx, cy, hk, [prev], fog, names)[0])
                s = F @ theta
                p = np.exp(s - s.max())
                cdf = np.cumsum(p)
                a = int(min(np.searchsorted(cdf, rng.random() * cdf[-1], side="right"), N_ACTIONS - 1))
                rows.append((m + 1, m * len(FOG_LEVELS) + t, fog_min, fog, int(cx[0]), int(cy[0]),
                             int(hk[0]), a, prev))
                cx, cy, hk = step_agents(cx, cy, hk, np.array([a]), grid.shape, rng, kernel)
                prev = a
    steps = pd.DataFrame(rows, columns=["moth", "trial", "fog_min", "fog_max", "cell_x", "cell_y",
                                        "heading_bin", "action", "prev_action"])
    return {"forest": forest, "grid": grid, "steps": steps, "names": names,
            "theta": dict(zip(names, theta.tolist())), "standardization": std}


def _savemat_bytes(mdict: dict) -> bytes:
    """``scipy.io.savemat`` (v5, compressed) with a fixed header instead of a time stamp."""
    buf = io.BytesIO()
    scipy.io.savemat(buf, mdict, do_compression=True, oned_as="column")
    raw = bytearray(buf.getvalue())
    raw[:116] = _HEADER.ljust(116, b" ")
    return bytes(raw)


def _write_bytes(data: bytes, path: Path) -> None:
    with atomic_path(path) as tmp:
        tmp.write_bytes(data)


def _moth_mat(steps: pd.DataFrame, grid: Grid, moth: int) -> bytes:
    trials = []
    t0 = 0.0
    for _, tr in steps[steps["moth"] == moth].groupby("trial", sort=True):
        n = len(tr)
        w = heading_centre(tr["heading_bin"].to_numpy())
        control = ACTION_CENTRES[tr["action"].to_numpy()]
        col = lambda v: np.asarray(v, dtype=float).reshape(-1, 1)  # noqa: E731
        trials.append({
            "fog_min": col(np.full(n, tr["fog_min"].iloc[0])),
            "fog_max": col(np.full(n, tr["fog_max"].iloc[0])),
            "t": col(t0 + DT * np.arange(n)),
            "pos_x": col(grid.centre_x(tr["cell_x"].to_numpy())),
            "pos_y": col(grid.centre_y(tr["cell_y"].to_numpy())),
            "head_x": col(np.cos(w)),
            "head_y": col(np.sin(w)),
            "yaw_torque": col(control),
            "yaw_control": col(-control),
        })
        t0 += DT * (n + 60)
    cell = np.empty((1, len(trials)), dtype=object)
    for i, tr in enumerate(trials):
        cell[0, i] = tr
    return _savemat_bytes({"n_data": {"id": float(moth), "data": cell}})


def write_dataset(out_dir: str | Path, cfg: type[SyntheticConfig] = SyntheticConfig, seed: int = SEED) -> dict:
    """Generate and write the data set into ``out_dir``, a new or empty folder (atomic per file).

    Returns the :func:`generate` result plus ``theta_json`` (the dict written).

    Raises
    ------
    InputError
        ``out_dir`` holds files already (the embedded set, a user's data): none is written over.
    """
    from .design import load_design

    out_dir = Path(out_dir)
    if out_dir.is_dir() and any(out_dir.iterdir()):
        first = min(p.name for p in out_dir.iterdir())
        raise InputError(f"--out {out_dir}: already holds {first}; choose a new or empty folder")
    out_dir.mkdir(parents=True, exist_ok=True)
    g = generate(cfg, seed)
    forest = g["forest"]
    _write_bytes(_savemat_bytes({"forest": {c: forest[c].to_numpy().reshape(-1, 1) for c in ("x", "y", "r")}}),
                 out_dir / "forest.mat")
    for moth in sorted(g["steps"]["moth"].unique()):
        _write_bytes(_moth_mat(g["steps"], g["grid"], int(moth)), out_dir / f"moth-{moth}-speed-2.mat")
    design = load_design(out_dir, g["names"])
    gen, fit = g["standardization"], design.standardization
    theta_design = {n: g["theta"][n] * fit.scale[i] / gen.scale[i] for i, n in enumerate(g["names"])}
    doc = {
        "description": "Synthetic moth data: a Boltzmann policy (Eq. 2) with theta on the "
                       "'standardization' scale; 'theta_design' is the same policy on the "
                       "standardization load_design fits on these files.",
        "seed": seed,
        "names": list(g["names"]),
        "theta": g["theta"],
        "standardization": gen.to_dict(),
        "theta_design": theta_design,
        "design_standardization": fit.to_dict(),
        "grid": g["grid"].to_dict(),
        "n_trees": int(len(forest)),
        "n_rows": int(len(g["steps"])),
        "n_samples_with_previous_action": int(design.n_samples),
    }
    text = json.dumps(doc, indent=2) + "\n"
    with atomic_path(out_dir / "theta_true.json") as tmp:
        tmp.write_text(text)
    g["theta_json"] = doc
    return g


@dataclass(frozen=True)
class LogitProblem:
    """A synthetic data set shaped like :class:`mothfit.fit.design.Design`.

    Attributes
    ----------
    F : ndarray of shape (n_samples, n_actions, n_features)
    y : ndarray of shape (n_samples,), int64
    theta : ndarray of shape (n_features,), the generating parameter
    names : tuple of str
    trial, moth : ndarray of shape (n_samples,), int64 group labels (consecutive blocks)
    """

    F: np.ndarray
    y: np.ndarray
    theta: np.ndarray
    names: tuple
    trial: np.ndarray
    moth: np.ndarray


def make_logit_problem(n_samples: int, theta, n_actions: int = 19, seed: int | None = 0,
                       groups: int = 10, n_moths: int = 3, correlation: float = 0.0) -> LogitProblem:
    """Draw F ~ N(0, 1) per sample, action and feature and y ~ mu(. | x; theta).

    Parameters
    ----------
    n_samples : int
    theta : array_like of shape (n_features,)
    n_actions : int
    seed : int or None
        Seed of the ``numpy.random.Generator``.
    groups : int
        Number of trials; samples are split into that many consecutive blocks.
    n_moths : int
        Trials are dealt round-robin to this many moths.
    correlation : float in [0, 1)
        Mixes a per-trial random offset into the features (correlated samples in a trial).
    """
    theta = np.asarray(theta, dtype=np.float64)
    rng = np.random.default_rng(seed)
    p = theta.size
    F = rng.standard_normal((n_samples, n_actions, p))
    trial = np.minimum(np.arange(n_samples) * groups // max(n_samples, 1), groups - 1).astype(np.int64)
    if correlation:
        offset = rng.standard_normal((groups, n_actions, p))
        F = np.sqrt(1 - correlation) * F + np.sqrt(correlation) * offset[trial]
    P = policy(F, theta)
    u = rng.random(n_samples)
    y = np.minimum((P.cumsum(axis=1) < u[:, None]).sum(axis=1), n_actions - 1).astype(np.int64)
    moth = (trial % n_moths).astype(np.int64)
    names = tuple(f"f{j}" for j in range(p))
    return LogitProblem(F=F, y=y, theta=theta, names=names, trial=trial, moth=moth)
