"""Periodic artificial forests (section 10)."""

import numpy as np
import pytest

from mothfit.core.errors import InputError
from mothfit.mdp.grid import FOG_SIM
from mothfit.world.layouts import artificial_forest, block_density


@pytest.mark.parametrize("n", [2, 4, 20])
def test_paper_layout_block_and_copies(n):
    af = artificial_forest(n)
    assert af.block_size == (4.0 * n, 3.0 * n)
    assert af.grid.width_x <= 0.23 and af.grid.width_y <= 0.23
    f = af.forest
    # the lattice of copies is exactly the block's tree shifted by whole blocks
    kx = (f["x"] - 1.0) / (4.0 * n)
    ky = (f["y"] - 1.0) / (3.0 * n)
    assert np.allclose(kx, np.round(kx)) and np.allclose(ky, np.round(ky))
    assert len(f.drop_duplicates()) == len(f)
    # every point of the block sees every tree copy within the fog distance
    gx, gy = np.meshgrid(af.grid.centre_x(np.arange(af.grid.n_x)), af.grid.centre_y(np.arange(af.grid.n_y)))
    for px, py in [(gx.min(), gy.min()), (gx.max(), gy.max()), (gx.min(), gy.max())]:
        ii, jj = np.meshgrid(np.arange(-10, 11), np.arange(-10, 11))
        lx, ly = 1.0 + 4.0 * n * ii.ravel(), 1.0 + 3.0 * n * jj.ravel()
        need = np.hypot(lx - px, ly - py) < FOG_SIM + 2.0
        have = set(zip(np.round(f["x"], 9), np.round(f["y"], 9)))
        assert all((round(a, 9), round(b, 9)) in have for a, b in zip(lx[need], ly[need]))


def test_densities_of_figure_8():
    assert block_density(2) == pytest.approx(1 / 48)
    assert block_density(6) == pytest.approx(1 / 432)


def test_code_layout():
    af = artificial_forest(3, layout="code")
    assert af.grid.shape == (9, 12)
    assert af.tree[0] == pytest.approx(af.grid.width_x / 2) and af.tree[1] == pytest.approx(af.grid.width_y / 2)


def test_bad_parameters():
    with pytest.raises(InputError, match=r"an artificial forest's n \(paper:N, code:K, --n\) must be an int >= 1. Got 0"):
        artificial_forest(0)
    with pytest.raises(InputError, match="--layout must be 'paper' or 'code'"):
        artificial_forest(2, layout="hex")
    with pytest.raises(InputError, match="tree radius must be"):
        artificial_forest(2, radius=-1.0)


#: Previous-action weights of the comparisons.
W = np.full(19, 1 / 19)


def _world1():
    """artificial_forest(1) as the world of the comparisons, with the weights W."""
    from mothfit.world.builder import DataSource, make_world

    return make_world(("paper", 1), DataSource("tests", "uniform weights", tuple(W), 0))


@pytest.fixture(scope="module")
def forest1():
    """artificial_forest(1) (18 x 14 cells of 0.23 m, reward -0.08 to 1), its compiled
    features and reward, built here independently of compare_in_forest."""
    from forest_cases import STD

    from mothfit.features import DEFAULT_FEATURES, state_space_table
    from mothfit.policy.compiled import PolicyFeatures
    from mothfit.world.reward import reward_map

    af = artificial_forest(1)
    pf = PolicyFeatures.compile(state_space_table(af.forest, af.grid), list(DEFAULT_FEATURES), STD)
    return af, pf, reward_map(af.forest, af.grid)


def _compare(af, seed, monkeypatch, alter=None, **kw):
    """compare_in_forest of moth, away and toward with 8 runs of 2000 steps, top 3; returns
    it and the runs it made (``alter`` may change them on their way back; ``kw`` go to
    compare_in_forest)."""
    from forest_cases import AWAY, MOTH, STD, TOWARD

    import mothfit.refine.actor_critic as ac
    from mothfit.features import DEFAULT_FEATURES
    from mothfit.forests.compare import compare_in_forest

    seen, real = [], ac.run_many

    def spy(*args, **kw):
        runs = real(*args, **kw)
        runs = alter(runs) if alter is not None else runs
        seen.extend(runs)
        return runs

    monkeypatch.setattr(ac, "run_many", spy)
    c = compare_in_forest(_world1(), {"moth": MOTH, "away": AWAY, "toward": TOWARD}, DEFAULT_FEATURES,
                          STD, best_of=(8, 2000, 3), seed=seed, n_jobs=1, **kw)
    return c, seen


def _independent_best(pf, R, runs, moth_exact):
    """The best-of-top-3 choice made here: the run's theta, or the moth's if it is worse."""
    from forest_cases import MOTH

    from mothfit.evaluate.evaluation import evaluate_policy

    finite = [r for r in runs if np.isfinite(r.estimate) and np.isfinite(r.theta).all()]
    top = sorted(finite, key=lambda r: -r.estimate)[:3]
    scored = [(evaluate_policy(pf, r.theta, R, W, damped=False).exact, r.theta) for r in top]
    e, theta = max(scored, key=lambda t: t[0]) if scored else (-np.inf, None)
    return (theta, e) if e >= moth_exact else (MOTH, moth_exact)


@pytest.mark.parametrize("seed, from_runs", [(0, True), (1, False)], ids=["run-kept", "moth-kept"])
def test_compare_in_forest_values_are_independent_evaluations(forest1, monkeypatch, seed, from_runs):
    """Every reward compare_in_forest reports equals evaluate_policy of that theta in the
    forest, done here; its "best" is the best of the top 3 runs chosen here, or the moth
    policy when none reaches it.  Seed 0 has a run above the moth (+0.003), seed 1 none
    (its top 3 are 0.031-0.050 below): both branches.  The policies are far apart (moth
    0.462, away 0.388, toward 0.224), so a reward filed under the wrong name fails."""
    from forest_cases import AWAY, MOTH, TOWARD

    from mothfit.evaluate.evaluation import evaluate_policy

    af, pf, R = forest1
    c, runs = _compare(af, seed, monkeypatch)
    assert c.n_runs == 8 and len(runs) == 8 and c.n_diverged == 0
    for key, th in (("moth", MOTH), ("away", AWAY), ("toward", TOWARD), ("best", c.best_theta)):
        ev = evaluate_policy(pf, th, R, W)
        assert c.exact[key] == pytest.approx(ev.exact, rel=1e-12), key
        assert c.damped[key] == pytest.approx(ev.damped, rel=1e-12), key
    assert c.exact["moth"] - c.exact["away"] > 0.05 and c.exact["away"] - c.exact["toward"] > 0.1
    theta, e = _independent_best(pf, R, runs, c.exact["moth"])
    np.testing.assert_array_equal(c.best_theta, theta)
    assert c.exact["best"] == pytest.approx(e, rel=1e-12)
    assert (not np.array_equal(c.best_theta, MOTH)) == from_runs


def test_compare_in_forest_published_variant_code_protocol(forest1, monkeypatch):
    """variant="published", protocol="code": the runs are the published variant's (estimate from
    0), the "best" is the run of largest final estimate whatever its exact reward (the start
    policy no candidate: at seed 1 that run is worse than the moth policy and still kept), and
    only that run is evaluated among the runs; the search's result says which variant and
    protocol."""
    from forest_cases import MOTH

    import mothfit.evaluate.evaluation as evaluate
    from mothfit.forests.compare import search_best

    af, pf, R = forest1
    c, runs = _compare(af, 1, monkeypatch, variant="published", protocol="code")
    assert {r.variant for r in runs} == {"published"} and {r.a0 for r in runs} == {0.0}
    top = max(runs, key=lambda r: r.estimate)
    np.testing.assert_array_equal(c.best_theta, top.theta)
    ev = evaluate.evaluate_policy(pf, top.theta, R, W)
    assert c.exact["best"] == pytest.approx(ev.exact, rel=1e-12)
    assert c.damped["best"] == pytest.approx(ev.damped, rel=1e-12)
    assert c.exact["best"] < c.exact["moth"]  # kept though worse: nothing evaluated in the choice
    calls, real = [], evaluate.evaluate_policy
    monkeypatch.setattr(evaluate, "evaluate_policy",
                        lambda pf_, th, *a, **k: calls.append(th) or real(pf_, th, *a, **k))
    moth_exact = real(pf, MOTH, R, W, damped=False).exact
    s = search_best(pf, R, W, MOTH, moth_exact, (8, 2000, 3), seed=1, n_jobs=1, variant="published", protocol="code")
    assert len(calls) == 1 and s.from_runs and (s.variant, s.protocol) == ("published", "code")
    np.testing.assert_array_equal(s.theta, top.theta)
    assert s.value == pytest.approx(ev.exact, rel=1e-12)
    with pytest.raises(InputError, match="--protocol must be one of"):
        search_best(pf, R, W, MOTH, moth_exact, (2, 10, 1), protocol="best")


def test_compare_in_forest_counts_and_warns_about_diverged_runs(forest1, monkeypatch):
    import dataclasses

    from forest_cases import MOTH

    af, pf, R = forest1

    def spoil(runs, which=(0, 2, 5)):
        return [dataclasses.replace(r, theta=np.full_like(r.theta, np.nan)) if i in which
                else (dataclasses.replace(r, estimate=np.inf) if i == 6 else r)
                for i, r in enumerate(runs)]

    with pytest.warns(RuntimeWarning, match=r"4 of 8 actor-critic runs diverged \(non-finite theta\); "
                                            r"they are excluded"):
        c, runs = _compare(af, 0, monkeypatch, spoil)
    assert c.n_diverged == 4 and c.n_runs == 8
    theta, e = _independent_best(pf, R, runs, c.exact["moth"])
    np.testing.assert_array_equal(c.best_theta, theta)
    assert np.isfinite(c.best_theta).all() and np.isfinite(c.exact["best"])
    # every run diverged: the moth policy is the best there is, and it says so
    with pytest.warns(RuntimeWarning, match="8 of 8 actor-critic runs diverged"):
        c, _ = _compare(af, 0, monkeypatch, lambda runs: spoil(runs, range(8)))
    assert c.n_diverged == 8
    np.testing.assert_array_equal(c.best_theta, MOTH)
    assert c.exact["best"] == c.exact["moth"]


def test_exact_best_beats_the_search_and_the_moth_policy(forest1):
    """In artificial_forest(1) the exact optimizer, started from the moth policy and from
    TOWARD, ends at a certified stationary point (projected gradient below 1e-6) whose reward
    is at least every actor-critic search's best and the moth policy's; the study's columns
    say so, and its seed j = 0 search is compare_in_forest's search with seed + n.  Its
    simulations are each policy's, seeded and reported as documented, and order the policies
    as the exact reward does."""
    from forest_cases import MOTH, STD, TOWARD

    from mothfit.evaluate.evaluation import evaluate_policy
    from mothfit.evaluate.simulation import Z_95, SimulationConfig, simulate
    from mothfit.features import DEFAULT_FEATURES
    from mothfit.forests.compare import compare_in_forest
    from mothfit.forests.measure import ratio_ci95, search_seeds, simulation_seed, study_forest
    from mothfit.refine.optimize import OptimizeConfig

    af, pf, R = forest1
    sim = SimulationConfig(agents=16, steps=300, burn_in=10, start="uniform")
    st = study_forest(_world1(), {"moth": MOTH, "toward": TOWARD}, DEFAULT_FEATURES, STD, search=(8, 2000, 3),
                      n_seeds=2, optimize=OptimizeConfig(pgtol=1e-7), simulation=sim, seed=5, n_jobs=1)
    best = st.best_exact
    assert best.pg_norm < 1e-6 and best.converged
    assert [s.seed for s in st.searches] == search_seeds(5, 1, 2) == [6, 1006]
    assert best.value >= st.search_values.max() - 1e-12 and best.value >= st.exact["moth"]
    for s, k in zip(st.optimum.starts, ("moth", "toward")):
        assert s.value >= st.exact[k] - 1e-12
    assert evaluate_policy(pf, best.theta, R, W, damped=False).exact == pytest.approx(best.value, rel=1e-9)
    row = st.row(DEFAULT_FEATURES)
    assert row["R_best_exact"] == best.value == max(row["R_best_exact_from_moth"], row["R_best_exact_from_toward"])
    assert row["R_best_AC_max"] == st.search_values.max() and row["R_best_AC_seed1"] == st.searches[1].value
    # the simulations are each policy's own (the optimum's theta under "best_exact"), with the
    # study's budget and policy i's seed simulation_seed(5, 1, i): simulate called here gives the
    # same numbers bit for bit (one process; its streams do not depend on the threads); the mean
    # and interval are the agents' mean and 1.96 sd / sqrt(agents), and the row reports them
    assert list(st.simulated) == ["moth", "toward", "best_exact"]
    for i, (k, th) in enumerate((("moth", MOTH), ("toward", TOWARD), ("best_exact", best.theta))):
        s, ref = st.simulated[k], simulate(pf, th, R, W, sim, seed=simulation_seed(5, 1, i))
        assert s.seed == ref.seed and s.config == sim and s.agent_means.shape == (sim.agents,), k
        assert s.mean == ref.mean and s.ci95 == ref.ci95, k
        np.testing.assert_array_equal(s.agent_means, ref.agent_means)
        assert s.mean == pytest.approx(s.agent_means.mean(), rel=1e-12)
        assert s.ci95 == pytest.approx(Z_95 * s.agent_means.std(ddof=1) / np.sqrt(sim.agents), rel=1e-12)
        assert (row[f"R_{k}_sim"], row[f"R_{k}_sim_ci95"]) == (s.mean, s.ci95), k
    # the simulation measures the full MDP, whose reward is not Eq. (11)'s (toward: 0.16 against
    # 0.22; their agreement with the full chain is tests/test_simulate.py's, on a forest small
    # enough for it); but it must order moth and toward as Eq. (11) does (0.46 against 0.22),
    # apart by more than the two intervals (0.29 against 0.05 here)
    moth, toward = st.simulated["moth"], st.simulated["toward"]
    assert st.exact["moth"] - st.exact["toward"] > 0.2
    assert moth.mean - toward.mean > moth.ci95 + toward.ci95
    c = compare_in_forest(_world1(), {"moth": MOTH}, DEFAULT_FEATURES, STD, best_of=(8, 2000, 3), seed=6, n_jobs=1)
    assert c.exact["best"] == pytest.approx(st.searches[0].value, rel=1e-12)
    assert ratio_ci95(2.0, 0.2, 4.0, 0.2) == pytest.approx(0.5 * np.hypot(0.1, 0.05))
