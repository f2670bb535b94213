"""The transition kernel P(move, next heading | heading, action) (conventions section 4)."""

import math

import numpy as np
import pytest

from mothfit.mdp.grid import KERNEL_ACTION_EDGES, N_ACTIONS, N_HEADINGS
from mothfit.mdp.kernel import KernelConfig, move_probabilities, step_agents, transition_kernel

E, N, W, S = range(4)


@pytest.fixture(scope="module")
def P():
    return transition_kernel()


def _oracle_slice(k: int, j: int) -> np.ndarray:
    """The kernel of one (heading bin, action), written straight from section 4 with scalars."""
    out = np.zeros((4, N_HEADINGS))
    lo, hi = KERNEL_ACTION_EDGES[j], KERNEL_ACTION_EDGES[j + 1]
    for i in range(200):
        w = math.radians(5 * k - 2.5 + 0.025 * i)
        for c in range(100):
            u = lo + (hi - lo) * c / 99
            w_new = w + 57 * u * (5 / 60)
            a = (w + 57 * u * (5 / 60) / 2) % (2 * math.pi)
            quadrant = int(a // (math.pi / 2))
            ref = a - quadrant * math.pi / 2
            if quadrant % 2:
                ref = math.pi / 2 - ref
            if ref >= math.atan(1.0):
                p_h = math.tan(math.pi / 2 - ref) / 2
            else:
                p_h = 1 - math.tan(ref) / 2
            horiz = E if quadrant in (0, 3) else W
            vert = N if quadrant in (0, 1) else S
            k_new = int(math.floor((math.degrees(w_new) + 2.5) % 360 / 5)) % 72
            out[horiz, k_new] += p_h
            out[vert, k_new] += 1 - p_h
    return out / out.sum()


def test_shape_and_rows_sum_to_one(P):
    assert P.shape == (N_HEADINGS, N_ACTIONS, 4, N_HEADINGS)
    assert P.min() >= 0
    np.testing.assert_allclose(P.sum(axis=(2, 3)), 1.0, atol=1e-12)
    assert not P.flags.writeable


@pytest.mark.parametrize("k,j", [(0, 9), (3, 2), (17, 16), (20, 5), (40, 18), (57, 0), (71, 12)])
def test_matches_scalar_oracle(P, k, j):
    np.testing.assert_allclose(P[k, j], _oracle_slice(k, j), atol=1e-12)


def test_straight_ahead_moves_east(P):
    moves = P[0, 9].sum(axis=1)
    assert moves[E] == pytest.approx(0.989, abs=5e-4)
    assert moves[N] == pytest.approx(0.005, abs=1e-3) and moves[S] == pytest.approx(0.005, abs=1e-3)
    assert moves[W] == 0.0
    # and it keeps (mostly) its heading
    assert P[0, 9].sum(axis=0)[0] > 0.97


def test_turn_direction(P):
    """Positive control turns left (heading angle grows), negative control right."""
    nxt = P[0].sum(axis=1)  # (19, 72) next-heading distribution per action
    signed = ((np.arange(72) + 36) % 72) - 36  # bin offsets in (-36, 36]
    mean_shift = nxt @ signed
    assert np.all(np.diff(mean_shift) > 0)
    assert mean_shift[9] == pytest.approx(0.0, abs=0.01)


def test_mirror_symmetry_up_to_subsampling(P):
    """Mirroring about the x-axis maps heading k -> -k, action j -> 18 - j and N <-> S.

    The 200 heading samples of a bin include its lower edge and exclude its upper one, so the
    mirrored sample set differs from the original in exactly one of 200 headings: the total
    variation distance between a slice and its mirror image is at most 1/200.
    """
    k = np.arange(N_HEADINGS)
    mirror = P[(-k) % 72][:, ::-1][:, :, [E, S, W, N]][:, :, :, (-k) % 72]
    tv = 0.5 * np.abs(P - mirror).sum(axis=(2, 3))
    assert tv.max() <= 1 / 200 + 1e-12
    assert tv.max() > 0  # the asymmetry is real, not zero: the bound is the statement


def test_move_probabilities_quadrants():
    a = np.deg2rad(np.array([0.0, 45.0, 90.0, 135.0, 180.0, 225.0, 270.0, 315.0, 30.0]))
    p = move_probabilities(a)
    np.testing.assert_allclose(p.sum(axis=1), 1.0)
    np.testing.assert_allclose(p[0], [1, 0, 0, 0], atol=1e-15)
    np.testing.assert_allclose(p[1], [0.5, 0.5, 0, 0])
    np.testing.assert_allclose(p[2], [0, 1, 0, 0], atol=1e-15)
    np.testing.assert_allclose(p[3], [0, 0.5, 0.5, 0])
    np.testing.assert_allclose(p[5], [0, 0, 0.5, 0.5])
    np.testing.assert_allclose(p[7], [0.5, 0, 0, 0.5])
    np.testing.assert_allclose(p[8], [1 - math.tan(math.radians(30)) / 2, math.tan(math.radians(30)) / 2, 0, 0])


def test_aspect_ratio_option():
    p = move_probabilities(np.array([math.atan(2.0)]), aspect=2.0)[0]
    np.testing.assert_allclose(p, [0.5, 0.5, 0, 0])
    with pytest.raises(ValueError, match="aspect"):
        KernelConfig(aspect=-1.0)


def test_step_agents_follows_kernel_and_wraps(P):
    rng = np.random.default_rng(0)
    n = 60_000
    k = np.full(n, 7)
    j = np.full(n, 3)
    x, y, k2 = step_agents(np.zeros(n, int), np.zeros(n, int), k, j, (5, 4), rng)
    assert set(np.unique(x)) <= {0, 1, 4} and set(np.unique(y)) <= {0, 1, 3}
    d = np.select([x == 1, y == 1, x == 4, y == 3], [E, N, W, S])
    counts = np.zeros((4, 72))
    np.add.at(counts, (d, k2), 1)
    expected = P[7, 3] * n
    mask = expected > 50
    z = (counts[mask] - expected[mask]) / np.sqrt(expected[mask])
    assert np.abs(z).max() < 5
    assert counts[~mask].sum() <= expected[~mask].sum() * 3 + 50
