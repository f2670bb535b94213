"""The method's log grids: correctly rounded, hence the same bits on every CPU."""

from __future__ import annotations

from fractions import Fraction

import numpy as np
import pytest

from mothfit.core.numbers import log_spaced
from mothfit.features.visibility import OSD_HALF_EDGES
from mothfit.fit.path import PAPER_GRID
from mothfit.mdp.grid import ACTION_EDGES, U_MAX, U_MIN_ABS


def test_decades_are_exact():
    """Point k of logspace(-4, 1, 6) is the double nearest 10**(k - 4): every decade exactly."""
    assert log_spaced(1e-4, 10.0, 6).tolist() == [1e-4, 1e-3, 1e-2, 1e-1, 1.0, 10.0]


@pytest.mark.parametrize("lo, hi, n", [(0.001, 0.6, 10), (0.001, np.pi / 2, 10), (1e-4, 10.0, 40)])
def test_each_point_is_the_nearest_double(lo, hi, n):
    """x_k^(n-1) brackets lo^(n-1-k) hi^k between the neighbours of x_k (exact rationals).

    If x_k is the double nearest t = lo (hi/lo)^(k/(n-1)), then the midpoints to its neighbours
    enclose t, i.e. their (n-1)-th powers enclose lo^(n-1-k) hi^k; checked in exact rational
    arithmetic, so no rounding of the check can hide a wrong last bit.
    """
    x = log_spaced(lo, hi, n)
    assert x[0] == lo and x[-1] == hi and np.all(np.diff(x) > 0)
    m = n - 1
    for k in range(1, m):
        target = Fraction(lo) ** (m - k) * Fraction(hi) ** k
        below = (Fraction(x[k]) + Fraction(np.nextafter(x[k], 0.0))) / 2
        above = (Fraction(x[k]) + Fraction(np.nextafter(x[k], np.inf))) / 2
        assert below ** m <= target <= above ** m, k


def test_the_method_grids_are_log_spaced():
    assert np.array_equal(ACTION_EDGES[10:], log_spaced(U_MIN_ABS, U_MAX, 10))
    assert np.array_equal(ACTION_EDGES[:10], -log_spaced(U_MIN_ABS, U_MAX, 10)[::-1])
    assert np.array_equal(OSD_HALF_EDGES, log_spaced(0.001, np.pi / 2, 10))
    assert np.array_equal(PAPER_GRID, log_spaced(1e-4, 10.0, 40))


def test_bad_ends_are_refused():
    with pytest.raises(ValueError, match="0 < lo <= hi"):
        log_spaced(0.0, 1.0, 3)
    assert log_spaced(2.0, 2.0, 1).tolist() == [2.0]
