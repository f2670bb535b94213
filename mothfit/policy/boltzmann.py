"""The Boltzmann policy mu(u | x; theta) of paper Eq. (2).

A feature tensor ``F`` of shape (n_states, n_actions, n_features) holds phi(x_i, u) for
every state and action; the scores are ``U = F @ theta`` and::

    mu(u | x_i; theta) = exp(U[i, u]) / sum_v exp(U[i, v])            (Eq. 2)

and the gradient of the log-policy, the compatible features of the actor-critic, is::

    psi(x_i, u) = phi(x_i, u) - sum_v mu(v | x_i) phi(x_i, v)          (Eq. 8)
"""

from __future__ import annotations

import numpy as np
from scipy.special import log_softmax, softmax

__all__ = ["scores", "log_policy", "policy", "compatible_features"]


def scores(F: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """Scores ``theta' phi(x, u)``, shape F.shape[:-1]."""
    return np.asarray(F) @ np.asarray(theta, dtype=float)


def log_policy(F: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """log mu(u | x; theta) for every state and action (numerically stable)."""
    return log_softmax(scores(F, theta), axis=-1)


def policy(F: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """mu(u | x; theta) of Eq. (2): rows over the action axis sum to one."""
    return softmax(scores(F, theta), axis=-1)


def compatible_features(F: np.ndarray, theta: np.ndarray) -> np.ndarray:
    """psi(x, u) = grad_theta log mu(u | x; theta) (Eq. 8), same shape as ``F``."""
    p = policy(F, theta)
    return F - np.einsum("...a,...af->...f", p, F)[..., None, :]
