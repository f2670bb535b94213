"""The exact optimizer's objective: J, its exact gradient and the chain's conditioning at a
point, counted and kept for the points a step comes back to, with the fence's test of
whether J is determined there (``mothfit.refine.optimize``, ``mothfit.refine.newton``,
``mothfit.refine.held_fence``)."""

from __future__ import annotations

from typing import Callable

import numpy as np

__all__ = ["Objective"]


class Objective:
    """``obj(theta)``: the :class:`mothfit.evaluate.gradient.ExactGradient` at theta, counted in
    ``n_eval``; the last :data:`KEEP` points are kept (a Newton step comes back to its point
    after the Hessian's differences).

    Parameters
    ----------
    evaluate : callable
        ``evaluate(pf, theta, reward, weights, kernel, pin=...)``, e.g.
        :func:`mothfit.evaluate.gradient.average_reward_gradient`.
    pf, reward, weights, kernel
        Its arguments.
    limit : float
        kappa_max: J is trusted at a point whose chain's ``condition`` is at most this.
    """

    #: Points kept.
    KEEP: int = 4

    def __init__(self, evaluate: Callable, pf, reward, weights, kernel, limit: float):
        self.evaluate, self.args, self.limit = evaluate, (pf, reward, weights, kernel), limit
        self.cache, self.eg, self.n_eval, self.n_rejected, self.n_untrusted = {}, None, 0, 0, 0

    def determined(self, eg) -> bool:
        """J is determined at eg's point: a trusted solve, inside the fence, finite."""
        return bool(eg.trusted and eg.condition <= self.limit and np.isfinite(eg.value))

    def __call__(self, theta: np.ndarray):
        key = np.asarray(theta, dtype=float).tobytes()
        if key not in self.cache:
            pf, reward, weights, kernel = self.args
            pin = 0 if self.eg is None else int(np.argmax(self.eg.pi))  # pi moves little between points
            self.eg = self.evaluate(pf, theta, reward, weights, kernel, pin=pin)
            self.cache[key] = self.eg
            if len(self.cache) > self.KEEP:
                del self.cache[next(iter(self.cache))]
            self.n_eval += 1
            counted = self.n_eval > 1  # the start is refused instead
            self.n_rejected += counted and not self.determined(self.eg)
            self.n_untrusted += counted and not self.eg.trusted
        return self.cache[key]
