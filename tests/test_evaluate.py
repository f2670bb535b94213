"""The reduced chain of Eq. (11), its stationary distribution and the full MDP chain."""

import tracemalloc

import numpy as np
import pytest
import scipy.sparse as sp

from mothfit._io import InputError
from mothfit.chain import action_frequencies, eval_headings, reduced_chain
from mothfit.evaluate import evaluate_policy
from mothfit.full_chain import full_chain, full_chain_average_reward, full_chain_nbytes
from mothfit.policy_features import PolicyFeatures
from mothfit.stationary import damped_iteration, stationary_distribution
from mothfit.features import DEFAULT_FEATURES, state_space_table
from mothfit.kernel import MOVE_DX, MOVE_DY, transition_kernel
from mothfit.policy import policy
from mothfit.reward import RewardConfig, reward_map

from forest_cases import MOTH, STD, periodic_forest





@pytest.fixture(scope="module", params=[(7, 5), (6, 4)], ids=["odd", "even"])
def world(request):
    nx, ny = request.param
    grid, forest, base = periodic_forest(nx, ny)
    table = state_space_table(forest, grid, headings=eval_headings() if nx == 6 else None)
    pf = PolicyFeatures.compile(table, DEFAULT_FEATURES, STD)
    R = reward_map(base, grid, RewardConfig(periodic=True))
    w = action_frequencies(np.random.default_rng(0).integers(3, 17, 500))
    return grid, table, pf, R, w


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
    ev = evaluate_policy(pf, MOTH, R, w)
    assert ev.exact == pytest.approx(float(R.ravel() @ ev.pi.ravel()))
    assert np.isfinite(ev.damped) and -0.1 <= ev.exact <= 1


def test_full_chain_stochastic_and_close_to_reduced(world):
    grid, table, pf, R, w = world
    if table.headings is not None:
        pytest.skip("the full chain needs all 72 headings")
    T = full_chain(pf, MOTH)
    np.testing.assert_allclose(np.asarray(T.sum(axis=1)).ravel(), 1.0, atol=1e-12)
    J, pi, info = full_chain_average_reward(pf, MOTH, R)
    assert info["residual"] < 1e-10
    assert pi.sum() == pytest.approx(1.0)
    # the reduced chain approximates the MDP's average reward (it averages headings away)
    assert abs(J - evaluate_policy(pf, MOTH, R, w, damped=False).exact) < 0.05


def test_unknown_feature_and_mismatched_standardization_refused(world):
    grid, table, pf, R, w = world
    with pytest.raises(InputError, match="cannot be computed"):
        PolicyFeatures.compile(table, ("OSD", "Sparkle"), STD.select(["OSD", "OF"]))
    with pytest.raises(InputError, match="standardization is for features"):
        PolicyFeatures.compile(table, DEFAULT_FEATURES, STD.select(list(DEFAULT_FEATURES[::-1])))


def test_evaluate_reexports_the_names_of_its_modules():
    """``from mothfit.evaluate import ...`` keeps working for every name it exported."""
    import mothfit.evaluate as ev
    from mothfit import chain, full_chain as fc, policy_features, stationary

    for mod in (policy_features, chain, stationary, fc):
        for name in mod.__all__:
            assert name in ev.__all__ and getattr(ev, name) is getattr(mod, name), name
    assert {"Evaluation", "evaluate_policy", "FOG_EVAL", "KIND_OSD", "EVAL_HEADING_STEP", "DAMPING",
            "N_DAMPED", "UNIFORM_MIX", "empirical_occupancy"} <= set(ev.__all__)
    assert all(hasattr(ev, name) for name in ev.__all__)


def test_full_chain_checks_its_memory_first(world):
    grid, table, pf, R, w = world
    with pytest.raises(InputError, match=r"^the full chain \(.*\) needs [0-9.]+ MB, more than "
                                         r"--max-memory \(1 kB\); the full chain is for small grids"):
        full_chain(pf, MOTH, max_memory="1kB")
    with pytest.raises(InputError, match=r"its stationary solve\) needs [0-9.]+ MB, more than --max-memory"):
        full_chain_average_reward(pf, MOTH, R, max_memory=1000)


def test_full_chain_memory_estimate_is_close_to_the_peak(world):
    grid, table, pf, R, w = world
    if table.headings is not None:
        pytest.skip("the full chain needs all 72 headings")
    P = transition_kernel()
    tracemalloc.start()
    try:
        T = full_chain(pf, MOTH, P, max_memory="1TB")
        peak = tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()
    assert T.nnz == grid.n_cells * 19 * np.count_nonzero(P)
    assert 0.95 * peak <= full_chain_nbytes(grid.n_cells, np.count_nonzero(P)) <= 1.25 * peak
