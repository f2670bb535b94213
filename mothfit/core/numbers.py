"""Constants computed the same way on every CPU.

numpy's transcendental loops (``np.power``, ``np.exp``, ``np.log10``, ...) dispatch on the
CPU: on a machine with AVX-512 they run vectorized kernels whose last bit differs from the
scalar ``libm`` of another machine (``np.logspace(log10 0.001, log10 0.6, 10)`` differs by up
to 4 ulps between an AVX-512 Xeon and the same numpy with AVX-512 switched off). A constant of
the method that depends on the CPU moves every result built on it, and the embedded data set
with it. The grids here are computed in software decimal arithmetic instead, each point
rounded once to the nearest double: the same bits on every machine.
"""

from __future__ import annotations

from decimal import Decimal, localcontext

import numpy as np

__all__ = ["log_spaced"]

#: Decimal digits carried before the one rounding to a double (a double holds 17).
_DIGITS = 50


def log_spaced(lo: float, hi: float, n: int) -> np.ndarray:
    """``n`` points from ``lo`` to ``hi`` evenly spaced in log, the same bits on every CPU.

    Point k is ``lo * (hi / lo) ** (k / (n - 1))``, the value numpy's
    ``logspace(log10(lo), log10(hi), n)`` approximates (to a few ulps, depending on the CPU),
    evaluated with 50 decimal digits and rounded once to the nearest double; the ends are
    ``lo`` and ``hi`` exactly.

    Parameters
    ----------
    lo, hi : float
        The ends, ``0 < lo <= hi``.
    n : int
        Number of points, ``n >= 1`` (``n == 1`` gives ``[lo]``).

    Returns
    -------
    numpy.ndarray
        The ``n`` points, ascending (a new, writable float64 array).
    """
    lo, hi, n = float(lo), float(hi), int(n)
    if not (0.0 < lo <= hi < np.inf) or n < 1:
        raise ValueError(f"a log grid lo:hi:n needs 0 < lo <= hi < inf and n >= 1. Got lo={lo!r}, hi={hi!r}, n={n!r}.")
    if n == 1:
        return np.array([lo])
    with localcontext() as ctx:
        ctx.prec = _DIGITS
        dlo, ratio = Decimal(lo), Decimal(hi) / Decimal(lo)
        inner = [float(dlo * ratio ** (Decimal(k) / Decimal(n - 1))) for k in range(1, n - 1)]
    return np.array([lo, *inner, hi])
