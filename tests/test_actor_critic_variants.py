"""The two variants of Algorithm 1 (``ActorCriticConfig.variant``) and the run protocols.

* ``"published"`` is the published code's step-4 script step for step: a seeded run equals,
  step by step, a plain numpy transcription of ``reference-conventions.md`` section 8 written
  here from the spec (the same uniforms, :func:`mothfit.refine.actor_critic.run_draws`), and its
  actor does not move at k = 1, 2, 3;
* ``"natural"`` is the algorithm every refinement used before the variants had names: its
  results are pinned bit for bit (digests of theta, a, the trace, r, A, b and n_singular,
  recorded with the code of commit d466b25 before the split into two variants);
* with the actor frozen, the natural critic's r points along the exact gradient of the
  average reward (mean cosine > 0.5 over runs) and the published one's direction has no
  mean (its mean cosine is closer to 0 than to the natural one's);
* ``mothfit.refine.protocols.select_runs``: the paper's and the code's choice of a run.

The world is ``forest_cases.varied_forest(5, 3)`` (1 m cells, reward 0 to 1, one tree).
"""

import hashlib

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


# ------------------------------------------------------------------ the published variant
def section8_transcription(pf, R, theta0, cfg, draws, steps):
    """Section 8's update, written plainly: theta and alpha after each step 1..steps."""
    cx, cy, h, U = draws
    n_x, n_y = R.shape
    P = transition_kernel().reshape(72, 19, 4 * 72)
    move_cdf = np.cumsum(P, axis=2) / P.sum(axis=2, keepdims=True)

    def draw(cum, x):  # inversion: the i with cum[i-1] <= x < cum[i]
        return min(int(np.searchsorted(cum, x, side="right")), cum.size - 1)

    def act(theta, cx, cy, h, up, x):  # u ~ mu(. | x; theta) and psi(x, u)
        F = pf.raw([cx], [cy], [h], [up])[0] / pf.scale
        s = F @ theta
        mu = np.exp(s - s.max())
        mu /= mu.sum()
        cum = np.cumsum(mu)
        u = draw(cum, x * cum[-1])
        return u, F[u] - mu @ F

    p = theta0.size
    theta = np.array(theta0, dtype=float)
    u, psi = act(theta, cx, cy, h, cfg.start_prev_action, U[0])
    z, b, A, r, alpha = np.zeros(p), np.zeros(p), np.eye(p), np.zeros(p), 0.0  # r_0 = 0, alpha_0 = 0
    thetas, alphas = [], []
    for k in range(1, steps + 1):
        # from x_k (u_k drawn, psi_k) move with the kernel, collect g_k, draw u_{k+1}, psi_{k+1}
        d, h = divmod(draw(move_cdf[h, u], U[2 * k - 1]), 72)
        cx, cy, up = (cx + MOVE_DX[d]) % n_x, (cy + MOVE_DY[d]) % n_y, u
        g = R[cx, cy]
        u, psi_next = act(theta, cx, cy, h, up, U[2 * k])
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
PINNED = (
    ('varied', {'steps': 3000}, 0.367, MOTH, 11, (
        ('0x1.7d9c6316d7e94p-2', '4619e56344ed9a0103a5903ac7e42193'),
        ('0x1.9d1df2e86cb82p-2', '4209a16f712b147594540199ea59446c'),
        ('0x1.75ae394f25818p-2', '81d14b13c335b2e134b89e945d891732'),
        ('0x1.54c660945a92fp-2', '8d2f276c1a1c85cd77575ea26d5d38d6'),
    )),
    ('varied', {'steps': 3000, 'actor': 'paper'}, 0.367, MOTH, 2, (
        ('0x1.6522e88030394p-2', '857fff5adb5b2f21198a6d61c7e53d57'),
        ('0x1.6080b0888bea5p-2', 'b982d6dafcc8463f0fd50372309e49ac'),
    )),
    ('varied', {'steps': 5000, 'c': 0.0, 'eta_first': 0.0}, 0.3, MOTH, 5, (
        ('0x1.767f7a23b98a4p-2', '1843f1b6d9765ab4b36377a9ffe8c208'),
        ('0x1.78a96dda2cc03p-2', 'c24481019783ce4458d2b60d3431f1f5'),
    )),
    ('varied', {'steps': 2000, 'record_every': 50}, 0.0, TOWARD, 3, (
        ('0x1.8a4c055daf009p-2', 'd2d8937b427911e223e70a7941a22d80'),
        ('0x1.7bbf291bef984p-2', '14b6bd14a983762929684dfa87f43686'),
    )),
    ('varied', {'steps': 20000}, 0.367, MOTH, 1, (
        ('0x1.7272554968c77p-2', '5e161d331b1cc3fc960e3e2cdb054bc0'),
        ('0x1.c234f95608b56p-2', '63027b8ca93ecec5720371101e1c5005'),
    )),
    ('periodic', {'steps': 3000}, 0.367, MOTH, 11, (
        ('0x1.d59a191349198p-2', 'af4c7cba0abed2a4e1cc75f24bcd1c3d'),
        ('0x1.e0a9b9d967348p-2', 'b7bafbc7e028d9e4f2a47a6dffe6d752'),
        ('0x1.e9e04edc0dcc2p-2', '7841b578b317964c3e8717d4fea776db'),
        ('0x1.e6989ef7cd676p-2', '8e70cba7c36661beeb52e2bdbb1d5d5c'),
    )),
    ('periodic', {'steps': 3000, 'actor': 'paper'}, 0.367, MOTH, 2, (
        ('0x1.e5b09ef408892p-2', '291a535b629e46a21a1e6775c913b905'),
        ('0x1.eb5e395af7144p-2', '6421e34b4e5fbcc841e549cfeafd3c68'),
    )),
    ('periodic', {'steps': 5000, 'c': 0.0, 'eta_first': 0.0}, 0.3, MOTH, 5, (
        ('0x1.e62d726c600adp-2', '94d79d5bcc2f1fc0aff059f7926b0851'),
        ('0x1.e1ad038ccb77ep-2', '8708047b7492d65019a29918b35c6d8b'),
    )),
    ('periodic', {'steps': 2000, 'record_every': 50}, 0.0, TOWARD, 3, (
        ('0x1.e5a4d2ebfeccap-2', '8a3b2cfb27e2ecd6a57f6c40406c5823'),
        ('0x1.e426f46f2d767p-2', 'c43c496b98da95be8092d5b85c6ceae1'),
    )),
    ('periodic', {'steps': 20000}, 0.367, MOTH, 1, (
        ('0x1.e4e9deac4e9b9p-2', '6395d2e452f12669319985010145dc9b'),
        ('0x1.ddd563e28bd24p-2', '18abe2178a14167e031b2fce40d4abef'),
    )),
)


def _digest(r):
    h = hashlib.sha256()
    for a in (r.theta, np.array([r.estimate]), r.trace, r.critic, r.A, r.b, np.array([r.n_singular], float)):
        h.update(np.ascontiguousarray(a, dtype=float).tobytes())
    return h.hexdigest()[:32]


def test_natural_variant_runs_unchanged_bit_for_bit(world, periodic_world):
    """Every pinned run (live, paper rule, frozen, a0 = 0, 20000 steps; two forests) is
    reproduced to the last bit by the default variant, with and without recording."""
    worlds = {"varied": world, "periodic": periodic_world}
    for w, cfg, a0, theta0, seed, pins in PINNED:
        pf, R = worlds[w]
        config = ActorCriticConfig(**cfg)
        assert config.variant == "natural" and config.a0 == "exact"
        runs = run_many(pf, theta0, R, a0, len(pins), config, seed=seed, n_jobs=1)
        got = [(float(r.estimate).hex(), _digest(r)) for r in runs]
        assert got == [tuple(p) for p in pins], (w, cfg)
    pf, R = world
    rec = run_actor_critic(pf, MOTH, R, 0.367, ActorCriticConfig(steps=3000), seed=11, run=2,
                           record_at=[1, 10, 3000])
    assert _digest(rec) == PINNED[0][5][2][1]
    np.testing.assert_array_equal(rec.record_theta[-1], rec.theta)
    np.testing.assert_array_equal(rec.record_critic[-1], rec.critic)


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
    with pytest.raises(InputError, match="'a0'"):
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
    dJ = (full_chain_average_reward(pf, MOTH + h * u, R)[0] - full_chain_average_reward(pf, MOTH - h * u, R)[0]) / (2 * h)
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
