"""The exact gradient of the Eq. (11) average reward and the exact optimizer.

The gradient (adjoint of the Poisson equation, score-function rows) must equal central
finite differences of the exact J (sparse LU stationary solve) to 1e-5 relative, on a small
periodic forest and on a patch of the experimental forest; the optimizer must end at a point
whose projected gradient is below 1e-6, with J above its start.
"""

from __future__ import annotations

import numpy as np
import pytest
from forest_cases import MOTH, STD, small_case

from mothfit.evaluate.chain import reduced_chain
from mothfit.evaluate.evaluation import evaluate_policy
from mothfit.evaluate.gradient import average_reward_gradient, chain_and_derivative
from mothfit.features import DEFAULT_FEATURES, state_space_table
from mothfit.mdp.grid import Grid
from mothfit.policy.compiled import PolicyFeatures
from mothfit.refine.optimize import (
    OptimizeConfig,
    kkt_residual,
    optimize_exact,
    perturbed_starts,
    projected_gradient_norm,
)
from mothfit.world.builder import eval_headings
from mothfit.world.layouts import tile_trees
from mothfit.world.reward import RewardConfig, reward_map

#: Step of the central differences, and the agreement asked of the gradient.
FD_STEP, FD_RTOL = 1e-5, 1e-5


def _weights(seed=0):
    w = np.random.default_rng(seed).dirichlet(np.ones(19))
    return (w + w[::-1]) / 2


@pytest.fixture(scope="module")
def small():
    return small_case()  # the 7 x 5 forest, reward 0 to 0.93


def _fd_gradient(pf, theta, R, w):
    out = np.empty(theta.size)
    for j in range(theta.size):
        e = np.zeros(theta.size)
        e[j] = FD_STEP
        hi = evaluate_policy(pf, theta + e, R, w, damped=False).exact
        lo = evaluate_policy(pf, theta - e, R, w, damped=False).exact
        out[j] = (hi - lo) / (2 * FD_STEP)
    return out


def _assert_gradient(pf, theta, R, w):
    eg = average_reward_gradient(pf, theta, R, w)
    assert eg.value == pytest.approx(evaluate_policy(pf, theta, R, w, damped=False).exact, abs=1e-14)
    fd = _fd_gradient(pf, theta, R, w)
    err = np.max(np.abs(eg.gradient - fd)) / np.max(np.abs(fd))
    assert err < FD_RTOL, (eg.gradient, fd)
    return eg


@pytest.mark.parametrize("theta", [MOTH, 3 * MOTH, np.array([1.5, -2.0, 0.7, -1.2, 0.4, 2.5])],
                         ids=["moth", "3 moth", "other"])
def test_gradient_equals_finite_differences_small_forest(small, theta):
    pf, R, w = small
    _assert_gradient(pf, theta, R, w)


def test_chain_of_the_gradient_is_the_reduced_chain(small):
    pf, R, w = small
    T, dT = chain_and_derivative(pf, MOTH, w)
    assert abs(T - reduced_chain(pf, MOTH, w)).max() == 0.0
    np.testing.assert_allclose(dT.sum(axis=1), 0.0, atol=1e-15)  # rows of T sum to one for every theta
    eg = average_reward_gradient(pf, MOTH, R, w)
    assert eg.value == evaluate_policy(pf, MOTH, R, w, damped=False).exact  # the same chain, the same J


def _pass_theta(pf, direct: bool) -> np.ndarray:
    """A point for each form of the derivative pass. The recursions: History 0.5 (span 18 x
    0.5 / 3.5 nats). The direct sums: History's raw weight c = -1.05 KMS_SPAN / 18 (span 630
    nats, beyond ``KMS_SPAN``: r^18 = e^-630), and Energy's raw weight |c| / (E(1) - E(0)), so
    that after u' = 0 (and 18) the actions 0 and 1 tie (Energy's rise from the edge pays
    History's cost of one action): mu is not saturated there and every kind's derivative is
    resolved, History's and Energy's included."""
    from mothfit.policy.compiled import KIND_ENERGY, KIND_HISTORY
    from mothfit.policy.kms import KMS_SPAN

    theta = np.array([1.5, -2.0, 0.7, -1.2, 0.5, 2.5])
    if direct:
        hist, energy = pf.kinds == KIND_HISTORY, pf.kinds == KIND_ENERGY
        c = -1.05 * KMS_SPAN / 18
        theta[hist] = c * pf.scale[hist]
        theta[energy] = abs(c) / (pf.energy[1] - pf.energy[0]) * pf.scale[energy]
    return theta


@pytest.mark.parametrize("direct", [False, True], ids=["recursions", "direct sums"])
def test_derivative_along_values_equals_finite_differences(small, direct, monkeypatch):
    """sum_d dP(d | c)/dtheta_j v[c, d] against central differences of the chain's rows, for
    random values v, in both forms of the pass (:func:`_pass_theta`); which compiled kernel ran
    is recorded, and History's column must carry the signal (at least 1e-3 of the largest, 100
    times the agreement asked), so a wrong History term cannot hide. A constant added to a
    cell's values changes nothing."""
    import mothfit.evaluate.gradient as gradient
    from mothfit.evaluate.chain import move_probabilities
    from mothfit.policy.compiled import KIND_HISTORY

    ran = []
    for name in ("_derivative_along", "_derivative_along_kms"):
        kernel = getattr(gradient, name)
        monkeypatch.setattr(gradient, name, lambda *a, _k=kernel, _n=name: (ran.append(_n), _k(*a))[1])
    pf, R, w = small
    theta = _pass_theta(pf, direct)
    v = np.random.default_rng(5).standard_normal((pf.grid.n_cells, 4))
    D = gradient.derivative_along(pf, theta, w, v)
    assert ran == ["_derivative_along" if direct else "_derivative_along_kms"]
    fd = np.empty_like(D)
    for j in range(theta.size):
        e = np.zeros(theta.size)
        e[j] = FD_STEP
        fd[:, j] = ((move_probabilities(pf, theta + e, w) - move_probabilities(pf, theta - e, w)) * v).sum(axis=1)
    fd /= 2 * FD_STEP
    assert np.max(np.abs(D - fd)) < FD_RTOL * np.max(np.abs(fd))
    assert np.max(np.abs(fd[:, pf.kinds == KIND_HISTORY])) > 1e-3 * np.max(np.abs(fd))
    shifted = gradient.derivative_along(pf, theta, w, v + np.arange(pf.grid.n_cells)[:, None])
    np.testing.assert_allclose(shifted, D, rtol=0, atol=1e-12 * np.max(np.abs(D)))


@pytest.mark.parametrize("history", [-3.0, -0.4, 0.0, 0.5, 2.0])
def test_history_recursions_equal_the_direct_sums(small, history, monkeypatch):
    """The r^|u - u'| recursions of the passes give the chain and derivative of the direct
    sums (both the gradient's pass and the evaluation's), for History weights of either sign
    and previous-action weights with zeros."""
    import mothfit.policy.kms as kms
    from mothfit.policy.compiled import KIND_HISTORY

    pf, R, _ = small
    theta = np.array([1.5, -2.0, 0.7, -1.2, 0.4, 2.5])
    theta[np.flatnonzero(pf.kinds == KIND_HISTORY)] = history
    w = _weights(3)
    w[[0, 7, 18]] = 0.0
    w /= w.sum()
    T, dT = chain_and_derivative(pf, theta, w)
    Tc = reduced_chain(pf, theta, w)
    monkeypatch.setattr(kms, "KMS_SPAN", -1.0)  # every sum formed directly
    T0, dT0 = chain_and_derivative(pf, theta, w)
    assert abs(T - T0).max() < 1e-14
    assert abs(Tc - reduced_chain(pf, theta, w)).max() < 1e-14
    np.testing.assert_allclose(dT, dT0, rtol=0, atol=1e-13 * np.abs(dT0).max())


@pytest.mark.realdata
@pytest.mark.slow
def test_gradient_equals_finite_differences_real_patch(real_dataset):
    """A 40 x 30-cell patch of the experimental forest, tiled periodically."""
    ds = real_dataset
    g = ds.grid
    x0, y0 = g.x_min + 300 * g.width_x, g.y_min + 300 * g.width_y
    grid = Grid(x0, x0 + 40 * g.width_x, y0, y0 + 30 * g.width_y, 40, 30)
    inside = ds.forest[(ds.forest.x >= x0) & (ds.forest.x < grid.x_max) & (ds.forest.y >= y0)
                       & (ds.forest.y < grid.y_max)]
    assert len(inside) >= 1
    base = inside.assign(x=inside.x - x0, y=inside.y - y0).reset_index(drop=True)
    grid0 = Grid(0.0, grid.x_max - x0, 0.0, grid.y_max - y0, 40, 30)
    trees = tile_trees(base, grid0.x_max, grid0.y_max, 8.6)
    table = state_space_table(trees, grid0, fog=6.6, headings=eval_headings())
    pf = PolicyFeatures.compile(table, DEFAULT_FEATURES, STD)
    R = reward_map(trees, grid0, RewardConfig())
    _assert_gradient(pf, MOTH, R, _weights(1))


def test_optimizer_climbs_to_a_stationary_point(small):
    pf, R, w = small
    cfg = OptimizeConfig(bound=20.0)
    opt = optimize_exact(pf, [MOTH] + perturbed_starts(MOTH, 1, seed=0), R, w, cfg)
    for s in opt.starts:
        assert s.pg_norm < 1e-6
        assert s.value > s.value0 + 0.05  # the moth policy is far from the optimum here
        assert np.all(np.abs(s.theta) <= cfg.bound)
        assert s.trace_value[0] == s.value0 and s.trace_value[-1] == s.value
        eg = average_reward_gradient(pf, s.theta, R, w)
        assert eg.value == pytest.approx(s.value, abs=1e-14)
        assert kkt_residual(s.theta, eg.gradient, s.multiplier, eg.log_condition_gradient,
                            cfg.bound) == pytest.approx(s.pg_norm, rel=1e-12)
        assert projected_gradient_norm(s.theta, eg.gradient, cfg.bound) < 1e-6  # the fence is far
    assert opt.best.value == max(s.value for s in opt.starts)


@pytest.mark.parametrize("fence", ["barrier", "hold", "reject"])
def test_evaluation_budget_stops_the_optimizer(small, fence):
    pf, R, w = small
    full = optimize_exact(pf, [MOTH], R, w, OptimizeConfig(bound=20.0, fence=fence)).starts[0]
    s = optimize_exact(pf, [MOTH], R, w, OptimizeConfig(bound=20.0, fence=fence, max_eval=10)).starts[0]
    assert "EVALUATIONS EXCEEDS LIMIT" in s.message and not s.converged
    assert 10 <= s.n_eval < full.n_eval and s.value0 < s.value < full.value + 1e-12


def test_projected_gradient_ignores_pushes_out_of_the_box():
    theta = np.array([5.0, -5.0, 0.0])
    g = np.array([1.0, -2.0, 0.5])
    assert projected_gradient_norm(theta, g, 5.0) == 0.5
    assert projected_gradient_norm(theta, g, None) == 2.0


def test_condition_is_the_span_of_the_poisson_solution(small):
    pf, R, w = small
    eg = average_reward_gradient(pf, MOTH, R, w)
    h = eg.h.ravel()
    assert eg.condition == pytest.approx((h.max() - h.min()) / np.abs(R.ravel() - eg.value).max(), rel=1e-12)
    assert 1.0 < eg.condition < 1e6  # a 7 x 5-cell torus forgets its start within a few hundred steps
    # (I - T) h = R - J: the span of h is what the certificate measures
    np.testing.assert_allclose(h - eg.chain @ h, R.ravel() - eg.value, atol=1e-12)


@pytest.mark.parametrize("theta", [MOTH, np.array([1.5, -2.0, 0.7, -1.2, 0.4, 2.5])], ids=["moth", "other"])
def test_condition_gradient_equals_finite_differences(small, theta):
    """d log(condition) / dtheta (the second adjoint solve) against central differences."""
    pf, R, w = small
    eg = average_reward_gradient(pf, theta, R, w)
    fd = np.empty(theta.size)
    for j in range(theta.size):
        e = np.zeros(theta.size)
        e[j] = FD_STEP
        hi = average_reward_gradient(pf, theta + e, R, w).condition
        lo = average_reward_gradient(pf, theta - e, R, w).condition
        fd[j] = (np.log(hi) - np.log(lo)) / (2 * FD_STEP)
    assert np.max(np.abs(eg.log_condition_gradient - fd)) / np.max(np.abs(fd)) < FD_RTOL


def test_barrier_ends_at_a_kkt_point_of_the_fence(small, monkeypatch):
    """The log barrier against a fence that binds: the conditioning is replaced by
    kappa = exp(|theta - theta_0|^2), so that the fence kappa <= e^{0.25} is the ball of radius
    0.5 around the start, which the unconstrained optimum (J 0.62, far out) lies beyond. The
    end point must lie on the sphere, be a KKT point (Lagrangian's gradient below 1e-6, the
    multiplier positive), every iterate inside, and match SLSQP on the same problem."""
    from dataclasses import replace

    from scipy.optimize import minimize

    import mothfit.refine.climb as om  # where each start's objective is made

    pf, R, w = small
    real = om.average_reward_gradient
    inside = []

    def ball(pf_, theta, *args, **kw):
        eg = real(pf_, theta, *args, **kw)
        d = np.asarray(theta) - MOTH
        inside.append(float(d @ d))
        return replace(eg, condition=float(np.exp(d @ d)), log_condition_gradient=2 * d)

    monkeypatch.setattr(om, "average_reward_gradient", ball)
    cfg = OptimizeConfig(bound=20.0, max_condition=float(np.exp(0.25)), fence="barrier")
    s = optimize_exact(pf, [MOTH], R, w, cfg).starts[0]
    d = s.theta - MOTH
    assert s.pg_norm < 1e-6 and s.multiplier > 0
    assert 0.25 - 1e-4 < d @ d < 0.25  # on the sphere, from inside (the gap mu / lambda)
    assert s.mu == cfg.barrier_mu_min and s.multiplier * (0.25 - d @ d) == pytest.approx(s.mu, rel=1e-9)
    eg = real(pf, s.theta, R, w)
    assert np.max(np.abs(eg.gradient - s.multiplier * 2 * d)) < 1e-6  # grad J = lambda grad log kappa
    assert s.value > s.value0 + 0.005  # J climbs 0.0064 within the ball
    assert max(inside) <= 0.25 or s.n_rejected >= 1  # points beyond were rejected, never kept
    ref = minimize(lambda t: -real(pf, t, R, w).value, MOTH, jac=lambda t: -real(pf, t, R, w).gradient,
                   method="SLSQP", constraints=[{"type": "ineq", "fun": lambda t: 0.25 - (t - MOTH) @ (t - MOTH),
                                                 "jac": lambda t: -2 * (t - MOTH)}],
                   options={"ftol": 1e-14, "maxiter": 200})
    assert s.value == pytest.approx(-ref.fun, abs=1e-6)


def test_optimizer_rejects_ill_conditioned_points(small, monkeypatch):
    """Points whose chain is ill-conditioned are rejected: here every theta whose J exceeds the
    start's by 0.1 is made to report an infinite condition. The optimizer must end inside the
    trusted region, having counted its rejections; a start above the limit is refused."""
    from dataclasses import replace

    import mothfit.refine.climb as om  # where each start's objective is made
    from mothfit.core.errors import InputError

    pf, R, w = small
    J0 = average_reward_gradient(pf, MOTH, R, w).value
    real = om.average_reward_gradient

    def fenced(*args, **kw):
        eg = real(*args, **kw)
        return replace(eg, condition=np.inf) if eg.value > J0 + 0.1 else eg

    monkeypatch.setattr(om, "average_reward_gradient", fenced)
    s = optimize_exact(pf, [MOTH], R, w, OptimizeConfig(bound=20.0)).starts[0]
    assert J0 < s.value <= J0 + 0.1 and s.n_rejected >= 1 and np.isfinite(s.condition)
    free = optimize_exact(pf, [MOTH], R, w, OptimizeConfig(bound=20.0, max_condition=None)).starts[0]
    assert free.value > J0 + 0.2 and free.n_rejected == 0  # unguarded, it climbs through the fence
    monkeypatch.setattr(om, "average_reward_gradient", real)
    c0 = real(pf, MOTH, R, w).condition
    with pytest.raises(InputError, match="ill-conditioned"):
        optimize_exact(pf, [MOTH], R, w, OptimizeConfig(max_condition=0.5 * c0))


def test_gradient_is_the_same_to_the_bit_on_one_and_two_threads(small):
    """The passes write each cell from one thread and sum nothing across cells, so J, its
    gradient and the fence's gradient do not depend on the thread count (the sweeps compare
    dask and loky results exactly)."""
    import numba

    pf, R, w = small
    n = numba.get_num_threads()
    try:
        out = []
        for k in (1, min(2, numba.config.NUMBA_NUM_THREADS)):
            numba.set_num_threads(k)
            eg = average_reward_gradient(pf, 3 * MOTH, R, w)
            out.append((eg.value, eg.gradient, eg.log_condition_gradient))
    finally:
        numba.set_num_threads(n)
    assert out[0][0] == out[1][0]
    np.testing.assert_array_equal(out[0][1], out[1][1])
    np.testing.assert_array_equal(out[0][2], out[1][2])
