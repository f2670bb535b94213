"""The L1 penalty lam * ||theta||_1 of the sparse logistic regression (paper Eq. 7)."""

from __future__ import annotations

import math

import numpy as np

from ..core.errors import InputError

__all__ = ["L1"]


class L1:
    """lam * ||theta||_1.

    Parameters
    ----------
    lam : float
        Penalty weight lambda >= 0 (on the mean-NLL scale of Eq. 7).
    """

    def __init__(self, lam: float):
        try:
            lam_f = float(lam)
        except (TypeError, ValueError):
            raise InputError(f"lambda must be a float >= 0. Got {lam!r} instead.") from None
        if not math.isfinite(lam_f) or lam_f < 0:
            raise InputError(f"lambda must be a finite float >= 0. Got {lam!r} instead.")
        self.lam = lam_f

    def value(self, theta) -> float:
        """lam * sum_j |theta_j|."""
        return self.lam * float(np.abs(theta).sum())

    def prox(self, x, step: float) -> np.ndarray:
        """argmin_t ||t - x||^2 / (2 step) + lam ||t||_1: soft thresholding at step * lam."""
        x = np.asarray(x, dtype=np.float64)
        return np.sign(x) * np.maximum(np.abs(x) - step * self.lam, 0.0)

    def subdiff_distance(self, theta, grad) -> np.ndarray:
        """Distance of -grad to the subdifferential of the penalty, per coordinate.

        theta_j != 0: |grad_j + lam sign(theta_j)|; theta_j = 0: max(0, |grad_j| - lam).
        Its maximum is the KKT violation every solver reports.
        """
        theta = np.asarray(theta, dtype=np.float64)
        grad = np.asarray(grad, dtype=np.float64)
        return np.where(theta != 0, np.abs(grad + self.lam * np.sign(theta)),
                        np.maximum(np.abs(grad) - self.lam, 0.0))

    @staticmethod
    def alpha_max(grad_at_zero) -> float:
        """||g(0)||_inf: the smallest lam for which theta = 0 is optimal."""
        return float(np.max(np.abs(grad_at_zero)))

    def __repr__(self) -> str:
        return f"L1(lam={self.lam!r})"
