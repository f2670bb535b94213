"""Monte Carlo of the full MDP: agents flying mu_theta in a forest, their average reward.

The reduced chain of Eq. (11) (``mothfit.evaluate.chain``) approximates the MDP by averaging the
heading over 8 bins and the previous action over the data's frequencies, the same in every
cell. This module measures a policy in the MDP itself, the process Algorithm 1 optimizes and
a drone would fly. Each agent carries the MDP's own state x = (cell, heading bin w, previous
action u') and, at every step k,

1. draws its action u from mu(u | x; theta) of Eq. (2) (features from the state-space table,
   History |u - u'| and Energy(u));
2. draws (move d, next heading w') from the kernel P(d, w' | w, u) (``mothfit.mdp.kernel``);
3. moves to the neighbour cell in direction d (periodic boundary) and earns the reward of
   the cell it moved into, R(cell_{k+1}) (Eq. 3);
4. carries u as the next previous action.

Agents are independent: agent i starts from the empirical occupancy of the data (the
experimental forest) or uniformly over the cells (artificial forests), with a heading drawn
uniformly from the 72 bins and a previous action from the action frequencies; its first
``burn_in`` steps are discarded and its average reward over the next ``steps`` is one draw.
The estimate is the mean over agents and its 95 % interval ``1.96 s / sqrt(n_agents)`` with
s the standard deviation of the agents' averages: the agents are independent and
identically distributed, so this interval is valid whatever the correlation along one
trajectory (batch means of one long trajectory would need that correlation to die out
within a batch, which in a 600 x 600-cell torus takes far longer than in our budgets).

Randomness: agent i draws from its own xoshiro256** stream seeded, through splitmix64,
from ``SeedSequence(seed).generate_state`` and i alone, so the result is the same bit for bit
whatever the number of threads (``n_jobs``) or the order in which agents run.

Speed: the part of the score that depends on the state only (every feature but History) is
precomputed once per policy as ``E[c, w, u] = exp(s(c, w, u) - max_u s)`` (float32), and the
History term as ``G[u', u] = exp(H[u', u] - max_u H)``, so a step costs 19 products, a draw
and a short scan of the kernel's support (11 of the 288 outcomes on average, most probable
first, :func:`kernel_support`); where the History weights span more
than :data:`EXACT_SCORE_RANGE` nats the scores are exponentiated at every step instead.
The table E (2 GB in the experimental forest) is far larger than the caches, and each step
reads a row of it at a new place: a thread steps :data:`AGENT_BLOCK` agents in turn and
prefetches each one's next row (``mothfit.evaluate.prefetch``), so the reads overlap.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numba
import numpy as np

from ..core.errors import InputError
from ..core.memory import check_memory
from ..mdp.grid import N_ACTIONS, N_HEADINGS
from ..mdp.kernel import transition_kernel
from ..policy.compiled import PolicyFeatures, draw, heading_base, history_terms
from .prefetch import prefetch

__all__ = [
    "AGENT_BLOCK", "DEFAULT_AGENTS", "DEFAULT_STEPS", "DEFAULT_BURN_IN", "EXACT_SCORE_RANGE", "Z_95",
    "SimulationConfig", "Simulation", "parse_budget", "kernel_support", "simulate", "simulation_nbytes",
]

#: Default number of independent agents.
DEFAULT_AGENTS: int = 4096
#: Default steps per agent counted after the burn-in.
DEFAULT_STEPS: int = 100_000
#: Default steps per agent discarded first.
DEFAULT_BURN_IN: int = 10_000
#: History weight span (nats) beyond which the scores are exponentiated at every step.
EXACT_SCORE_RANGE: float = 60.0
#: Agents one thread steps in turn (their memory reads overlap; see :func:`_agents`).
AGENT_BLOCK: int = 32
#: Two-sided 95 % quantile of the normal distribution.
Z_95: float = 1.959963984540054


@dataclass(frozen=True)
class SimulationConfig:
    """Budget of a simulation.

    Attributes
    ----------
    agents : int
        Independent agents (the sample size of the interval).
    steps : int
        Steps per agent whose rewards are averaged.
    burn_in : int
        Steps per agent discarded before that.
    start : {"occupancy", "uniform"}
        Start cells: the data's empirical occupancy, or uniform over the grid.
    """

    agents: int = DEFAULT_AGENTS
    steps: int = DEFAULT_STEPS
    burn_in: int = DEFAULT_BURN_IN
    start: str = "occupancy"

    def __post_init__(self) -> None:
        for name in ("agents", "steps"):
            v = getattr(self, name)
            if not isinstance(v, (int, np.integer)) or v < 1:
                raise InputError(f"--simulate AGENTS:STEPS: {name.upper()} must be an int >= 1. Got {v!r} instead.")
        if not isinstance(self.burn_in, (int, np.integer)) or self.burn_in < 0:
            raise InputError(f"--burn-in must be an int >= 0. Got {self.burn_in!r} instead.")
        if self.start not in ("occupancy", "uniform"):
            raise InputError(f"the simulation's start must be 'occupancy' or 'uniform'. Got {self.start!r} instead.")

    @property
    def agent_steps(self) -> int:
        """Agent-steps simulated, burn-in included."""
        return int(self.agents) * (int(self.steps) + int(self.burn_in))


def parse_budget(text: str | None, burn_in: int = DEFAULT_BURN_IN, start: str = "occupancy") -> SimulationConfig:
    """``AGENTS:STEPS`` (e.g. ``2048:100000``) or None/empty for the default budget.

    A budget must give an interval: at least 2 agents (the 95 % interval is taken over the
    agents' means) and at least 1 step after the ``burn_in`` (an int >= 0, ``--burn-in``).

    Raises
    ------
    InputError
        One line naming ``--simulate`` or ``--burn-in`` and what they take.
    """
    if isinstance(burn_in, bool) or not isinstance(burn_in, (int, np.integer)) or burn_in < 0:
        raise InputError(f"--burn-in must be an int >= 0 (steps per agent discarded). Got {burn_in!r} instead.")
    if not text:
        return SimulationConfig(burn_in=burn_in, start=start)
    parts = str(text).split(":")
    try:
        if len(parts) != 2:
            raise ValueError
        agents, steps = int(parts[0]), int(parts[1])
    except ValueError:
        raise InputError(f"--simulate takes AGENTS:STEPS (e.g. 2048:100000). Got {text!r} instead.") from None
    if agents < 2 or steps < 1:
        raise InputError(f"--simulate AGENTS:STEPS needs AGENTS >= 2 (the 95 % interval is taken over agents) and "
                         f"STEPS >= 1 (the steps averaged after the --burn-in of {burn_in}). Got {text!r} instead.")
    return SimulationConfig(agents=agents, steps=steps, burn_in=burn_in, start=start)


@dataclass(frozen=True)
class Simulation:
    """The simulated average reward of one policy.

    Attributes
    ----------
    mean : float
        Mean over agents of each agent's average reward.
    ci95 : float
        Half-width of the 95 % interval of ``mean``.
    agent_means : ndarray of shape (agents,)
    config : SimulationConfig
    seed : int
    seconds : float
    """

    mean: float
    ci95: float
    agent_means: np.ndarray
    config: SimulationConfig
    seed: int
    seconds: float

    @property
    def standard_error(self) -> float:
        return self.ci95 / Z_95

    def to_dict(self) -> dict:
        """The ``simulated`` record of evaluation.json."""
        return {"mean": self.mean, "ci95": self.ci95, "agent_steps": self.config.agent_steps,
                "agents": int(self.config.agents), "steps": int(self.config.steps),
                "burn_in": int(self.config.burn_in), "start": self.config.start,
                "interval": "1.96 sd / sqrt(agents) over independent agents", "seed": int(self.seed),
                "seconds": self.seconds}


# ---------------------------------------------------------------------------------- streams
@numba.njit(cache=True, inline="always")
def _rotl(x, k):
    return (x << numba.uint64(k)) | (x >> numba.uint64(64 - k))


@numba.njit(cache=True, inline="always")
def _splitmix(x):
    x = x + numba.uint64(0x9E3779B97F4A7C15)
    z = x
    z = (z ^ (z >> numba.uint64(30))) * numba.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> numba.uint64(27))) * numba.uint64(0x94D049BB133111EB)
    return x, z ^ (z >> numba.uint64(31))


@numba.njit(cache=True, inline="always")
def _uniform(s):
    """Next double in [0, 1) of the xoshiro256** state ``s`` (4 uint64, updated in place)."""
    result = _rotl(s[1] * numba.uint64(5), 7) * numba.uint64(9)
    t = s[1] << numba.uint64(17)
    s[2] ^= s[0]
    s[3] ^= s[1]
    s[1] ^= s[2]
    s[0] ^= s[3]
    s[2] ^= t
    s[3] = _rotl(s[3], 45)
    return (result >> numba.uint64(11)) * (1.0 / 9007199254740992.0)


@numba.njit(cache=True, inline="always")
def _seed_stream(root, agent, s):
    x = root ^ (numba.uint64(agent) * numba.uint64(0xD1B54A32D192ED03))
    for i in range(4):
        x, s[i] = _splitmix(x)


# ---------------------------------------------------------------------------------- kernels
@numba.njit(cache=True, nogil=True, parallel=True)
def _state_scores(osd, of, hidx, kinds, thr, coef, energy, as_exp, out):
    """out[cx, cy, w, u]: the non-History part of the score (or its exp minus the row max)."""
    n_x, n_y, n_a = osd.shape[0], osd.shape[1], osd.shape[3]
    for c in numba.prange(n_x * n_y):
        cx = c // n_y
        cy = c - cx * n_y
        base = np.empty(n_a)
        E = np.empty(n_a)
        for w in range(N_HEADINGS):
            heading_base(osd, of, cx, cy, hidx[w], kinds, thr, coef, energy, base, E)
            for u in range(n_a):
                out[cx, cy, w, u] = E[u] if as_exp else base[u]


@numba.njit(cache=True, nogil=True, parallel=True)
def _agents(E, as_exp, G, H, sup_idx, sup_cdf, sup_n, R, start_cdf, prev_cdf, root, first, burn_in, steps, block, out):
    """Fly agents first, first + 1, ...; out[i] = the average reward of agent first + i.

    One prange iteration steps a block of ``block`` agents in turn, and each agent, once its
    next state is known, prefetches the score row and reward it will read at its next turn,
    so that the memory reads of one agent overlap the arithmetic of the others. Each agent
    draws from its own stream and adds its rewards in step order: the block changes no bit.
    """
    n_x, n_y, n_a = E.shape[0], E.shape[1], E.shape[3]
    n = out.shape[0]
    Ef = E.reshape(-1)
    Rf = R.reshape(-1)
    for blk in numba.prange((n + block - 1) // block):
        i0 = blk * block
        m = min(block, n - i0)
        st = np.empty((m, 4), dtype=np.uint64)
        state = np.empty((m, 4), dtype=np.int64)  # cell x, cell y, heading bin, previous action
        total = np.zeros(m)
        for b in range(m):
            s = st[b]
            _seed_stream(root, first + i0 + b, s)
            c = draw(start_cdf, _uniform(s))
            state[b, 0] = c // n_y
            state[b, 1] = c - state[b, 0] * n_y
            state[b, 2] = min(int(_uniform(s) * N_HEADINGS), N_HEADINGS - 1)
            state[b, 3] = draw(prev_cdf, _uniform(s))
        pr = np.empty(n_a)
        for k in range(burn_in + steps):
            for b in range(m):
                s = st[b]
                cx, cy, w, up = state[b, 0], state[b, 1], state[b, 2], state[b, 3]
                if k > burn_in:  # the reward of the cell moved into at step k - 1
                    total[b] += R[cx, cy]
                z = 0.0
                if as_exp:
                    for u in range(n_a):
                        pr[u] = E[cx, cy, w, u] * G[up, u]
                        z += pr[u]
                if not z > 1e-280:  # exact scores (large History span, or underflow)
                    mx = -np.inf
                    for u in range(n_a):
                        v = (np.log(E[cx, cy, w, u]) if as_exp else E[cx, cy, w, u]) + H[up, u]
                        pr[u] = v
                        if v > mx:
                            mx = v
                    z = 0.0
                    for u in range(n_a):
                        pr[u] = np.exp(pr[u] - mx)
                        z += pr[u]
                x = _uniform(s) * z
                u = n_a - 1
                acc = 0.0
                for v in range(n_a):
                    acc += pr[v]
                    if x < acc:
                        u = v
                        break
                x = _uniform(s)
                n_s = sup_n[w, u]
                idx = sup_idx[w, u, n_s - 1]
                for j in range(n_s - 1):  # support sorted by probability: a few comparisons
                    if x < sup_cdf[w, u, j]:
                        idx = sup_idx[w, u, j]
                        break
                d = idx // N_HEADINGS
                w = idx - d * N_HEADINGS
                if d == 0:
                    cx = cx + 1 if cx + 1 < n_x else 0
                elif d == 1:
                    cy = cy + 1 if cy + 1 < n_y else 0
                elif d == 2:
                    cx = cx - 1 if cx > 0 else n_x - 1
                else:
                    cy = cy - 1 if cy > 0 else n_y - 1
                row = ((cx * n_y + cy) * N_HEADINGS + w) * n_a
                prefetch(Ef, row)
                prefetch(Ef, row + n_a - 1)
                prefetch(Rf, cx * n_y + cy)
                state[b, 0], state[b, 1], state[b, 2], state[b, 3] = cx, cy, w, u
        for b in range(m):  # the reward of the cell moved into at the last step
            total[b] += R[state[b, 0], state[b, 1]]
            out[i0 + b] = total[b] / steps


# ---------------------------------------------------------------------------------- public
def kernel_support(kernel: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The kernel's support per (heading, action), most probable first, and its cumulative sum.

    Returns ``idx`` (72, 19, m) int64 of flat outcomes ``d * 72 + w'``, ``cdf`` (72, 19, m)
    and ``n`` (72, 19), the support sizes (m the largest; at most 33 of the 288 outcomes).
    """
    flat = np.asarray(kernel, dtype=float).reshape(N_HEADINGS, N_ACTIONS, 4 * N_HEADINGS)
    n = (flat > 0).sum(axis=2)
    m = int(n.max())
    order = np.argsort(-flat, axis=2, kind="stable")[:, :, :m]
    p = np.take_along_axis(flat, order, axis=2)
    cdf = np.cumsum(p, axis=2)
    cdf /= cdf[:, :, -1:]
    return np.ascontiguousarray(order.astype(np.int64)), np.ascontiguousarray(cdf), n.astype(np.int64)


def simulation_nbytes(grid, n_agents: int) -> int:
    """Bytes :func:`simulate` allocates: the state scores (n_x, n_y, 72, 19) float32 and one
    float64 per agent."""
    return int(grid.n_x) * int(grid.n_y) * N_HEADINGS * N_ACTIONS * 4 + 8 * int(n_agents)


def _history_span(pf: PolicyFeatures, coef: np.ndarray) -> float:
    H, _ = history_terms(pf, coef)
    return float((H.max(axis=1) - H.min(axis=1)).max())


def simulate(pf: PolicyFeatures, theta, reward: np.ndarray, weights, config: SimulationConfig = SimulationConfig(),
             occupancy: np.ndarray | None = None, seed: int = 0, n_jobs: int | None = None,
             kernel: np.ndarray | None = None, max_memory: int | str | None = None,
             first_agent: int = 0) -> Simulation:
    """Average reward of mu_theta in the full MDP by independent agents.

    Parameters
    ----------
    pf : PolicyFeatures
        Features over all 72 heading bins.
    theta : array_like of shape (p,)
    reward : ndarray of shape (n_x, n_y)
        R of the cell moved into.
    weights : array_like of shape (19,)
        Distribution of the agents' first previous action (the action frequencies).
    config : SimulationConfig
    occupancy : ndarray of shape (n_cells,), optional
        Start distribution over cells (``c = cell_x * n_y + cell_y``) when
        ``config.start == "occupancy"``.
    seed : int
        Root seed; agent i's stream depends on (seed, i) alone.
    first_agent : int
        Index of the first agent: agents ``first_agent, ..., first_agent + config.agents - 1``
        are flown, so that a sweep can split one simulation into chunks of agents whose
        ``agent_means`` concatenate to those of the whole, bit for bit.
    n_jobs : int, optional
        Threads (numba); None keeps numba's setting. The result does not depend on it.
    max_memory : int or str, optional
        Limit on the precomputed scores (:func:`simulation_nbytes`), default the memory available.

    Returns
    -------
    Simulation
    """
    g = pf.grid
    if not isinstance(first_agent, (int, np.integer)) or first_agent < 0:
        raise InputError(f"first_agent must be an int >= 0. Got {first_agent!r} instead.")
    if (pf.heading_index < 0).any():
        raise InputError("the simulation needs a feature table over all 72 heading bins")
    R = np.ascontiguousarray(reward, dtype=np.float64)
    if R.shape != g.shape:
        raise InputError(f"reward map shape {R.shape} differs from the grid {g.shape}")
    w = np.asarray(weights, dtype=float).ravel()
    if w.size != N_ACTIONS or (w < 0).any() or not np.isclose(w.sum(), 1.0):
        raise InputError("weights must be 19 non-negative numbers summing to one")
    if config.start == "occupancy":
        if occupancy is None:
            raise InputError("start 'occupancy' needs the occupancy over cells (or start='uniform')")
        occ = np.asarray(occupancy, dtype=float).ravel()
        if occ.size != g.n_cells or (occ < 0).any() or not occ.sum() > 0:
            raise InputError(f"occupancy must hold {g.n_cells} non-negative numbers, not all zero")
    else:
        occ = np.ones(g.n_cells)
    check_memory(simulation_nbytes(g, config.agents), f"the simulation's state scores ({g.n_x} x {g.n_y} cells, "
                 f"72 headings)", "simulate a smaller forest", max_memory)
    coef = pf.coef(theta)
    H, G = history_terms(pf, coef)
    as_exp = _history_span(pf, coef) <= EXACT_SCORE_RANGE
    sup_idx, sup_cdf, sup_n = kernel_support(transition_kernel() if kernel is None else kernel)
    start_cdf = np.cumsum(occ) / occ.sum()
    prev_cdf = np.cumsum(w) / w.sum()
    root = np.random.SeedSequence(int(seed)).generate_state(1, np.uint64)[0]
    threads = numba.get_num_threads()
    if n_jobs is not None:
        numba.set_num_threads(max(1, min(int(n_jobs), numba.config.NUMBA_NUM_THREADS)))
    try:
        t0 = time.perf_counter()
        E = np.empty((g.n_x, g.n_y, N_HEADINGS, N_ACTIONS), dtype=np.float32)
        _state_scores(pf.osd, pf.of, pf.heading_index, pf.kinds, pf.thresholds, coef, pf.energy, as_exp, E)
        out = np.empty(int(config.agents))
        _agents(E, as_exp, G, H, sup_idx, sup_cdf, sup_n, R, start_cdf, prev_cdf, root, int(first_agent),
                int(config.burn_in), int(config.steps), AGENT_BLOCK, out)
        seconds = time.perf_counter() - t0
    finally:
        numba.set_num_threads(threads)
    n = out.size
    sd = float(out.std(ddof=1)) if n > 1 else float("nan")
    return Simulation(float(out.mean()), Z_95 * sd / np.sqrt(n), out, config, int(seed), seconds)
