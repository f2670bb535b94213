"""Monte Carlo of the full MDP: agrees with the exact full chain, reproducible bit for bit.

On a small periodic forest the full chain over (cell, heading, previous action) is solved
exactly (``full_chain_average_reward``); the simulated average reward of the same policy must
lie within 4 standard errors of it, for policies whose exact values differ by far more than
the standard error, on both scoring paths (precomputed exponentials and exact scores).
"""

from __future__ import annotations

import numpy as np
import pytest
from forest_cases import MOTH, STD, periodic_forest

import mothfit.evaluate.simulation as simmod
from mothfit.core.errors import InputError
from mothfit.evaluate.mdp_chain import full_chain_average_reward
from mothfit.evaluate.simulation import SimulationConfig, parse_budget, simulate
from mothfit.features import DEFAULT_FEATURES, state_space_table
from mothfit.policy.compiled import PolicyFeatures
from mothfit.world.reward import RewardConfig, reward_map

#: A policy whose full-chain reward (0.4626) lies 0.009 below the moth policy's (0.4716)
#: here: 30 times the 95 % interval of the budget below.
OTHER = np.array([3.9, 2.8, -2.1, -3.8, -1.9, 0.1])
#: One tree of radius 3 cm in a 5 x 4-cell tile: the reward spans 0 to 1 over the cells.
TREE = (0.4, 0.3, 0.03)
BUDGET = SimulationConfig(agents=400, steps=20_000, burn_in=2_000, start="uniform")


@pytest.fixture(scope="module")
def world():
    grid, trees, base = periodic_forest(5, 4, TREE)
    table = state_space_table(trees, grid, fog=6.6)
    pf = PolicyFeatures.compile(table, DEFAULT_FEATURES, STD)
    R = reward_map(trees, grid, RewardConfig())
    w = np.random.default_rng(2).dirichlet(np.ones(19))
    exact = {name: full_chain_average_reward(pf, th, R)[0] for name, th in (("moth", MOTH), ("other", OTHER))}
    return pf, R, (w + w[::-1]) / 2, exact


@pytest.mark.parametrize("path", ["exponentials", "exact scores"])
def test_simulated_reward_agrees_with_the_full_chain(world, path, monkeypatch):
    pf, R, w, exact = world
    if path == "exact scores":
        monkeypatch.setattr(simmod, "EXACT_SCORE_RANGE", -1.0)
    sims = {}
    for name, th in (("moth", MOTH), ("other", OTHER)):
        s = simulate(pf, th, R, w, BUDGET, seed=7)
        sims[name] = s
        assert abs(s.mean - exact[name]) < 4 * s.standard_error, (name, s.mean, exact[name], s.ci95)
    # the two policies differ by far more than the interval: the test can tell them apart
    assert abs(exact["moth"] - exact["other"]) > 10 * max(s.ci95 for s in sims.values())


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
