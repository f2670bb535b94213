"""The exact optimizer: L-BFGS-B on the Eq. (11) average reward, beside the actor-critic.

Algorithm 1 (``mothfit.actor_critic``) climbs J(theta) from noisy samples; here J and its
exact gradient (``mothfit.gradient``) are computed on the reduced chain itself, so a
quasi-Newton method can climb to a stationary point and certify it by the projected gradient
norm. J is not concave: several starts (the moth theta, perturbations of it, or the best
actor-critic runs) and the best end point kept.

    maximize_theta  J(theta) = R . pi(theta)   subject to  |theta_j| <= bound (optional)
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable, Sequence

import numpy as np
from scipy.optimize import minimize

from ._io import InputError
from .gradient import average_reward_gradient
from .policy_features import PolicyFeatures

__all__ = ["DEFAULT_BOUND", "MAX_CONDITION", "REJECTED_VALUE", "OptimizeConfig", "StartResult", "ExactOptimum", "projected_gradient_norm",
           "perturbed_starts", "optimize_exact"]


#: Default box |theta_j| <= 100 of the exact optimizer (the paper's refined weights reach 66.5).
DEFAULT_BOUND: float = 100.0
#: Largest conditioning ``ExactGradient.condition`` (steps for the chain to forget its start)
#: at which J is trusted: rounding of the chain's entries (1e-16) moves J by up to about
#: condition x 1e-16, here 1e-6, what a line search comparing values needs (the experimental
#: forest's moth policy: about 10^4; an unguarded optimizer climbed to 2.5e16, where J jumped
#: from 0.62 to 0.01 as theta moved by 1e-3).
MAX_CONDITION: float = 1e10
#: The value L-BFGS-B is given at a rejected point: below every reward (R >= -0.1), with a
#: zero gradient, so that its line search steps back.
REJECTED_VALUE: float = -1.0


@dataclass(frozen=True)
class OptimizeConfig:
    """Settings of :func:`optimize_exact`.

    Attributes
    ----------
    max_iter : int
        L-BFGS-B iterations per start.
    pgtol : float
        Stop when the projected gradient's largest entry falls below this.
    bound : float or None
        Box ``|theta_j| <= bound`` (default :data:`DEFAULT_BOUND`). None leaves theta free;
        then J's supremum is approached by ever more deterministic policies (theta -> inf,
        where the gradient vanishes), and an unbounded run ends far out at a saturated policy.
    memory : int
        L-BFGS-B's number of stored corrections.
    max_condition : float or None
        Points whose chain's ``condition`` exceeds this are rejected (default
        :data:`MAX_CONDITION`); None trusts every J.
    """

    max_iter: int = 300
    pgtol: float = 1e-8
    bound: float | None = DEFAULT_BOUND
    memory: int = 10
    max_condition: float | None = MAX_CONDITION

    def __post_init__(self) -> None:
        if not isinstance(self.max_iter, (int, np.integer)) or self.max_iter < 1:
            raise InputError(f"The 'max_iter' parameter must be an int >= 1. Got {self.max_iter!r} instead.")
        if not (self.pgtol > 0):
            raise InputError(f"The 'pgtol' parameter must be a float > 0. Got {self.pgtol!r} instead.")
        if self.bound is not None and not (np.isfinite(self.bound) and self.bound > 0):
            raise InputError(f"The 'bound' parameter must be a float > 0 or None. Got {self.bound!r} instead.")
        if self.max_condition is not None and not (self.max_condition > 0):
            raise InputError(f"The 'max_condition' parameter must be a float > 0 or None. Got {self.max_condition!r} instead.")

    def to_dict(self) -> dict:
        return {"method": "L-BFGS-B (scipy)", "max_iter": int(self.max_iter), "pgtol": self.pgtol,
                "bound": self.bound, "memory": int(self.memory), "max_condition": self.max_condition}


@dataclass(frozen=True)
class StartResult:
    """One start of the optimizer.

    Attributes
    ----------
    start : int
    theta0, theta : ndarray of shape (p,)
        Start and end point.
    value0, value : float
        J at both.
    trace_value, trace_pg : ndarray
        J and the projected gradient norm at the start and after every iteration.
    n_iter, n_eval : int
        Iterations and evaluations of (J, gradient).
    seconds : float
    converged : bool
        The projected gradient norm reached ``pgtol``.
    message : str
        scipy's message.
    n_rejected : int
        Evaluations rejected for their chain's conditioning (``OptimizeConfig.max_condition``).
    condition : float
        The conditioning of the end point's chain.
    """

    start: int
    theta0: np.ndarray
    theta: np.ndarray
    value0: float
    value: float
    trace_value: np.ndarray = field(repr=False)
    trace_pg: np.ndarray = field(repr=False)
    n_iter: int
    n_eval: int
    seconds: float
    converged: bool
    message: str
    n_rejected: int = 0
    condition: float = float("nan")

    @property
    def pg_norm(self) -> float:
        return float(self.trace_pg[-1])


@dataclass(frozen=True)
class ExactOptimum:
    """All starts and the best end point."""

    starts: tuple
    config: OptimizeConfig

    @property
    def best(self) -> StartResult:
        return max(self.starts, key=lambda s: s.value)


def projected_gradient_norm(theta: np.ndarray, grad: np.ndarray, bound: float | None) -> float:
    """Largest entry of the gradient of J projected on the box (ascent directions only)."""
    g = np.asarray(grad, dtype=float).copy()
    if bound is not None:
        g[(theta >= bound) & (g > 0)] = 0.0
        g[(theta <= -bound) & (g < 0)] = 0.0
    return float(np.max(np.abs(g))) if g.size else 0.0


def perturbed_starts(theta0, k: int, seed: int = 0, scale: float = 0.5) -> list[np.ndarray]:
    """``k`` starts around ``theta0``: theta0 + scale * max(|theta0|, 1) * N(0, 1), seeded."""
    theta0 = np.asarray(theta0, dtype=float)
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(0x5EED,)))
    return [theta0 + scale * np.maximum(np.abs(theta0), 1.0) * rng.standard_normal(theta0.size)
            for _ in range(int(k))]


def _one_start(pf, theta0, reward, weights, config, start, kernel, progress=None) -> StartResult:
    theta0 = np.asarray(theta0, dtype=float).copy()
    if config.bound is not None:
        theta0 = np.clip(theta0, -config.bound, config.bound)
    cache: dict = {}
    n_eval, n_rejected, condition = [0], [0], {}
    limit = np.inf if config.max_condition is None else float(config.max_condition)

    def evaluate(theta):
        key = theta.tobytes()
        if key not in cache:
            cache.clear()
            eg = average_reward_gradient(pf, theta, reward, weights, kernel)
            n_eval[0] += 1
            condition[key] = eg.condition
            if eg.condition <= limit:
                cache[key] = (eg.value, eg.gradient)
            else:  # J is not determined here: step back
                n_rejected[0] += 1
                cache[key] = (REJECTED_VALUE, np.zeros_like(eg.gradient))
        return cache[key]

    def fun(theta):
        J, g = evaluate(theta)
        return -J, -g

    J0, g0 = evaluate(theta0)
    if n_rejected[0]:
        raise InputError(f"start {start}: the reduced chain of this theta is ill-conditioned (condition "
                         f"{condition[theta0.tobytes()]:.1e} > max_condition {limit:.0e}): its J is not determined")
    trace_v, trace_pg = [J0], [projected_gradient_norm(theta0, g0, config.bound)]

    def callback(xk):
        J, g = evaluate(np.asarray(xk))
        trace_v.append(J)
        trace_pg.append(projected_gradient_norm(xk, g, config.bound))
        if progress is not None:
            progress(f"iteration {len(trace_v) - 1}: J {J:.6f}, projected gradient {trace_pg[-1]:.2e}, "
                     f"{n_eval[0]} evaluations ({n_rejected[0]} rejected), {time.perf_counter() - t0:.0f} s")

    bounds = None if config.bound is None else [(-config.bound, config.bound)] * theta0.size
    t0 = time.perf_counter()
    res = minimize(fun, theta0, jac=True, method="L-BFGS-B", bounds=bounds, callback=callback,
                   options={"maxiter": int(config.max_iter), "gtol": float(config.pgtol), "ftol": 0.0,
                            "maxcor": int(config.memory)})
    seconds = time.perf_counter() - t0
    theta = np.asarray(res.x, dtype=float)
    J, g = evaluate(theta)
    pg = projected_gradient_norm(theta, g, config.bound)
    if trace_pg[-1] != pg:
        trace_v.append(J)
        trace_pg.append(pg)
    return StartResult(int(start), theta0, theta, float(J0), float(J), np.array(trace_v), np.array(trace_pg),
                       int(res.nit), int(n_eval[0]), seconds, bool(pg <= config.pgtol), str(res.message),
                       int(n_rejected[0]), float(condition.get(theta.tobytes(), np.nan)))


def optimize_exact(pf: PolicyFeatures, starts: Sequence, reward: np.ndarray, weights,
                   config: OptimizeConfig = OptimizeConfig(), kernel: np.ndarray | None = None,
                   log: Callable[[str], None] | None = None,
                   progress: Callable[[str], None] | None = None) -> ExactOptimum:
    """Maximize J(theta) of Eq. (11) by L-BFGS-B with the exact gradient, from each start.

    Parameters
    ----------
    pf : PolicyFeatures
        Over the evaluation headings (``mothfit.chain.eval_headings``) at least.
    starts : sequence of array_like of shape (p,)
        Start points (the moth theta first, by convention).
    reward : ndarray of shape (n_x, n_y)
    weights : array_like of shape (19,)
    config : OptimizeConfig
    log : callable, optional
        Receives one line per finished start.
    progress : callable, optional
        Receives one line per iteration (J, projected gradient norm, evaluations, seconds).

    Returns
    -------
    ExactOptimum
        Every start's end point, trace and certificate; ``best`` the highest J.
    """
    starts = [np.asarray(s, dtype=float).ravel() for s in starts]
    if not starts:
        raise InputError("optimize_exact needs at least one start")
    for s in starts:
        pf.coef(s)  # length check
        if not np.isfinite(s).all():
            raise InputError("optimize_exact: a start holds non-finite values")
    out = []
    for i, s in enumerate(starts):
        r = _one_start(pf, s, reward, weights, config, i, kernel, progress)
        out.append(r)
        if log is not None:
            log(f"start {i + 1}/{len(starts)}: J {r.value0:.6f} -> {r.value:.6f}, projected gradient "
                f"{r.pg_norm:.2e}, {r.n_iter} iterations, {r.seconds:.1f} s ({r.message})")
    return ExactOptimum(tuple(out), config)
