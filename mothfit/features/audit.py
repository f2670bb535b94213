"""The feature audit, library part: per-feature summaries of raw features over the data
samples, and the long (sample, action) table of them.

:func:`audit_table` and :func:`long_table` are what ``python -m mothfit.features`` writes
(:mod:`mothfit.cli.features`); its figures are drawn by :mod:`mothfit.core.plotting`.
"""

from __future__ import annotations

from typing import Sequence

import numpy as np
import pandas as pd

from ..mdp.grid import N_ACTIONS
from .registry import FEATURES
from .standardization import Standardization

__all__ = ["audit_table", "long_table"]


def audit_table(raw: np.ndarray, y: np.ndarray, names: Sequence[str],
                standardization: Standardization | None = None) -> tuple[pd.DataFrame, pd.DataFrame]:
    """Per-feature audit of raw features (n, 19, p) with chosen actions y (n,).

    Returns
    -------
    (table, correlation) : DataFrames
        ``table``: one row per feature with its symbol, raw min / max, mean, std, share of
        zeros, mean at the chosen action, the correlation over all (sample, action) pairs
        of the feature with the indicator "this action was chosen", and the
        standardization's shift and scale; ``correlation``: the features' correlation
        matrix over all (sample, action) pairs.
    """
    n, m, p = raw.shape
    flat = raw.reshape(n * m, p)
    chosen = np.zeros((n, m))
    chosen[np.arange(n), y] = 1.0
    chosen = chosen.ravel()
    rows = []
    for i, name in enumerate(names):
        v = flat[:, i]
        ok = np.isfinite(v)
        sd = v[ok].std()
        corr = float(np.corrcoef(v[ok], chosen[ok])[0, 1]) if sd > 0 else float("nan")
        rows.append({
            "feature": name, "symbol": FEATURES[name].symbol,
            "min": float(v[ok].min()), "max": float(v[ok].max()),
            "mean": float(v[ok].mean()), "std": float(sd), "share_zero": float((v[ok] == 0).mean()),
            "mean_at_chosen": float(raw[np.arange(n), y, i].mean()),
            "corr_with_chosen": corr,
            "shift": standardization.shift[i] if standardization else float("nan"),
            "scale": standardization.scale[i] if standardization else float("nan"),
        })
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.corrcoef(flat[np.isfinite(flat).all(axis=1)], rowvar=False)
    corr = pd.DataFrame(np.atleast_2d(c), index=list(names), columns=list(names))
    return pd.DataFrame(rows), corr


def long_table(raw: np.ndarray, sample: np.ndarray, names: Sequence[str]) -> pd.DataFrame:
    """One row per (sample, action): columns ``sample``, ``action`` and one per feature."""
    n = raw.shape[0]
    cols = {"sample": np.repeat(np.asarray(sample, dtype=np.int64), N_ACTIONS),
            "action": np.tile(np.arange(N_ACTIONS, dtype=np.int64), n)}
    for i, name in enumerate(names):
        cols[name] = raw[..., i].ravel()
    return pd.DataFrame(cols)
