"""Newton steps that hold the conditioning fence as a constraint of its own: the exact
optimizer's last stage with ``fence="hold"`` (``mothfit.refine.optimize``).

The log barrier certifies its end point only up to its last weight mu, and its last stages
creep towards log kappa_max, where J's gains fall below its rounding (docs/evaluate.md). Here
the fence is held a margin inside and the problem solved as it stands,

    maximize J(theta)  subject to  ell(theta) = log kappa(theta) <= L = log kappa_max - margin,
                                   |theta_j| <= bound,

by trust-region SQP steps (Nocedal & Wright, ch. 18; the Byrd-Omojokun split) on the free
weights, with g = grad J, a = grad ell, c = L - ell (the slack) and Delta the trust radius:

1. the box's active set, as in :func:`mothfit.refine.newton.newton_stage`, from the gradient of the
   Lagrangian g - lambda a, lambda >= 0 the least-squares multiplier (:func:`fence_multiplier`);
2. the Hessians of J and ell by differences of the exact gradients
   (:func:`mothfit.refine.newton._curvature`), kept while the model predicts well, with their
   entries' measured errors: an eigenvalue within its own error counts as minus that error
   (:func:`mothfit.refine.newton.trust_region_step`), so a saturated direction gets no long step;
3. the step: the trust-region Newton step of J alone when it keeps to the linearized fence
   (a . d <= c); otherwise the fence is held as an equality, a normal step
   d_n = c a / |a|^2 onto the linearized surface (at most :data:`NORMAL_SHARE` Delta long; a
   step whose normal part the radius cut counts as reaching the radius, which may grow) plus
   a tangential step Z w in the null space of a maximizing the model of the Lagrangian
   J - lambda ell within the rest of the radius;
4. a step is taken when the l1 merit J - nu max(0, ell - L) rises by at least
   :data:`mothfit.refine.newton.ETA` of the model's prediction (nu >= 2 lambda + :data:`NU_FLOOR`,
   never lowered); a point beyond kappa_max itself is refused (J is not trusted there): the
   margin leaves room for steps that overshoot L.

It stops certified (:func:`fence_certificate`) when the projected gradient of the Lagrangian
is below ``gtol`` and the slack is at least -:data:`HOLD_TOL`: the fence active (|c| <=
HOLD_TOL, lambda >= 0, complementarity gap lambda c at most lambda HOLD_TOL) or inactive
(lambda = 0). The point is then a KKT point of the fence kappa <= kappa_max e^-margin.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np
from scipy.linalg import null_space

from .newton import (
    ETA,
    KEEP_RATIO,
    MAX_REFUSALS,
    RADIUS0,
    TRUSTED,
    NewtonResult,
    _curvature,
    box_trial,
    kkt_residual,
    radius_after,
    to_the_bounds,
    trust_region_step,
    value_resolution,
)

__all__ = ["HOLD_MARGIN", "HOLD_TOL", "NU_FLOOR", "NORMAL_SHARE", "HeldFenceResult", "fence_multiplier",
           "fence_certificate", "held_fence_stage"]

#: How far inside log kappa_max the fence is held (``OptimizeConfig.hold_margin``): kappa at
#: most kappa_max e^-0.1 = 0.90 kappa_max. Steps that overshoot the held fence by less than
#: this are still evaluated (J trusted up to kappa_max); it costs J about lambda x margin.
HOLD_MARGIN: float = 0.1
#: The fence counts as active when the slack |L - log kappa| is at most this (log units):
#: the complementarity gap lambda c is then at most lambda x 1e-6, below the barrier's last
#: weight 1e-6.
HOLD_TOL: float = 1e-6
#: Least weight of the merit's penalty beyond the multiplier: nu >= 2 lambda + NU_FLOOR.
NU_FLOOR: float = 1e-3
#: Largest share of the trust radius the normal step may take; the tangential step has the rest.
NORMAL_SHARE: float = 0.8


@dataclass(frozen=True)
class HeldFenceResult(NewtonResult):
    """:class:`mothfit.refine.newton.NewtonResult` with the fence's multiplier lambda and the slack
    c = L - log kappa at the end point."""

    multiplier: float = 0.0
    slack: float = float("nan")


def fence_multiplier(theta: np.ndarray, grad: np.ndarray, log_condition_gradient: np.ndarray,
                     bound: float | None) -> float:
    """The least-squares multiplier lambda >= 0 of the fence: argmin |g - lambda a| over the
    weights the box leaves free (those at a bound whose Lagrangian gradient pushes out are
    held; the set is found again once with the first lambda)."""
    g, a = np.asarray(grad, dtype=float), np.asarray(log_condition_gradient, dtype=float)
    free = np.ones(g.size, dtype=bool) if bound is None else np.abs(theta) < bound
    lam = 0.0
    for _ in range(2):
        aa = float(a[free] @ a[free])
        lam = max(float(g[free] @ a[free]) / aa, 0.0) if aa > 0 else 0.0
        if bound is None:
            break
        gl = g - lam * a
        free = ~(((theta >= bound) & (gl > 0)) | ((theta <= -bound) & (gl < 0)))
    return lam


def fence_certificate(theta: np.ndarray, eg, hold_limit: float, bound: float | None) -> tuple[float, float, float]:
    """(slack c = L - log kappa, multiplier lambda, KKT residual) at eg's point for the fence
    held at ``hold_limit`` = L: lambda from :func:`fence_multiplier` when the fence is active
    or violated (c <= :data:`HOLD_TOL`), else 0; the residual is
    :func:`mothfit.refine.newton.kkt_residual` with that lambda."""
    c = float(hold_limit - np.log(max(eg.condition, 1.0)))
    lam = fence_multiplier(theta, eg.gradient, eg.log_condition_gradient, bound) if c <= HOLD_TOL else 0.0
    return c, lam, kkt_residual(theta, eg.gradient, lam, eg.log_condition_gradient, bound)


def _violation(c: float) -> float:
    return max(0.0, -c)


def _held_step(g, a, H, c, radius, error):
    """Normal step onto the linearized surface a . d = c, then the tangential step in the null
    space of a maximizing the model (g + H d_n) . Z w + 1/2 w' Z' H Z w within the radius left;
    and whether the radius cut the normal step (the step then counts as reaching it)."""
    dn = c * a / float(a @ a)
    n = float(np.linalg.norm(dn))
    capped = n > NORMAL_SHARE * radius
    if capped:
        dn *= NORMAL_SHARE * radius / n
    Z = null_space(a[None, :])
    if Z.shape[1] == 0:
        return dn, capped
    rest = np.sqrt(max(radius ** 2 - float(dn @ dn), 0.0))
    return dn + Z @ trust_region_step(Z.T @ (g + H @ dn), Z.T @ H @ Z, rest, error, Z), capped


def held_fence_stage(obj, theta, log_limit: float, bound: float | None, gtol: float, max_steps: int,
                     max_eval: float, margin: float = HOLD_MARGIN, radius: float = RADIUS0,
                     callback: Callable[[np.ndarray], None] | None = None) -> HeldFenceResult:
    """Trust-region SQP steps on ``max J s.t. log kappa <= log_limit - margin`` and the box
    (module docstring) until the point is certified.

    Parameters
    ----------
    obj : callable
        ``obj(theta)`` returns the point's :class:`mothfit.evaluate.gradient.ExactGradient` (counted in
        ``obj.n_eval``); ``obj.determined(eg)`` says whether J is trusted there (inside
        kappa_max, a trusted solve).
    theta : ndarray of shape (p,)
        Start, inside kappa_max (not necessarily inside the held fence).
    log_limit : float
        log kappa_max.
    bound : float or None
        The box.
    gtol : float
        Certify when the KKT residual (:func:`fence_certificate`) is at most this.
    max_steps : int
        Steps at most.
    max_eval : float
        Evaluations at most (``obj.n_eval`` counts them).
    margin : float
        The fence is held at L = log_limit - margin (:data:`HOLD_MARGIN`).
    radius : float
        First trust radius (e.g. the one an earlier stage left).
    callback : callable, optional
        Called with theta after every step.
    """
    theta = np.asarray(theta, dtype=float).copy()
    hold = float(log_limit - margin)
    n0 = obj.n_eval
    eg = obj(theta)
    c, lam, kkt = fence_certificate(theta, eg, hold, bound)
    nu, steps, refused, curvature, keep = 0.0, 0, 0, None, False

    def done(message, converged=False):
        cv = None if curvature is None else replace(curvature, radius=radius)
        return HeldFenceResult(theta, eg, message, steps, cv, converged, lam, c)

    while True:
        if kkt <= gtol and c >= -HOLD_TOL:
            return done("Held fence: KKT residual <= gtol", True)
        if steps >= max_steps:
            return done("Held fence: STOP: TOTAL NO. OF ITERATIONS REACHED LIMIT")
        if obj.n_eval - n0 >= max_eval or (not keep and obj.n_eval - n0 + theta.size + 1 > max_eval):
            return done("Held fence: STOP: TOTAL NO. OF F,G EVALUATIONS EXCEEDS LIMIT")
        g, a = np.asarray(eg.gradient, dtype=float), np.asarray(eg.log_condition_gradient, dtype=float)
        lam_step = fence_multiplier(theta, g, a, bound)  # for the held step, whatever the slack
        active, d = to_the_bounds(theta, g - lam_step * a, bound)
        if not keep or not np.array_equal(curvature.free, ~active):
            curvature = _curvature(obj, theta, eg, ~active, bound, radius)
        f = curvature.free
        d = box_trial(theta, d, bound)[1]  # the bound moves, clipped
        c_free = c - float(a @ d)  # the slack the free weights have left
        HJ = curvature.hess_value[np.ix_(f, f)]
        H, capped = HJ, False
        if f.any():
            blk = np.ix_(f, f)
            d_free = trust_region_step(g[f], HJ, radius, curvature.error_value[blk])
            if float(a[f] @ d_free) > c_free and float(a[f] @ a[f]) > 0:  # crosses: hold the fence
                H = HJ - lam_step * curvature.hess_log_condition[blk]
                error = curvature.error_value[blk] + lam_step * curvature.error_log_condition[blk]
                d_free, capped = _held_step(g[f], a[f], H, c_free, radius, error)
            d[f] = d_free
        if not d.any():
            return done("Held fence: no free weight to move")
        trial, step = box_trial(theta, d, bound)
        sf = step[f]
        model = float(g @ step) + 0.5 * float(sf @ H @ sf)
        relief = _violation(c) - _violation(c - float(a @ step))  # predicted fall of the violation
        nu = max(nu, 2 * lam_step + NU_FLOOR)  # only the multiplier raises it (not a step's model)
        predicted = model + nu * relief
        eg_t = obj(trial)
        ok = obj.determined(eg_t) and predicted > 0
        if ok:
            c_t, lam_t, kkt_t = fence_certificate(trial, eg_t, hold, bound)
            rho = ((eg_t.value - eg.value) - nu * (_violation(c_t) - _violation(c))) / predicted
            if predicted < value_resolution(eg.value, eg.condition):  # below J's rounding: judged by the certificate
                rho = 1.0 if kkt_t < kkt and _violation(c_t) <= max(_violation(c), HOLD_TOL) else 0.0
            ok = rho >= ETA
        if not ok:  # beyond kappa_max, or the model over-promised: a smaller radius
            radius = 0.25 * (float(np.linalg.norm(sf)) if sf.size else radius)
            refused += 1
            keep = np.array_equal(curvature.theta, theta)
            if refused >= MAX_REFUSALS or radius <= 1e-12 * (1.0 + float(np.linalg.norm(theta))):
                return done("Held fence: no ascent within the trust region")
            continue
        refused = 0
        radius, reached = radius_after(radius, radius if capped else float(np.linalg.norm(sf)), rho)
        keep = (rho >= KEEP_RATIO and kkt_t <= KEEP_RATIO * kkt) or (reached and abs(rho - 1.0) <= 1.0 - TRUSTED)
        theta, eg, c, lam, kkt = trial, eg_t, c_t, lam_t, kkt_t
        steps += 1
        curvature = replace(curvature, theta=theta.copy() if keep else curvature.theta, radius=radius)
        if callback is not None:
            callback(theta)
