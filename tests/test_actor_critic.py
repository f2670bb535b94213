"""Algorithm 1 (LSTD actor-critic) on a small periodic test forest."""

import numpy as np
import pytest

from mothfit._io import InputError
from mothfit.actor_critic import ActorCriticConfig, run_actor_critic, run_many, run_nbytes
from mothfit.chain import action_frequencies
from mothfit.evaluate import evaluate_policy
from mothfit.full_chain import full_chain_average_reward
from mothfit.policy_features import PolicyFeatures
from mothfit.features import DEFAULT_FEATURES, state_space_table
from mothfit.reward import RewardConfig, reward_map

from forest_cases import MOTH, STD, periodic_forest





@pytest.fixture(scope="module")
def world():
    grid, forest, base = periodic_forest(5, 3)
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


def test_critic_direction_ascends_the_exact_average_reward(world):
    """The actor's step direction, averaged over seeds, has a positive inner product with
    the exact gradient of the MDP's average reward (central differences of the exact
    full-chain evaluation along that direction).

    The actor is frozen (c = eta_1 = 0) so the critic estimates the direction at theta0;
    the code's update is eta Gamma ||psi||^2 r, a positive multiple of r.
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


def test_runs_raise_the_exact_average_reward(world):
    pf, R, J0 = world
    w = action_frequencies(np.arange(19))
    moth = evaluate_policy(pf, MOTH, R, w, damped=False).exact
    runs = run_many(pf, MOTH, R, moth, 40, ActorCriticConfig(steps=5000), seed=1)
    top = sorted(runs, key=lambda r: -r.estimate)[:5]
    best = max(evaluate_policy(pf, r.theta, R, w, damped=False).exact for r in top)
    assert best > moth + 0.01
    # the MDP itself (not only the reduced chain) improves too
    best_theta = max(top, key=lambda r: evaluate_policy(pf, r.theta, R, w, damped=False).exact).theta
    assert full_chain_average_reward(pf, best_theta, R)[0] > J0


def test_paper_actor_rule_runs(world):
    pf, R, J0 = world
    res = run_actor_critic(pf, MOTH, R, J0, ActorCriticConfig(steps=2000, actor="paper"), seed=2)
    assert np.isfinite(res.theta).all() and np.isfinite(res.estimate)
    assert res.trace.shape == (20,)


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
