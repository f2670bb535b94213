"""The LSTD actor-critic of paper Algorithm 1 (constants of ``reference-conventions.md`` s. 8).

The MDP state is x = (cell, heading bin, previous action u'); its features phi(x, u) for
every action come from the state-space table (OSD, OF) and the action terms (History,
Energy), standardized as in the fit (:class:`mothfit.policy.compiled.PolicyFeatures`).
With the compatible features psi(x, u) = phi(x, u) - sum_v mu(v | x) phi(x, v) (Eq. 8),
iteration k = 1, 2, ... of one run is:

1. move: (d, w') ~ P[w_k, u_k, :, :] of the kernel, periodic boundary, u'_{k+1} = u_k;
   the reward g_k = R(cell moved into);
2. draw u_{k+1} ~ mu(. | x_{k+1}; theta_k) and form psi_{k+1} = psi_{theta_k}(x_{k+1}, u_{k+1});
3. critic and actor (zeta_k = 1 / (k + 1); eta_k = c / (k ln k), eta_1 = 1;
   Gamma(r) = min(1, D / ||r||)), in one of two timings, ``ActorCriticConfig.variant``:

   * ``"natural"`` (default)::

         z_{k+1} = rho z_k + psi_k
         b_{k+1} = b_k + zeta_k [(g_k - a_k) z_{k+1} - b_k]
         A_{k+1} = A_k + zeta_k [z_{k+1} (psi_{k+1} - psi_k)' - A_k]
         a_{k+1} = a_k + zeta_k (g_k - a_k)
         r_{k+1} = -A_{k+1}^{-1} b_{k+1}
         theta  += eta_k Gamma(r_{k+1}) ||psi_{k+1}||^2 r_{k+1}

     The trace holds psi_k when it enters b and A, so E[A] tends to -G (G the Fisher
     information of the policy) and r to the natural gradient G^{-1} grad J: a natural
     actor-critic that climbs.
   * ``"published"``: the published code's step-4 script (section 8), every update from the
     values held before the step: b and A with the old trace z_k (without psi_k), r from the
     old A and b, the actor with the old r, ``theta -= eta_k Gamma(r_k) ||psi_{k+1}||^2 r_k``,
     and the estimate from a_0 = 0 by default.  Its actor steps at k = 1, 2, 3 are exactly
     zero, and E[A_k] = I / (k + 1): the critic has no expected direction, and a run is a
     random search (the published protocols select among many runs, ``mothfit.refine.protocols``).

   The actor direction rule is a separate option of either variant (``actor``):
   ``"code"`` (default) steps along r times ||psi_{k+1}||^2, ``"paper"`` along
   (psi_{k+1}' r) psi_{k+1} (the paper's text), with the variant's sign.

Counting k from 1 keeps A_0 = I in the average with weight 1/(k+1) (with k from 0,
zeta_0 = 1 would erase it and leave A_1 of rank one).  If A is numerically singular at a
step, the actor step that would use its r is not made (counted in ``RunResult.n_singular``).

The step loops are numba functions (``mothfit.refine.actor_critic_kernels``, ``cache=True``,
``nogil=True``): no Python per step, and since they release the GIL, runs go in parallel on
threads that share the (4 GB) feature table instead of copying it into worker processes.
All randomness is drawn up front (:func:`run_draws`) from
``numpy.random.Generator(PCG64(SeedSequence))``, so a seed reproduces a run bit for bit,
whatever the number of workers, and both variants use the same uniforms.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from functools import partial

import numpy as np
from joblib import effective_n_jobs

from ..core.errors import InputError
from ..core.memory import check_memory
from ..mdp.grid import N_ACTIONS, N_HEADINGS
from ..mdp.kernel import MOVE_DX, MOVE_DY, transition_kernel
from ..policy.compiled import PolicyFeatures
from .actor_critic_kernels import run_natural, run_published

__all__ = [
    "RHO", "C_ACTOR", "ETA_FIRST", "D_BOUND", "STEPS_EXPERIMENTAL", "STEPS_ARTIFICIAL",
    "START_PREV_ACTION", "ACTOR_RULES", "VARIANTS", "A0_RULES", "A0_DEFAULT", "ActorCriticConfig", "RunResult",
    "run_actor_critic", "run_many", "run_seed_sequence", "run_draws", "run_nbytes", "ACRun", "run_key", "ac_run",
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
#: Actor direction rules: the published code's (default) and the paper's text.
ACTOR_RULES: tuple[str, ...] = ("code", "paper")
#: Timings of the critic and actor (module docstring): ours (default) and the published code's.
VARIANTS: tuple[str, ...] = ("natural", "published")
#: How the average-reward estimate starts: at 0, or at the start policy's damped or exact
#: Eq. (11) value (which the caller passes as ``a0``).
A0_RULES: tuple[str, ...] = ("zero", "damped", "exact")
#: The estimate's start of each variant unless set: the published step-4 script's a_0 = 0; the
#: natural variant as before (the callers pass the exact value).
A0_DEFAULT: dict = {"natural": "exact", "published": "zero"}


@dataclass(frozen=True)
class ActorCriticConfig:
    """Constants of Algorithm 1 (section 8).

    Attributes
    ----------
    steps : int
        Iterations per run (1e5 in the experimental forest, 5000 in artificial forests).
    rho : float
        Trace discount rho in [0, 1).
    c : float
        Actor step constant c of eta_k = c / (k ln k) (0 with ``eta_first = 0`` freezes the actor).
    eta_first : float
        eta_1 (k ln k = 0 at k = 1).
    D : float
        Bound D of Gamma(r).
    actor : {"code", "paper"}
        Actor direction rule (module docstring).
    start_prev_action : int
        Previous action of the random start state.
    record_every : int
        Keep the average-reward estimate a_k every this many steps (for the figure).
    variant : {"natural", "published"}
        Timing of the critic and actor (module docstring): ``"natural"`` (default) climbs;
        ``"published"`` is the published code's step-4 script.
    a0 : {"zero", "damped", "exact"} or None
        How the estimate starts: ``"zero"`` at 0, whatever ``a0`` value the caller passes;
        ``"damped"`` / ``"exact"`` at the caller's ``a0`` value, which must then be the start
        policy's damped / exact Eq. (11) reward (the label records which one it is; the run
        cannot check it).  None (default): ``"zero"`` for the published variant, ``"exact"``
        for the natural one (what ``mothfit.refine`` and ``mothfit.forests`` pass).
    """

    steps: int = STEPS_EXPERIMENTAL
    rho: float = RHO
    c: float = C_ACTOR
    eta_first: float = ETA_FIRST
    D: float = D_BOUND
    actor: str = "code"
    start_prev_action: int = START_PREV_ACTION
    record_every: int = 100
    variant: str = "natural"
    a0: str | None = None

    def __post_init__(self) -> None:
        if not (isinstance(self.steps, (int, np.integer)) and self.steps >= 1):
            raise InputError(f"--steps must be an int >= 1. Got {self.steps!r} instead.")
        if not 0.0 <= self.rho < 1.0:
            raise InputError(f"the actor-critic's rho must be a float in [0, 1). Got {self.rho!r} instead.")
        for name in ("c", "eta_first", "D"):
            v = getattr(self, name)
            if not (np.isfinite(v) and v >= 0):
                raise InputError(f"the actor-critic's {name} must be a float >= 0. Got {v!r} instead.")
        if self.actor not in ACTOR_RULES:
            raise InputError(f"--actor must be one of {list(ACTOR_RULES)}. Got {self.actor!r} instead.")
        if self.variant not in VARIANTS:
            raise InputError(f"--variant must be one of {list(VARIANTS)}. Got {self.variant!r} instead.")
        if self.a0 is None:
            object.__setattr__(self, "a0", A0_DEFAULT[self.variant])
        if self.a0 not in A0_RULES:
            raise InputError(f"--a0 must be one of {list(A0_RULES)} (default the variant's). Got {self.a0!r} instead.")
        if not 0 <= self.start_prev_action < N_ACTIONS:
            raise InputError(f"the actor-critic's start_prev_action must be an action in 0..{N_ACTIONS - 1}. "
                             f"Got {self.start_prev_action!r} instead.")
        if self.record_every < 1:
            raise InputError(f"the actor-critic's record_every must be an int >= 1. Got {self.record_every!r} instead.")

    @property
    def sign(self) -> float:
        """+1 if the actor steps along the critic's r (natural), -1 against it (published)."""
        return 1.0 if self.variant == "natural" else -1.0

    def start_estimate(self, a0: float) -> float:
        """The estimate a run starts from, given the caller's ``a0`` (0 for ``a0="zero"``)."""
        return 0.0 if self.a0 == "zero" else float(a0)

    def to_dict(self) -> dict:
        return {k: getattr(self, k) for k in ("steps", "rho", "c", "eta_first", "D", "actor",
                                                "start_prev_action", "record_every", "variant", "a0")}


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
        Steps whose A could not be inverted (no actor update with that r).
    critic : ndarray of shape (p,)
        The critic's last r = -A^{-1} b (the r the next actor step would use).
    A, b : ndarray
        The critic's final A (p, p) and b (p,).
    variant : str
        The variant that made the run (``ActorCriticConfig.variant``).
    a0 : float
        The estimate the run started from.
    record_steps : ndarray of int, or None
        The steps after which r, theta and a were recorded (``record_at``).
    record_critic, record_theta : ndarray of shape (n, p), or None
        r and theta after each of those steps.
    record_estimate : ndarray of shape (n,), or None
        a after each of those steps.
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
    variant: str = "natural"
    a0: float = float("nan")
    record_steps: np.ndarray = field(repr=False, default=None)
    record_critic: np.ndarray = field(repr=False, default=None)
    record_theta: np.ndarray = field(repr=False, default=None)
    record_estimate: np.ndarray = field(repr=False, default=None)

    @property
    def direction(self) -> np.ndarray:
        """The direction of the actor's step (rule ``"code"``): r for the natural variant, -r
        for the published one (``theta -= ... r``)."""
        return self.critic if self.variant == "natural" else -self.critic

    @property
    def record_direction(self) -> np.ndarray | None:
        """:attr:`direction` after each recorded step."""
        if self.record_critic is None:
            return None
        return self.record_critic if self.variant == "natural" else -self.record_critic


def _move_cdf(kernel: np.ndarray) -> np.ndarray:
    """Cumulative kernel over (d, w') per (w, u): shape (72, 19, 4 * 72), last entry 1."""
    flat = kernel.reshape(N_HEADINGS, N_ACTIONS, 4 * N_HEADINGS)
    cdf = np.cumsum(flat, axis=2)
    cdf /= cdf[:, :, -1:]
    return np.ascontiguousarray(cdf)


def run_seed_sequence(seed: int, run: int) -> np.random.SeedSequence:
    """The seed of run ``run``: child ``run`` of ``SeedSequence(seed).spawn``."""
    return np.random.SeedSequence(int(seed), spawn_key=(int(run),))


def run_draws(shape: tuple[int, int], steps: int, seed: int, run: int) -> tuple[int, int, int, np.ndarray]:
    """Every random draw of a run: start cell (cx, cy), start heading h and the uniforms.

    From ``Generator(PCG64(run_seed_sequence(seed, run)))``, in this order: ``cx`` in
    0..n_x-1, ``cy`` in 0..n_y-1, ``h`` in 0..71, then ``2 steps + 1`` uniforms: uniform 0
    draws the first action, uniforms 2k - 1 and 2k the move and the next action of step k
    (each by inversion of the cumulative probabilities).  A run of fewer steps uses a prefix.
    """
    rng = np.random.Generator(np.random.PCG64(run_seed_sequence(seed, run)))
    cx = int(rng.integers(shape[0]))
    cy = int(rng.integers(shape[1]))
    h = int(rng.integers(N_HEADINGS))
    return cx, cy, h, rng.random(2 * steps + 1)


def run_nbytes(config: ActorCriticConfig, p: int, n_runs: int = 1, n_workers: int = 1,
               n_record: int = 0) -> int:
    """Bytes of the per-run buffers: ``2 steps + 1`` uniforms and the trace of each run in
    progress (``n_workers`` at a time), the trace, theta, critic, A and b of each finished one
    (and its ``n_record`` recorded r, theta and a)."""
    kept = (config.steps // config.record_every + 3 * p + p * p + n_record * (2 * p + 2)) * 8
    return int(min(n_workers, n_runs) * (2 * config.steps + 1) * 8 + n_runs * kept)


def _check_run_memory(config: ActorCriticConfig, p: int, n_runs: int, n_workers: int, max_memory,
                      n_record: int = 0) -> None:
    check_memory(run_nbytes(config, int(p), int(n_runs), int(n_workers), int(n_record)),
                 f"the actor-critic buffers ({n_runs} runs of {config.steps} steps, a_k recorded "
                 f"every {config.record_every})", "fewer --runs, fewer --steps or a larger record interval",
                 max_memory)


def _record_steps(record_at, steps: int) -> np.ndarray:
    k = np.unique(np.asarray([] if record_at is None else record_at, dtype=np.int64).ravel())
    if k.size and (k[0] < 1 or k[-1] > steps):
        raise InputError(f"record_at: steps must be in 1..{steps} (the run's steps)")
    return k


def run_actor_critic(pf: PolicyFeatures, theta0, reward: np.ndarray, a0: float,
                     config: ActorCriticConfig = ActorCriticConfig(), seed: int = 0, run: int = 0,
                     kernel: np.ndarray | None = None, _cdf: np.ndarray | None = None,
                     max_memory: int | str | None = None, _checked: bool = False,
                     record_at=None) -> RunResult:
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
        The start policy's damped or exact expected average reward, as ``config.a0`` says;
        ignored if ``config.a0 == "zero"`` (the estimate then starts at 0).
    config : ActorCriticConfig
        Its ``variant`` chooses the algorithm (module docstring).
    seed, run : int
        The run draws from ``Generator(PCG64(SeedSequence(seed, spawn_key=(run,))))``
        (:func:`run_draws`): its start cell and heading, then two uniforms per step.
    max_memory : int or str, optional
        Limit on the run's buffers (:func:`run_nbytes`; bytes or a size like ``"4GB"``),
        default the memory available; checked before they are allocated.
    record_at : array_like of int, optional
        Steps (1..steps) after which to record r, theta and a (``RunResult.record_*``).
    """
    if (pf.heading_index < 0).any():
        raise InputError("the actor-critic needs a feature table over all 72 heading bins")
    R = np.ascontiguousarray(reward, dtype=float)
    if R.shape != pf.grid.shape:
        raise InputError(f"reward map shape {R.shape} differs from the grid {pf.grid.shape}")
    theta0 = np.asarray(theta0, dtype=float).ravel()
    pf.coef(theta0)  # checks the length
    rec_k = _record_steps(record_at, config.steps)
    if not _checked:
        _check_run_memory(config, theta0.size, 1, 1, max_memory, rec_k.size)
    cdf = _move_cdf(transition_kernel() if kernel is None else kernel) if _cdf is None else _cdf
    cx, cy, h, uniforms = run_draws(pf.grid.shape, config.steps, seed, run)
    trace = np.full(config.steps // config.record_every, np.nan)
    p = theta0.size
    rec_r, rec_theta, rec_a = np.empty((rec_k.size, p)), np.empty((rec_k.size, p)), np.empty(rec_k.size)
    start = config.start_estimate(a0)
    loop = run_natural if config.variant == "natural" else run_published
    t0 = time.perf_counter()
    theta, a, n_sing, r_fin, A_fin, b_fin = loop(pf.osd, pf.of, pf.heading_index, pf.kinds, pf.thresholds, pf.scale,
                            pf.energy, R, cdf, MOVE_DX, MOVE_DY, theta0, start, cx, cy, h,
                            config.start_prev_action, uniforms, config.steps, config.rho,
                            config.c, config.eta_first, config.D, config.actor == "code",
                            config.record_every, trace, rec_k, rec_r, rec_theta, rec_a)
    recorded = (rec_k, rec_r, rec_theta, rec_a) if record_at is not None else (None,) * 4
    return RunResult(int(run), int(seed), theta, float(a), trace, time.perf_counter() - t0,
                     int(n_sing), r_fin, A_fin, b_fin, config.variant, start, *recorded)


@dataclass(frozen=True)
class ACRun:
    """A unit of :func:`run_many`: the run ``run``, seeded by ``SeedSequence(seed, spawn_key=(run,))``."""

    run: int


def run_key(unit: ACRun) -> tuple[int]:
    """The ``spawn_key`` of a run's seed, ``(run,)``: child ``run`` of ``SeedSequence(seed).spawn``."""
    return (int(unit.run),)


def ac_run(unit: ACRun, seed: np.random.SeedSequence, *, theta0, a0, config, record_at=None, recipe=None,
           world=None) -> dict:
    """One run as a sweep unit (:func:`run_many`): the fields of its :class:`RunResult`, plain.

    ``world`` is ``(pf, reward, cdf)`` when the run goes in the caller's process; elsewhere
    ``recipe`` builds ``(pf, reward)`` there (:func:`mothfit.sweep.worker_build`, once per process).
    """
    if world is None:
        from ..sweep import worker_build

        pf, reward = worker_build(recipe)
        world = (pf, reward, _move_cdf(transition_kernel()))
    pf, reward, cdf = world
    r = run_actor_critic(pf, np.asarray(theta0, float), reward, a0, ActorCriticConfig(**config), int(seed.entropy),
                         int(seed.spawn_key[0]), _cdf=cdf, _checked=True, record_at=record_at)
    out = {k: getattr(r, k) for k in ("theta", "estimate", "trace", "seconds", "n_singular", "critic", "A", "b", "a0")}
    if record_at is not None:
        out.update({k: getattr(r, k) for k in ("record_steps", "record_critic", "record_theta", "record_estimate")})
    return out


def _run_result(row: dict, seed: int, config: ActorCriticConfig, p: int, recorded: bool) -> RunResult:
    arr = lambda k, shape=(-1,): np.asarray(row[k], dtype=float).reshape(shape)  # noqa: E731
    rec = ((np.asarray(row["record_steps"], dtype=np.int64), arr("record_critic", (-1, p)),
            arr("record_theta", (-1, p)), arr("record_estimate")) if recorded else (None,) * 4)
    return RunResult(int(row["run"]), int(seed), arr("theta"), float(row["estimate"]), arr("trace"),
                     float(row["seconds"]), int(row["n_singular"]), arr("critic"), arr("A", (p, p)), arr("b"),
                     config.variant, float(row["a0"]), *rec)


def run_many(pf: PolicyFeatures, theta0, reward: np.ndarray, a0: float, n_runs: int,
             config: ActorCriticConfig = ActorCriticConfig(), seed: int = 0, n_jobs: int = -1,
             kernel: np.ndarray | None = None, progress_desc: str | None = None,
             max_memory: int | str | None = None, record_at=None, *, backend: str = "threads",
             scheduler=None, recipe: dict | None = None, store=None, resume: bool = False) -> list[RunResult]:
    """``n_runs`` independent runs (seeds ``SeedSequence(seed).spawn(n_runs)``), a sweep of :class:`ACRun`.

    The runs go through :func:`mothfit.sweep.run_sweep` (seed of run ``i``:
    ``SeedSequence(seed, spawn_key=(i,))``); results are in run order and depend neither on
    ``n_jobs`` nor on ``backend``. The runs' buffers (:func:`run_nbytes`) are checked against
    ``max_memory`` (default the memory available) before the first run starts. ``a0`` and
    ``record_at`` as in :func:`run_actor_critic`.

    Parameters
    ----------
    backend : {"threads", "serial", "loky", "dask"}
        ``threads`` (default): this process's threads share ``pf`` (the numba steps release
        the GIL). ``loky`` (more than one worker) and ``dask`` run in other processes, which
        build ``pf`` and ``reward`` from ``recipe`` (``{"builder": "module:function", "args":
        {...}}`` returning ``(pf, reward)``, e.g. :func:`mothfit.refine.ac_refine.runs_world`'s).
    scheduler, store, resume
        Of :func:`mothfit.sweep.run_sweep` (``store``: a folder for the finished runs; a
        store needs ``recipe``, which names the runs' world in its manifest).
    """
    from ..sweep import run_sweep
    from ..sweep.backends import resolve_n_jobs

    if n_runs < 1:
        raise InputError(f"--runs must be an int >= 1. Got {n_runs!r} instead.")
    n_rec = _record_steps(record_at, config.steps).size
    _check_run_memory(config, np.asarray(theta0).size, n_runs, effective_n_jobs(n_jobs), max_memory, n_rec)
    here = backend in ("threads", "serial") or (backend == "loky" and resolve_n_jobs(n_jobs, n_runs) == 1)
    if not here and (recipe is None or kernel is not None):
        raise InputError(f"--backend {backend} runs in other processes, which build the runs' table "
                         "from a recipe: pass recipe= (and the default kernel)")
    if store is not None and recipe is None:
        raise InputError("a store of actor-critic runs needs recipe= (it names the runs' world in the store's "
                         "manifest)")
    theta0 = np.asarray(theta0, dtype=float).ravel()
    fn = ac_run
    if here:
        cdf = _move_cdf(transition_kernel() if kernel is None else kernel)
        # compile (or load from cache) once before the threads start
        run_actor_critic(pf, theta0, reward, a0, ActorCriticConfig(steps=1, variant=config.variant),
                         seed, 0, _cdf=cdf, _checked=True)
        fn = partial(ac_run, world=(pf, np.ascontiguousarray(reward, dtype=float), cdf))
    rec = None if record_at is None else [int(k) for k in _record_steps(record_at, config.steps)]
    params = {"theta0": theta0, "a0": float(a0), "config": config.to_dict(), "record_at": rec, "recipe": recipe}
    table = run_sweep(fn, [ACRun(i) for i in range(int(n_runs))], seed=seed, params=params,
                      name="actor-critic runs", backend=backend, n_jobs=n_jobs, scheduler=scheduler, store=store,
                      resume=resume, progress=bool(progress_desc), seed_key=run_key)
    return [_run_result(row, seed, config, theta0.size, rec is not None) for row in table.to_dict("records")]
