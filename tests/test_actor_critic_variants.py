"""The two variants of Algorithm 1 (``ActorCriticConfig.variant``) and the run protocols.

* ``"published"`` is the published code's step-4 script step for step: a seeded run equals,
  step by step, a plain numpy transcription of ``reference-conventions.md`` section 8 written
  here from the spec (the same uniforms, :func:`mothfit.refine.actor_critic.run_draws`), and its
  actor does not move at k = 1, 2, 3;
* ``"natural"`` is the algorithm every refinement used before the variants had names: a
  seeded run equals, for 300 steps, a plain numpy transcription of its update written here
  from ``mothfit.refine.actor_critic``'s docstring (theta and r to a tolerance the run's
  sensitivity to one ulp justifies, ``TRANSCRIPTION_RTOL``; the same uniforms), and within one
  process a seed fixes a run to the last bit on one thread, two or serially, recorded or not
  (its critic's direction, the natural gradient: ``tests/test_natural_critic.py``);
* with the actor frozen, the natural critic's r points along the exact gradient of the
  average reward (mean cosine > 0.5 over runs) and the published one's direction has no
  mean (its mean cosine is closer to 0 than to the natural one's);
* ``mothfit.refine.protocols.select_runs``: the paper's and the code's choice of a run.

The world is ``forest_cases.varied_forest(5, 3)`` (1 m cells, reward 0 to 1, one tree).
"""

import numpy as np
import pytest
from forest_cases import MOTH, STD, TOWARD, periodic_forest, varied_forest

from mothfit.core.errors import InputError
from mothfit.evaluate.gradient import average_reward_gradient
from mothfit.evaluate.mdp_chain import full_chain_average_reward
from mothfit.features import DEFAULT_FEATURES, state_space_table
from mothfit.mdp.kernel import MOVE_DX, MOVE_DY, transition_kernel
from mothfit.policy.compiled import PolicyFeatures
from mothfit.refine.actor_critic import ActorCriticConfig, RunResult, run_actor_critic, run_draws, run_many
from mothfit.refine.protocols import PROTOCOLS, select_runs
from mothfit.world.builder import action_frequencies
from mothfit.world.reward import RewardConfig, reward_map


def _world(grid, forest, base):
    pf = PolicyFeatures.compile(state_space_table(forest, grid), DEFAULT_FEATURES, STD)
    return pf, reward_map(base, grid, RewardConfig(periodic=True))


@pytest.fixture(scope="module")
def world():
    return _world(*varied_forest(5, 3))


@pytest.fixture(scope="module")
def periodic_world():
    return _world(*periodic_forest(5, 4, (0.4, 0.3, 0.03)))


# ------------------------------------------------------------------ plain transcriptions
def _draw(cum, x):
    """Inversion: the i with cum[i-1] <= x < cum[i]."""
    return min(int(np.searchsorted(cum, x, side="right")), cum.size - 1)


def _act(pf, theta, cx, cy, h, up, x):
    """u ~ mu(. | x; theta) by the uniform x, and psi(x, u) (Eq. 8, standardized scale)."""
    F = pf.raw([cx], [cy], [h], [up])[0] / pf.scale
    s = F @ theta
    mu = np.exp(s - s.max())
    mu /= mu.sum()
    cum = np.cumsum(mu)
    u = _draw(cum, x * cum[-1])
    return u, F[u] - mu @ F


def _move_cdf():
    P = transition_kernel().reshape(72, 19, 4 * 72)
    return np.cumsum(P, axis=2) / P.sum(axis=2, keepdims=True)


# ------------------------------------------------------------------ the published variant
def section8_transcription(pf, R, theta0, cfg, draws, steps):
    """Section 8's update, written plainly: theta and alpha after each step 1..steps."""
    cx, cy, h, U = draws
    n_x, n_y = R.shape
    move_cdf = _move_cdf()
    p = theta0.size
    theta = np.array(theta0, dtype=float)
    u, psi = _act(pf, theta, cx, cy, h, cfg.start_prev_action, U[0])
    z, b, A, r, alpha = np.zeros(p), np.zeros(p), np.eye(p), np.zeros(p), 0.0  # r_0 = 0, alpha_0 = 0
    thetas, alphas = [], []
    for k in range(1, steps + 1):
        # from x_k (u_k drawn, psi_k) move with the kernel, collect g_k, draw u_{k+1}, psi_{k+1}
        d, h = divmod(_draw(move_cdf[h, u], U[2 * k - 1]), 72)
        cx, cy, up = (cx + MOVE_DX[d]) % n_x, (cy + MOVE_DY[d]) % n_y, u
        g = R[cx, cy]
        u, psi_next = _act(pf, theta, cx, cy, h, up, U[2 * k])
        zeta = 1.0 / (k + 1)
        eta = cfg.eta_first if k <= 1 else cfg.c / (k * np.log(k))
        # all from the values held before this step's updates
        alpha_new = alpha + zeta * (g - alpha)
        z_new = cfg.rho * z + psi
        b_new = b + zeta * ((g - alpha) * z - b)
        A_new = A + zeta * (np.outer(z, psi_next - psi) - A)
        r_new = -np.linalg.solve(A, b)
        nr = np.linalg.norm(r)
        gamma = 1.0 if nr <= cfg.D else cfg.D / nr
        theta = theta - eta * gamma * (psi_next @ psi_next) * r
        z, b, A, r, alpha = z_new, b_new, A_new, r_new, alpha_new
        psi = psi_next
        thetas.append(theta.copy())
        alphas.append(alpha)
    return np.array(thetas), np.array(alphas)


@pytest.mark.parametrize("seed, run", [(0, 0), (3, 7)])
def test_published_variant_is_section_8_step_for_step(world, seed, run):
    pf, R = world
    steps = 200
    cfg = ActorCriticConfig(steps=steps, variant="published")
    assert cfg.a0 == "zero"
    res = run_actor_critic(pf, MOTH, R, 0.367, cfg, seed=seed, run=run, record_at=np.arange(1, steps + 1))
    assert res.variant == "published" and res.a0 == 0.0  # "zero": the a0 passed is not used
    thetas, alphas = section8_transcription(pf, R, MOTH, cfg, run_draws(R.shape, steps, seed, run), steps)
    np.testing.assert_array_equal(res.record_steps, np.arange(1, steps + 1))
    # the same moves and actions (the rewards, hence alpha, agree to the last bit), and theta
    # to rounding (the transcription sums in numpy's order)
    np.testing.assert_array_equal(res.record_estimate, alphas)
    np.testing.assert_allclose(res.record_theta, thetas, rtol=1e-9, atol=1e-12)
    assert res.estimate == alphas[-1] and np.array_equal(res.theta, res.record_theta[-1])
    # the actor steps at k = 1, 2, 3 are exactly zero (r_0 = 0, then b = 0); the first is at k = 4
    for k in range(3):
        assert np.array_equal(res.record_theta[k], MOTH)
    assert np.linalg.norm(res.record_theta[3] - MOTH) > 1e-3
    assert np.isfinite(res.theta).all() and np.linalg.norm(res.theta - MOTH) > 0.1


def test_paper_actor_rule_of_the_published_variant(world):
    """The paper's direction rule in the published timing: still no step at k = 1, 2, 3, then
    a path of its own from the same seed."""
    pf, R = world
    cfg = ActorCriticConfig(steps=300, variant="published", actor="paper")
    res = run_actor_critic(pf, MOTH, R, 0.0, cfg, seed=1, record_at=[1, 2, 3, 300])
    assert all(np.array_equal(t, MOTH) for t in res.record_theta[:3])
    assert np.linalg.norm(res.theta - MOTH) > 0.01
    code = run_actor_critic(pf, MOTH, R, 0.0, ActorCriticConfig(steps=300, variant="published"), seed=1)
    assert np.linalg.norm(code.theta - res.theta) > 0.01


def test_frozen_variants_share_the_draws(world):
    """With the actor frozen both variants fly the same path from the same uniforms: their
    estimates agree bit for bit; their critics differ."""
    pf, R = world
    frozen = dict(steps=3000, c=0.0, eta_first=0.0, a0="zero")
    nat = run_actor_critic(pf, MOTH, R, 0.3, ActorCriticConfig(variant="natural", **frozen), seed=4)
    pub = run_actor_critic(pf, MOTH, R, 0.3, ActorCriticConfig(variant="published", **frozen), seed=4)
    np.testing.assert_array_equal(nat.trace, pub.trace)
    assert nat.estimate == pub.estimate and np.array_equal(nat.theta, MOTH) and np.array_equal(pub.theta, MOTH)
    assert np.linalg.norm(nat.critic - pub.critic) > 1e-3
    np.testing.assert_array_equal(nat.direction, nat.critic)
    np.testing.assert_array_equal(pub.direction, -pub.critic)


# ------------------------------------------------------------------ the natural variant
def natural_transcription(pf, R, theta0, a0, cfg, draws, steps):
    """The natural variant's update (``mothfit.refine.actor_critic``'s docstring), written
    plainly: theta, r and a after each step 1..steps."""
    cx, cy, h, U = draws
    n_x, n_y = R.shape
    move_cdf = _move_cdf()
    p = theta0.size
    theta = np.array(theta0, dtype=float)
    u, psi = _act(pf, theta, cx, cy, h, cfg.start_prev_action, U[0])
    z, b, A, a = np.zeros(p), np.zeros(p), np.eye(p), cfg.start_estimate(a0)
    thetas, rs, estimates = [], [], []
    for k in range(1, steps + 1):
        # from x_k (u_k drawn, psi_k) move with the kernel, collect g_k, draw u_{k+1} under theta_k
        d, h = divmod(_draw(move_cdf[h, u], U[2 * k - 1]), 72)
        cx, cy, up = (cx + MOVE_DX[d]) % n_x, (cy + MOVE_DY[d]) % n_y, u
        g = R[cx, cy]
        u, psi_next = _act(pf, theta, cx, cy, h, up, U[2 * k])
        # the critic: the trace takes psi_k before it enters b and A; r from the new A and b
        zeta = 1.0 / (k + 1)
        z = cfg.rho * z + psi
        b = b + zeta * ((g - a) * z - b)
        A = A + zeta * (np.outer(z, psi_next - psi) - A)
        a = a + zeta * (g - a)
        r = -np.linalg.solve(A, b)
        # the actor, with the new r
        eta = cfg.eta_first if k <= 1 else cfg.c / (k * np.log(k))
        nr = np.linalg.norm(r)
        gamma = 1.0 if nr <= cfg.D else cfg.D / nr
        step = (psi_next @ psi_next) * r if cfg.actor == "code" else (psi_next @ r) * psi_next
        theta = theta + eta * gamma * step
        psi = psi_next
        thetas.append(theta)
        rs.append(r)
        estimates.append(a)
    return np.array(thetas), np.array(rs), np.array(estimates)


#: The natural runs checked: live (actor rule code), the paper's rule, the actor frozen, a
#: start at a0 = 0 away from the moth policy; (config, theta0, a0).
NATURAL_RUNS = (
    ({}, MOTH, 0.367),
    ({"actor": "paper"}, MOTH, 0.367),
    ({"c": 0.0, "eta_first": 0.0}, MOTH, 0.3),
    ({"record_every": 50}, TOWARD, 0.0),
)
#: Relative tolerance, per step in the max norm, of the natural loop against its transcription.
#: The two make the same operations in other orders (numpy's sums and LAPACK's solve; the
#: loop's sums and elimination): a few roundings of eps = 2.2e-16 per step.  The run feeds theta
#: back into its critic, so a rounding at one step reaches the later thetas and r amplified by
#: the run's sensitivity, measured by nudging theta0 by one ulp: theta moves by at most 6e5 eps
#: and r by 3e6 eps in 300 steps (the varied forest, live, seed 3, run 7; 3e4 eps or less in
#: every other run below; cond(A) stays below 1e3).  300 steps x eps x 3e6 = 2e-7 bounds the
#: accumulated difference; 1e-6 leaves a factor 5 (measured: 1e-10 for theta, 4e-10 for r).
#: Another update, or one other action drawn (another psi in A, b and the actor's step),
#: differs by orders of magnitude more.
TRANSCRIPTION_RTOL = 1e-6
#: a_k averages k rewards in [0, 1] by the same operations in both: at most 2 roundings of
#: eps / 2 = 1.1e-16 per step, 7e-14 after 300 steps; one other reward collected moves it by
#: 2e-7 or more (the closest rewards of the two maps are 6e-5 apart, zeta_k >= 1/301).
ESTIMATE_ATOL = 1e-12


@pytest.mark.parametrize("forest", ["varied", "periodic"])
@pytest.mark.parametrize("case", range(len(NATURAL_RUNS)), ids=["live", "paper", "frozen", "toward-from-0"])
def test_natural_variant_is_its_update_step_for_step(world, periodic_world, forest, case):
    """A seeded natural run equals, for 300 steps, the plain numpy transcription of its update
    (the same uniforms, :func:`run_draws`): theta and r after every step to
    ``TRANSCRIPTION_RTOL``, a to ``ESTIMATE_ATOL`` (the same moves and actions)."""
    pf, R = world if forest == "varied" else periodic_world
    cfg, theta0, a0 = NATURAL_RUNS[case]
    steps = 300
    config = ActorCriticConfig(steps=steps, **cfg)
    assert config.variant == "natural" and config.a0 == "exact"
    for seed, run in ((3, 7), (11, 2)):
        res = run_actor_critic(pf, theta0, R, a0, config, seed=seed, run=run, record_at=np.arange(1, steps + 1))
        thetas, rs, estimates = natural_transcription(pf, R, theta0, a0, config, run_draws(R.shape, steps, seed, run),
                                                      steps)
        np.testing.assert_allclose(res.record_estimate, estimates, rtol=0, atol=ESTIMATE_ATOL)
        for got, want in ((res.record_theta, thetas), (res.record_critic, rs)):
            err = np.abs(got - want).max(axis=1) / np.abs(want).max(axis=1)
            assert err.max() < TRANSCRIPTION_RTOL, (seed, run, int(err.argmax()) + 1, err.max())
        assert res.n_singular == 0 and res.estimate == res.record_estimate[-1]
        np.testing.assert_array_equal(res.theta, res.record_theta[-1])
        moved = np.linalg.norm(res.theta - theta0)
        assert (moved == 0.0) if config.c == 0.0 else (moved > 0.1)


def _fields(r):
    """Every output of a run, as bytes."""
    return [np.asarray(x, dtype=float).tobytes()
            for x in (r.theta, r.estimate, r.trace, r.critic, r.A, r.b, r.n_singular, r.a0)]


def test_natural_runs_repeat_bit_for_bit(world, periodic_world):
    """In one process a seed fixes a natural run to the last bit (theta, a, the trace, r, A, b,
    n_singular, a0), whatever makes it: ``run_many`` on one thread, on two or serially, and
    ``run_actor_critic`` with or without recording, whose last record is the final state."""
    for pf, R in (world, periodic_world):
        for cfg, theta0, a0 in NATURAL_RUNS:
            config = ActorCriticConfig(steps=3000, **cfg)
            one = run_many(pf, theta0, R, a0, 3, config, seed=11, n_jobs=1)
            for kw in ({"n_jobs": 2}, {"backend": "serial"}):
                other = run_many(pf, theta0, R, a0, 3, config, seed=11, **kw)
                assert [_fields(r) for r in other] == [_fields(r) for r in one], (cfg, kw)
            alone = run_actor_critic(pf, theta0, R, a0, config, seed=11, run=2)
            rec = run_actor_critic(pf, theta0, R, a0, config, seed=11, run=2, record_at=[1, 10, 3000])
            assert _fields(alone) == _fields(one[2]) and _fields(rec) == _fields(alone), cfg
            assert _fields(one[0]) != _fields(one[1])
            np.testing.assert_array_equal(rec.record_theta[-1], rec.theta)
            np.testing.assert_array_equal(rec.record_critic[-1], rec.critic)
            assert rec.record_estimate[-1] == rec.estimate


def test_a0_option(world):
    """"zero" starts at 0 whatever the caller passes; "damped" / "exact" at the value passed."""
    pf, R = world
    zero = run_actor_critic(pf, MOTH, R, 0.4, ActorCriticConfig(steps=500, a0="zero"), seed=2)
    passed0 = run_actor_critic(pf, MOTH, R, 0.0, ActorCriticConfig(steps=500), seed=2)
    assert zero.a0 == 0.0 and zero.theta.tobytes() == passed0.theta.tobytes()
    for rule in ("damped", "exact"):
        r = run_actor_critic(pf, MOTH, R, 0.4, ActorCriticConfig(steps=500, variant="published", a0=rule), seed=2)
        assert r.a0 == 0.4
    assert ActorCriticConfig().to_dict()["variant"] == "natural"
    assert ActorCriticConfig(variant="published").to_dict()["a0"] == "zero"
    assert ActorCriticConfig(variant="published", a0="damped").to_dict()["a0"] == "damped"
    with pytest.raises(InputError, match="variant"):
        ActorCriticConfig(variant="code")
    with pytest.raises(InputError, match="--a0"):
        ActorCriticConfig(a0="moth")
    with pytest.raises(InputError, match="record_at"):
        run_actor_critic(pf, MOTH, R, 0.0, ActorCriticConfig(steps=10), record_at=[11])


# ------------------------------------------------------------------ the critic's direction
def _cosines(D, g):
    return D @ g / (np.linalg.norm(D, axis=-1) * np.linalg.norm(g))


def test_natural_critic_follows_the_exact_gradient_and_the_published_one_does_not(world):
    """Actor frozen at the moth policy (c = eta_1 = 0), 40 runs of 20000 steps per variant.

    Measured (root seed 5): the natural direction's mean cosine with the exact Eq. (11)
    gradient is 0.69 (sd over runs 0.16), the published one's -0.03 (sd 0.41); against the
    full chain's gradient (central differences; cosine 0.93 with the Eq. 11 one) 0.65 and
    -0.05.  Over root seeds 0-7 the means are 0.67-0.75 (natural) and -0.06 to 0.12
    (published).  Margins: 0.5 is 7 standard errors below the natural mean, and "closer to 0
    than to the natural mean" leaves the published mean 5 standard errors of room.
    """
    pf, R = world
    g = average_reward_gradient(pf, MOTH, R, action_frequencies(np.arange(19))).gradient
    cos, mean_dir = {}, {}
    for variant in ("natural", "published"):
        cfg = ActorCriticConfig(steps=20000, c=0.0, eta_first=0.0, variant=variant)
        runs = run_many(pf, MOTH, R, 0.0, 40, cfg, seed=5, n_jobs=2)
        assert all(np.array_equal(r.theta, MOTH) for r in runs)
        D = np.array([r.direction for r in runs])
        cos[variant] = _cosines(D, g).mean()
        mean_dir[variant] = (D / np.linalg.norm(D, axis=1, keepdims=True)).mean(axis=0)
    assert cos["natural"] > 0.5
    assert abs(cos["published"]) < abs(cos["natural"] - cos["published"])
    # the MDP itself (the full chain the runs sample): J rises along the natural mean direction
    u = mean_dir["natural"] / np.linalg.norm(mean_dir["natural"])
    h = 1e-3
    dJ = (full_chain_average_reward(pf, MOTH + h * u, R)[0]
          - full_chain_average_reward(pf, MOTH - h * u, R)[0]) / (2 * h)
    assert dJ > 0.5 * np.linalg.norm(g)


# ------------------------------------------------------------------ protocols
def _fake(run, estimate, theta=None):
    return RunResult(run, 0, np.full(6, float(run)) if theta is None else theta, estimate, np.array([estimate]), 0.0, 0)


def test_protocols_choose_as_published():
    runs = [_fake(i, e) for i, e in enumerate([0.1, 0.5, 0.3, 0.45, np.nan, 0.2])]
    runs.append(_fake(6, 0.9, np.full(6, np.inf)))  # diverged: never chosen
    value = {0: 0.0, 1: 0.2, 2: 0.9, 3: 0.6, 5: 0.1}
    calls = []

    def evaluate(theta):
        calls.append(int(theta[0]))
        return value[int(theta[0])]

    paper = select_runs(runs, "paper", evaluate=evaluate, top=3)
    assert [r.run for _, r in paper.top] == [1, 3, 2] and paper.best.run == 2 and paper.best_value == 0.9
    assert sorted(calls) == [1, 2, 3] and paper.diverged == (4, 6) and paper.n_runs == 7
    calls.clear()
    code = select_runs(runs, "code", evaluate=evaluate)
    assert code.best.run == 1 and calls == [] and np.isnan(code.best_value)
    assert PROTOCOLS["paper"].runs == 1000 and PROTOCOLS["paper"].top == 10
    assert PROTOCOLS["code"].runs == 20 and PROTOCOLS["code"].top == 1 and not PROTOCOLS["code"].evaluate
    d = paper.to_dict()
    assert d["best_run"] == 2 and d["protocol"]["name"] == "paper" and d["n_diverged"] == 2
    with pytest.raises(InputError, match="evaluate"):
        select_runs(runs, "paper")
    with pytest.raises(InputError, match="protocol"):
        select_runs(runs, "best")
    with pytest.raises(InputError, match="diverged"):
        select_runs([runs[4], runs[6]], "code")
