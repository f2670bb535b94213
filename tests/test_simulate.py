"""Monte Carlo of the full MDP: agrees with the exact full chain, its interval covers, reproducible.

On a small periodic forest the full chain over (cell, heading, previous action) is solved
exactly (``full_chain_average_reward``).  The simulated average reward of a policy must lie
within 4 standard errors of it, for policies whose exact values differ from the uniform
policy's (theta = 0) and from each other's by many intervals, on both scoring paths
(precomputed exponentials and exact scores); and the simulator's 95 % interval must cover the
exact value in about 95 % of independent simulations.
"""

from __future__ import annotations

import numpy as np
import pytest
from forest_cases import MOTH, STD, periodic_forest
from scipy.stats import binom

import mothfit.evaluate.simulation as simmod
from mothfit.core.errors import InputError
from mothfit.evaluate.mdp_chain import full_chain_average_reward
from mothfit.evaluate.simulation import SimulationConfig, parse_budget, simulate
from mothfit.features import DEFAULT_FEATURES, state_space_table
from mothfit.policy.compiled import PolicyFeatures
from mothfit.world.reward import RewardConfig, reward_map

#: One tree of radius 3 cm in a 5 x 4-cell tile: the reward spans 0 to 1 over the cells.
TREE = (0.4, 0.3, 0.03)
#: Two policies on either side of the uniform policy (theta = 0, full-chain reward 0.4715
#: here, the mean of the reward map): BELOW reaches 0.4626 (0.0089 lower) and ABOVE = -2 BELOW
#: 0.4768 (0.0053 higher), 40 and 35 times their 95 % intervals at BUDGET (2.2e-4, 1.5e-4).  (The moth
#: policy of Table 1 scores 0.4716 here, within one standard error of the uniform policy: a
#: simulator that ignored theta would pass an agreement test on it.)
BELOW = np.array([3.9, 2.8, -2.1, -3.8, -1.9, 0.1])
ABOVE = -2.0 * BELOW
POLICIES = {"uniform": np.zeros(len(DEFAULT_FEATURES)), "below": BELOW, "above": ABOVE}
BUDGET = SimulationConfig(agents=400, steps=20_000, burn_in=2_000, start="uniform")
#: The coverage test's budget, where the interval's assumptions hold: 100 independent agents
#: (their mean is close to normal), and a burn-in and run long against the mixing of this
#: 20-cell chain: an agent's expected average reward is the exact value to 2e-5 +- 5e-5
#: (measured over 200,000 agents), against a standard error of 2.2e-3 for 100 agents.
COVERAGE_BUDGET = SimulationConfig(agents=100, steps=200, burn_in=100, start="uniform")
#: Independent simulations (seeds) of the coverage test.
COVERAGE_RUNS = 200


@pytest.fixture(scope="module")
def world():
    grid, trees, base = periodic_forest(5, 4, TREE)
    table = state_space_table(trees, grid, fog=6.6)
    pf = PolicyFeatures.compile(table, DEFAULT_FEATURES, STD)
    R = reward_map(trees, grid, RewardConfig())
    w = np.random.default_rng(2).dirichlet(np.ones(19))
    exact = {name: full_chain_average_reward(pf, th, R)[0] for name, th in POLICIES.items()}
    return pf, R, (w + w[::-1]) / 2, exact


@pytest.mark.parametrize("path", ["exponentials", "exact scores"])
def test_simulated_reward_agrees_with_the_full_chain(world, path, monkeypatch):
    """Simulated and exact average rewards agree within 4 standard errors, for two policies
    whose exact values lie many (> 10) intervals from the uniform policy's and from each other:
    a simulator that flew the uniform policy, or either one for the other, would fail."""
    pf, R, w, exact = world
    if path == "exact scores":
        monkeypatch.setattr(simmod, "EXACT_SCORE_RANGE", -1.0)
    sims = {}
    for name in ("below", "above"):
        s = simulate(pf, POLICIES[name], R, w, BUDGET, seed=7)
        sims[name] = s
        assert abs(s.mean - exact[name]) < 4 * s.standard_error, (name, s.mean, exact[name], s.ci95)
    # the test can tell the policies apart: each lies many intervals from the uniform policy and the other one
    ci = max(s.ci95 for s in sims.values())
    for a, b in (("below", "uniform"), ("above", "uniform"), ("below", "above")):
        assert abs(exact[a] - exact[b]) > 10 * ci, (a, b, exact[a], exact[b], ci)


def test_interval_covers_the_exact_value_95_percent_of_the_time(world):
    """Over ``COVERAGE_RUNS`` = 200 independent simulations (seeds 0-199) of one policy, the
    number whose 95 % interval ``mean +- ci95`` covers the full chain's exact value lies in the
    two-sided 99.9 % acceptance region of Binomial(200, 0.95), [179, 198] (each tail <= 0.05 %).

    The interval uses the sample standard deviation of 100 agents, so its true coverage is
    P(|t_99| < 1.96) = 0.947 (measured: 0.946 +- 0.005 over 2000 seeds), inside the region with
    probability 0.999.  A doubled interval covers with probability 0.9998 and lands above 198
    with probability 0.9995; a halved one covers with probability 0.67 and lands
    below 179 with probability 1 - 1e-13: the test tells both from the right interval.
    """
    pf, R, w, exact = world
    target = exact["below"]
    covered = 0
    for seed in range(COVERAGE_RUNS):
        s = simulate(pf, BELOW, R, w, COVERAGE_BUDGET, seed=seed, n_jobs=1)
        covered += int(abs(s.mean - target) <= s.ci95)
    lo = int(binom.ppf(0.0005, COVERAGE_RUNS, 0.95))  # smallest k with P(C <= k) >= 0.0005
    hi = int(binom.isf(0.0005, COVERAGE_RUNS, 0.95))  # smallest k with P(C > k) <= 0.0005
    assert binom.cdf(lo - 1, COVERAGE_RUNS, 0.95) <= 0.0005 and binom.sf(hi, COVERAGE_RUNS, 0.95) <= 0.0005
    assert lo <= covered <= hi, (covered, lo, hi)


def test_seed_reproduces_bit_for_bit_whatever_the_threads(world):
    pf, R, w, _ = world
    cfg = SimulationConfig(agents=37, steps=500, burn_in=10, start="uniform")
    a = simulate(pf, MOTH, R, w, cfg, seed=11, n_jobs=1)
    b = simulate(pf, MOTH, R, w, cfg, seed=11, n_jobs=2)
    c = simulate(pf, MOTH, R, w, cfg, seed=12, n_jobs=2)
    np.testing.assert_array_equal(a.agent_means, b.agent_means)
    assert a.mean == b.mean and a.ci95 == b.ci95
    assert not np.array_equal(a.agent_means, c.agent_means)
    # agent i's stream depends on (seed, i) only: fewer agents give a prefix
    d = simulate(pf, MOTH, R, w, SimulationConfig(agents=20, steps=500, burn_in=10, start="uniform"), seed=11)
    np.testing.assert_array_equal(d.agent_means, a.agent_means[:20])
    # chunks of agents (a sweep's units) concatenate to the whole, bit for bit
    chunks = [simulate(pf, MOTH, R, w, SimulationConfig(agents=n, steps=500, burn_in=10, start="uniform"),
                       seed=11, first_agent=f) for f, n in ((0, 5), (5, 31), (36, 1))]
    np.testing.assert_array_equal(np.concatenate([ch.agent_means for ch in chunks]), a.agent_means)
    with pytest.raises(InputError, match="first_agent"):
        simulate(pf, MOTH, R, w, cfg, seed=11, first_agent=-1)


def test_occupancy_start_and_budget_parsing(world):
    pf, R, w, _ = world
    occ = np.zeros(pf.grid.n_cells)
    occ[3] = 1.0
    cfg = SimulationConfig(agents=8, steps=1, burn_in=0, start="occupancy")
    s = simulate(pf, MOTH, R, w, cfg, occupancy=occ, seed=0)
    # one step from cell 3 reaches one of its 4 neighbours: the reward is one of theirs
    cx, cy = divmod(3, pf.grid.n_y)
    nbr = {R[(cx + dx) % pf.grid.n_x, (cy + dy) % pf.grid.n_y] for dx, dy in ((1, 0), (0, 1), (-1, 0), (0, -1))}
    assert set(np.round(s.agent_means, 12)) <= set(np.round(list(nbr), 12))
    with pytest.raises(InputError, match="needs the occupancy"):
        simulate(pf, MOTH, R, w, cfg)
    assert parse_budget("64:1000").agents == 64 and parse_budget("64:1000").steps == 1000
    assert parse_budget(None) == SimulationConfig()
    for bad in ("64", "a:b", "0:10", "1:2:3"):
        with pytest.raises(InputError, match="AGENTS:STEPS|must be an int"):
            parse_budget(bad)
