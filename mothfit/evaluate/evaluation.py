"""Evaluating a policy exactly: the expected average reward of Eq. (3) on the chain of Eq. (11).

:func:`evaluate_policy` builds the reduced chain over cells of paper Eq. (11)
(``mothfit.evaluate.chain``) from the policy's compiled features (``mothfit.policy.compiled``), finds
its stationary distribution pi (``mothfit.evaluate.stationary``) and returns the expected average
reward of Eq. (3), ``R . pi`` (``R`` the reward map of ``mothfit.world.reward``: the reward
collected in the cell moved into), in an :class:`Evaluation`.  Two values are reported side
by side: ``exact``, with the sparse direct solve of pi = pi T, and ``damped``, after the
published 1000 damped steps from the empirical occupancy (see ``mothfit.evaluate.stationary``).

Every evaluation is at fog :data:`FOG_EVAL` = 6.6 m.  The full chain of the MDP over
(cell, heading, previous action), for small grids, is in ``mothfit.evaluate.mdp_chain``.

The names of those modules are re-exported here (``__all__``), so that
``from mothfit.evaluate import PolicyFeatures, reduced_chain, full_chain_average_reward``
keeps working; library modules import them from their own modules.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace

import numpy as np

from ..core.errors import InputError
from ..policy.compiled import PolicyFeatures
from .chain import reduced_chain
from .gradient import average_reward_gradient
from .simulation import Simulation, SimulationConfig, simulate
from .stationary import UNIFORM_MIX, damped_iteration, stationary_distribution

__all__ = ["Evaluation", "damped_start", "evaluate_policy", "PolicyAssessment", "assess", "assess_policy"]



@dataclass(frozen=True)
class Evaluation:
    """The evaluation of one policy.

    Attributes
    ----------
    exact : float
        ``R . pi`` with the exact stationary distribution.
    damped : float
        ``R . p`` after the published damped iteration.
    pi, p_damped : ndarray of shape (n_x, n_y)
    residual : float
        ``||pi T - pi||_1``.
    seconds : dict
        Wall-clock seconds of the chain, the solve and the damped iteration.
    """

    exact: float
    damped: float
    pi: np.ndarray = field(repr=False)
    p_damped: np.ndarray = field(repr=False)
    residual: float
    seconds: dict

    def to_dict(self) -> dict:
        return {"exact": self.exact, "damped": self.damped, "residual": self.residual,
                "seconds": self.seconds}


def damped_start(start: np.ndarray | None, n_cells: int) -> np.ndarray:
    """Start of the published damped iteration: the occupancy mixed with 1% uniform, or uniform."""
    uniform = np.full(n_cells, 1.0 / n_cells)
    if start is None:
        return uniform
    occ = np.asarray(start, dtype=float).ravel()
    return (1.0 - UNIFORM_MIX) * occ / occ.sum() + UNIFORM_MIX * uniform


def evaluate_policy(pf: PolicyFeatures, theta, reward: np.ndarray, weights,
                    start: np.ndarray | None = None, kernel: np.ndarray | None = None,
                    damped: bool = True) -> Evaluation:
    """Exact and published expected average reward of a policy (Eqs. 3 and 11).

    Parameters
    ----------
    pf : PolicyFeatures
    theta : array_like of shape (p,)
    reward : ndarray of shape (n_x, n_y)
        One-step reward map (``mothfit.world.reward.reward_map``).
    weights : array_like of shape (19,)
        Previous-action distribution (:func:`action_frequencies`).
    start : ndarray of shape (n_x, n_y) or (n_cells,), optional
        Start of the damped iteration: the empirical occupancy, mixed here with 1% uniform;
        uniform if omitted (artificial forests).
    kernel : ndarray, optional
    damped : bool
        Also run the published damped iteration.
    """
    g = pf.grid
    R = np.asarray(reward, dtype=float)
    if R.shape != g.shape:
        raise InputError(f"reward map shape {R.shape} differs from the grid {g.shape}")
    t0 = time.perf_counter()
    T = reduced_chain(pf, theta, weights, kernel)
    t1 = time.perf_counter()
    pi, res = stationary_distribution(T, g.shape)
    t2 = time.perf_counter()
    r = R.ravel()
    pd_ = damped_iteration(T, damped_start(start, g.n_cells)) if damped else np.full(g.n_cells, np.nan)
    t3 = time.perf_counter()
    return Evaluation(float(r @ pi), float(r @ pd_), pi.reshape(g.shape), pd_.reshape(g.shape),
                      res, {"chain": t1 - t0, "stationary": t2 - t1, "damped": t3 - t2})


# --------------------------------------------------------------------------------------------
# three ways at once: exact (with its gradient), damped, simulated


@dataclass(frozen=True)
class PolicyAssessment:
    """One policy measured three ways in one forest.

    Attributes
    ----------
    features : tuple of str
    theta : ndarray of shape (p,)
    evaluation : Evaluation
        Exact and damped average reward of the reduced chain (Eq. 11).
    gradient : ndarray of shape (p,)
        dJ/dtheta of the exact value (``mothfit.evaluate.gradient``).
    simulated : Simulation or None
        The full-MDP Monte Carlo (``mothfit.evaluate.simulation``), when asked for.
    condition : float
        Conditioning of the reduced chain (``mothfit.evaluate.gradient.ExactGradient.condition``):
        above ``mothfit.evaluate.gradient.MAX_CONDITION`` the exact value is not determined.
    """

    features: tuple
    theta: np.ndarray
    evaluation: Evaluation
    gradient: np.ndarray
    simulated: Simulation | None = None
    condition: float = float("nan")

    def to_dict(self) -> dict:
        """The record of a policy in evaluation.json."""
        return {"features": list(self.features), "theta": list(map(float, self.theta)),
                "exact": self.evaluation.exact, "damped": self.evaluation.damped,
                "residual": self.evaluation.residual, "condition": self.condition,
                "gradient": list(map(float, self.gradient)),
                "simulated": None if self.simulated is None else self.simulated.to_dict(),
                "seconds": self.evaluation.seconds}


def assess(pf: PolicyFeatures, theta, reward: np.ndarray, weights, occupancy: np.ndarray | None = None,
           simulation: SimulationConfig | None = None, seed: int = 0, n_jobs: int | None = None,
           kernel: np.ndarray | None = None, max_memory=None, pin: int = 0) -> PolicyAssessment:
    """Exact value and gradient (one pass, one LU), damped value and, optionally, simulation.

    ``occupancy`` (the data's, over cells) starts the damped iteration and the simulated
    agents; None means uniform (artificial forests). ``simulation`` needs ``pf`` over all 72
    headings; its ``start`` is set from ``occupancy``. ``pin`` is the cell the stationary solve
    fixes first (``mothfit.evaluate.stationary.stationary_solve``; the exact optimizer's end point gives
    its own).

    Warns
    -----
    RuntimeWarning
        The stationary solve is not trusted (``mothfit.evaluate.stationary``): the exact value is not
        determined.
    """
    g = pf.grid
    theta = np.asarray(theta, dtype=float).ravel()
    eg = average_reward_gradient(pf, theta, reward, weights, kernel, pin=pin)
    if not eg.trusted:
        warnings.warn(f"the stationary solve of this policy's reduced chain failed (||pi T - pi||_1 = "
                      f"{eg.residual:.1e}): its exact value {eg.value:.6g} is not determined", RuntimeWarning,
                      stacklevel=2)
    t0 = time.perf_counter()
    pd_ = damped_iteration(eg.chain, damped_start(occupancy, g.n_cells))
    seconds = {"chain": eg.seconds["chain"], "stationary": eg.seconds["stationary"],
               "adjoint": eg.seconds["adjoint"], "derivative": eg.seconds["derivative"], "damped": time.perf_counter() - t0}
    ev = Evaluation(eg.value, float(np.asarray(reward, dtype=float).ravel() @ pd_), eg.pi,
                    pd_.reshape(g.shape), eg.residual, seconds)
    sim = None
    if simulation is not None:
        cfg = replace(simulation, start="occupancy" if occupancy is not None else "uniform")
        sim = simulate(pf, theta, reward, weights, cfg, occupancy=occupancy, seed=seed, n_jobs=n_jobs,
                       kernel=kernel, max_memory=max_memory)
        ev.seconds["simulated"] = sim.seconds
    return PolicyAssessment(tuple(pf.names), theta, ev, eg.gradient, sim, eg.condition)


def assess_policy(world, table, tf, simulation: SimulationConfig | None = None, seed: int = 0,
                  n_jobs: int | None = None, max_memory=None) -> PolicyAssessment:
    """:func:`assess` of a theta.json (``ThetaFile``) in a ``mothfit.world.builder.World``."""
    pf = world.policy_features(tf.features, tf.standardization, table=table)
    return assess(pf, tf.theta_array, world.reward, world.weights, world.occupancy, simulation, seed,
                  n_jobs, max_memory=max_memory)
