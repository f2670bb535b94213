"""The three solvers agree, certify, warn, and give exact zeros where they should."""

import warnings

import numpy as np
import pytest

from mothfit.core.errors import InputError
from mothfit.fit.datafit import ConditionalLogit
from mothfit.fit.penalty import L1
from mothfit.fit.solvers import (
    BFGS,
    Clarabel,
    ClarabelError,
    ConvergenceWarning,
    ProxNewton,
    SolverResult,
    certify,
    make_solver,
    solve,
)
from mothfit.fit.solvers.bfgs import DEFAULT_GAP_TOL
from mothfit.fit.synthetic import make_logit_problem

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


@pytest.mark.slow  # the first test compiles the Clarabel problem (the module fixture)
@pytest.mark.parametrize("lam", LAMS)
def test_fast_and_clarabel_agree(df, clarabel_results, lam):
    fast = ProxNewton().solve(df, L1(lam))
    cl = clarabel_results[lam]
    assert cl.status == "optimal" and fast.status == "optimal"
    assert cl.info["clarabel_status"] == "optimal" and cl.solver == "clarabel" and cl.lam == lam
    assert cl.n_iter >= 1 and fast.n_iter >= 1
    np.testing.assert_allclose(fast.theta, cl.theta, atol=1e-6)
    assert abs(fast.objective - cl.objective) <= 1e-8 * abs(cl.objective)
    assert fast.kkt <= 1e-10 and fast.gap <= 1e-10
    assert cl.gap <= 1e-6


@pytest.mark.parametrize("lam", LAMS)
def test_bfgs_reaches_the_objective(df, lam):
    fast = ProxNewton().solve(df, L1(lam))
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)  # at these lambdas BFGS converges
        b = BFGS().solve(df, L1(lam))
    assert b.status == "optimal" and b.gap <= DEFAULT_GAP_TOL
    assert abs(b.objective - fast.objective) <= 1e-7 * abs(fast.objective)


#: lambdas where the exact solution certainly has zeros: feature 0 is generated with weight 0
#: (its gradient at the solution is ~1/sqrt(n) = 0.035 < lam), and half of lambda_max
ZERO_LAMS = [0.1, "half lambda_max"]


@pytest.mark.parametrize("lam", ZERO_LAMS)
def test_bfgs_puts_small_values_where_the_exact_solution_has_zeros(df, lam):
    lam = 0.5 * df.lambda_max() if lam == "half lambda_max" else lam
    fast = ProxNewton().solve(df, L1(lam))
    zeros = np.asarray(fast.theta) == 0
    assert zeros[0] and 1 <= zeros.sum() < zeros.size  # the case is built to have zeros
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        b = BFGS().solve(df, L1(lam))
    assert b.status == "optimal" and b.gap <= DEFAULT_GAP_TOL
    assert abs(b.objective - fast.objective) <= 1e-7 * abs(fast.objective)
    # no exact zeros from a subgradient method, but small ones (docs/fit.md)
    assert np.abs(np.asarray(b.theta)[zeros]).max() < 1e-6
    np.testing.assert_allclose(np.asarray(b.theta)[~zeros], np.asarray(fast.theta)[~zeros], atol=1e-4)


def test_scipy_phase_alone_is_the_papers_solver(df):
    # at lam = 0.1 scipy's strong-Wolfe line search stalls at a kink before the gap tolerance
    # (docs/fit.md): the paper's solver alone stops short, the weak Wolfe phase finishes
    lam = 0.1
    fast = ProxNewton().solve(df, L1(lam))
    with pytest.warns(ConvergenceWarning, match=r"bfgs solver did not converge at lambda=0\.1: duality gap"):
        b = BFGS(phase="scipy").solve(df, L1(lam))
    assert b.status == "stalled" and "weak_wolfe_nit" not in b.info
    assert b.gap == b.info["scipy_gap"] > DEFAULT_GAP_TOL and b.n_iter == b.info["scipy_nit"] >= 1
    assert 1e-7 < (b.objective - fast.objective) / fast.objective < 1e-2
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        full = BFGS().solve(df, L1(lam))
    assert full.status == "optimal" and full.info["weak_wolfe_nit"] >= 1
    assert full.info["scipy_gap"] == b.info["scipy_gap"]  # the same first phase
    assert full.gap <= DEFAULT_GAP_TOL and full.n_iter == full.info["scipy_nit"] + full.info["weak_wolfe_nit"]
    assert abs(full.objective - fast.objective) <= 1e-7 * abs(fast.objective)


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
    assert r.status == "optimal" and r.kkt <= 1e-10 and abs(r.gap) <= 1e-10 and r.seconds > 0
    # the certificates are the shared ones, recomputed at the answer
    assert (r.objective, r.kkt, r.gap) == certify(df, L1(0.01), r.theta)
    with pytest.raises(Exception):
        r.theta[0] = 1.0  # read-only
    with pytest.raises(InputError, match="--solver must be one of"):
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
@pytest.mark.slow
def test_fast_and_clarabel_agree_on_real_subsample(real_design):
    d = real_design
    idx = np.random.default_rng(0).choice(d.y.size, REAL_SUBSAMPLE, replace=False)
    sub = ConditionalLogit(d.F[idx], d.y[idx])
    slv = Clarabel()
    for lam in (1e-3, 5.3e-3):
        fast = ProxNewton().solve(sub, L1(lam))
        cl = slv.solve(sub, L1(lam))
        np.testing.assert_allclose(fast.theta, cl.theta, atol=1e-6)
        assert abs(fast.objective - cl.objective) <= 1e-8 * abs(cl.objective)


# ---------------------------------------------------------------------------------------
# the claim of the command line, on all the real samples: at the lambda the CLI chooses
# (its defaults: split:0.8, seed 0, the paper grid) fast, BFGS and Clarabel agree
# ---------------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def real_chosen(real_design):
    """The CLI's selection and its three-solver refit on all real samples (one Clarabel solve)."""
    import mothfit.cli.path as mpath
    from mothfit.fit.audit import refit_all_solvers
    from mothfit.fit.cv import cross_validate
    from mothfit.fit.path import parse_lambdas

    args = mpath._parser().parse_args([])  # the CLI's defaults, from its own parser
    assert (args.cv, args.seed, args.solver, args.lambdas) == ("split:0.8", 0, "fast", None)
    d = real_design
    df = ConditionalLogit(d.F, d.y)
    cv = cross_validate(df, lambdas=parse_lambdas(args.lambdas), cv=args.cv, seed=args.seed,
                        solver=args.solver, moth=d.moth, trial=d.trial)
    with warnings.catch_warnings():
        warnings.simplefilter("error", ConvergenceWarning)
        refits = refit_all_solvers(df, lam=cv.best_lambda, fast=cv.refit)
    return d, cv, refits


@pytest.mark.realdata
@pytest.mark.slow
def test_real_data_cli_selection_is_the_least_validation_nll(real_chosen):
    from mothfit.fit.path import PAPER_GRID

    d, cv, refits = real_chosen
    assert d.F.shape == (d.n_samples, 19, 6) and d.n_samples > 30000  # all samples, 6 moths
    assert np.unique(d.moth).size == 6
    np.testing.assert_array_equal(cv.lambdas, PAPER_GRID[::-1])
    (train, val), = cv.folds
    assert train.size == round(0.8 * d.n_samples) and train.size + val.size == d.n_samples
    assert cv.best_lambda == cv.lambdas[cv.best_index]
    assert cv.mean_val_nll[cv.best_index] == cv.mean_val_nll.min()
    assert all(r.lam == cv.best_lambda for r in refits.values())


@pytest.mark.realdata
@pytest.mark.slow
def test_real_data_three_solvers_agree_at_the_chosen_lambda(real_chosen):
    from mothfit.fit.audit import OBJECTIVE_RTOL, THETA_TOL_BFGS, THETA_TOL_EXACT, solver_agreement
    from mothfit.fit.path import FAST_TOL

    _, cv, refits = real_chosen
    agree = solver_agreement(refits)
    assert agree["reference"] == "clarabel" and set(agree["pairs"]) == {"fast-clarabel", "bfgs-clarabel"}
    cl = refits["clarabel"]
    for name, tol in (("fast", THETA_TOL_EXACT), ("bfgs", THETA_TOL_BFGS)):
        pair = agree["pairs"][f"{name}-clarabel"]
        r = refits[name]
        dtheta = np.max(np.abs(np.asarray(r.theta) - np.asarray(cl.theta)))
        dobj = abs(r.objective - cl.objective) / max(1.0, abs(cl.objective))
        assert pair["max_abs_theta_diff"] == dtheta <= tol, (name, dtheta)
        assert pair["objective_rel_diff"] == dobj <= OBJECTIVE_RTOL, (name, dobj)
        assert pair["theta_tol"] == tol and pair["objective_rtol"] == OBJECTIVE_RTOL and pair["ok"]
    assert agree["ok"]
    # and each answer is certified optimal by its own criterion
    assert [r.status for r in refits.values()] == ["optimal"] * 3
    assert refits["fast"].kkt <= FAST_TOL and refits["bfgs"].gap <= DEFAULT_GAP_TOL
