"""One start of the exact optimizer, climbed in named stages (:class:`Climb`).

The stages of :func:`mothfit.refine.optimize.optimize_exact` from one start (its module
docstring says why each exists):

1. :meth:`Climb.lbfgs_stage`: L-BFGS-B on J, or on the barrier objective
   ``J + mu log(log kappa_max - log kappa)`` of one weight mu, started again with an empty
   memory when it slows; the barrier's weights run down :func:`barrier_schedule`;
2. :meth:`Climb.newton_steps`: projected trust-region Newton steps
   (:func:`mothfit.refine.newton.newton_stage`) where L-BFGS-B hands over;
3. :meth:`Climb.held_fence`: with ``fence="hold"``, after the barrier's first stage, SQP steps
   holding the fence (:func:`mothfit.refine.held_fence.held_fence_stage`);

and :meth:`Climb.run` drives them, counting iterations and evaluations against the budget and
keeping the traces; :meth:`Climb.result` certifies the end point (its KKT residual and
complementarity gap) in a :class:`StartResult`.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numpy as np
from scipy.optimize import minimize

from ..core.errors import InputError
from ..evaluate.gradient import average_reward_gradient
from .held_fence import fence_certificate, held_fence_stage
from .newton import barrier_value, kkt_residual, newton_stage
from .objective import Objective

__all__ = ["REJECTED_VALUE", "StartResult", "Climb", "barrier_schedule", "describe_rejections"]


#: The value L-BFGS-B is given at a rejected point: below every reward (R >= -0.1), with a
#: zero gradient, so that its line search steps back.
REJECTED_VALUE: float = -1.0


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
    trace_value, trace_pg, trace_seconds : ndarray
        J, the certificate (:func:`kkt_residual`: the projected gradient norm unless the
        barrier holds J back) and the seconds since the start's first evaluation, at the
        start and after every iteration.
    n_iter, n_eval : int
        Iterations (L-BFGS-B's and Newton steps) and evaluations of (J, gradient).
    seconds : float
    converged : bool
        The certificate reached ``pgtol`` (in the barrier's last stage).
    message : str
        The last stage's message (scipy's, or "Newton: ..." from ``mothfit.refine.newton``).
    n_rejected : int
        Evaluations rejected: their chain's conditioning beyond the fence
        (``OptimizeConfig.max_condition``), or an untrusted stationary solve.
    n_untrusted : int
        Those of them rejected for an untrusted solve (``mothfit.evaluate.stationary.stationary_solve``).
    n_newton : int
        Of the iterations, projected Newton steps (or the held fence's SQP steps).
    n_restarts : int
        Times L-BFGS-B was started again with a fresh memory (``OptimizeConfig.restart_tol``).
    condition : float
        The conditioning of the end point's chain.
    multiplier : float
        lambda, the fence's multiplier at the end point (0 without the barrier).
    mu : float
        The complementarity gap: with the barrier its last weight, lambda x (log kappa_max -
        log kappa); with the fence held, lambda x (the slack to the held fence), or 0.
    pin : int
        The cell of the end point's largest pi: the cell a later stationary solve of its chain
        should fix (``mothfit.evaluate.stationary.stationary_solve``).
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
    multiplier: float = 0.0
    mu: float = 0.0
    pin: int = 0
    trace_seconds: np.ndarray = field(default=None, repr=False)
    n_untrusted: int = 0
    n_newton: int = 0
    n_restarts: int = 0

    @property
    def pg_norm(self) -> float:
        return float(self.trace_pg[-1])


class Climb:
    """One start of the exact optimizer, stage by stage (the module docstring).

    It holds what the stages share: the counted objective
    (:class:`~mothfit.refine.objective.Objective` of the exact average reward, or ``objective``:
    another quantity with the same interface, its fence at ``config.max_condition``), the
    barrier's weight mu, whether Newton steps or the held fence have taken over, the traces and
    the counters. :meth:`run` is the driver.
    """

    def __init__(self, pf, theta0, reward, weights, config, start: int, kernel=None, progress=None,
                 objective: Objective | None = None):
        theta0 = np.asarray(theta0, dtype=float).copy()
        self.theta0 = theta0 if config.bound is None else np.clip(theta0, -config.bound, config.bound)
        self.config, self.start, self.progress = config, int(start), progress
        limit = np.inf if config.max_condition is None else float(config.max_condition)
        # the counted objective: the exact Eq. (11) average reward's, unless the caller brings its own
        self.obj = (Objective(average_reward_gradient, pf, reward, weights, kernel, limit)
                    if objective is None else objective)
        self.eg0 = eg0 = self.obj(self.theta0)
        if not eg0.trusted:
            raise InputError(f"start {start}: the stationary solve of this theta's reduced chain failed "
                             f"(||pi T - pi||_1 = {eg0.residual:.1e}): its J is not determined")
        if not eg0.condition <= limit:
            raise InputError(f"start {start}: the reduced chain of this theta is ill-conditioned (condition "
                             f"{eg0.condition:.1e} > max_condition {limit:.0e}): its J is not determined")
        self.barrier = config.max_condition is not None and config.fence in ("barrier", "hold")
        self.hold = self.barrier and config.fence == "hold"  # the barrier's first stage, then the fence held
        self.log_limit = float(np.log(limit)) if self.barrier else np.inf
        self.mu, self.held, self.newton, self.curvature = 0.0, False, False, None
        self.stage = self.n_iter = self.n_newton = self.n_restarts = 0
        self.message = ""
        self.trace_v, self.trace_pg, self.trace_t = [eg0.value], [self.certificate(self.theta0, eg0)], [0.0]
        self.t0 = time.perf_counter()

    # ---- the objective of the stage and its certificate
    def multiplier(self, eg, theta=None) -> float:
        """The fence's multiplier: the held fence's least-squares one, or mu / s under the barrier."""
        if self.held:
            return fence_certificate(theta, eg, self.log_limit - self.config.hold_margin, self.config.bound)[1]
        if self.barrier and self.mu > 0:  # s = log kappa_max - log kappa, > 0 inside the fence
            return self.mu / (self.log_limit - np.log(max(eg.condition, 1.0)))
        return 0.0

    def certificate(self, theta, eg) -> float:
        """The KKT residual of the stage's problem at theta."""
        return kkt_residual(theta, eg.gradient, self.multiplier(eg, theta), eg.log_condition_gradient, self.config.bound)

    def fun(self, theta):
        """L-BFGS-B's objective: minus J (with the barrier's term); a rejected point steps back."""
        eg = self.obj(theta)
        if not self.obj.determined(eg):
            return -(REJECTED_VALUE + self.mu * np.log(1e-300)), np.zeros(theta.size)
        value, grad = barrier_value(eg, self.mu, self.log_limit)  # J alone without the barrier
        return -value, -grad

    def callback(self, xk) -> None:
        """After every iteration of every stage: the traces, and a progress line."""
        eg = self.obj(np.asarray(xk))
        self.n_iter += 1
        self.n_newton += bool(self.newton)
        self.trace_v.append(eg.value)
        self.trace_pg.append(self.certificate(xk, eg))
        self.trace_t.append(time.perf_counter() - self.t0)
        if self.progress is not None:
            tag = f"stage {self.stage + 1}, mu {self.mu:.0e}, " if self.barrier and not self.held else ""
            tag += "held-fence step" if self.held else "Newton step" if self.newton else "iteration"
            self.progress(f"{tag} {self.n_iter}: J {eg.value:.6f}, "
                          f"{'KKT residual' if self.barrier else 'projected gradient'} {self.trace_pg[-1]:.2e}, "
                          f"condition {eg.condition:.1e}, {self.obj.n_eval} evaluations "
                          f"({describe_rejections(self.obj.n_rejected, self.obj.n_untrusted)}), {self.trace_t[-1]:.0f} s")

    def budget(self) -> tuple[int, float]:
        """Iterations and evaluations left."""
        c = self.config
        return int(c.max_iter) - self.n_iter, np.inf if c.max_eval is None else int(c.max_eval) - self.obj.n_eval

    # ---- the stages
    def lbfgs_stage(self, theta, gtol: float, last: bool):
        """L-BFGS-B on the stage's objective, started again with an empty memory when it slows
        (``restart_tol``) or stalls; it hands over to Newton steps (``newton_switch``, or a
        stalled last stage) or, with the fence held, ends at its first slow-down."""
        c = self.config
        bounds = None if c.bound is None else [(-c.bound, c.bound)] * theta.size
        ftol = c.newton_switch or c.restart_tol or 0.0
        left, evals = self.budget()
        while left >= 1 and evals >= 1:
            res = minimize(self.fun, theta, jac=True, method="L-BFGS-B", bounds=bounds, callback=self.callback,
                           options={"maxiter": left, "maxfun": int(min(evals, 10**9)), "gtol": gtol, "ftol": ftol,
                                    "maxcor": int(c.memory)})
            theta, self.message = np.asarray(res.x, dtype=float), str(res.message)
            # slowed down (ftol) or stuck (line search), not at the stage's tolerance nor out of budget
            stalled = res.status != 1 and self.certificate(theta, self.obj(theta)) > gtol
            if c.newton_switch is not None or self.hold or not (ftol and stalled) or (res.nit <= 1 and not last):
                self.newton = stalled and (c.newton_switch is not None or last) and not self.hold  # Newton finishes
                return theta  # handed over, done, or (a fresh start that could not move) on to the next stage
            self.n_restarts += 1  # again with an empty memory; in the last stage, stuck: without ftol
            ftol = ftol if res.nit > 1 else 0.0
            left, evals = self.budget()
        return theta

    def newton_steps(self, theta, gtol: float):
        """Projected trust-region Newton steps on the stage's objective (:func:`newton_stage`)."""
        left, evals = self.budget()
        nr = newton_stage(self.obj, theta, self.mu, self.log_limit, self.config.bound, gtol, left, evals,
                          self.curvature, callback=self.callback)
        self.message, self.curvature = nr.message, nr.curvature
        return nr.theta

    def held_fence(self, theta):
        """SQP steps holding the fence ``hold_margin`` inside log kappa_max (:func:`held_fence_stage`)."""
        left, evals = self.budget()
        self.held = self.newton = True
        held = held_fence_stage(self.obj, theta, self.log_limit, self.config.bound, float(self.config.pgtol), left,
                                evals, self.config.hold_margin, callback=self.callback)
        self.message = held.message
        return held

    def run(self) -> StartResult:
        """The driver: the barrier's stages (with ``fence="hold"`` its first only), each by
        L-BFGS-B or Newton steps, then the held fence; the result certified at its end."""
        c, theta, held = self.config, self.theta0, None
        mus = [c.barrier_mu0] if self.hold else barrier_schedule(c) if self.barrier else [0.0]
        for self.stage, mu in enumerate(mus):
            if min(self.budget()) < 1:
                break
            self.mu = float(mu)
            last = self.stage == len(mus) - 1 and not self.hold  # earlier stages need only be near their optimum
            gtol = float(c.pgtol) if last else max(float(c.pgtol), 1e-2 * mu)
            if not self.newton:
                theta = self.lbfgs_stage(theta, gtol, last)
            if self.newton:
                theta = self.newton_steps(theta, gtol)
        if self.hold and min(self.budget()) >= 1:  # the fence held: SQP steps to a KKT point
            held = self.held_fence(theta)
            theta = held.theta
        return self.result(theta, held, mus)

    def result(self, theta, held, mus) -> StartResult:
        """The end point, its certificate and complementarity gap, the traces, the counters."""
        seconds = time.perf_counter() - self.t0
        eg = self.obj(theta)
        pg = self.certificate(theta, eg)
        if held is not None:  # certified with the slack too; the gap lambda c
            converged, gap = held.converged, held.multiplier * max(held.slack, 0.0)
        else:  # the barrier's last stage reached (with fence="hold": its first stage, not held)
            converged, gap = self.mu == mus[-1] and not self.hold and pg <= self.config.pgtol, float(self.mu)
        if self.trace_pg[-1] != pg or self.trace_v[-1] != eg.value:
            self.trace_v.append(eg.value)
            self.trace_pg.append(pg)
            self.trace_t.append(seconds)
        obj = self.obj
        return StartResult(start=self.start, theta0=self.theta0, theta=theta, value0=float(self.eg0.value),
                           value=float(eg.value), trace_value=np.array(self.trace_v), trace_pg=np.array(self.trace_pg),
                           n_iter=int(self.n_iter), n_eval=int(obj.n_eval), seconds=seconds, converged=bool(converged),
                           message=self.message, n_rejected=int(obj.n_rejected), condition=float(eg.condition),
                           multiplier=float(self.multiplier(eg, theta)), mu=gap, pin=int(np.argmax(eg.pi)),
                           trace_seconds=np.array(self.trace_t), n_untrusted=int(obj.n_untrusted),
                           n_newton=int(self.n_newton), n_restarts=int(self.n_restarts))


def describe_rejections(n_rejected: int, n_untrusted: int) -> str:
    """'k rejected' and, when some were, why: beyond the fence or an untrusted solve."""
    return f"{n_rejected} rejected: {n_rejected - n_untrusted} fence, {n_untrusted} solve" if n_rejected else "0 rejected"


def barrier_schedule(config) -> list[float]:
    """The barrier weights mu_0, mu_0 / 10, ..., down to ``config.barrier_mu_min``."""
    n = int(np.floor(np.log10(config.barrier_mu0 / config.barrier_mu_min) + 1e-9)) + 1
    return [config.barrier_mu0 / 10.0 ** k for k in range(max(n - 1, 0))] + [float(config.barrier_mu_min)]
