"""Synthetic conditional-logit problems with a known theta, for tests and examples.

Features are drawn at random and each label from the Boltzmann policy of paper Eq. (2)
with the generating theta, so a consistent estimator recovers theta as n grows.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .policy import policy

__all__ = ["LogitProblem", "make_logit_problem"]


@dataclass(frozen=True)
class LogitProblem:
    """A synthetic data set shaped like :class:`mothfit.design.Design`.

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
