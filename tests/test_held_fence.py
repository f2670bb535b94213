"""The held-fence stage of the exact optimizer (``mothfit.refine.held_fence``).

On problems whose KKT point is known the SQP steps must reach it: a concave quadratic below a
linear fence (the closed form x = c - lambda Q^-1 a), with the fence binding or not, with a
start beyond the held fence, and with the box binding too; on the small periodic forest, with
the conditioning replaced by a ball around the start, the optimizer with ``fence="hold"`` must
end on the held sphere, certified, where SLSQP ends on the same problem. Where the real
conditioning binds (a 6 x 4 forest whose kappa rises as J climbs), no accepted point may lie
beyond kappa_max, points beyond it must be refused, and ``converged`` must say whether the
fence's certificate holds, also when the budget stops the climb.
"""

from __future__ import annotations

from types import SimpleNamespace

import numpy as np
import pytest
from forest_cases import MOTH, STD, small_case, varied_forest
from scipy.optimize import minimize

from mothfit.evaluate.gradient import average_reward_gradient
from mothfit.refine.held_fence import HOLD_MARGIN, HOLD_TOL, fence_certificate, fence_multiplier, held_fence_stage
from mothfit.refine.objective import Objective
from mothfit.refine.optimize import OptimizeConfig, optimize_exact


@pytest.fixture(scope="module")
def small():
    return small_case()


class _Fenced:
    """J = -1/2 (x - c) Q (x - c) with log kappa = ell(x) given with its gradient; the interface
    of the optimizer's objective, counted, J trusted where ell <= log_limit."""

    def __init__(self, Q, c, ell, ell_grad, log_limit):
        self.Q, self.c, self.ell, self.ell_grad, self.log_limit, self.n_eval = Q, c, ell, ell_grad, log_limit, 0

    def determined(self, eg) -> bool:
        return bool(np.log(eg.condition) <= self.log_limit)

    def __call__(self, x):
        x = np.asarray(x, dtype=float)
        self.n_eval += 1
        r = x - self.c
        return SimpleNamespace(value=float(-0.5 * r @ self.Q @ r), gradient=-self.Q @ r, trusted=True,
                               condition=float(np.exp(self.ell(x))), log_condition_gradient=self.ell_grad(x))


def _linear_case(seed, p=5, shift=1.0):
    """A concave quadratic and a linear fence: log kappa = 10 + shift + a . (x - c), held at
    L = 10 (binding when shift > 0), and a start 2 below it."""
    rng = np.random.default_rng(seed)
    A = rng.standard_normal((p, p))
    Q = A @ A.T + 0.5 * np.eye(p)
    c = rng.standard_normal(p)
    a = rng.standard_normal(p)
    hold = 10.0
    obj = _Fenced(Q, c, lambda x: hold + shift + float(a @ (x - c)), lambda x: a.copy(), hold + HOLD_MARGIN)
    start = c - (shift + 2.0) * a / (a @ a)
    return Q, c, a, hold, start, obj


@pytest.mark.parametrize("seed", [0, 1, 2])
def test_held_fence_reaches_the_kkt_point_of_a_linear_fence(seed):
    Q, c, a, hold, start, obj = _linear_case(seed)
    Qi_a = np.linalg.solve(Q, a)
    lam = 1.0 / float(a @ Qi_a)  # closed form (shift 1), lambda > 0
    x_star = c - lam * Qi_a
    res = held_fence_stage(obj, start, obj.log_limit, None, 1e-10, 50, np.inf)
    assert res.converged and res.message == "Held fence: KKT residual <= gtol"
    assert np.max(np.abs(res.theta - x_star)) < 1e-8
    assert res.multiplier == pytest.approx(lam, rel=1e-7) and abs(res.slack) <= HOLD_TOL


@pytest.mark.parametrize("seed", [0, 1])
def test_held_fence_released_when_it_does_not_bind(seed):
    """The unconstrained maximizer c lies inside the held fence: the stage ends there, lambda 0."""
    Q, c, a, hold, start, obj = _linear_case(seed, shift=-0.5)
    res = held_fence_stage(obj, start, obj.log_limit, None, 1e-10, 50, np.inf)
    assert res.converged and res.multiplier == 0.0 and res.slack > HOLD_TOL
    assert np.max(np.abs(res.theta - c)) < 1e-9


def test_held_fence_comes_back_from_beyond_it():
    """A start between the held fence and kappa_max is infeasible for the held problem: the
    stage must end at the same KKT point as from inside."""
    Q, c, a, hold, start, obj = _linear_case(3)
    x_in = held_fence_stage(obj, start, obj.log_limit, None, 1e-10, 50, np.inf).theta
    beyond = x_in + 0.05 * a / (a @ a)  # log kappa 0.05 beyond the held fence, inside kappa_max
    assert hold < obj.ell(beyond) < obj.log_limit
    res = held_fence_stage(obj, beyond, obj.log_limit, None, 1e-10, 50, np.inf)
    assert res.converged and np.max(np.abs(res.theta - x_in)) < 1e-8


def test_held_fence_radius_grows_while_the_normal_step_is_cut():
    """From beyond the held fence along its normal (J = -|x - c|^2 / 2, so the tangential
    step is zero) with a tiny first radius, only the normal step moves, cut to 0.8 of the
    radius: such steps count as reaching it, so the radius doubles and the stage ends at the
    KKT point in a few steps (a radius that never grew would need over 30)."""
    rng = np.random.default_rng(5)
    c, a = rng.standard_normal(4), rng.standard_normal(4)
    obj = _Fenced(np.eye(4), c, lambda x: 11.0 + float(a @ (x - c)), lambda x: a.copy(), 10.0 + HOLD_MARGIN)
    x_star = c - a / (a @ a)  # lambda = 1 / |a|^2
    beyond = x_star + 0.05 * a / (a @ a)
    assert 0.05 / (0.8e-3 * np.linalg.norm(a)) > 30
    res = held_fence_stage(obj, beyond, obj.log_limit, None, 1e-10, 100, np.inf, radius=1e-3)
    assert res.converged and np.max(np.abs(res.theta - x_star)) < 1e-8 and res.n_steps <= 20


class _Recorded(_Fenced):
    """:class:`_Fenced` keeping every point it evaluates (trial points and curvature probes);
    beyond kappa_max it reports J + 10^6 (J is not trusted there: an untrusted solve may report
    anything), a gain no merit test refuses, so that only the fence test keeps a step out."""

    def __init__(self, *args):
        super().__init__(*args)
        self.points = []

    def __call__(self, x):
        self.points.append(np.array(x, dtype=float))
        eg = super().__call__(x)
        if self.ell(x) > self.log_limit:
            eg.value += 1e6
        return eg


def test_held_fence_with_the_box_matches_slsqp():
    """Fence and box both binding, the fence curved (log kappa = 10.5 + a . (x - c) + |x - c|^2 / 2,
    held at 10, kappa_max at 10.1): the end point is the KKT point SLSQP finds on the same
    problem, and every step's trial point is inside kappa_max or refused: of the points
    evaluated, every accepted one (the iterates) lies inside kappa_max, and those beyond it (here
    an SQP step that overshot the curved fence by more than the margin) are never taken."""
    rng = np.random.default_rng(4)
    A = rng.standard_normal((5, 5))
    Q, c, a = A @ A.T + 0.5 * np.eye(5), rng.standard_normal(5), rng.standard_normal(5)
    hold = 10.0
    obj = _Recorded(Q, c, lambda x: hold + 0.5 + float(a @ (x - c)) + 0.5 * float((x - c) @ (x - c)),
                    lambda x: a + (x - c), hold + HOLD_MARGIN)
    bound = 0.5 * float(np.max(np.abs(c)))  # the unconstrained maximizer beyond the box
    start = np.clip(c - 2.5 * a / (a @ a), -bound, bound)
    assert obj.ell(start) < hold
    iterates = [start]
    res = held_fence_stage(obj, start, obj.log_limit, bound, 1e-10, 100, np.inf,
                           callback=lambda t: iterates.append(t.copy()))
    ref = minimize(lambda x: 0.5 * (x - c) @ Q @ (x - c), start, jac=lambda x: Q @ (x - c),
                   method="SLSQP", bounds=[(-bound, bound)] * c.size,
                   constraints=[{"type": "ineq", "fun": lambda x: hold - obj.ell(x),
                                 "jac": lambda x: -obj.ell_grad(x)}],
                   options={"ftol": 1e-15, "maxiter": 500})
    assert ref.success
    assert res.converged and np.max(np.abs(res.theta - ref.x)) < 1e-6
    assert np.any(np.abs(res.theta) == bound)  # the box binds
    assert abs(obj.ell(ref.x) - hold) < 1e-8 and abs(obj.ell(res.theta) - hold) <= HOLD_TOL  # and the fence
    assert len(iterates) == res.n_steps + 1 and np.array_equal(iterates[-1], res.theta)
    assert all(any(np.array_equal(t, x) for x in obj.points) for t in iterates)  # each evaluated before taken
    assert max(obj.ell(t) for t in iterates) <= obj.log_limit
    beyond = [x for x in obj.points if obj.ell(x) > obj.log_limit]
    assert beyond and not any(np.array_equal(x, t) for x in beyond for t in iterates)


def test_fence_multiplier_is_the_least_squares_fit():
    g, a = np.array([2.0, 1.0, -3.0]), np.array([1.0, 0.5, 0.0])
    assert fence_multiplier(np.zeros(3), g, a, None) == pytest.approx((g @ a) / (a @ a))
    assert fence_multiplier(np.zeros(3), -g, a, None) == 0.0  # never negative
    eg = SimpleNamespace(gradient=g, log_condition_gradient=a, condition=np.exp(5.0))
    c, lam, kkt = fence_certificate(np.zeros(3), eg, 5.0 + 1.0, None)  # 1 inside: inactive
    assert c == pytest.approx(1.0) and lam == 0.0 and kkt == 3.0


def test_hold_ends_at_a_kkt_point_of_the_held_ball(small, monkeypatch):
    """``fence="hold"`` against a fence that binds (the conditioning replaced by
    kappa = exp(|theta - theta_0|^2), as in test_gradient's barrier test): the end point must lie
    on the held sphere |d|^2 = 0.25 - hold_margin, be certified (KKT residual below pgtol, the
    multiplier positive, grad J = lambda grad log kappa) and match SLSQP on that ball."""
    from dataclasses import replace

    import mothfit.refine.climb as om  # where each start's objective is made

    pf, R, w = small
    real = om.average_reward_gradient

    def ball(pf_, theta, *args, **kw):
        eg = real(pf_, theta, *args, **kw)
        d = np.asarray(theta) - MOTH
        return replace(eg, condition=float(np.exp(d @ d)), log_condition_gradient=2 * d)

    monkeypatch.setattr(om, "average_reward_gradient", ball)
    cfg = OptimizeConfig(bound=20.0, max_condition=float(np.exp(0.25)), fence="hold")
    s = optimize_exact(pf, [MOTH], R, w, cfg).starts[0]
    d = s.theta - MOTH
    r2 = 0.25 - cfg.hold_margin
    assert s.converged and s.pg_norm <= cfg.pgtol and s.multiplier > 0 and s.n_newton >= 1
    assert abs(d @ d - r2) <= HOLD_TOL and 0 <= s.mu <= s.multiplier * HOLD_TOL
    eg = real(pf, s.theta, R, w)
    assert np.max(np.abs(eg.gradient - s.multiplier * 2 * d)) < 1e-8
    ref = minimize(lambda t: -real(pf, t, R, w).value, MOTH, jac=lambda t: -real(pf, t, R, w).gradient,
                   method="SLSQP", constraints=[{"type": "ineq", "fun": lambda t: r2 - (t - MOTH) @ (t - MOTH),
                                                 "jac": lambda t: -2 * (t - MOTH)}],
                   options={"ftol": 1e-14, "maxiter": 200})
    assert s.value == pytest.approx(-ref.fun, abs=1e-7)
    assert np.max(np.abs(s.theta - ref.x)) < 1e-4


def test_hold_margin_is_checked():
    from mothfit.core.errors import InputError

    with pytest.raises(InputError, match="--hold-margin"):
        OptimizeConfig(fence="hold", hold_margin=0.0)
    cfg = OptimizeConfig()
    assert cfg.fence == "hold" and cfg.to_dict()["hold_margin"] == HOLD_MARGIN  # the default
    assert cfg.to_dict()["method"] == "L-BFGS-B (scipy), then SQP steps holding the fence"


def test_hold_ends_at_the_free_optimum_when_the_fence_is_far(small):
    """On the small forest the fence does not bind (the optimum's conditioning is far below
    kappa_max): ``fence="hold"`` must release it (multiplier 0) and end certified at the
    stationary point L-BFGS-B without a fence reaches, from the moth theta and a perturbed start
    (the same J; off the OSD(0)/OSD(0.5) ridge the same theta to 1e-4, as in tests/test_newton.py)."""
    from mothfit.refine.optimize import perturbed_starts

    pf, R, w = small
    for theta0 in [MOTH] + perturbed_starts(MOTH, 1, seed=0):
        free = optimize_exact(pf, [theta0], R, w, OptimizeConfig(bound=20.0, max_condition=None)).starts[0]
        held = optimize_exact(pf, [theta0], R, w, OptimizeConfig(bound=20.0, fence="hold")).starts[0]
        assert held.converged and held.pg_norm <= 1e-8 and held.multiplier == 0.0 and held.mu == 0.0
        assert held.message.startswith("Held fence") and held.n_newton >= 0
        assert free.converged and held.value == pytest.approx(free.value, abs=1e-7)  # the ridge: < 1e-8
        ridge = np.isin(pf.names, ["OSD(0)", "OSD(0.5)"])  # J's ridge (tests/test_newton.py)
        np.testing.assert_allclose(held.theta[~ridge], free.theta[~ridge], atol=1e-4)


#: kappa_max of the binding case: in :func:`rising` kappa is 3.82 at MOTH and 5.12 at the free
#: optimum (L-BFGS-B, ``max_condition=None``; J 0.636), measured; the fence held at 4.5 e^-0.1 = 4.07.
RISING_KAPPA_MAX = 4.5


@pytest.fixture(scope="module")
def rising():
    """``forest_cases.varied_forest(6, 4)`` (1 m cells, reward 0 to 1) with the action
    frequencies of ``small_case``: unlike the 7 x 5 forest, where kappa falls as J climbs, here
    the policies that score higher take longer to forget their start, so a kappa_max between
    the start's and the free optimum's binds. ``(pf, reward, weights)``."""
    from mothfit.features import DEFAULT_FEATURES, state_space_table
    from mothfit.policy.compiled import PolicyFeatures
    from mothfit.world.builder import eval_headings
    from mothfit.world.reward import RewardConfig, reward_map

    grid, trees, _ = varied_forest(6, 4)
    table = state_space_table(trees, grid, fog=6.6, headings=eval_headings())
    w = np.random.default_rng(0).dirichlet(np.ones(19))
    pf = PolicyFeatures.compile(table, DEFAULT_FEATURES, STD)
    return pf, reward_map(trees, grid, RewardConfig()), (w + w[::-1]) / 2


def _certified(theta, eg, cfg) -> bool:
    """The held fence's certificate at eg's point: KKT residual <= pgtol, slack >= -HOLD_TOL."""
    c, _, kkt = fence_certificate(theta, eg, np.log(cfg.max_condition) - cfg.hold_margin, cfg.bound)
    return bool(kkt <= cfg.pgtol and c >= -HOLD_TOL)


def _climb(rising, cfg):
    """One start (MOTH) of ``optimize_exact`` with the accepted points' kappa recorded (the
    driver's callback, after every iteration of every stage) and the evaluations spent when the
    held stage began."""
    import mothfit.refine.climb as climb

    pf, R, w = rising
    accepted, entry = [], []
    callback, held_fence = climb.Climb.callback, climb.Climb.held_fence

    def recorded(self, xk):
        callback(self, xk)
        accepted.append(self.obj(np.asarray(xk)).condition)  # kept by the objective: not evaluated again

    def entered(self, theta):
        entry.append(self.obj.n_eval)
        return held_fence(self, theta)

    with pytest.MonkeyPatch.context() as mp:
        mp.setattr(climb.Climb, "callback", recorded)
        mp.setattr(climb.Climb, "held_fence", entered)
        s = optimize_exact(pf, [MOTH], R, w, cfg).starts[0]
    return s, np.array(accepted), entry


@pytest.fixture(scope="module")
def bound_climb(rising):
    cfg = OptimizeConfig(bound=20.0, max_condition=RISING_KAPPA_MAX, fence="hold")
    return cfg, *_climb(rising, cfg)


def test_hold_keeps_the_real_conditioning_where_it_binds(rising, bound_climb):
    """kappa_max 4.5 between the start's kappa and the free optimum's: the climb must end on
    the held fence, certified, with the fence holding J back (lambda > 0 and grad J = lambda
    grad log kappa on the weights inside the box, the slack within HOLD_TOL); every accepted
    point inside kappa_max; and ``converged`` is the certificate."""
    pf, R, w = rising
    cfg, s, accepted, entry = bound_climb
    hold = np.log(cfg.max_condition) - cfg.hold_margin
    k0 = average_reward_gradient(pf, MOTH, R, w).condition
    assert k0 < np.exp(hold)  # the start inside: the fence is met on the way up
    assert len(entry) == 1 and s.message.startswith("Held fence") and s.n_newton >= 1
    eg = average_reward_gradient(pf, s.theta, R, w)
    assert s.converged and _certified(s.theta, eg, cfg)
    assert s.multiplier > 0 and abs(hold - np.log(s.condition)) <= HOLD_TOL  # on the held fence
    lagrangian = eg.gradient - s.multiplier * eg.log_condition_gradient
    free = np.abs(s.theta) < cfg.bound  # OSD(0) and OSD(0.5) end at the box (their ridge, tests/test_newton.py)
    assert free.sum() >= 3 and np.max(np.abs(lagrangian[free])) <= cfg.pgtol  # J held back by the fence there
    assert np.all(np.sign(s.theta[~free]) * lagrangian[~free] >= 0) and s.value > s.value0
    assert accepted.size == s.n_iter and np.all(accepted <= cfg.max_condition)


def test_hold_stopped_by_its_budget_is_not_converged(rising, bound_climb):
    """The same climb with evaluations for one Hessian and one step of the held stage (its
    entry as in the full climb: L-BFGS-B's stage is the same): it must stop on the budget, its
    end point not certified, and say so (``converged`` False)."""
    from dataclasses import replace

    pf, R, w = rising
    cfg_full, _, _, entry = bound_climb
    cfg = replace(cfg_full, max_eval=entry[0] + pf.p + 2)
    s, accepted, entry_short = _climb(rising, cfg)
    assert entry_short == entry and s.n_newton >= 1  # the held stage ran, and moved
    assert s.message == "Held fence: STOP: TOTAL NO. OF F,G EVALUATIONS EXCEEDS LIMIT" and s.n_eval <= cfg.max_eval
    eg = average_reward_gradient(pf, s.theta, R, w)
    assert not _certified(s.theta, eg, cfg) and not s.converged
    assert s.value > s.value0 and np.all(accepted <= cfg.max_condition)


def test_held_stage_refuses_the_points_beyond_kappa_max(rising):
    """With a thin margin (1e-3) the held stage's steps, started at MOTH, overshoot kappa_max
    itself, where J is not trusted: those points must be evaluated and refused, none accepted,
    and the stage end certified on the held fence. The merit alone would take some of them (J
    gains more there than nu times the violation: without the ``determined`` test the stage
    accepts kappa 4.53 and stops beyond kappa_max); with the default margin 0.1 it refuses
    them too, so the climb of :func:`bound_climb` cannot tell."""
    pf, R, w = rising
    log_limit, margin = np.log(RISING_KAPPA_MAX), 1e-3
    seen = []

    def evaluate(*args, **kw):
        eg = average_reward_gradient(*args, **kw)
        seen.append(eg.condition)
        return eg

    obj = Objective(evaluate, pf, R, w, None, RISING_KAPPA_MAX)
    accepted = []
    res = held_fence_stage(obj, MOTH, log_limit, 20.0, 1e-8, 100, np.inf, margin,
                           callback=lambda t: accepted.append(obj(t).condition))
    assert obj.n_rejected >= 1 and max(seen) > RISING_KAPPA_MAX  # the refusals
    assert len(accepted) == res.n_steps and max(accepted) <= RISING_KAPPA_MAX
    cfg = OptimizeConfig(bound=20.0, max_condition=RISING_KAPPA_MAX, hold_margin=margin)
    assert res.converged and _certified(res.theta, res.eg, cfg) and res.multiplier > 0
