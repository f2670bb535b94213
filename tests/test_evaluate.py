"""The reduced chain of Eq. (11), its stationary distribution and the full MDP chain.

The worlds are periodic tiles of 1 m cells with one tree (``forest_cases.varied_forest``),
5 x 3 ("odd") and 4 x 4 ("even": both sides even, so the 4-neighbour walk on the torus is
bipartite and no plain power method converges on it), each with its feature table over all 72
headings, so the full chain runs on both.  The reward runs from 0 to 1 across cells, and the
policies compared score clearly differently (values in :func:`test_reduced_chain_ranks_
policies_like_the_full_chain`).
"""

import tracemalloc

import numpy as np
import pytest
import scipy.sparse as sp
from forest_cases import AWAY, MOTH, STD, TOWARD, varied_forest

from mothfit.core.errors import InputError
from mothfit.evaluate.chain import reduced_chain
from mothfit.evaluate.evaluation import evaluate_policy
from mothfit.evaluate.mdp_chain import full_chain, full_chain_average_reward, full_chain_nbytes
from mothfit.evaluate.stationary import damped_iteration, stationary_distribution
from mothfit.features import DEFAULT_FEATURES, state_space_table
from mothfit.mdp.kernel import MOVE_DX, MOVE_DY, transition_kernel
from mothfit.policy.boltzmann import policy
from mothfit.policy.compiled import PolicyFeatures
from mothfit.world.builder import action_frequencies, eval_headings
from mothfit.world.reward import RewardConfig, reward_map

#: The policies compared, in the order of their average reward in both worlds.
POLICIES = {"away": AWAY, "zero": np.zeros(6), "moth": MOTH, "toward": TOWARD}
#: |reduced - full| allowed for the steering policies (measured at most 0.017; see below).
TOL_REDUCED = 0.02


@pytest.fixture(scope="module", params=[(5, 3), (4, 4)], ids=["odd", "even"])
def world(request):
    grid, forest, base = varied_forest(*request.param)
    table = state_space_table(forest, grid)  # all 72 headings: the full chain needs them
    pf = PolicyFeatures.compile(table, DEFAULT_FEATURES, STD)
    R = reward_map(base, grid, RewardConfig(periodic=True))
    w = action_frequencies(np.random.default_rng(0).integers(3, 17, 500))
    return grid, table, pf, R, w


@pytest.fixture(scope="module")
def rewards(world):
    """Average reward of each policy: reduced chain (Eq. 11) and full chain (the MDP)."""
    grid, table, pf, R, w = world
    reduced = {k: evaluate_policy(pf, th, R, w, damped=False).exact for k, th in POLICIES.items()}
    full = {k: full_chain_average_reward(pf, th, R) for k, th in POLICIES.items()}
    return reduced, full


def test_the_reward_varies_across_cells(world):
    grid, table, pf, R, w = world
    assert R.min() < 0.01 and R.max() == pytest.approx(1.0)
    assert (R < 0.05).mean() >= 0.4 and (R > 0.5).sum() >= 4


def test_action_frequencies_symmetric():
    f = action_frequencies([0, 0, 1, 18])
    np.testing.assert_allclose(f, f[::-1])
    assert f.sum() == pytest.approx(1.0)
    assert f[0] == pytest.approx((0.5 + 0.25) / 2)
    with pytest.raises(InputError):
        action_frequencies([19])


def test_reduced_chain_matches_eq11_by_hand(world):
    grid, table, pf, R, w = world
    T = reduced_chain(pf, MOTH, w)
    assert isinstance(T, sp.csr_matrix) and T.shape == (grid.n_cells,) * 2
    np.testing.assert_allclose(np.asarray(T.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    assert (np.diff(T.indptr) == 4).all()
    P = transition_kernel()
    std = STD
    for c in (0, 7, grid.n_cells - 1):
        cx, cy = divmod(c, grid.n_y)
        probs = np.zeros(4)
        for h in eval_headings():
            for up in range(19):
                raw = table.features(DEFAULT_FEATURES, [cx], [cy], [h], [up])
                mu = policy(std.apply(raw), MOTH)[0]
                probs += w[up] * mu @ P[h].sum(axis=2) / 8
        dense = T[c].toarray().ravel()
        for d in range(4):
            nb = ((cx + MOVE_DX[d]) % grid.n_x) * grid.n_y + (cy + MOVE_DY[d]) % grid.n_y
            assert dense[nb] == pytest.approx(probs[d], abs=1e-12)


def test_stationary_distribution_is_invariant(world):
    grid, table, pf, R, w = world
    T = reduced_chain(pf, MOTH, w)
    pi, res = stationary_distribution(T)
    assert np.abs(pi @ T - pi).sum() < 1e-10
    assert res < 1e-10
    assert pi.sum() == pytest.approx(1.0, abs=1e-14)
    assert (pi > 0).all()


def test_damped_iteration_is_the_published_recursion(world):
    grid, table, pf, R, w = world
    T = reduced_chain(pf, MOTH, w)
    p0 = np.full(grid.n_cells, 1.0 / grid.n_cells)
    p = p0.copy()
    Td = T.toarray()
    for _ in range(25):
        p = 0.01 * p + 0.99 * Td.T @ p
    np.testing.assert_allclose(damped_iteration(T, p0, n_steps=25), p, atol=1e-15)


def test_evaluation_is_the_stationary_reward_and_the_damped_one(world):
    """evaluate_policy against a dense computation of its two numbers, for a policy that
    steers: the exact value from the null vector of T' - I (SVD), the damped one by the
    published 1000 steps, from uniform and from 0.99 occupancy + 0.01 uniform."""
    grid, table, pf, R, w = world
    Td = reduced_chain(pf, TOWARD, w).toarray()
    null = np.linalg.svd(Td.T - np.eye(grid.n_cells))[2][-1]
    pi = null / null.sum()
    occ = np.random.default_rng(1).random(grid.n_cells)
    starts = {None: np.full(grid.n_cells, 1.0 / grid.n_cells),
              "occ": 0.99 * occ / occ.sum() + 0.01 / grid.n_cells}
    for key, p in starts.items():
        ev = evaluate_policy(pf, TOWARD, R, w, start=None if key is None else occ.reshape(grid.shape))
        assert ev.exact == pytest.approx(float(R.ravel() @ pi), abs=1e-12)
        np.testing.assert_allclose(ev.pi.ravel(), pi, atol=1e-12)
        for _ in range(1000):
            p = 0.01 * p + 0.99 * Td.T @ p
        assert ev.damped == pytest.approx(float(R.ravel() @ p), abs=1e-12)
    # this policy is far from uniform: its reward is not the map's mean
    assert ev.exact - R.mean() > 0.05


def test_zero_policy_reduced_equals_full_equals_mean_reward(world, rewards):
    """Where the reduced chain is exact: a policy that ignores the state moves every cell
    alike, so both chains' cell marginals are uniform (the kernel is symmetric)."""
    grid, table, pf, R, w = world
    reduced, full = rewards
    assert reduced["zero"] == pytest.approx(R.mean(), abs=1e-12)
    assert full["zero"][0] == pytest.approx(R.mean(), abs=1e-12)


def test_reduced_chain_ranks_policies_like_the_full_chain(world, rewards):
    """The reduced chain approximates the cell marginal of the full chain's stationary
    distribution: it replaces the heading in each cell by 8 equally weighted bins and the
    previous action by the empirical frequencies, so it misses the heading persistence that a
    steering policy builds up (it is exact for theta = 0, above).

    Measured (reduced / full):

    ======  =============  =============  =============  =============
    world   away           zero           moth           toward
    ======  =============  =============  =============  =============
    odd     0.292 / 0.275  0.359 / 0.359  0.365 / 0.367  0.441 / 0.457
    even    0.290 / 0.276  0.337 / 0.337  0.342 / 0.343  0.404 / 0.417
    ======  =============  =============  =============  =============

    Spread: away, moth and toward are >= 0.052 apart in either chain (0.073-0.092 odd,
    0.052-0.074 even); |reduced - full| is at most 0.017 (toward and away; 0.002 for the
    moth), so the tolerance 0.02 is under half the smallest gap: a chain that evaluated
    another policy, or the same policy for every theta, fails.  Zero and moth are closer
    (0.0045-0.0076) and are told apart by the ranking, which is the same in both chains.
    """
    grid, table, pf, R, w = world
    reduced, full = rewards
    order = list(POLICIES)
    J = {k: full[k][0] for k in order}
    assert sorted(order, key=reduced.get) == order
    assert sorted(order, key=J.get) == order
    steering = ("away", "moth", "toward")
    for chain in (reduced, J):
        assert min(chain[b] - chain[a] for a, b in zip(steering, steering[1:])) > 0.05
    for k in steering:
        assert abs(reduced[k] - J[k]) < TOL_REDUCED, k


def test_full_chain_is_stochastic_and_its_pi_stationary(world, rewards):
    grid, table, pf, R, w = world
    T = full_chain(pf, TOWARD)
    np.testing.assert_allclose(np.asarray(T.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    J, pi, info = rewards[1]["toward"]
    assert info["residual"] < 1e-10
    assert pi.sum() == pytest.approx(1.0) and (pi >= 0).all()
    flat = pi.ravel()
    assert np.abs(T.T @ flat - flat).sum() < 1e-10
    assert J == pytest.approx(float(R.ravel() @ pi.sum(axis=(1, 2))), abs=1e-14)


def test_unknown_feature_and_mismatched_standardization_refused(world):
    grid, table, pf, R, w = world
    with pytest.raises(InputError, match="cannot be computed"):
        PolicyFeatures.compile(table, ("OSD", "Sparkle"), STD.select(["OSD", "OF"]))
    with pytest.raises(InputError, match="standardization is for features"):
        PolicyFeatures.compile(table, DEFAULT_FEATURES, STD.select(list(DEFAULT_FEATURES[::-1])))


def test_the_evaluate_package_names_its_modules_objects():
    """``from mothfit.evaluate import ...``: each name of the package is its module's object."""
    import mothfit.evaluate as pkg
    from mothfit.evaluate import agents, chain, evaluation, gradient, simulation, stationary

    for mod in (evaluation, chain, stationary, gradient, simulation, agents):
        for name in mod.__all__:
            assert name in pkg.__all__ and getattr(pkg, name) is getattr(mod, name), name
    assert {"Evaluation", "evaluate_policy", "assess", "reduced_chain", "DAMPING", "N_DAMPED", "UNIFORM_MIX",
            "simulate", "simulate_policies", "average_reward_gradient"} <= set(pkg.__all__)


def test_full_chain_checks_its_memory_first(world):
    grid, table, pf, R, w = world
    with pytest.raises(InputError, match=r"^the full chain \(.*\) needs [0-9.]+ MB, more than "
                                         r"--max-memory \(1 kB\); the full chain is for small grids"):
        full_chain(pf, MOTH, max_memory="1kB")
    with pytest.raises(InputError, match=r"its stationary solve\) needs [0-9.]+ MB, more than --max-memory"):
        full_chain_average_reward(pf, MOTH, R, max_memory=1000)


def test_full_chain_memory_estimate_is_close_to_the_peak(world):
    grid, table, pf, R, w = world
    P = transition_kernel()
    tracemalloc.start()
    try:
        T = full_chain(pf, MOTH, P, max_memory="1TB")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert T.nnz == grid.n_cells * 19 * np.count_nonzero(P)
    assert 0.95 * peak <= full_chain_nbytes(grid.n_cells, np.count_nonzero(P)) <= 1.25 * peak
