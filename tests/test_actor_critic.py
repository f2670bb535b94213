"""Algorithm 1 (LSTD actor-critic, the default ``variant="natural"``) on a small periodic test
forest whose reward varies (the published variant and the protocols:
``tests/test_actor_critic_variants.py``).

The world is ``forest_cases.varied_forest(5, 3)``: 1 m cells, one tree, reward 0 in 7 of the
15 cells and up to 1 in the others; the full chain (the MDP itself) gives the exact average
reward J of a policy there: 0.367 for the moth policy, 0.275 steering away from the tree by
optic flow, 0.457 steering toward it.
"""

import numpy as np
import pytest
from forest_cases import AWAY, MOTH, STD, TOWARD, varied_forest

from mothfit.core.errors import InputError
from mothfit.evaluate.evaluation import evaluate_policy
from mothfit.evaluate.mdp_chain import full_chain_average_reward
from mothfit.features import DEFAULT_FEATURES, state_space_table
from mothfit.policy.compiled import PolicyFeatures
from mothfit.refine.actor_critic import ActorCriticConfig, run_actor_critic, run_many, run_nbytes
from mothfit.world.builder import action_frequencies
from mothfit.world.reward import RewardConfig, reward_map


@pytest.fixture(scope="module")
def world():
    grid, forest, base = varied_forest(5, 3)
    table = state_space_table(forest, grid)
    pf = PolicyFeatures.compile(table, DEFAULT_FEATURES, STD)
    R = reward_map(base, grid, RewardConfig(periodic=True))
    J0 = full_chain_average_reward(pf, MOTH, R)[0]
    return pf, R, J0


def test_seed_reproduces_a_run_bit_for_bit(world):
    pf, R, J0 = world
    cfg = ActorCriticConfig(steps=3000)
    a = run_actor_critic(pf, MOTH, R, J0, cfg, seed=11, run=3)
    b = run_actor_critic(pf, MOTH, R, J0, cfg, seed=11, run=3)
    c = run_actor_critic(pf, MOTH, R, J0, cfg, seed=11, run=4)
    assert a.theta.tobytes() == b.theta.tobytes()
    assert a.trace.tobytes() == b.trace.tobytes() and a.estimate == b.estimate
    assert a.theta.tobytes() != c.theta.tobytes()
    # run_many's run i is the same run whatever the number of workers
    many1 = run_many(pf, MOTH, R, J0, 6, cfg, seed=11, n_jobs=1)
    many2 = run_many(pf, MOTH, R, J0, 6, cfg, seed=11, n_jobs=2)
    assert many1[3].theta.tobytes() == a.theta.tobytes()
    assert all(x.theta.tobytes() == y.theta.tobytes() for x, y in zip(many1, many2))


@pytest.mark.slow
def test_critic_direction_ascends_the_exact_average_reward(world):
    """The actor's step direction, averaged over seeds, has a positive inner product with
    the exact gradient of the MDP's average reward (central differences of the exact
    full-chain evaluation along that direction).

    The actor is frozen (c = eta_1 = 0) so the critic estimates the direction at theta0;
    the natural variant's update (actor rule "code") is eta Gamma ||psi||^2 r, a positive
    multiple of r.  Measured here:
    dJ = 0.012 along the mean critic (cosine 0.85 with the exact gradient, |grad J| = 0.015).
    """
    pf, R, J0 = world
    cfg = ActorCriticConfig(steps=5000, c=0.0, eta_first=0.0)
    runs = run_many(pf, MOTH, R, J0, 200, cfg, seed=5)
    assert all(np.array_equal(r.theta, MOTH) for r in runs)
    m = np.mean([r.critic for r in runs], axis=0)
    u = m / np.linalg.norm(m)
    h = 1e-3
    dJ = (full_chain_average_reward(pf, MOTH + h * u, R)[0]
          - full_chain_average_reward(pf, MOTH - h * u, R)[0]) / (2 * h)
    assert dJ > 0


@pytest.mark.slow
def test_runs_raise_the_exact_average_reward(world):
    """The best of the top 10 of 200 runs (5000 steps) beats the moth policy by > 0.12.

    Measured over root seeds 0-7: the best run gains 0.203-0.298 by the reduced chain
    (mean 0.256, seed-to-seed sd 0.031) and 0.197-0.310 by the full chain (mean 0.266, sd
    0.039), so the margin 0.12 is three seed-to-seed standard deviations and still 0.08
    below the worst seed.  A single run is no better than its start on average (mean exact
    reward of the 200 runs 0.359-0.369 vs the moth's 0.368): the gain comes from selecting
    among runs, which is what this checks, on both objectives.
    """
    pf, R, J0 = world
    w = action_frequencies(np.arange(19))
    moth = evaluate_policy(pf, MOTH, R, w, damped=False).exact
    runs = run_many(pf, MOTH, R, moth, 200, ActorCriticConfig(steps=5000), seed=1)
    top = sorted(runs, key=lambda r: -r.estimate)[:10]
    exact = [evaluate_policy(pf, r.theta, R, w, damped=False).exact for r in top]
    assert max(exact) > moth + 0.12
    # the MDP itself (not only the reduced chain) improves as much
    best_theta = top[int(np.argmax(exact))].theta
    assert full_chain_average_reward(pf, best_theta, R)[0] > J0 + 0.12


def test_frozen_actor_estimate_converges_to_the_exact_average_reward(world):
    """With the actor frozen (c = eta_1 = 0) a_k is the running average of the rewards
    collected, started from a_0 = 0: after 20000 steps it is J of the frozen policy.

    Measured (20 runs each): every run within 0.012 of J, the mean of the runs within 0.001
    (standard error 0.001), for three policies whose J are 0.09 apart (0.275, 0.367, 0.457);
    the tolerances (0.025 per run, 0.005 for the mean) are well below that spread.
    """
    pf, R, J0 = world
    cfg = ActorCriticConfig(steps=20000, c=0.0, eta_first=0.0, record_every=100)
    J = {"away": full_chain_average_reward(pf, AWAY, R)[0], "moth": J0,
         "toward": full_chain_average_reward(pf, TOWARD, R)[0]}
    assert J["moth"] - J["away"] > 0.08 and J["toward"] - J["moth"] > 0.08
    for key, theta in (("away", AWAY), ("moth", MOTH), ("toward", TOWARD)):
        runs = run_many(pf, theta, R, 0.0, 20, cfg, seed=3)
        est = np.array([r.estimate for r in runs])
        assert all(np.array_equal(r.theta, theta) for r in runs)
        assert np.abs(est - J[key]).max() < 0.025, key
        assert abs(est.mean() - J[key]) < 0.005, key
        # the trace's last entry is the estimate the run returns
        assert all(r.trace[-1] == r.estimate for r in runs)


def test_trace_is_the_estimate_of_the_shorter_run(world):
    """trace[i] is a_k at step k = (i + 1) record_every: a run of k steps from the same seed
    (its uniforms are a prefix of the longer run's) returns exactly that estimate."""
    pf, R, J0 = world
    long = run_actor_critic(pf, MOTH, R, J0, ActorCriticConfig(steps=3000, record_every=100), seed=7)
    for k in (100, 1200, 3000):
        short = run_actor_critic(pf, MOTH, R, J0, ActorCriticConfig(steps=k, record_every=100), seed=7)
        assert short.estimate == long.trace[k // 100 - 1]
        np.testing.assert_array_equal(short.trace, long.trace[: k // 100])
    assert not np.array_equal(long.theta, MOTH)


def test_paper_actor_rule_moves_theta_otherwise_the_same_run(world):
    """The actor rules differ only in the step of theta: with the actor frozen the paper's
    and the code's runs are the same bit for bit (estimate, critic, A, b); with it live the
    paper's rule moves theta elsewhere than the code's, from the same seed."""
    pf, R, J0 = world
    frozen = dict(steps=2000, c=0.0, eta_first=0.0)
    a = run_actor_critic(pf, MOTH, R, J0, ActorCriticConfig(actor="paper", **frozen), seed=2)
    b = run_actor_critic(pf, MOTH, R, J0, ActorCriticConfig(actor="code", **frozen), seed=2)
    assert a.estimate == b.estimate
    for x, y in ((a.critic, b.critic), (a.A, b.A), (a.b, b.b), (a.trace, b.trace)):
        np.testing.assert_array_equal(x, y)
    assert np.linalg.norm(a.critic) > 0
    live_p = run_actor_critic(pf, MOTH, R, J0, ActorCriticConfig(steps=2000, actor="paper"), seed=2)
    live_c = run_actor_critic(pf, MOTH, R, J0, ActorCriticConfig(steps=2000, actor="code"), seed=2)
    assert np.isfinite(live_p.theta).all() and live_p.trace[-1] == live_p.estimate
    assert np.linalg.norm(live_p.theta - MOTH) > 0.1
    assert np.linalg.norm(live_p.theta - live_c.theta) > 0.1


def test_bad_config_refused(world):
    with pytest.raises(InputError, match="actor"):
        ActorCriticConfig(actor="natural")
    with pytest.raises(InputError, match="rho"):
        ActorCriticConfig(rho=1.0)
    pf, R, J0 = world
    with pytest.raises(InputError, match="entries"):
        run_actor_critic(pf, MOTH[:3], R, J0, ActorCriticConfig(steps=10))


def test_run_buffers_checked_before_the_runs(world):
    pf, R, J0 = world
    cfg = ActorCriticConfig(steps=100_000, record_every=10)
    # 2 workers' uniforms (2 x 1.6 MB) and 50 traces of 10,000 estimates (4 MB), plus theta, A, ...
    assert run_nbytes(cfg, 6, 50, 2) == 2 * 200_001 * 8 + 50 * (10_000 + 18 + 36) * 8
    with pytest.raises(InputError, match=r"actor-critic buffers \(50 runs of 100000 steps.*\) needs "
                                         r"7\.\d+ MB, more than --max-memory \(5 MB\); fewer --runs"):
        run_many(pf, MOTH, R, J0, 50, cfg, n_jobs=2, max_memory="5MB")
    with pytest.raises(InputError, match="--max-memory"):
        run_actor_critic(pf, MOTH, R, J0, cfg, max_memory="1MB")
