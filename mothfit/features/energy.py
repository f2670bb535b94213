"""The energy features E_1, E_2, E of the 19 actions: exact means of three turn-cost profiles
over each action's visual segment.

They depend on the action only (not on the state): the mean over OSD segment u (relative
angles ``OSD_EDGES[u]..OSD_EDGES[u+1]`` of :mod:`mothfit.features.visibility`) of |a| / (pi/2),
2 (1 / (1 + exp(-3|a| / (pi/2))) - 1/2) and exp(-a^2 / (pi/3)^2), each from its
antiderivative (no quadrature).
"""

from __future__ import annotations

from functools import lru_cache

import numpy as np
from scipy.special import erf

from . import visibility as vis

__all__ = ["ENERGY_LOGISTIC_SLOPE", "ENERGY_GAUSS_WIDTH", "energy_profiles"]

#: Energy(logistic): slope c of 1 / (1 + exp(-c |a|)), c = 3 / (pi/2).
ENERGY_LOGISTIC_SLOPE: float = 3.0 / (np.pi / 2)
#: Energy: width sigma of the Gaussian profile exp(-a^2 / sigma^2), sigma = pi/3.
ENERGY_GAUSS_WIDTH: float = np.pi / 3


def _mean_abs(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Mean of |x| over [a, b]."""
    return (np.sign(b) * b * b - np.sign(a) * a * a) / 2 / (b - a)


def _mean_logistic(a: np.ndarray, b: np.ndarray, c: float) -> np.ndarray:
    """Mean over [a, b] of 2 (sigmoid(c |x|) - 1/2), from its antiderivative."""
    def H(t):  # antiderivative of sigmoid(c|x|) - 1/2, odd in t
        at = np.abs(t)
        return np.sign(t) * ((np.logaddexp(0.0, c * at) - np.log(2.0)) / c - at / 2)
    return 2 * (H(b) - H(a)) / (b - a)


def _mean_gauss(a: np.ndarray, b: np.ndarray, s: float) -> np.ndarray:
    """Mean over [a, b] of exp(-x^2 / s^2)."""
    return s * np.sqrt(np.pi) / 2 * (erf(b / s) - erf(a / s)) / (b - a)


@lru_cache(maxsize=1)
def _energy_cached() -> dict[str, np.ndarray]:
    a, b = vis.OSD_EDGES[:-1], vis.OSD_EDGES[1:]
    out = {
        "Energy(linear)": _mean_abs(a, b) / (np.pi / 2),
        "Energy(logistic)": _mean_logistic(a, b, ENERGY_LOGISTIC_SLOPE),
        "Energy": _mean_gauss(a, b, ENERGY_GAUSS_WIDTH),
    }
    for v in out.values():
        v.setflags(write=False)
    return out


def energy_profiles() -> dict[str, np.ndarray]:
    """The three energy features of the 19 actions (exact segment means), name -> (19,).

    They depend on the action only: the mean over OSD segment u (relative angles
    ``OSD_EDGES[u]..OSD_EDGES[u+1]``) of the profiles |a| / (pi/2),
    2 (1 / (1 + exp(-3|a| / (pi/2))) - 1/2) and exp(-a^2 / (pi/3)^2).
    """
    return dict(_energy_cached())
