"""The LSTD actor-critic of paper Algorithm 1 (constants of ``reference-conventions.md`` s. 8).

The MDP state is x = (cell, heading bin, previous action u'); its features phi(x, u) for
every action come from the state-space table (OSD, OF) and the action terms (History,
Energy), standardized as in the fit (:class:`mothfit.policy_features.PolicyFeatures`).
With the compatible features psi(x, u) = phi(x, u) - sum_v mu(v | x) phi(x, v) (Eq. 8),
iteration k = 1, 2, ... of one run is:

1. move: (d, w') ~ P[w_k, u_k, :, :] of the kernel, periodic boundary, u'_{k+1} = u_k;
   the reward g_k = R(cell moved into);
2. draw u_{k+1} ~ mu(. | x_{k+1}; theta_k) and form psi_{k+1} = psi_{theta_k}(x_{k+1}, u_{k+1});
3. critic (zeta_k = 1 / (k + 1))::

       z_{k+1} = rho z_k + psi_k
       b_{k+1} = b_k + zeta_k [(g_k - a_k) z_{k+1} - b_k]
       A_{k+1} = A_k + zeta_k [z_{k+1} (psi_{k+1} - psi_k)' - A_k]
       a_{k+1} = a_k + zeta_k (g_k - a_k)
       r_{k+1} = -A_{k+1}^{-1} b_{k+1}

   (the critic runs on psi, not phi, and takes the minus sign of the code: A accumulates
   z (psi_{k+1} - psi_k)', the negative of LSTD's usual z (psi_k - psi_{k+1})'; section 8);
4. actor (eta_k = c / (k ln k), eta_1 = 1; Gamma(r) = min(1, D / ||r||)):

   * ``actor="code"`` (default, behind Table 1): theta += eta_k Gamma(r) ||psi_{k+1}||^2 r,
     a step along r itself (the natural-gradient direction for compatible features);
   * ``actor="paper"``: theta += eta_k Gamma(r) (psi_{k+1}' r) psi_{k+1}.

The trace z_{k+1} includes the current psi_k (standard LSTD(lambda)); the paper's text writes
z_k in the b and A updates, which would lag the trace by one step.  Counting k from 1 keeps
A_0 = I in the average with weight 1/(k+1) (with k from 0, zeta_0 = 1 would erase it and
leave A_1 of rank one).  If A is numerically singular at a step, that step makes no actor
update (counted in ``RunResult.n_singular``).

The inner loop is one numba function (``cache=True``, ``nogil=True``): no Python per step,
and since it releases the GIL, runs go in parallel on threads that share the (4 GB)
feature table instead of copying it into worker processes.  All randomness is drawn up
front from ``numpy.random.Generator(PCG64(SeedSequence))``, so a seed reproduces a run bit
for bit, whatever the number of workers.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field

import numba
import numpy as np
from joblib import Parallel, delayed, effective_n_jobs

from ._io import InputError, check_memory
from .grid import N_ACTIONS, N_HEADINGS
from .kernel import MOVE_DX, MOVE_DY, transition_kernel
from .policy_features import PolicyFeatures, _raw_feature

__all__ = [
    "RHO", "C_ACTOR", "ETA_FIRST", "D_BOUND", "STEPS_EXPERIMENTAL", "STEPS_ARTIFICIAL",
    "START_PREV_ACTION", "ACTOR_RULES", "ActorCriticConfig", "RunResult", "run_actor_critic",
    "run_many", "run_seed_sequence", "run_nbytes",
]

#: rho, the discount of the eligibility trace z (Algorithm 1).
RHO: float = 0.9
#: c of the actor step eta_k = c / (k ln k).
C_ACTOR: float = 100.0
#: eta_k for k <= 1, where k ln k is not positive (the code's 1).
ETA_FIRST: float = 1.0
#: D, the bound of Gamma(r) = min(1, D / ||r||).
D_BOUND: float = 10.0
#: Steps per run in the experimental forest.
STEPS_EXPERIMENTAL: int = 100_000
#: Steps per run in artificial forests.
STEPS_ARTIFICIAL: int = 5_000
#: Previous action of the start state: the code's action 1 (0-based 0).
START_PREV_ACTION: int = 0
#: Actor updates: the published code's (default) and the paper's.
ACTOR_RULES: tuple[str, ...] = ("code", "paper")


@dataclass(frozen=True)
class ActorCriticConfig:
    """Constants of Algorithm 1 (section 8).

    Attributes
    ----------
    steps : int
        Iterations per run (1e5 in the experimental forest, 5000 in artificial forests).
    rho : float
        Trace discount rho in (0, 1).
    c : float
        Actor step constant c of eta_k = c / (k ln k).
    eta_first : float
        eta_1 (k ln k = 0 at k = 1).
    D : float
        Bound D of Gamma(r).
    actor : {"code", "paper"}
        Actor update rule (module docstring).
    start_prev_action : int
        Previous action of the random start state.
    record_every : int
        Keep the average-reward estimate a_k every this many steps (for the figure).
    """

    steps: int = STEPS_EXPERIMENTAL
    rho: float = RHO
    c: float = C_ACTOR
    eta_first: float = ETA_FIRST
    D: float = D_BOUND
    actor: str = "code"
    start_prev_action: int = START_PREV_ACTION
    record_every: int = 100

    def __post_init__(self) -> None:
        if not (isinstance(self.steps, (int, np.integer)) and self.steps >= 1):
            raise InputError(f"The 'steps' parameter of ActorCriticConfig must be an int >= 1. Got {self.steps!r} instead.")
        if not 0.0 <= self.rho < 1.0:
            raise InputError(f"The 'rho' parameter of ActorCriticConfig must be in [0, 1). Got {self.rho!r} instead.")
        for name in ("c", "eta_first", "D"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"The '{name}' parameter of ActorCriticConfig must be a float >= 0. Got {v!r} instead.")
        if self.actor not in ACTOR_RULES:
            raise InputError(f"The 'actor' parameter of ActorCriticConfig must be one of {list(ACTOR_RULES)}. Got {self.actor!r} instead.")
        if not 0 <= self.start_prev_action < N_ACTIONS:
            raise InputError(f"The 'start_prev_action' parameter must be in 0..{N_ACTIONS - 1}. Got {self.start_prev_action!r} instead.")
        if self.record_every < 1:
            raise InputError("The 'record_every' parameter of ActorCriticConfig must be >= 1.")

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("steps", "rho", "c", "eta_first", "D", "actor",
                                                "start_prev_action", "record_every")}


@dataclass(frozen=True)
class RunResult:
    """One run of Algorithm 1.

    Attributes
    ----------
    run : int
        Index of the run; its seed is ``SeedSequence(seed, spawn_key=(run,))``.
    seed : int
        The root seed.
    theta : ndarray of shape (p,)
        Final theta.
    estimate : float
        Final average-reward estimate a_K.
    trace : ndarray
        a_k every ``record_every`` steps.
    seconds : float
    n_singular : int
        Steps whose A could not be inverted (no actor update).
    critic : ndarray of shape (p,)
        The last critic solution r = -A^{-1} b (the direction of the code's actor step).
    A, b : ndarray
        The critic's final A (p, p) and b (p,).
    """

    run: int
    seed: int
    theta: np.ndarray = field(repr=False)
    estimate: float
    trace: np.ndarray = field(repr=False)
    seconds: float
    n_singular: int
    critic: np.ndarray = field(repr=False, default=None)
    A: np.ndarray = field(repr=False, default=None)
    b: np.ndarray = field(repr=False, default=None)


def _move_cdf(kernel: np.ndarray) -> np.ndarray:
    """Cumulative kernel over (d, w') per (w, u): shape (72, 19, 4 * 72), last entry 1."""
    flat = kernel.reshape(N_HEADINGS, N_ACTIONS, 4 * N_HEADINGS)
    cdf = np.cumsum(flat, axis=2)
    cdf /= cdf[:, :, -1:]
    return np.ascontiguousarray(cdf)


@numba.njit(cache=True, nogil=True)
def _features_policy(osd, of, cx, cy, h, up, kinds, thr, scale, energy, coef, F, mu):
    """Standardized-scale raw features F (19, p) / scale and mu (19,) at one state."""
    n_a = F.shape[0]
    p = F.shape[1]
    m = -np.inf
    for u in range(n_a):
        s = 0.0
        for f in range(p):
            v = _raw_feature(kinds[f], thr[f], osd[cx, cy, h, u], of[cx, cy, h, u], u, up, energy)
            F[u, f] = v / scale[f]
            s += coef[f] * v
        mu[u] = s
        if s > m:
            m = s
    z = 0.0
    for u in range(n_a):
        mu[u] = np.exp(mu[u] - m)
        z += mu[u]
    for u in range(n_a):
        mu[u] /= z


@numba.njit(cache=True, nogil=True)
def _draw(cdf, x):
    """Index i with cdf[i-1] <= x < cdf[i] (binary search; clamped)."""
    lo = 0
    hi = cdf.shape[0] - 1
    while lo < hi:
        mid = (lo + hi) // 2
        if cdf[mid] > x:
            hi = mid
        else:
            lo = mid + 1
    return lo


@numba.njit(cache=True, nogil=True)
def _solve(A, b, out):
    """out = A^{-1} b by Gaussian elimination with partial pivoting; False if singular."""
    p = b.shape[0]
    M = A.copy()
    y = b.copy()
    for col in range(p):
        piv = col
        best = abs(M[col, col])
        for r in range(col + 1, p):
            if abs(M[r, col]) > best:
                best = abs(M[r, col])
                piv = r
        if not best > 1e-300:
            return False
        if piv != col:
            for j in range(p):
                t = M[col, j]
                M[col, j] = M[piv, j]
                M[piv, j] = t
            t = y[col]
            y[col] = y[piv]
            y[piv] = t
        for r in range(col + 1, p):
            fct = M[r, col] / M[col, col]
            if fct != 0.0:
                for j in range(col, p):
                    M[r, j] -= fct * M[col, j]
                y[r] -= fct * y[col]
    for r in range(p - 1, -1, -1):
        s = y[r]
        for j in range(r + 1, p):
            s -= M[r, j] * out[j]
        out[r] = s / M[r, r]
    for r in range(p):
        if not np.isfinite(out[r]):
            return False
    return True


@numba.njit(cache=True, nogil=True)
def _run(osd, of, hidx, kinds, thr, scale, energy, R, cdf, dx, dy, theta0, a0,
         cx, cy, h, up, uniforms, steps, rho, c, eta_first, D, actor_code, record_every, trace):
    n_x, n_y = R.shape
    n_a = osd.shape[3]
    p = theta0.shape[0]
    theta = theta0.copy()
    coef = theta / scale
    F = np.empty((n_a, p))
    mu = np.empty(n_a)
    cmu = np.empty(n_a)
    psi = np.empty(p)
    psi_n = np.empty(p)
    z = np.zeros(p)
    b = np.zeros(p)
    A = np.eye(p)
    r = np.zeros(p)
    a = a0
    n_singular = 0
    # the first action and its psi
    _features_policy(osd, of, cx, cy, hidx[h], up, kinds, thr, scale, energy, coef, F, mu)
    acc = 0.0
    for u in range(n_a):
        acc += mu[u]
        cmu[u] = acc
    u_k = _draw(cmu, uniforms[0] * acc)
    for f in range(p):
        s = 0.0
        for v in range(n_a):
            s += mu[v] * F[v, f]
        psi[f] = F[u_k, f] - s
    for k in range(1, steps + 1):
        # 1. move with the kernel
        idx = _draw(cdf[h, u_k], uniforms[2 * k - 1])
        d = idx // cdf.shape[0]
        h = idx - d * cdf.shape[0]
        cx = (cx + dx[d]) % n_x
        cy = (cy + dy[d]) % n_y
        up = u_k
        g = R[cx, cy]
        # 2. next action under the current theta
        _features_policy(osd, of, cx, cy, hidx[h], up, kinds, thr, scale, energy, coef, F, mu)
        acc = 0.0
        for u in range(n_a):
            acc += mu[u]
            cmu[u] = acc
        u_n = _draw(cmu, uniforms[2 * k] * acc)
        for f in range(p):
            s = 0.0
            for v in range(n_a):
                s += mu[v] * F[v, f]
            psi_n[f] = F[u_n, f] - s
        # 3. critic
        zeta = 1.0 / (k + 1.0)
        delta = g - a
        for f in range(p):
            z[f] = rho * z[f] + psi[f]
        for f in range(p):
            b[f] += zeta * (delta * z[f] - b[f])
            for j in range(p):
                A[f, j] += zeta * (z[f] * (psi_n[j] - psi[j]) - A[f, j])
        a += zeta * delta
        if _solve(A, b, r):
            nr = 0.0
            for f in range(p):
                r[f] = -r[f]
                nr += r[f] * r[f]
            nr = np.sqrt(nr)
            gam = 1.0 if nr <= D else D / nr
            eta = eta_first if k <= 1 else c / (k * np.log(k))
            if actor_code:
                q = 0.0
                for f in range(p):
                    q += psi_n[f] * psi_n[f]
                for f in range(p):
                    theta[f] += eta * gam * q * r[f]
            else:
                q = 0.0
                for f in range(p):
                    q += psi_n[f] * r[f]
                for f in range(p):
                    theta[f] += eta * gam * q * psi_n[f]
            for f in range(p):
                coef[f] = theta[f] / scale[f]
        else:
            n_singular += 1
        for f in range(p):
            psi[f] = psi_n[f]
        u_k = u_n
        if k % record_every == 0:
            trace[k // record_every - 1] = a
    return theta, a, n_singular, r, A, b


def run_seed_sequence(seed: int, run: int) -> np.random.SeedSequence:
    """The seed of run ``run``: child ``run`` of ``SeedSequence(seed).spawn``."""
    return np.random.SeedSequence(int(seed), spawn_key=(int(run),))


def run_nbytes(config: ActorCriticConfig, p: int, n_runs: int = 1, n_workers: int = 1) -> int:
    """Bytes of the per-run buffers: ``2 steps + 1`` uniforms and the trace of each run in
    progress (``n_workers`` at a time), the trace, theta, critic, A and b of each finished one."""
    kept = (config.steps // config.record_every + 3 * p + p * p) * 8
    return int(min(n_workers, n_runs) * (2 * config.steps + 1) * 8 + n_runs * kept)


def _check_run_memory(config: ActorCriticConfig, p: int, n_runs: int, n_workers: int, max_memory) -> None:
    check_memory(run_nbytes(config, int(p), int(n_runs), int(n_workers)),
                 f"the actor-critic buffers ({n_runs} runs of {config.steps} steps, a_k recorded "
                 f"every {config.record_every})", "fewer --runs, fewer --steps or a larger record interval",
                 max_memory)


def run_actor_critic(pf: PolicyFeatures, theta0, reward: np.ndarray, a0: float,
                     config: ActorCriticConfig = ActorCriticConfig(), seed: int = 0, run: int = 0,
                     kernel: np.ndarray | None = None, _cdf: np.ndarray | None = None,
                     max_memory: int | str | None = None, _checked: bool = False) -> RunResult:
    """One run of Algorithm 1 from theta0.

    Parameters
    ----------
    pf : PolicyFeatures
        Features over all 72 heading bins (the table of the forest the agent flies in).
    theta0 : array_like of shape (p,)
        Start, the moth policy.
    reward : ndarray of shape (n_x, n_y)
        One-step reward map.
    a0 : float
        Initial average-reward estimate: the start policy's expected average reward.
    config : ActorCriticConfig
    seed, run : int
        The run draws from ``Generator(PCG64(SeedSequence(seed, spawn_key=(run,))))``: its
        start cell and heading, then two uniforms per step.
    max_memory : int or str, optional
        Limit on the run's buffers (:func:`run_nbytes`; bytes or a size like ``"4GB"``),
        default the memory available; checked before they are allocated.
    """
    if (pf.heading_index < 0).any():
        raise InputError("the actor-critic needs a feature table over all 72 heading bins")
    R = np.ascontiguousarray(reward, dtype=float)
    if R.shape != pf.grid.shape:
        raise InputError(f"reward map shape {R.shape} differs from the grid {pf.grid.shape}")
    theta0 = np.asarray(theta0, dtype=float).ravel()
    pf.coef(theta0)  # checks the length
    if not _checked:
        _check_run_memory(config, theta0.size, 1, 1, max_memory)
    cdf = _move_cdf(transition_kernel() if kernel is None else kernel) if _cdf is None else _cdf
    rng = np.random.Generator(np.random.PCG64(run_seed_sequence(seed, run)))
    cx = int(rng.integers(pf.grid.n_x))
    cy = int(rng.integers(pf.grid.n_y))
    h = int(rng.integers(N_HEADINGS))
    uniforms = rng.random(2 * config.steps + 1)
    trace = np.full(config.steps // config.record_every, np.nan)
    t0 = time.perf_counter()
    theta, a, n_sing, r_fin, A_fin, b_fin = _run(pf.osd, pf.of, pf.heading_index, pf.kinds, pf.thresholds, pf.scale,
                            pf.energy, R, cdf, MOVE_DX, MOVE_DY, theta0, float(a0), cx, cy, h,
                            config.start_prev_action, uniforms, config.steps, config.rho,
                            config.c, config.eta_first, config.D, config.actor == "code",
                            config.record_every, trace)
    return RunResult(int(run), int(seed), theta, float(a), trace, time.perf_counter() - t0,
                     int(n_sing), r_fin, A_fin, b_fin)


def run_many(pf: PolicyFeatures, theta0, reward: np.ndarray, a0: float, n_runs: int,
             config: ActorCriticConfig = ActorCriticConfig(), seed: int = 0, n_jobs: int = -1,
             kernel: np.ndarray | None = None, progress_desc: str | None = None,
             max_memory: int | str | None = None) -> list[RunResult]:
    """``n_runs`` independent runs (seeds ``SeedSequence(seed).spawn(n_runs)``) on threads.

    Results are in run order and do not depend on ``n_jobs``.  The runs' buffers
    (:func:`run_nbytes`) are checked against ``max_memory`` (default the memory available)
    before the first run starts.
    """
    if n_runs < 1:
        raise InputError(f"The 'runs' parameter must be an int >= 1. Got {n_runs!r} instead.")
    _check_run_memory(config, np.asarray(theta0).size, n_runs, effective_n_jobs(n_jobs), max_memory)
    cdf = _move_cdf(transition_kernel() if kernel is None else kernel)
    # compile (or load from cache) once before the threads start
    run_actor_critic(pf, theta0, reward, a0, ActorCriticConfig(steps=1), seed, 0, _cdf=cdf,
                     _checked=True)
    jobs = (delayed(run_actor_critic)(pf, theta0, reward, a0, config, seed, i, _cdf=cdf,
                                      _checked=True)
            for i in range(n_runs))
    par = Parallel(n_jobs=n_jobs, prefer="threads", return_as="generator")
    out = []
    if progress_desc:
        from ._io import progress
        for res in progress(par(jobs), total=n_runs, desc=progress_desc):
            out.append(res)
    else:
        out = list(par(jobs))
    return out
