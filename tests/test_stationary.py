"""The exact stationary solve: the torus ordering is a permutation and changes only rounding.

A chain over the cells of a periodic grid is factorized with its unknowns in nested-dissection
order (``torus_dissection``) and without pivoting; any other chain with SuperLU's ordering.
Both must give the same pi (to rounding), a residual at machine precision, and a Poisson
solve h with ``(I - T) h = g``.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp

from mothfit.evaluate.stationary import stationary_solve, torus_dissection


def torus_chain(n_x: int, n_y: int, seed: int) -> sp.csr_matrix:
    """A random 4-neighbour walk on an n_x x n_y torus (cells c = x * n_y + y)."""
    rng = np.random.default_rng(seed)
    n = n_x * n_y
    x, y = np.divmod(np.arange(n), n_y)
    nb = np.stack([((x + 1) % n_x) * n_y + y, x * n_y + (y + 1) % n_y,
                   ((x - 1) % n_x) * n_y + y, x * n_y + (y - 1) % n_y], axis=1)
    P = rng.dirichlet(np.full(4, 0.7), size=n)
    return sp.csr_matrix((P.ravel(), nb.ravel(), np.arange(0, 4 * n + 1, 4)), shape=(n, n))


@pytest.mark.parametrize("shape", [(2, 2), (3, 5), (8, 8), (40, 33), (17, 64)])
def test_torus_dissection_is_a_permutation(shape):
    order = torus_dissection(*shape)
    np.testing.assert_array_equal(np.sort(order), np.arange(shape[0] * shape[1]))


@pytest.mark.parametrize("shape", [(3, 5), (8, 8), (40, 33), (64, 17)])
def test_grid_ordering_changes_only_rounding(shape):
    T = torus_chain(*shape, seed=sum(shape))
    plain = stationary_solve(T)
    grid = stationary_solve(T, shape)
    np.testing.assert_allclose(grid.pi, plain.pi, rtol=1e-10, atol=1e-15)
    assert grid.residual < 1e-13 and plain.residual < 1e-13
    g = np.random.default_rng(1).normal(size=T.shape[0])
    g -= grid.pi @ g  # pi . g = 0
    for sol in (plain, grid):
        h = sol.poisson(g)
        assert h[0] == 0.0
        np.testing.assert_allclose(h - T @ h, g, atol=1e-10 * np.abs(g).max())
    np.testing.assert_allclose(grid.poisson(g), plain.poisson(g), atol=1e-9 * np.abs(plain.poisson(g)).max())


def test_shape_of_another_size_falls_back_to_the_general_ordering():
    T = torus_chain(6, 7, seed=3)
    a = stationary_solve(T, (5, 7))  # does not describe T: ignored
    b = stationary_solve(T)
    np.testing.assert_array_equal(a.pi, b.pi)


def test_a_cell_of_tiny_mass_is_not_the_fixed_one():
    """A birth-death chain on 60 states drifting up (probability 0.75 each step): pi_i is
    proportional to 3^i, so pi_0 is about 3^-59 of the largest. The solve fixes the cell of
    the largest pi, is trusted and equals detailed balance to 1e-12 relative on the cells of
    visible mass."""
    import scipy.sparse as sp

    from mothfit.evaluate.stationary import stationary_solve

    n, p = 60, 0.75
    up, down = np.arange(n - 1), np.arange(1, n)
    rows = np.concatenate([up, down])
    cols = np.concatenate([up + 1, down - 1])
    vals = np.concatenate([np.where(up == 0, 1.0, p), np.where(down == n - 1, 1.0, 1 - p)])
    T = sp.csr_matrix((vals, (rows, cols)), shape=(n, n))
    sol = stationary_solve(T)
    assert sol.trusted and sol.pin == int(np.argmax(sol.pi)) != 0 and sol.residual < 1e-15
    assert sol.pi[0] < 1e-20 * sol.pi.max()
    ref = np.array([1.0] + [p ** (i - 1) / (1 - p) ** i for i in range(1, n - 1)] + [p ** (n - 2) / (1 - p) ** (n - 2)])
    ref /= ref.sum()
    big = ref > 1e-6 * ref.max()
    np.testing.assert_allclose(sol.pi[big], ref[big], rtol=1e-12)


def drift_chain(n_x: int, n_y: int, eps: float, seed: int) -> sp.csr_matrix:
    """A 4-neighbour walk on a torus drawn to its centre: a move that brings the walker closer
    has weight 1, any other ``eps`` (times a random factor in [0.5, 1.5]); pi decays like
    eps^distance, so the cells far from the centre, cell 0 among them, carry almost nothing."""
    rng = np.random.default_rng(seed)
    n = n_x * n_y
    x, y = np.divmod(np.arange(n), n_y)
    nb = np.stack([((x + 1) % n_x) * n_y + y, x * n_y + (y + 1) % n_y,
                   ((x - 1) % n_x) * n_y + y, x * n_y + (y - 1) % n_y], axis=1)

    def distance(c):
        cx, cy = np.divmod(c, n_y)
        dx, dy = (cx - n_x // 2) % n_x, (cy - n_y // 2) % n_y
        return np.minimum(dx, n_x - dx) + np.minimum(dy, n_y - dy)

    W = np.where(distance(nb) < distance(np.arange(n))[:, None], 1.0, eps) * rng.uniform(0.5, 1.5, (n, 4))
    P = W / W.sum(axis=1, keepdims=True)
    return sp.csr_matrix((P.ravel(), nb.ravel(), np.arange(0, 4 * n + 1, 4)), shape=(n, n))


@pytest.mark.parametrize("grid", [True, False])
@pytest.mark.parametrize("shape,eps", [((20, 20), 0.1), ((30, 31), 3e-3)])
def test_a_failed_solve_points_at_the_cell_to_fix(shape, eps, grid):
    """Fixing cell 0 (pi_0 below 1e-17 of the largest) the raw solution is rounding noise and
    the solve is untrusted; stationary_solve then fixes the cell of that solution's largest
    magnitude, is trusted, and equals the lazy chain's power iteration on the visible mass."""
    from mothfit.evaluate.stationary import _pinned_solve

    T = drift_chain(*shape, eps, seed=0)
    A = (T.T - sp.identity(T.shape[0], format="csr")).tocsc()
    failed, _ = _pinned_solve(T, A, shape if grid else None, 0)
    assert not failed.trusted
    sol = stationary_solve(T, shape if grid else None)
    assert sol.trusted and sol.pin == int(np.argmax(sol.pi)) and sol.residual < 1e-15
    lazy = (0.5 * (T + sp.identity(T.shape[0]))).T.tocsr()  # the same pi, aperiodic
    p = np.full(T.shape[0], 1.0 / T.shape[0])
    for _ in range(3000):
        p = lazy @ p
    big = p > 1e-6 * p.max()
    np.testing.assert_allclose(sol.pi[big], p[big], rtol=1e-9)
