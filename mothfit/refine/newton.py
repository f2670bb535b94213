"""Projected Newton steps on the exact optimizer's objective, after L-BFGS-B has slowed.

Near the experimental forest's optima the Hessian of J is badly scaled (eigenvalues spanning
about 3e5: a direction where Energy saturates beside its bound is almost flat), and
L-BFGS-B's few stored corrections crawl there (docs/benchmarks.md). With p = 6 weights a full
Hessian costs p exact gradients, by forward differences of :func:`mothfit.evaluate.gradient.
average_reward_gradient`; both J's Hessian and that of log kappa (the conditioning of the
fence) come from the same evaluations, so the Hessian of the barrier objective

    phi(theta) = J(theta) + mu log s(theta),   s = log kappa_max - log kappa(theta),

    Hess phi = Hess J - (mu / s) Hess log kappa - (mu / s^2) grad log kappa grad log kappa^T,

is known for every barrier weight mu from one set of differences (:meth:`Curvature.hessian`),
and kept for the next step while its quadratic model predicts the step's gain.

One step (:func:`newton_stage`), maximizing phi on the box ``|theta_j| <= bound``, is a
trust-region Newton step (Nocedal & Wright, ch. 4):

1. the active set: weights within their difference step of a bound whose gradient pushes
   out go to the bound (Bertsekas' projected Newton method);
2. on the free weights, the maximizer of the quadratic model g . d + 1/2 d' H d within the
   radius ``|d| <= Delta`` (:func:`trust_region_step`: the eigenvalues of the small free
   block, a root of the secular equation), so a flat or upward-curved direction gives a step
   of the radius, never a step to infinity;
3. the step projected on the box; taken when phi rises by at least :data:`ETA` of the
   model's prediction inside the fence (phi is -inf beyond it). The radius shrinks after a
   poor or refused step and grows after a good one that reached it; it is carried from one
   barrier stage to the next.
"""

from __future__ import annotations

from dataclasses import dataclass, replace
from typing import Callable

import numpy as np

__all__ = ["FD_STEP", "ETA", "RADIUS0", "MAX_REFUSALS", "KEEP_RATIO", "TRUSTED", "VALUE_RESOLUTION", "FLOOR_STEP",
           "FLOOR_REPEATS", "Curvature", "NewtonResult", "barrier_value", "trust_region_step", "to_the_bounds", "box_trial",
           "value_resolution", "radius_after", "projected_gradient_norm",
           "kkt_residual", "certificate_floor", "newton_stage"]

#: Relative forward-difference step of the Hessian: h_j = FD_STEP * max(1, |theta_j|). The
#: gradient is exact to about condition x 1e-16 (1e-6 at the fence), so 1e-4 keeps the
#: difference's rounding (1e-2 of the curvature) and its truncation (1e-4) small.
FD_STEP: float = 1e-4
#: A step is taken when phi rises by at least ETA of the model's predicted gain.
ETA: float = 1e-4
#: First trust radius Delta (theta's units: standardized features), when no earlier stage
#: left one.
RADIUS0: float = 1.0
#: Refused steps in a row (each one evaluation, the radius cut each time) before the stage
#: gives up.
MAX_REFUSALS: int = 30
#: The Hessian is kept for the next step after a step whose gain is at least KEEP_RATIO of
#: the model's prediction and which cut the projected gradient by KEEP_RATIO at least (a
#: stale Hessian converges only linearly), or a step to the trust radius whose gain the model
#: predicted to within 1 - :data:`TRUSTED`; otherwise it is differenced again.
KEEP_RATIO: float = 0.5
#: See :data:`KEEP_RATIO`.
TRUSTED: float = 0.9
#: Resolution of phi, in units of max(1, |phi|) plus the chain's condition x 1e-16 (the
#: rounding of J, ``mothfit.evaluate.gradient.ExactGradient.condition``): a step whose predicted gain
#: is below it cannot be judged by phi's values and is taken when it cuts the projected
#: gradient instead.
VALUE_RESOLUTION: float = 1e-15

#: Size of the seeded perturbations with which :func:`certificate_floor` measures the rounding
#: of the certificate: they move the gradients by about 1e-9 times the Hessian, far less than
#: their rounding at a badly conditioned chain (docs/evaluate.md).
FLOOR_STEP: float = 1e-9
#: Perturbed points of :func:`certificate_floor`.
FLOOR_REPEATS: int = 4


_OUT_OF_EVALUATIONS = "Newton: STOP: TOTAL NO. OF F,G EVALUATIONS EXCEEDS LIMIT"


@dataclass(frozen=True)
class Curvature:
    """Forward-difference Hessians of J and log kappa at ``theta`` (free weights only), the
    trust radius the last step left, and the error of each Hessian entry, measured:
    ``|H_ij - H_ji| / 2`` of the differences (the true Hessians are symmetric), zero outside
    the free block."""

    theta: np.ndarray
    free: np.ndarray
    hess_value: np.ndarray
    hess_log_condition: np.ndarray
    radius: float = RADIUS0
    error_value: np.ndarray | None = None
    error_log_condition: np.ndarray | None = None

    def hessian(self, eg, mu: float, log_limit: float) -> np.ndarray:
        """Hess phi on the free block at eg's point, for barrier weight ``mu``."""
        f = self.free
        H = self.hess_value[np.ix_(f, f)]
        if mu > 0 and np.isfinite(log_limit):
            s = log_limit - np.log(max(eg.condition, 1.0))
            gl = np.asarray(eg.log_condition_gradient, dtype=float)[f]
            H = H - (mu / s) * self.hess_log_condition[np.ix_(f, f)] - (mu / s ** 2) * np.outer(gl, gl)
        return H


@dataclass(frozen=True)
class NewtonResult:
    """End of :func:`newton_stage`: the point, its evaluation, why it stopped, steps taken,
    and the curvature (with the trust radius) for the next stage."""

    theta: np.ndarray
    eg: object
    message: str
    n_steps: int
    curvature: Curvature | None
    converged: bool


def barrier_value(eg, mu: float, log_limit: float) -> tuple[float, np.ndarray]:
    """phi and its gradient at eg's point (mu = 0 or no fence: J and its gradient)."""
    if mu > 0 and np.isfinite(log_limit):
        s = log_limit - np.log(max(eg.condition, 1.0))
        return float(eg.value + mu * np.log(s)), eg.gradient - (mu / s) * eg.log_condition_gradient
    return float(eg.value), np.asarray(eg.gradient, dtype=float)


def trust_region_step(g: np.ndarray, H: np.ndarray, radius: float, error: np.ndarray | None = None,
                      basis: np.ndarray | None = None) -> np.ndarray:
    """The maximizer of ``g . d + 1/2 d' H d`` subject to ``|d| <= radius``.

    With H = V diag(w) V' and gamma = V' g, d(lam) = V gamma / (lam - w) for lam >= max(w, 0)
    (the optimality conditions (lam I - H) d = g, lam (radius - |d|) = 0, lam I - H >= 0):
    the Newton step -H^-1 g if H is negative definite and it lies inside, else the root of
    |d(lam)| = radius (bisection on lam). In the hard case (g orthogonal to the top
    eigenvector) that eigenvector fills the step up to the radius.

    With ``error`` (the entries' errors of a differenced H, :class:`Curvature`; in the
    coordinates ``basis @ d`` when H = basis' H_0 basis) each eigenvalue w_k is resolved only
    to e_k = |v_k|' error |v_k|, v_k its eigenvector in those coordinates; one within +-e_k
    counts as -e_k. A direction whose curvature the differences cannot resolve then gets the
    step gamma_k / e_k, instead of the radius that a noise eigenvalue of either sign gives it,
    while a small curvature they do resolve keeps its long Newton step.
    """
    w, V = np.linalg.eigh(H)
    if error is not None:
        W = np.abs(V if basis is None else basis @ V)
        e = np.einsum("ik,ij,jk->k", W, error, W)
        w = np.where(np.abs(w) < e, -e, w)
    gam = V.T @ g
    top = float(w[-1])
    if top < 0:
        d = V @ (gam / -w)
        if np.linalg.norm(d) <= radius:
            return d
    lo = max(top, 0.0)
    norm = lambda lam: np.linalg.norm(gam / (lam - w))  # noqa: E731 (decreasing in lam > top)
    if norm(lo + 1e-300 + 1e-12 * max(abs(lo), 1.0)) <= radius:  # hard case
        d = V @ (gam / np.maximum(lo - w, 1e-300) * (w < top))
        t = np.sqrt(max(radius ** 2 - d @ d, 0.0))
        return d + t * V[:, -1]
    hi = lo + np.linalg.norm(g) / radius + 1.0
    while norm(hi) > radius:
        hi = lo + 2 * (hi - lo)
    for _ in range(200):
        mid = 0.5 * (lo + hi)
        if norm(mid) > radius:
            lo = mid
        else:
            hi = mid
        if hi - lo <= 1e-12 * hi:
            break
    return V @ (gam / (hi - w))


def to_the_bounds(theta: np.ndarray, grad: np.ndarray, bound: float | None) -> tuple[np.ndarray, np.ndarray]:
    """The active set of Bertsekas' projected Newton method, the weights within their
    difference step of a bound whose gradient ``grad`` pushes out, and the step that takes
    them to it (twice the difference step, for :func:`box_trial` to clip); zero elsewhere."""
    d = np.zeros(theta.size)
    if bound is None:
        return np.zeros(theta.size, dtype=bool), d
    band = FD_STEP * np.maximum(1.0, np.abs(theta))
    active = ((theta >= bound - band) & (grad > 0)) | ((theta <= -bound + band) & (grad < 0))
    d[active] = np.sign(grad[active]) * 2 * band[active]
    return active, d


def box_trial(theta: np.ndarray, d: np.ndarray, bound: float | None) -> tuple[np.ndarray, np.ndarray]:
    """The trial point theta + d projected on the box |theta_j| <= bound, and the step taken."""
    trial = theta + d if bound is None else np.clip(theta + d, -bound, bound)
    return trial, trial - theta


def value_resolution(value: float, condition: float) -> float:
    """The rounding of an objective of size ``value`` at a chain of conditioning ``condition``:
    :data:`VALUE_RESOLUTION` x max(1, |value|) plus condition x 1e-16 (the rounding of J)."""
    return VALUE_RESOLUTION * max(1.0, abs(float(value))) + 1e-16 * max(float(condition), 1.0)


def radius_after(radius: float, step_norm: float, rho: float) -> tuple[float, bool]:
    """The trust radius after a taken step of length ``step_norm`` whose gain was ``rho`` of
    the prediction: doubled after a good step (rho > 0.75) that reached it, cut to a quarter
    of the step after a poor one (rho < 0.25); and whether the step reached it."""
    reached = step_norm >= 0.99 * radius
    if rho > 0.75 and reached:
        return 2.0 * radius, reached
    return (0.25 * step_norm if rho < 0.25 else radius), reached


def projected_gradient_norm(theta: np.ndarray, grad: np.ndarray, bound: float | None) -> float:
    """Largest entry of a gradient projected on the box |theta_j| <= bound (ascent
    directions only: a component pushing out at a bound counts 0)."""
    g = np.asarray(grad, dtype=float).copy()
    if bound is not None:
        g[(theta >= bound) & (g > 0)] = 0.0
        g[(theta <= -bound) & (g < 0)] = 0.0
    return float(np.max(np.abs(g))) if g.size else 0.0


def kkt_residual(theta: np.ndarray, grad: np.ndarray, multiplier: float, log_condition_gradient: np.ndarray | None,
                 bound: float | None) -> float:
    """Stationarity of the Lagrangian of ``max J s.t. log kappa <= log kappa_max, |theta| <= bound``.

    The projected gradient (:func:`projected_gradient_norm`) of ``J - lambda log kappa``, with
    ``lambda`` the conditioning constraint's multiplier (0 when it is not enforced); with
    ``lambda = 0`` it is the projected gradient of J.
    """
    g = np.asarray(grad, dtype=float)
    if multiplier:
        g = g - float(multiplier) * np.asarray(log_condition_gradient, dtype=float)
    return projected_gradient_norm(theta, g, bound)


def certificate_floor(gradients: Callable, theta: np.ndarray, multiplier: float = 0.0, eps: float = FLOOR_STEP,
                      repeats: int = FLOOR_REPEATS, seed: int = 0) -> float:
    """The rounding of the certificate at ``theta``: how finely the arithmetic resolves the
    gradient of the Lagrangian ``g - lambda a`` (:func:`kkt_residual`), measured.

    ``gradients(t)`` returns an :class:`mothfit.evaluate.gradient.ExactGradient` at t; it is called at
    theta and at ``repeats`` points ``theta + eps N(0, I)`` (seeded). The result is the largest
    standard deviation over the weights of ``g - multiplier a`` at those points: an upper bound
    on its rounding (it includes the change over eps, about eps times the Hessian). A
    certificate below it cannot be reached in double precision (docs/evaluate.md).
    """
    theta = np.asarray(theta, dtype=float)
    rng = np.random.default_rng(np.random.SeedSequence(int(seed), spawn_key=(0xF100,)))
    points = [theta] + [theta + eps * rng.standard_normal(theta.size) for _ in range(int(repeats))]
    rows = []
    for t in points:
        eg = gradients(t)
        g = np.asarray(eg.gradient, dtype=float)
        rows.append(g - float(multiplier) * np.asarray(eg.log_condition_gradient, dtype=float) if multiplier else g)
    return float(np.max(np.std(np.array(rows), axis=0)))


def _curvature(obj, theta, eg, free, bound, radius) -> Curvature:
    """Differences of the gradients of J and log kappa along each free weight; a weight whose
    both neighbours are rejected (beyond the fence) is dropped from the free set."""
    p = theta.size
    HJ, HL = np.zeros((p, p)), np.zeros((p, p))
    free = free.copy()
    for j in np.flatnonzero(free):
        h = FD_STEP * max(1.0, abs(theta[j]))
        signs = (-1.0, 1.0) if bound is not None and theta[j] + h > bound else (1.0, -1.0)
        for sgn in signs:
            e = np.zeros(p)
            e[j] = sgn * h
            eg2 = obj(theta + e)
            if obj.determined(eg2):
                HJ[:, j] = (eg2.gradient - eg.gradient) / e[j]
                HL[:, j] = (eg2.log_condition_gradient - eg.log_condition_gradient) / e[j]
                break
        else:
            free[j] = False
    out = np.outer(~free, np.ones(p, dtype=bool)) | np.outer(np.ones(p, dtype=bool), ~free)
    err = [np.where(out, 0.0, 0.5 * np.abs(M - M.T)) for M in (HJ, HL)]
    return Curvature(theta.copy(), free, 0.5 * (HJ + HJ.T), 0.5 * (HL + HL.T), radius, *err)


def newton_stage(obj, theta, mu: float, log_limit: float, bound: float | None, gtol: float, max_steps: int,
                 max_eval: float, curvature: Curvature | None = None,
                 callback: Callable[[np.ndarray], None] | None = None) -> NewtonResult:
    """Projected trust-region Newton steps maximizing phi (module docstring) until its
    projected gradient falls below ``gtol``.

    Parameters
    ----------
    obj : callable
        ``obj(theta)`` returns the point's :class:`mothfit.evaluate.gradient.ExactGradient` (counted in
        ``obj.n_eval``); ``obj.determined(eg)`` says whether J is trusted there.
    theta : ndarray of shape (p,)
        Start, inside the fence.
    mu, log_limit : float
        Barrier weight and log kappa_max (mu = 0: phi = J, points beyond the fence rejected).
    bound : float or None
        The box.
    gtol : float
        Stop when the projected gradient of phi is at most this.
    max_steps : int
        Newton steps at most.
    max_eval : float
        Evaluations at most (``obj.n_eval`` counts them).
    curvature : Curvature, optional
        From an earlier stage: its trust radius is kept, its Hessians too if still at its point.
    callback : callable, optional
        Called with theta after every step.
    """
    theta = np.asarray(theta, dtype=float).copy()
    n0 = obj.n_eval
    eg = obj(theta)
    f, g = barrier_value(eg, mu, log_limit)
    radius = RADIUS0 if curvature is None else curvature.radius
    keep = curvature is not None and np.array_equal(curvature.theta, theta)
    steps = refused = 0

    def done(message, converged=False):
        c = None if curvature is None else replace(curvature, radius=radius)
        return NewtonResult(theta, eg, message, steps, c, converged)

    while True:
        pg = projected_gradient_norm(theta, g, bound)
        if pg <= gtol:
            return done("Newton: projected gradient <= gtol", True)
        if steps >= max_steps:
            return done("Newton: STOP: TOTAL NO. OF ITERATIONS REACHED LIMIT")
        if obj.n_eval - n0 >= max_eval or (not keep and obj.n_eval - n0 + theta.size + 1 > max_eval):
            return done(_OUT_OF_EVALUATIONS)  # no room for a Hessian and one trial
        active, d = to_the_bounds(theta, g, bound)
        if not keep or not np.array_equal(curvature.free, ~active):
            curvature = _curvature(obj, theta, eg, ~active, bound, radius)
        free = curvature.free
        H = curvature.hessian(eg, mu, log_limit)
        if free.any():
            d[free] = trust_region_step(g[free], H, radius)
        if not d.any():
            return done("Newton: no free weight to move")
        trial, step = box_trial(theta, d, bound)
        sf = step[free]
        predicted = float(g @ step) + 0.5 * float(sf @ H @ sf)
        eg_t = obj(trial)
        ok = obj.determined(eg_t) and predicted > 0
        if ok:
            f_t, g_t = barrier_value(eg_t, mu, log_limit)
            rho = (f_t - f) / predicted
            if predicted < value_resolution(f, eg.condition):  # below phi's rounding: judged by the gradient
                rho = 1.0 if projected_gradient_norm(trial, g_t, bound) < pg else 0.0
            ok = rho >= ETA
        if not ok:  # beyond the fence, or the model over-promised: a smaller radius
            radius = 0.25 * (float(np.linalg.norm(sf)) if sf.size else radius)
            refused += 1
            keep = np.array_equal(curvature.theta, theta)  # a Hessian from an earlier point: again
            if refused >= MAX_REFUSALS or radius <= 1e-12 * (1.0 + float(np.linalg.norm(theta))):
                return done("Newton: no ascent within the trust region")
            continue
        refused = 0
        radius, reached = radius_after(radius, float(np.linalg.norm(sf)), rho)
        pg_t = projected_gradient_norm(trial, g_t, bound)
        keep = (rho >= KEEP_RATIO and pg_t <= KEEP_RATIO * pg) or (reached and abs(rho - 1.0) <= 1.0 - TRUSTED)
        theta, eg, f, g = trial, eg_t, f_t, g_t
        steps += 1
        curvature = replace(curvature, theta=theta.copy() if keep else curvature.theta, radius=radius)
        if callback is not None:
            callback(theta)
