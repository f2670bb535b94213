"""The projected Newton stage of the exact optimizer (``mothfit.refine.newton``).

On functions whose maximizer is known, Newton's steps must reach it (a concave quadratic in a
box: the box-constrained maximizer, in a few steps), climb from a saddle, and keep inside the
fence; on the small periodic forest the Hessian of the barrier objective assembled from the
differences of J and log kappa must equal differences of the barrier gradient, and the
optimizer with the hand-over must end where L-BFGS-B alone ends, certified.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from forest_cases import MOTH, small_case
from scipy.optimize import minimize

from mothfit.evaluate.gradient import average_reward_gradient
from mothfit.refine.newton import Curvature, barrier_value, certificate_floor, newton_stage, trust_region_step
from mothfit.refine.optimize import OptimizeConfig, optimize_exact, perturbed_starts


class _Function:
    """An objective with the interface of the optimizer's (value, gradient, condition,
    log_condition_gradient, trusted), counted; ``condition`` 1 (no fence) unless given."""

    def __init__(self, f, grad, condition=None, limit=np.inf):
        self.f, self.grad, self.cond, self.limit, self.n_eval, self.points = f, grad, condition, limit, 0, []

    def determined(self, eg) -> bool:
        return bool(eg.condition <= self.limit)

    def __call__(self, theta):
        theta = np.asarray(theta, dtype=float)
        self.n_eval += 1
        self.points.append(theta.copy())
        c = 1.0 if self.cond is None else float(self.cond(theta))
        return SimpleNamespace(value=float(self.f(theta)), gradient=np.asarray(self.grad(theta), dtype=float),
                               condition=c, log_condition_gradient=np.zeros(theta.size), trusted=True)


def _quadratic(seed=0, p=5):
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((p, p))
    Q = A @ A.T + 0.1 * np.eye(p)  # J = -1/2 (x - c) Q (x - c): concave
    c = 3.0 * rng.standard_normal(p)
    return Q, c, _Function(lambda x: -0.5 * (x - c) @ Q @ (x - c), lambda x: -Q @ (x - c))


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_newton_reaches_the_box_constrained_maximizer_of_a_quadratic(seed):
    Q, c, obj = _quadratic(seed)
    bound = 2.0
    res = newton_stage(obj, np.zeros(c.size), 0.0, np.inf, bound, 1e-10, 50, np.inf)
    ref = minimize(lambda x: 0.5 * (x - c) @ Q @ (x - c), np.zeros(c.size), jac=lambda x: Q @ (x - c),
                   method="L-BFGS-B", bounds=[(-bound, bound)] * c.size, options={"gtol": 1e-13, "ftol": 0})
    assert res.converged
    np.testing.assert_allclose(res.theta, ref.x, atol=1e-7)
    assert np.any(np.abs(res.theta) == bound)  # the box binds (c is outside it)
    assert res.n_steps <= 2 * c.size  # one step per change of the active set, about


def test_newton_on_an_unconstrained_quadratic_needs_one_hessian():
    """The model is exact: the trust radius (1 at first) doubles until the Newton step fits,
    with the one Hessian kept throughout (p differences, then one evaluation per step)."""
    Q, c, obj = _quadratic(3)
    res = newton_stage(obj, np.zeros(c.size), 0.0, np.inf, None, 1e-9, 10, np.inf)
    assert res.converged
    np.testing.assert_allclose(res.theta, c, atol=1e-8)
    assert res.n_steps <= int(np.ceil(np.log2(np.linalg.norm(c)))) + 1
    assert obj.n_eval == 1 + c.size + res.n_steps


def test_newton_climbs_from_a_saddle():
    """J = -x^2 + y^2 - y^4 / 4 from next to the saddle at the origin: the model's flipped
    curvature must give an ascent step, to the maxima at (0, +-sqrt(2))."""
    obj = _Function(lambda t: -t[0] ** 2 + t[1] ** 2 - t[1] ** 4 / 4,
                    lambda t: np.array([-2 * t[0], 2 * t[1] - t[1] ** 3]))
    res = newton_stage(obj, np.array([0.3, 1e-3]), 0.0, np.inf, None, 1e-10, 50, np.inf)
    assert res.converged
    np.testing.assert_allclose(np.abs(res.theta), [0.0, np.sqrt(2.0)], atol=1e-8)


def test_newton_keeps_inside_the_fence_and_its_budget():
    """A fence |x|^2 <= 1 around the origin (rejected beyond) and the maximizer outside it:
    no accepted point lies beyond, and the evaluation budget is kept."""
    Q, c, obj = _quadratic(4)
    fenced = _Function(obj.f, obj.grad, condition=lambda x: x @ x, limit=1.0)
    res = newton_stage(fenced, np.zeros(c.size), 0.0, np.inf, None, 1e-10, 50, 40)
    assert res.theta @ res.theta <= 1.0
    assert fenced.n_eval <= 40 + 1  # the start's evaluation and 40
    assert res.eg.value > fenced.f(np.zeros(c.size))


@pytest.fixture(scope="module")
def small():
    return small_case()  # the 7 x 5 forest, reward 0 to 0.93


def test_barrier_hessian_equals_differences_of_the_barrier_gradient(small):
    """Hess phi = Hess J - (mu / s) Hess log kappa - (mu / s^2) g g^T, from differences of
    J's and log kappa's gradients, against central differences of phi's gradient."""
    pf, R, w = small
    theta = np.array([1.5, -2.0, 0.7, -1.2, 0.4, 2.5])
    ev = lambda t: average_reward_gradient(pf, t, R, w)  # noqa: E731
    eg = ev(theta)
    mu, log_limit = 1e-2, np.log(10 * eg.condition)
    h, p = 1e-5, theta.size
    HJ, HL, Hphi = np.zeros((p, p)), np.zeros((p, p)), np.zeros((p, p))
    for j in range(p):
        e = np.zeros(p)
        e[j] = h
        hi, lo = ev(theta + e), ev(theta - e)
        HJ[:, j] = (hi.gradient - lo.gradient) / (2 * h)
        HL[:, j] = (hi.log_condition_gradient - lo.log_condition_gradient) / (2 * h)
        Hphi[:, j] = (barrier_value(hi, mu, log_limit)[1] - barrier_value(lo, mu, log_limit)[1]) / (2 * h)
    curv = Curvature(theta, np.ones(p, dtype=bool), 0.5 * (HJ + HJ.T), 0.5 * (HL + HL.T))
    H = curv.hessian(eg, mu, log_limit)
    assert np.max(np.abs(H - 0.5 * (Hphi + Hphi.T))) < 1e-6 * np.max(np.abs(Hphi))
    np.testing.assert_allclose(curv.hessian(eg, 0.0, log_limit), curv.hess_value[np.ix_(curv.free, curv.free)])


@pytest.mark.parametrize("fence", ["barrier", "reject"])
def test_hand_over_ends_where_lbfgsb_alone_ends(small, fence):
    pf, R, w = small
    for theta0 in [MOTH] + perturbed_starts(MOTH, 1, seed=0):
        alone = optimize_exact(pf, [theta0], R, w, OptimizeConfig(bound=20.0, fence=fence, newton_switch=None)).starts[0]
        both = optimize_exact(pf, [theta0], R, w, OptimizeConfig(bound=20.0, fence=fence, newton_switch=1e-5)).starts[0]
        assert alone.n_newton == 0 and both.n_newton >= 1
        assert both.converged and both.pg_norm < 1e-6 and both.message.startswith("Newton")
        # the optimum is a ridge: OSD(0) and OSD(0.5) trade against each other over several
        # units while J moves by less than 1e-8 (both certificates <= pgtol 1e-8 per unit)
        assert both.value == pytest.approx(alone.value, abs=1e-7)
        ridge = np.isin(pf.names, ["OSD(0)", "OSD(0.5)"])
        np.testing.assert_allclose(both.theta[~ridge], alone.theta[~ridge], atol=1e-4)
        assert np.all(np.abs(both.theta) <= 20.0)


def _step_rounding(g: np.ndarray, w: np.ndarray, floored: np.ndarray) -> np.ndarray:
    """How far rounding can move each component of the Newton step ``d_i = g_i / |w~_i|`` of a
    diagonal H = diag(w) (exact eigenvectors e_k) when it is computed in a rotated basis.

    Forming Q' H Q and Q' g and the eigendecomposition (backward stable) solve exactly a problem
    perturbed by E (|E| <= eta_H = 2 p eps |H|: p rounding errors in each of the two products,
    and eigh's own backward error of the same order) and by eta_g = 2 p eps |g| in g. To first
    order (Wilkinson) the eigenvector v_k turns towards v_i by eps_ik = v_i' E v_k / (w_k - w_i)
    (antisymmetric), which moves d_i by sum_{k != i} eps_ik g_k (1/|w~_k| - 1/|w~_i|): the
    component along v_i of v_k's step, less the part of g_k newly read along v_i. An eigenvalue
    kept moves by at most eta_H, d_i by |d_i| eta_H / |w~_i|; a floored one is -e_i = -|v_i|'
    err |v_i|, which moves only to second order in eps_ik. The error of g read along v_i adds
    eta_g / |w~_i|. The gap w_2 - w_3 ~ 1e-6 makes eps_32 ~ eta_H / 1e-6 ~ 1e-9, and d_3 =
    1e-2 reads it amplified by g_2 / (|w~_3| |d_3|) = g_2 / g_3 = 100 (a relative 1e-8 in d_3;
    1.4e-9 measured on an AMD EPYC and with the x86-64-v3 code paths, 1e-10 on an Intel Xeon).
    """
    eps, p = np.finfo(float).eps, g.size
    eta_h, eta_g = 2 * p * eps * np.max(np.abs(w)), 2 * p * eps * np.linalg.norm(g)
    d = g / np.abs(floored)
    out = np.empty(p)
    for i in range(p):
        k = np.arange(p) != i
        turn = eta_h / np.abs(w[k] - w[i]) * np.abs(g[k]) * np.abs(1 / np.abs(floored[k]) - 1 / np.abs(floored[i]))
        kept = eta_h * abs(d[i]) / abs(floored[i]) if floored[i] == w[i] else 0.0
        out[i] = turn.sum() + kept + eta_g / abs(floored[i])
    return out


def test_trust_region_step_floors_only_the_curvature_the_differences_cannot_resolve():
    """An eigenvalue below its measured error counts as minus that error (a short step along
    a direction of noise), one above it keeps its Newton step however small; in a rotated basis
    the error is read along each eigenvector's image.

    With H diagonal the eigendecomposition is exact and each component one division: 1e-12 is
    room to spare. In the rotated basis the eigenvectors of the nearly degenerate pair (-1e-6,
    1e-9) are determined only to rounding / gap, and the step's components are checked to the
    bound :func:`_step_rounding` derives from that (relative 1e-13, 1e-9 and 1e-7), far below
    what a wrong floor changes (d_3 = 1e-2 against 1e-9 / 1e-9 = 1 unfloored or 10 the radius).
    """
    H = np.diag([-1.0, -1e-6, 1e-9])  # the last eigenvalue is noise: its error is 1e-7
    err = np.diag([1e-4, 1e-8, 1e-7])
    g = np.array([1e-3, 1e-7, 1e-9])
    expected = np.array([1e-3, 0.1, 1e-2])
    np.testing.assert_allclose(trust_region_step(g, H, 10.0, err), expected, rtol=1e-12)
    assert np.linalg.norm(trust_region_step(g, H, 10.0)) == pytest.approx(10.0)  # noise fills the radius
    Q = np.linalg.qr(np.random.default_rng(0).standard_normal((3, 3)))[0]
    d = trust_region_step(Q.T @ g, Q.T @ H @ Q, 10.0, err, Q)  # H in the coordinates u, d = Q u
    floored = np.where(np.abs(np.diag(H)) < np.diag(err), -np.diag(err), np.diag(H))  # -1, -1e-6, -1e-7
    bound = _step_rounding(g, np.diag(H), floored)
    assert np.all(bound < 1e-6 * expected)  # the check still separates the floored step from the others
    assert np.all(np.abs(Q @ d - expected) <= bound), (Q @ d - expected, bound)


def test_newton_switch_is_checked():
    from mothfit.core.errors import InputError

    with pytest.raises(InputError, match="--newton-switch"):
        OptimizeConfig(newton_switch=0.0)
    assert OptimizeConfig(fence="barrier", newton_switch=None).to_dict()["method"] == "L-BFGS-B (scipy)"


@pytest.mark.parametrize("fence", ["barrier", "reject"])
@pytest.mark.parametrize("restart_tol", [1e-2, 1e-6])
def test_restarts_end_certified(small, fence, restart_tol):
    """With ``restart_tol`` L-BFGS-B starts again from where it slowed, with an empty memory;
    a stage whose fresh start cannot move ends there, the last one goes on without the gain
    test. Every run ends certified above its start. At the default 1e-6 it ends where one run
    per stage ends (the same J; off the OSD(0)/OSD(0.5) ridge the same theta); a gain of 1e-2
    per iteration is more than L-BFGS-B makes here, so those runs restart (and, leaving the
    first stages early, may end at another stationary point)."""
    pf, R, w = small
    for theta0 in [MOTH] + perturbed_starts(MOTH, 1, seed=0):
        once = optimize_exact(pf, [theta0], R, w, OptimizeConfig(bound=20.0, fence=fence, restart_tol=None)).starts[0]
        again = optimize_exact(pf, [theta0], R, w, OptimizeConfig(bound=20.0, fence=fence,
                                                                  restart_tol=restart_tol)).starts[0]
        assert once.n_restarts == 0 and again.n_newton == 0
        assert again.converged and again.pg_norm < 1e-6 and again.value > again.value0
        if restart_tol == 1e-2:
            assert again.n_restarts >= 1
        else:
            assert again.value == pytest.approx(once.value, abs=1e-7)
            ridge = np.isin(pf.names, ["OSD(0)", "OSD(0.5)"])
            np.testing.assert_allclose(again.theta[~ridge], once.theta[~ridge], atol=1e-4)


def test_restart_tol_is_checked():
    from mothfit.core.errors import InputError

    with pytest.raises(InputError, match="--restart-tol"):
        OptimizeConfig(restart_tol=1.0)
    assert OptimizeConfig().to_dict()["restart_tol"] == 1e-6  # the default
    assert OptimizeConfig(restart_tol=None).restart_tol is None


def test_certificate_floor_is_the_spread_of_the_lagrangian_gradient():
    """For a linear gradient A theta the spread over points eps N(0, I) around theta is eps
    times A's rows (here the largest 3 eps); the fence's gradient, constant, adds nothing;
    the seed fixes the points."""
    from types import SimpleNamespace

    A = np.diag([1.0, 2.0, 3.0])
    a = np.array([1.0, 0.0, 0.0])
    grads = lambda t: SimpleNamespace(gradient=A @ t, log_condition_gradient=a.copy())  # noqa: E731
    theta = np.array([1.0, -2.0, 0.5])
    floor = certificate_floor(grads, theta, multiplier=0.5, eps=1e-3, repeats=64, seed=1)
    assert 0.7 * 3e-3 < floor < 1.3 * 3e-3
    assert floor == certificate_floor(grads, theta, 0.5, eps=1e-3, repeats=64, seed=1)
