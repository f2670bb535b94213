"""The exact optimizer: L-BFGS-B on the Eq. (11) average reward, beside the actor-critic.

Algorithm 1 (``mothfit.refine.actor_critic``) climbs J(theta) from noisy samples; here J and its
exact gradient (``mothfit.evaluate.gradient``) are computed on the reduced chain itself, so a
quasi-Newton method can climb to a stationary point and certify it. J is not concave:
several starts (the moth theta, perturbations of it, or the best actor-critic runs) and the
best end point kept.

    maximize_theta  J(theta) = R . pi(theta)
    subject to      log kappa(theta) <= log kappa_max,   |theta_j| <= bound (optional)

kappa is the chain's conditioning (``ExactGradient.condition``, steps to forget the start):
where a policy nearly closes a set of cells on itself kappa grows without bound and J is no
longer determined by the arithmetic. On the experimental forest J climbs towards such
policies, so the fence is where the optimum lies (``docs/evaluate.md``). Three ways to keep it:

* ``fence="barrier"``: a log barrier, L-BFGS-B on
  ``J + mu log(log kappa_max - log kappa)`` for mu = 1e-2, 1e-3, ..., 1e-6, each stage from
  the last one's end (``d log kappa / dtheta`` by a second adjoint solve,
  :func:`mothfit.evaluate.gradient.log_condition_gradient`). Every iterate lies inside the fence; the
  end point is certified by the KKT residual (:func:`kkt_residual`) with the multiplier
  ``lambda = mu / (log kappa_max - log kappa)``, whose complementarity gap ``lambda s`` is
  the last mu (1e-6, the resolution of J at kappa_max).
* ``fence="hold"`` (default): the barrier's first stage (mu_0) by L-BFGS-B until it slows, then the
  fence held ``hold_margin`` inside log kappa_max as a constraint of its own, by trust-region
  SQP steps (:func:`mothfit.refine.held_fence.held_fence_stage`) to a KKT point of
  ``log kappa <= log kappa_max - hold_margin``, certified with the least-squares multiplier.
* ``fence="reject"``: points beyond the fence get the value :data:`REJECTED_VALUE` and a zero
  gradient, so that L-BFGS-B's line search steps back. It does not see the fence coming: on
  the experimental forest it spent 16 of 43 evaluations on rejected points (docs/benchmarks.md).

When L-BFGS-B slows (gains below ``restart_tol``) or its line search fails, it starts again
with an empty memory; or, with ``newton_switch`` set, projected trust-region Newton steps
(:func:`mothfit.refine.newton.newton_stage`) take over for that stage and the later ones; they also
finish a last stage where a fresh L-BFGS-B cannot move (its unit first step is too long there).

Each start is climbed by :class:`mothfit.refine.climb.Climb`, a driver of those named stages.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Callable, Sequence

import numpy as np

from ..core.errors import InputError
from ..evaluate.gradient import MAX_CONDITION
from ..policy.compiled import PolicyFeatures
from .climb import REJECTED_VALUE, Climb, StartResult, barrier_schedule, describe_rejections
from .held_fence import HOLD_MARGIN
from .newton import kkt_residual, projected_gradient_norm

__all__ = ["DEFAULT_BOUND", "MAX_CONDITION", "REJECTED_VALUE", "FENCES", "DEFAULT_FENCE", "BARRIER_MU0", "BARRIER_MU_MIN",
           "NEWTON_SWITCH", "RESTART_TOL",
           "OptimizeConfig", "StartResult", "ExactOptimum", "projected_gradient_norm", "kkt_residual",
           "barrier_schedule", "perturbed_starts", "describe_rejections", "optimize_exact"]


#: Default box |theta_j| <= 100 of the exact optimizer (the paper's refined weights reach 66.5).
DEFAULT_BOUND: float = 100.0
#: How the conditioning fence is kept: a log barrier; the barrier's first stage, then the
#: fence held as a constraint; or rejection of the points beyond it.
FENCES: tuple = ("barrier", "hold", "reject")
#: The default of ``OptimizeConfig.fence``: the only one that certified an optimum of the
#: experimental forest, where the fence binds (docs/evaluate.md).
DEFAULT_FENCE: str = "hold"
#: First weight mu of the log barrier: its pull (mu / s) d log kappa against J's gradient
#: (about 1e-2 near the experimental forest's optima). With 1e-2 a climb there keeps away
#: from the fence and goes higher on the same budget; with 1e-4 it reaches the fence and
#: follows it (docs/benchmarks.md).
BARRIER_MU0: float = 1e-2
#: A switch for the Newton stage (``OptimizeConfig.newton_switch``; off by default): L-BFGS-B
#: hands over to projected Newton steps (``mothfit.refine.newton``) when an iteration raises the
#: objective by less than this (relative to max(|f|, 1): scipy's ``ftol``), or its line
#: search fails. On the small test forest it certifies with fewer evaluations; on the
#: experimental forest L-BFGS-B alone finished the barrier stages sooner (docs/benchmarks.md).
NEWTON_SWITCH: float = 1e-5
#: A relative gain per iteration below which L-BFGS-B starts again with an empty memory
#: (``OptimizeConfig.restart_tol``, the default): a run without it once spent 100 evaluations of the
#: first stage in failing line searches; in a later pair of runs the two were even (docs/evaluate.md).
RESTART_TOL: float = 1e-6
#: Last weight mu of the log barrier: the complementarity gap of the end point, about the
#: resolution of J at :data:`MAX_CONDITION` (1e10 x 1e-16).
BARRIER_MU_MIN: float = 1e-6


@dataclass(frozen=True)
class OptimizeConfig:
    """Settings of :func:`optimize_exact`.

    Attributes
    ----------
    max_iter : int
        L-BFGS-B iterations per start.
    max_eval : int or None
        Evaluations of (J, gradient) per start, the start's included (None: no limit beyond
        L-BFGS-B's own); a budget that compares methods fairly. L-BFGS-B checks it after each
        iteration, so a line search under way may add a few.
    pgtol : float
        Stop when the certificate (:func:`kkt_residual`: the projected gradient of the
        Lagrangian) falls below this.
    bound : float or None
        Box ``|theta_j| <= bound`` (default :data:`DEFAULT_BOUND`). None leaves theta free;
        then J's supremum is approached by ever more deterministic policies (theta -> inf,
        where the gradient vanishes), and an unbounded run ends far out at a saturated policy.
    memory : int
        L-BFGS-B's number of stored corrections.
    max_condition : float or None
        kappa_max: the fence on the chain's ``condition`` (default :data:`MAX_CONDITION`);
        None trusts every J (plain L-BFGS-B).
    fence : {"barrier", "hold", "reject"}
        How the fence is kept (module docstring; default :data:`DEFAULT_FENCE`, "hold").
    hold_margin : float
        With ``fence="hold"``: the fence is held at log kappa_max - hold_margin
        (:data:`mothfit.refine.held_fence.HOLD_MARGIN`).
    barrier_mu0, barrier_mu_min : float
        First and last barrier weight (:data:`BARRIER_MU0`, :data:`BARRIER_MU_MIN`), a factor
        10 between stages; ``max_iter`` counts the iterations of all stages.
    newton_switch : float or None
        L-BFGS-B's smallest relative gain per iteration before projected Newton steps take
        over, for that stage and the later ones (e.g. :data:`NEWTON_SWITCH`); None (default):
        L-BFGS-B alone.
        ``max_iter`` and ``max_eval`` count the Newton steps and the Hessians' differences.
    restart_tol : float or None
        Without the Newton stage: when an L-BFGS-B iteration raises the objective by less than
        this (relative, scipy's ``ftol``) or its line search fails, before the stage's
        tolerance, L-BFGS-B starts again from that point with an empty memory (default
        :data:`RESTART_TOL`). When a fresh start cannot move either, the stage ends there (the
        last stage goes on without the gain test). None: one L-BFGS-B run per stage. Either way a
        last stage left short of ``pgtol`` within budget is finished by projected Newton steps.
    """

    max_iter: int = 300
    max_eval: int | None = None
    pgtol: float = 1e-8
    bound: float | None = DEFAULT_BOUND
    memory: int = 10
    max_condition: float | None = MAX_CONDITION
    fence: str = DEFAULT_FENCE
    barrier_mu0: float = BARRIER_MU0
    barrier_mu_min: float = BARRIER_MU_MIN
    newton_switch: float | None = None
    restart_tol: float | None = RESTART_TOL
    hold_margin: float = HOLD_MARGIN

    def __post_init__(self) -> None:
        if not isinstance(self.max_iter, (int, np.integer)) or self.max_iter < 1:
            raise InputError(f"--max-iter must be an int >= 1. Got {self.max_iter!r} instead.")
        if self.max_eval is not None and (not isinstance(self.max_eval, (int, np.integer)) or self.max_eval < 2):
            raise InputError(f"--max-eval must be an int >= 2 or none. Got {self.max_eval!r} instead.")
        if not (self.pgtol > 0):
            raise InputError(f"--pgtol must be a float > 0. Got {self.pgtol!r} instead.")
        if self.bound is not None and not (np.isfinite(self.bound) and self.bound > 0):
            raise InputError(f"--bound must be a float > 0 or none. Got {self.bound!r} instead.")
        if self.max_condition is not None and not (self.max_condition > 0):
            raise InputError(f"--max-condition must be a float > 0 or none. Got {self.max_condition!r} instead.")
        if self.fence not in FENCES:
            raise InputError(f"--fence must be one of {list(FENCES)}. Got {self.fence!r} instead.")
        if not (0 < self.barrier_mu_min <= self.barrier_mu0):
            raise InputError(f"--barrier-mu0 must be a float >= the barrier's last weight {self.barrier_mu_min!r} > 0. "
                             f"Got {self.barrier_mu0!r} instead.")
        if not (np.isfinite(self.hold_margin) and self.hold_margin > 0):
            raise InputError(f"--hold-margin must be a float > 0. Got {self.hold_margin!r} instead.")
        for name in ("newton_switch", "restart_tol"):  # relative gains per iteration
            if getattr(self, name) is not None and not (0 < getattr(self, name) < 1):
                raise InputError(f"--{name.replace('_', '-')} must be a float in (0, 1) or none. Got "
                                 f"{getattr(self, name)!r} instead.")

    def to_dict(self) -> dict:
        """The settings, with ``method`` naming the algorithm (not a field)."""
        method = "L-BFGS-B (scipy)" + (", then SQP steps holding the fence" if self.fence == "hold" else
                                       "" if self.newton_switch is None else ", then projected Newton")
        return {"method": method, "max_iter": int(self.max_iter),
                "max_eval": None if self.max_eval is None else int(self.max_eval), "pgtol": self.pgtol,
                "bound": self.bound, "memory": int(self.memory), "max_condition": self.max_condition,
                "fence": self.fence, "barrier_mu0": self.barrier_mu0, "barrier_mu_min": self.barrier_mu_min,
                "newton_switch": self.newton_switch, "restart_tol": self.restart_tol, "hold_margin": self.hold_margin}


@dataclass(frozen=True)
class ExactOptimum:
    """All starts and the best end point."""

    starts: tuple
    config: OptimizeConfig

    @property
    def best(self) -> StartResult:
        return max(self.starts, key=lambda s: s.value)


def perturbed_starts(theta0, k: int, seed: int = 0, scale: float = 0.5) -> list[np.ndarray]:
    """``k`` starts around ``theta0``: theta0 + scale * max(|theta0|, 1) * N(0, 1), seeded."""
    theta0 = np.asarray(theta0, dtype=float)
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(0x5EED,)))
    return [theta0 + scale * np.maximum(np.abs(theta0), 1.0) * rng.standard_normal(theta0.size)
            for _ in range(int(k))]






def optimize_exact(pf: PolicyFeatures, starts: Sequence, reward: np.ndarray, weights,
                   config: OptimizeConfig = OptimizeConfig(), kernel: np.ndarray | None = None,
                   log: Callable[[str], None] | None = None,
                   progress: Callable[[str], None] | None = None) -> ExactOptimum:
    """Maximize J(theta) of Eq. (11) by L-BFGS-B with the exact gradient, from each start,
    inside the conditioning fence ``config.max_condition`` (module docstring).

    Parameters
    ----------
    pf : PolicyFeatures
        Over the evaluation headings (``mothfit.world.builder.eval_headings``) at least.
    starts : sequence of array_like of shape (p,)
        Start points (the moth theta first, by convention).
    reward : ndarray of shape (n_x, n_y)
    weights : array_like of shape (19,)
    config : OptimizeConfig
    log : callable, optional
        Receives one line per finished start.
    progress : callable, optional
        Receives one line per iteration (barrier stage, J, certificate, condition, evaluations,
        seconds).

    Returns
    -------
    ExactOptimum
        Every start's end point, trace and certificate; ``best`` the highest J.
    """
    starts = [np.asarray(s, dtype=float).ravel() for s in starts]
    if not starts:
        raise InputError("the exact optimizer needs at least one start")
    for s in starts:
        pf.coef(s)  # length check
        if not np.isfinite(s).all():
            raise InputError("a start of the exact optimizer holds NaN or inf")
    out = []
    for i, s in enumerate(starts):
        r = Climb(pf, s, reward, weights, config, i, kernel, progress).run()
        out.append(r)
        if log is not None:
            log(f"start {i + 1}/{len(starts)}: J {r.value0:.6f} -> {r.value:.6f}, certificate "
                f"{r.pg_norm:.2e} (condition {r.condition:.1e}, multiplier {r.multiplier:.2e}), {r.n_iter} "
                f"iterations, {r.n_eval} evaluations ({describe_rejections(r.n_rejected, r.n_untrusted)}), {r.seconds:.1f} s "
                f"({r.message})")
    return ExactOptimum(tuple(out), config)
