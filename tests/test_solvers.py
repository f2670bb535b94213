"""The three solvers agree, certify, warn, and give exact zeros where they should."""

import warnings

import numpy as np
import pytest

from mothfit._io import InputError
from mothfit.datafit import ConditionalLogit
from mothfit.penalty import L1
from mothfit.solvers import (BFGS, Clarabel, ClarabelError, ConvergenceWarning, ProxNewton,
                             SolverResult, make_solver, solve)
from mothfit.testing import make_logit_problem

THETA = np.array([0.0, -0.1, 0.12, 0.76, -1.13, 0.75])
LAMS = [1e-3, 1e-2, 0.1]
#: Real-data subsample size for the Clarabel comparison (keeps the test budget).
REAL_SUBSAMPLE = 1500


@pytest.fixture(scope="module")
def df():
    pr = make_logit_problem(800, THETA, seed=11)
    return ConditionalLogit(pr.F, pr.y)


@pytest.fixture(scope="module")
def clarabel_results(df):
    slv = Clarabel()  # one compile, re-solved with lam a Parameter
    return {lam: slv.solve(df, L1(lam)) for lam in LAMS}


@pytest.mark.parametrize("lam", LAMS)
def test_fast_and_clarabel_agree(df, clarabel_results, lam):
    fast = ProxNewton().solve(df, L1(lam))
    cl = clarabel_results[lam]
    assert cl.status == "optimal" and fast.status == "optimal"
    np.testing.assert_allclose(fast.theta, cl.theta, atol=1e-6)
    assert abs(fast.objective - cl.objective) <= 1e-8 * abs(cl.objective)
    assert fast.kkt <= 1e-10 and fast.gap <= 1e-10
    assert cl.gap <= 1e-6


@pytest.mark.parametrize("lam", LAMS)
def test_bfgs_reaches_the_objective(df, lam):
    fast = ProxNewton().solve(df, L1(lam))
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        b = BFGS().solve(df, L1(lam))
    assert abs(b.objective - fast.objective) <= 1e-7 * abs(fast.objective)
    zeros = np.asarray(fast.theta) == 0
    # no exact zeros from a subgradient method, but small ones (docs/fit.md)
    if zeros.any():
        assert np.abs(np.asarray(b.theta)[zeros]).max() < 1e-4


def test_scipy_phase_alone_is_the_papers_solver(df):
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ConvergenceWarning)
        b = BFGS(phase="scipy").solve(df, L1(0.01))
    assert "scipy_message" in b.info and "weak_wolfe_nit" not in b.info


def test_lambda_above_lambda_max_gives_exact_zero(df):
    lmax = df.lambda_max()
    r = ProxNewton().solve(df, L1(lmax * 1.0001))
    assert np.all(np.asarray(r.theta) == 0) and r.n_iter == 0 and r.kkt == 0
    r = ProxNewton().solve(df, L1(lmax * 0.9), theta0=np.ones(6))
    assert np.count_nonzero(r.theta) >= 1


def test_fast_gives_exact_zeros_and_refit_takes_no_iteration(df):
    r = ProxNewton().solve(df, L1(0.1))
    assert np.any(np.asarray(r.theta) == 0)
    again = ProxNewton().solve(df, L1(0.1), theta0=r.theta)
    assert again.n_iter == 0


def test_fast_recovers_generating_theta():
    pr = make_logit_problem(20000, THETA, seed=5)
    d = ConditionalLogit(pr.F, pr.y)
    r = ProxNewton().solve(d, L1(0.0))
    H = d.hessian(r.theta)
    se = np.sqrt(np.diag(np.linalg.inv(H)) / d.n_samples)
    assert np.all(np.abs(np.asarray(r.theta) - THETA) < 4 * se)


def test_result_type_and_interface(df):
    r = solve(df, L1(0.01), solver="fast")
    assert isinstance(r, SolverResult) and r.solver == "fast" and r.lam == 0.01
    with pytest.raises(Exception):
        r.theta[0] = 1.0  # read-only
    with pytest.raises(InputError, match="'solver' parameter"):
        make_solver("newton")
    with pytest.raises(InputError, match="theta0"):
        ProxNewton().solve(df, L1(0.01), theta0=np.zeros(3))


def test_solve_checks_what_the_solver_needs(df):
    class NoHessian:
        n_features = 6

        def value_and_gradient(self, theta):
            return 0.0, np.zeros(6)

    with pytest.raises(AttributeError, match="derivatives"):
        ProxNewton().solve(NoHessian(), L1(0.1))


def test_non_convergence_warns(df):
    with pytest.warns(ConvergenceWarning, match="tol=.*max_iter=1"):
        ProxNewton(max_iter=1).solve(df, L1(1e-3))


def test_clarabel_failure_names_lambda_and_status(df):
    slv = Clarabel(max_iter=2)
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", UserWarning)  # CVXPY's "may be inaccurate"
        with pytest.raises(ClarabelError, match=r"lambda=0\.01.*status"):
            slv.solve(df, L1(0.01))


@pytest.mark.realdata
def test_fast_and_clarabel_agree_on_real_subsample(real_data_dir):
    from mothfit.design import load_design

    d = load_design(real_data_dir)
    idx = np.random.default_rng(0).choice(d.y.size, REAL_SUBSAMPLE, replace=False)
    sub = ConditionalLogit(d.F[idx], d.y[idx])
    slv = Clarabel()
    for lam in (1e-3, 5.3e-3):
        fast = ProxNewton().solve(sub, L1(lam))
        cl = slv.solve(sub, L1(lam))
        np.testing.assert_allclose(fast.theta, cl.theta, atol=1e-6)
        assert abs(fast.objective - cl.objective) <= 1e-8 * abs(cl.objective)
