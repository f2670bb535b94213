"""Property-based tests (hypothesis) of the invariants the code relies on.

Each test states one property for every input hypothesis can draw in a small domain: kernel
rows sum to one and mirror within the proven bound; the policy is unchanged by a shift common
to all actions; visibility coverage lies in [0, 1], mirrors for a mirrored forest and grows
with the fog; the datafit's gradient and Hessian equal central finite differences; theta.json
round-trips; the standardization inverts. The profile (tests/conftest.py) is derandomized,
so CI draws the same examples every run, and has no deadline (no wall-clock limit in tests).
"""

from __future__ import annotations

import tempfile
from pathlib import Path

import numpy as np
import pandas as pd
from hypothesis import given
from hypothesis import strategies as st

from mothfit.features import DEFAULT_FEATURES, FEATURE_NAMES, Standardization
from mothfit.features import visibility as vis
from mothfit.fit.datafit import ConditionalLogit
from mothfit.fit.theta import ThetaFile, load_theta, save_theta
from mothfit.mdp.grid import N_ACTIONS, N_HEADINGS
from mothfit.mdp.kernel import transition_kernel
from mothfit.policy.boltzmann import policy

E, N, W, S = range(4)
seeds = st.integers(0, 2**32 - 1)
finite = st.floats(-5, 5, allow_nan=False, allow_infinity=False)


# ----------------------------------------------------------------------------- kernel
@given(k=st.integers(0, N_HEADINGS - 1), j=st.integers(0, N_ACTIONS - 1))
def test_kernel_row_sums_to_one_and_mirrors_within_the_bound(k, j):
    P = transition_kernel()
    assert abs(P[k, j].sum() - 1.0) < 1e-12
    assert (P[k, j] >= 0).all()
    # the mirror image about the x axis: heading -k, action 18 - j, N <-> S, heading' -k'
    mirror = P[(-k) % N_HEADINGS, N_ACTIONS - 1 - j][[E, S, W, N]][:, (-np.arange(N_HEADINGS)) % N_HEADINGS]
    assert 0.5 * np.abs(P[k, j] - mirror).sum() <= 1 / 200 + 1e-12


# ----------------------------------------------------------------------------- policy
@given(seed=seeds, n=st.integers(1, 6), p=st.integers(1, 5), scale=st.floats(0.1, 20))
def test_policy_unchanged_by_a_shift_common_to_all_actions(seed, n, p, scale):
    rng = np.random.default_rng(seed)
    F = rng.normal(size=(n, N_ACTIONS, p))
    theta = rng.normal(size=p)
    shift = scale * rng.normal(size=(n, 1, p))  # the same feature shift for every action
    mu = policy(F, theta)
    np.testing.assert_allclose(mu.sum(axis=-1), 1.0, atol=1e-12)
    np.testing.assert_allclose(policy(F + shift, theta), mu, rtol=1e-9, atol=1e-14)
    y = rng.integers(0, N_ACTIONS, n)
    np.testing.assert_allclose(ConditionalLogit(F + shift, y).probabilities(theta),
                               ConditionalLogit(F, y).probabilities(theta), rtol=1e-9, atol=1e-14)


# ----------------------------------------------------------------------------- visibility
trees_strategy = st.lists(
    st.tuples(st.floats(-6, 6), st.floats(-6, 6), st.floats(0.03, 0.5)), min_size=1, max_size=6)


def _forest(trees) -> pd.DataFrame:
    return pd.DataFrame(list(trees), columns=["x", "y", "r"], dtype=float)


@given(trees=trees_strategy, fog=st.floats(0.5, 10))
def test_coverage_lies_in_unit_interval(trees, fog):
    c = vis.visibility(_forest(trees), [0.0], [0.0], fog).circle
    assert c.shape == (1, vis.N_CIRCLE_BINS)
    assert (c >= 0).all() and (c <= 1 + 1e-12).all()


@given(trees=trees_strategy, fog=st.floats(0.5, 10))
def test_coverage_mirrors_for_a_mirrored_forest(trees, fog):
    f = _forest(trees)
    m = f.assign(y=-f["y"])  # mirrored about the x axis through the point
    a = vis.visibility(f, [0.0], [0.0], fog).circle[0]
    b = vis.visibility(m, [0.0], [0.0], fog).circle[0]
    # bin [5i, 5i + 5) degrees mirrors onto [-5i - 5, -5i), which is bin 71 - i
    np.testing.assert_allclose(a, b[::-1], atol=1e-9)


@given(trees=trees_strategy, fog=st.floats(0.5, 10), more=st.floats(0.0, 5))
def test_coverage_grows_with_the_fog_distance(trees, fog, more):
    f = _forest(trees)
    near = vis.visibility(f, [0.0], [0.0], fog).circle
    far = vis.visibility(f, [0.0], [0.0], fog + more).circle
    assert (far >= near - 1e-12).all()


# ----------------------------------------------------------------------------- datafit
@given(seed=seeds, n=st.integers(2, 12), p=st.integers(1, 4), spread=st.floats(0.1, 2))
def test_datafit_gradient_and_hessian_equal_finite_differences(seed, n, p, spread):
    rng = np.random.default_rng(seed)
    F = rng.normal(size=(n, N_ACTIONS, p))
    y = rng.integers(0, N_ACTIONS, n)
    w = rng.uniform(0.5, 2.0, n)
    df = ConditionalLogit(F, y, w)
    theta = spread * rng.normal(size=p)
    h = 1e-5
    eye = np.eye(p)
    fd_grad = np.array([(df.value(theta + h * e) - df.value(theta - h * e)) / (2 * h) for e in eye])
    fd_hess = np.array([(df.gradient(theta + h * e) - df.gradient(theta - h * e)) / (2 * h) for e in eye])
    np.testing.assert_allclose(df.gradient(theta), fd_grad, rtol=1e-6, atol=1e-8)
    np.testing.assert_allclose(df.hessian(theta), fd_hess, rtol=1e-6, atol=1e-8)


# ----------------------------------------------------------------------------- theta.json
@given(names=st.lists(st.sampled_from(FEATURE_NAMES), min_size=1, max_size=6, unique=True),
       values=st.lists(st.floats(-1e6, 1e6, allow_nan=False), min_size=6, max_size=6),
       lam=st.floats(0, 10), scales=st.lists(st.floats(1e-3, 1e3), min_size=6, max_size=6))
def test_theta_json_round_trips(names, values, lam, scales):
    std = {"rule": "test", "features": {n: {"shift": v / 7, "scale": s}
                                        for n, v, s in zip(names, values, scales)}}
    tf = ThetaFile(features=tuple(names), theta=tuple(values[: len(names)]), lam=lam,
                   standardization=std, solver="fast", certificates={"kkt": 0.0},
                   data={"dir": "data", "fingerprint": "f"})
    with tempfile.TemporaryDirectory() as d:
        back = load_theta(save_theta(tf, Path(d) / "theta.json"))
    assert back == tf
    np.testing.assert_array_equal(back.theta_array, np.asarray(values[: len(names)]))


# ----------------------------------------------------------------------------- standardization
@given(seed=seeds, n=st.integers(2, 20), loc=finite, scale=st.floats(0.01, 100))
def test_standardization_inverts(seed, n, loc, scale):
    rng = np.random.default_rng(seed)
    names = DEFAULT_FEATURES
    raw = loc + scale * rng.normal(size=(n, N_ACTIONS, len(names)))
    std = Standardization.fit(raw, names)
    z = std.apply(raw)
    np.testing.assert_allclose(std.invert(z), raw, rtol=1e-12, atol=1e-12 * (abs(loc) + scale))
    back = Standardization.from_dict(std.to_dict())
    assert back == std
