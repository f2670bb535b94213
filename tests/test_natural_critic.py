"""The natural critic of Algorithm 1 (``variant="natural"``) estimates the natural gradient.

What defines a natural actor-critic is the direction of its critic: with the actor frozen at
theta, r = -A^{-1} b tends to F^{-1} grad J, the gradient of the average reward preconditioned
by the Fisher information F of the policy, not to grad J itself.  The test computes both
exactly, in numpy written here from the definitions, on the chain the runs sample:

* the MDP's full chain over x = (cell, heading bin of 72, previous action u'), periodic
  boundary: from x the agent draws u ~ mu(. | x; theta) (Eq. 2), then (d, h') from the kernel
  P[h, u, d, h'], and moves to (cell + d, h', u); the reward g_k is R of the cell moved into
  (``mothfit.refine.actor_critic_kernels.run_natural``; ``mothfit.evaluate.mdp_chain``).  Not the
  reduced chain of Eq. (11), whose J and gradient differ;
* J = sum_x pi(x) R(cell of x), pi the stationary distribution of that chain (from
  :func:`mothfit.evaluate.mdp_chain.full_chain_average_reward`, checked stationary for the chain
  built here);
* F = E_{x ~ pi, u ~ mu(. | x)}[psi psi'], psi = grad_theta log mu (Eq. 8, standardized scale);
* grad J = E_{x ~ pi, u ~ mu}[psi(x, u) Q(x, u)] (the policy gradient theorem, average reward),
  Q(x, u) = E[g - J + V(x') | x, u], V the solution of the Poisson equation (I - T) V = r - J
  with pi V = 0 (GMRES).  During its writing the gradient agreed with central differences of
  ``full_chain_average_reward`` (h = 1e-4) to 2e-9 relative in every component.

What the critic converges to, exactly: psi_{k+1} has mean 0 given x_{k+1} and the past, so
E[z_{k+1} psi_{k+1}'] = 0 and A -> -E[z_{k+1} psi_k'] = -F; b -> E[psi_k sum_j rho^j (g_{k+j} -
J)], the gradient of J with the trace's discount rho = 0.9 (cosine 0.9999 with grad J here).
So r -> F^{-1} b, whose cosine with F^{-1} grad J is 0.999 in this setting.  A vanilla critic
(r = b, or r = -b, no A^{-1}) points along grad J instead.
"""

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from forest_cases import AWAY, STD, varied_forest
from threadpoolctl import threadpool_limits

from mothfit.evaluate.mdp_chain import full_chain_average_reward
from mothfit.features import DEFAULT_FEATURES, state_space_table
from mothfit.mdp.grid import N_ACTIONS, N_HEADINGS
from mothfit.mdp.kernel import MOVE_DX, MOVE_DY, transition_kernel
from mothfit.policy.compiled import PolicyFeatures
from mothfit.refine.actor_critic import ActorCriticConfig, run_many
from mothfit.world.reward import RewardConfig, reward_map


@pytest.fixture(scope="module")
def world():
    grid, forest, base = varied_forest(5, 3)
    pf = PolicyFeatures.compile(state_space_table(forest, grid), DEFAULT_FEATURES, STD)
    return pf, reward_map(base, grid, RewardConfig(periodic=True))


def full_chain_natural_gradient(pf, theta, R):
    """J, the Fisher information F and grad J of the MDP's full chain under mu_theta.

    States x = (c, h, u') at index ``(c * 72 + h) * 19 + u'`` (the order of
    ``mothfit.evaluate.mdp_chain``), cell c = cx * n_y + cy.

    Returns
    -------
    J : float
    F : ndarray of shape (p, p)
    g : ndarray of shape (p,)
    """
    n_x, n_y = R.shape
    C, H, U = n_x * n_y, N_HEADINGS, N_ACTIONS
    n = C * H * U
    cell, h, up = np.unravel_index(np.arange(n), (C, H, U))
    phi = pf.raw(cell // n_y, cell % n_y, h, up) / pf.scale  # (n, 19, p): phi(x, u), standardized scale
    s = phi @ np.asarray(theta, dtype=float)
    mu = np.exp(s - s.max(axis=1, keepdims=True))
    mu /= mu.sum(axis=1, keepdims=True)  # mu(u | x), Eq. (2)
    psi = phi - np.einsum("xu,xuf->xf", mu, phi)[:, None, :]  # Eq. (8)
    # the move after u in (c, h): M[(c, h, u), (c + d, h', u)] = P[h, u, d, h'] (the next state's u' is u)
    P = transition_kernel()
    c = np.arange(C)
    nbr = ((c // n_y)[:, None] + MOVE_DX) % n_x * n_y + ((c % n_y)[:, None] + MOVE_DY) % n_y
    kh, ku, kd, kh2 = np.nonzero(P)
    rows = (c[:, None] * H + kh) * U + ku
    cols = (nbr[:, kd] * H + kh2) * U + ku
    M = sp.csr_matrix((np.broadcast_to(P[kh, ku, kd, kh2], rows.shape).ravel(), (rows.ravel(), cols.ravel())),
                      shape=(n, n))

    def after(v):
        """E[v(x') | x, u] for every (x, u), shape (n, 19): M v, the same for every u' of x."""
        return np.broadcast_to((M @ v).reshape(C * H, 1, U), (C * H, U, U)).reshape(n, U)

    J, pi, _ = full_chain_average_reward(pf, theta, R)
    pi = pi.ravel()
    # pi is stationary for the chain written here: sum_{x, u} pi(x) mu(u | x) M[(c, h, u), x'] = pi(x')
    q = (pi[:, None] * mu).reshape(C * H, U, U).sum(axis=1).ravel()
    assert np.abs(M.T @ q - pi).sum() < 1e-12
    r_x = np.repeat(R.ravel(), H * U)  # R of the cell of x
    g_xu = after(r_x)  # E[g | x, u]
    w = pi[:, None] * mu  # the stationary weight of (x, u)
    X = (np.sqrt(w)[:, :, None] * psi).reshape(-1, pf.p)
    F = X.T @ X
    # Poisson: (I - T) V = E[g | x] - J with pi V = 0, (T V)(x) = sum_u mu(u | x) E[V(x') | x, u]
    rhs = (mu * g_xu).sum(axis=1) - J
    op = sla.LinearOperator((n, n), matvec=lambda v: v - (mu * after(v)).sum(axis=1) + pi @ v, dtype=float)
    with threadpool_limits(limits=1, user_api="blas"):  # threaded inner products spin on a busy machine
        V, info = sla.gmres(op, rhs, rtol=1e-12, atol=0.0, restart=200, maxiter=50)
    assert info == 0 and np.abs(op @ V - rhs).max() < 1e-10
    Q = g_xu - J + after(V)
    g = np.einsum("xu,xuf,xu->f", w, psi, Q)
    return J, F, g


def _cos(a, b):
    return float(a @ b / (np.linalg.norm(a) * np.linalg.norm(b)))


def test_natural_critic_tends_to_the_natural_gradient_of_the_full_chain(world):
    """Actor frozen (c = eta_1 = 0) at theta = AWAY (steering away from the tree by optic flow)
    in ``varied_forest(5, 3)``: 8 runs of 50000 steps, a_0 the exact J.

    The setting discriminates: there cos(grad J, F^{-1} grad J) = 0.45 (0.82 at the moth
    policy, too close to tell the two apart), so a critic along grad J fails every assertion.
    Measured over 80 runs (root seeds 0-9): cos(r, F^{-1} grad J) 0.984 (sd 0.024, least
    0.87; mean of 8 runs 0.969-0.993 across the seeds), cos(r, grad J) 0.46 (sd 0.05, largest
    0.57), so every run is closer to F^{-1} grad J by at least 0.3; ||A + F|| / ||F|| at most
    0.015.  Thresholds: the mean 0.95 is 4 standard errors (0.0085) below the mean; 0.05 for A
    is 3 times the largest error seen.  The vanilla critic r = b: cos(r, F^{-1} grad J) 0.45,
    cos(r, grad J) 0.997.
    """
    pf, R = world
    J, F, g = full_chain_natural_gradient(pf, AWAY, R)
    ng = np.linalg.solve(F, g)
    assert _cos(g, ng) < 0.5  # F^{-1} grad J and grad J are far apart in direction
    cfg = ActorCriticConfig(steps=50_000, c=0.0, eta_first=0.0)
    runs = run_many(pf, AWAY, R, J, 8, cfg, seed=0, n_jobs=2)
    assert all(np.array_equal(r.theta, AWAY) for r in runs)
    to_natural = np.array([_cos(r.critic, ng) for r in runs])
    to_plain = np.array([_cos(r.critic, g) for r in runs])
    assert to_natural.mean() > 0.95, to_natural
    assert (to_natural > to_plain).all(), (to_natural, to_plain)
    # the critic's A estimates minus the Fisher information of the policy
    err = [np.linalg.norm(r.A + F) / np.linalg.norm(F) for r in runs]
    assert max(err) < 0.05, err
