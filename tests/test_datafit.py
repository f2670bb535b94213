"""The conditional-logit datafit and the L1 penalty: derivatives, lambda_max, duality."""

import numpy as np
import pytest

from mothfit.core.errors import InputError
from mothfit.fit.datafit import ConditionalLogit
from mothfit.fit.penalty import L1
from mothfit.fit.synthetic import make_logit_problem
from mothfit.policy.boltzmann import log_policy

THETA = np.array([0.0, -0.1, 0.12, 0.76, -1.13, 0.75])


@pytest.fixture(scope="module")
def problem():
    return make_logit_problem(600, THETA, seed=3)


@pytest.fixture(scope="module")
def df(problem):
    return ConditionalLogit(problem.F, problem.y)


def test_value_is_mean_nll_of_policy(problem, df):
    lp = log_policy(problem.F, THETA)
    expected = -lp[np.arange(len(problem.y)), problem.y].mean()
    assert df.value(THETA) == pytest.approx(expected, rel=1e-13)
    assert df.value_and_gradient(THETA)[0] == pytest.approx(expected, rel=1e-13)


def test_gradient_matches_finite_differences(df):
    rng = np.random.default_rng(0)
    theta = rng.normal(size=6)
    g = df.gradient(theta)
    h = 1e-6
    fd = np.array([(df.value(theta + h * e) - df.value(theta - h * e)) / (2 * h) for e in np.eye(6)])
    np.testing.assert_allclose(g, fd, atol=1e-8)


def test_hessian_matches_finite_differences(df):
    theta = np.random.default_rng(1).normal(size=6) * 0.5
    H = df.hessian(theta)
    h = 1e-6
    fd = np.stack([(df.gradient(theta + h * e) - df.gradient(theta - h * e)) / (2 * h) for e in np.eye(6)])
    np.testing.assert_allclose(H, fd, atol=1e-7)
    np.testing.assert_allclose(H, H.T)
    assert np.linalg.eigvalsh(H).min() > 0


def test_compiled_and_numpy_paths_agree(df):
    v, g, H = df.derivatives(THETA)
    v2, g2, H2 = df._derivatives_numpy(THETA)
    assert v == pytest.approx(v2, rel=1e-14)
    np.testing.assert_allclose(g, g2, atol=1e-14)
    np.testing.assert_allclose(H, H2, atol=1e-14)


def test_weights_equal_repeated_samples(problem):
    w = np.arange(len(problem.y)) % 3
    a = ConditionalLogit(problem.F, problem.y, w)
    rep = np.repeat(np.arange(len(problem.y)), w)
    b = ConditionalLogit(problem.F[rep], problem.y[rep])
    assert a.value(THETA) == pytest.approx(b.value(THETA), rel=1e-13)
    np.testing.assert_allclose(a.hessian(THETA), b.hessian(THETA), atol=1e-13)


def test_lambda_max_is_gradient_at_zero(df):
    g0 = df.gradient_at_zero()
    assert df.lambda_max() == pytest.approx(np.abs(g0).max())
    assert L1.alpha_max(g0) == df.lambda_max()


def test_duality_gap_nonnegative_and_matches_explicit_dual(df):
    lam = 0.05
    theta = np.random.default_rng(2).normal(size=6) * 0.3
    gap = df.duality_gap(theta, lam)
    assert gap > 0
    # explicit dual point: q = c p + (1 - c) e_y
    val, g = df.value_and_gradient(theta)
    c = min(1.0, lam / np.abs(g).max())
    Q = c * df.probabilities(theta)
    Q[np.arange(df.n_samples), df.y] += 1 - c
    primal = val + lam * np.abs(theta).sum()
    assert gap == pytest.approx(primal - df.dual_value(Q), rel=1e-10)


def test_penalty_prox_and_subdiff():
    pen = L1(0.5)
    np.testing.assert_array_equal(pen.prox([2.0, -0.2, -1.0], 1.0), [1.5, 0.0, -0.5])
    d = pen.subdiff_distance(np.array([0.0, 0.0, 1.0]), np.array([0.3, -0.7, -0.5]))
    np.testing.assert_allclose(d, [0.0, 0.2, 0.0])
    assert pen.value([1.0, -2.0]) == 1.5


@pytest.mark.parametrize("lam", [-1.0, float("nan"), "x"])
def test_bad_lambda_for_penalty(lam):
    with pytest.raises(InputError, match="lambda must be a"):
        L1(lam)


def test_bad_inputs_give_one_line_errors(problem):
    with pytest.raises(InputError, match="no samples"):
        ConditionalLogit(np.zeros((0, 19, 6)), np.zeros(0, dtype=int))
    with pytest.raises(InputError, match=r"^y must "):
        ConditionalLogit(problem.F, problem.y + 19)
    with pytest.raises(InputError, match="shape"):
        ConditionalLogit(problem.F[0], problem.y)
