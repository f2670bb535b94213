"""Refine the moth policy by the exact optimizer instead of the actor-critic (``--method exact``).

The library of ``python -m mothfit.refine --method exact`` (command line in
:mod:`mothfit.cli.refine`).  Beside Algorithm 1, which climbs J from noisy samples, this climbs
the exact Eq. (11) average reward J(theta) = R . pi(theta) with its exact gradient
(``mothfit.evaluate.gradient``) by L-BFGS-B, inside the conditioning fence
(:func:`mothfit.refine.optimize.optimize_exact`):

1. in the experimental forest's :class:`~mothfit.world.World` (the weights and occupancy of
   Eq. (11), the reward map of Eqs. 9-10), the state-space table at fog 6.6 over the 8
   evaluation headings only (``mothfit.world.builder.eval_headings``: all the reduced chain
   reads, 9x smaller than the 72 of the actor-critic's table);
2. the moth policy assessed (exact value and gradient in one pass, damped iteration:
   :func:`mothfit.evaluate.evaluation.assess`);
3. L-BFGS-B from K starts: the moth theta, then K - 1 perturbations of it
   (:func:`mothfit.refine.optimize.perturbed_starts`, seeded) or the best K - 1 runs of an earlier
   actor-critic refinement (:func:`ac_run_starts`, from its runs.csv);
4. the best end point assessed again, and kept only if its exact J is at least the moth
   policy's (the rule of :func:`mothfit.refine.ac_refine.refine_policy`); else the moth theta is kept.

It returns an :class:`ExactRefinement`; :meth:`ExactRefinement.runs_frame` is runs.csv.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace
from typing import Callable, Sequence

import numpy as np
import pandas as pd

from ..core.errors import InputError
from ..evaluate.evaluation import PolicyAssessment, assess
from ..evaluate.gradient import average_reward_gradient
from ..world.builder import World
from ..world.reward import RewardConfig
from .newton import certificate_floor
from .optimize import ExactOptimum, OptimizeConfig, StartResult, describe_rejections, optimize_exact, perturbed_starts

__all__ = ["ExactRefinement", "ac_run_starts", "refine_exact", "join_trace"]


def join_trace(values) -> str:
    """A trace as one csv cell: the values ``;``-joined at full precision."""
    return ";".join(repr(float(v)) for v in np.asarray(values, dtype=float).ravel())


def ac_run_starts(runs: pd.DataFrame, features: Sequence[str], k: int, src: str = "runs.csv"
                  ) -> list[tuple[str, np.ndarray]]:
    """The best ``k`` runs of an actor-critic refinement's runs.csv, as (label, theta) starts.

    Runs are ranked by their ``exact`` reward (the top runs the refinement evaluated), then
    the others by their final ``estimate``; diverged runs (column ``diverged``, or a
    non-finite theta or estimate) are skipped.

    Raises
    ------
    InputError
        A column ``theta_<name>`` of ``features`` (or ``run`` / ``estimate``) is missing, or
        fewer than ``k`` usable runs.
    """
    cols = [f"theta_{n}" for n in features]
    missing = [c for c in ["run", "estimate", *cols] if c not in runs.columns]
    if missing:
        raise InputError(f"{src}: no column {missing[0]!r}; is it the runs.csv of a --method ac "
                         f"refinement of a theta with features {list(features)}?")
    th = runs[cols].to_numpy(dtype=float)
    est = runs["estimate"].to_numpy(dtype=float)
    exact = runs["exact"].to_numpy(dtype=float) if "exact" in runs.columns else np.full(len(runs), np.nan)
    ok = np.isfinite(th).all(axis=1) & np.isfinite(est)
    if "diverged" in runs.columns:
        ok &= ~runs["diverged"].astype(bool).to_numpy()
    idx = [i for i in range(len(runs)) if ok[i]]
    idx.sort(key=lambda i: (0 if np.isfinite(exact[i]) else 1, -exact[i] if np.isfinite(exact[i]) else 0.0,
                            -est[i]))
    if len(idx) < k:
        raise InputError(f"{src}: {len(idx)} usable runs (finite, not diverged), fewer than the "
                         f"{k} extra starts asked for")
    return [(f"ac run {int(runs['run'].iloc[i])}", th[i].copy()) for i in idx[:k]]


@dataclass(frozen=True)
class ExactRefinement:
    """The result of :func:`refine_exact`.

    Attributes
    ----------
    features : tuple of str
    theta0 : ndarray of shape (p,)
        The moth policy (the first start).
    moth, refined : PolicyAssessment
        Exact value and gradient and damped value (Eqs. 3 and 11) of the moth policy and of
        the best end point.
    optimum : ExactOptimum
        Every start's end point, traces and certificate (``optimum.best`` the highest J).
    origins : tuple of str
        Where each start came from: ``"moth"``, ``"perturbed k"`` or ``"ac run N"``.
    reward : ndarray of shape (n_x, n_y)
    reward_config : RewardConfig
    seed : int
        Seed of the perturbed starts.
    n_samples, table_nbytes : int
    seconds : dict
        Wall-clock seconds of the table (``"table"``), of the optimization (``"optimize"``)
        and of the certificate floors (``"certificate_floor"``).
    kept : {"refined", "moth"}
    floors : tuple of float
        Each start's certificate floor: how finely the arithmetic resolves its certificate at
        its end point (:func:`mothfit.refine.newton.certificate_floor`).
    """

    features: tuple
    theta0: np.ndarray = field(repr=False)
    moth: PolicyAssessment = field(repr=False)
    refined: PolicyAssessment = field(repr=False)
    optimum: ExactOptimum = field(repr=False)
    origins: tuple
    reward: np.ndarray = field(repr=False)
    reward_config: RewardConfig
    seed: int
    n_samples: int
    table_nbytes: int
    seconds: dict
    kept: str = "refined"
    floors: tuple = ()

    @property
    def config(self) -> OptimizeConfig:
        return self.optimum.config

    @property
    def best(self) -> StartResult:
        return self.optimum.best

    @property
    def theta(self) -> np.ndarray:
        """The theta kept: the best end point's, or the moth theta if it is worse."""
        return self.best.theta if self.kept == "refined" else self.theta0

    def runs_frame(self) -> pd.DataFrame:
        """One row per start (runs.csv): start, origin, n_iter (of them n_newton projected
        Newton or held-fence steps), n_restarts (L-BFGS-B's fresh starts), n_eval, seconds, converged, message, J0, J, pg_norm (the certificate: KKT residual), n_rejected, n_untrusted,
        condition, multiplier and mu (evaluations rejected, those of them for an untrusted
        stationary solve rather than the fence, the end point's conditioning, the fence's
        multiplier and the complementarity gap: ``mothfit.refine.optimize``), certificate_floor (the
        rounding of pg_norm at the end point, :func:`mothfit.refine.newton.certificate_floor`),
        theta0_<name> (the start), theta_<name> (the end point),
        best, trace_J, trace_pg and trace_seconds (J, the certificate and the seconds
        since the start, at the start and after every iteration, ``;``-joined)."""
        s = self.optimum.starts
        rows = pd.DataFrame({"start": [r.start for r in s], "origin": list(self.origins),
                             "n_iter": [r.n_iter for r in s], "n_newton": [r.n_newton for r in s],
                             "n_restarts": [r.n_restarts for r in s],
                             "n_eval": [r.n_eval for r in s],
                             "seconds": [r.seconds for r in s], "converged": [r.converged for r in s],
                             "message": [r.message for r in s], "J0": [r.value0 for r in s],
                             "J": [r.value for r in s], "pg_norm": [r.pg_norm for r in s],
                             "n_rejected": [r.n_rejected for r in s],
                             "n_untrusted": [r.n_untrusted for r in s], "condition": [r.condition for r in s],
                             "multiplier": [r.multiplier for r in s], "mu": [r.mu for r in s],
                             "certificate_floor": list(self.floors) if self.floors else np.nan})
        for j, n in enumerate(self.features):
            rows[f"theta0_{n}"] = [float(r.theta0[j]) for r in s]
        for j, n in enumerate(self.features):
            rows[f"theta_{n}"] = [float(r.theta[j]) for r in s]
        rows["best"] = rows["start"] == self.best.start
        rows["trace_J"] = [join_trace(r.trace_value) for r in s]
        rows["trace_pg"] = [join_trace(r.trace_pg) for r in s]
        rows["trace_seconds"] = [join_trace(r.trace_seconds) for r in s]
        return rows


def refine_exact(world: World, features: Sequence[str], theta0, standardization, starts: int = 1,
                 ac_starts: Sequence[tuple[str, np.ndarray]] | None = None,
                 config: OptimizeConfig = OptimizeConfig(), seed: int = 0, max_memory: int | str | None = None,
                 log: Callable[[str], None] | None = None) -> ExactRefinement:
    """Maximize the exact Eq. (11) reward from ``theta0`` (and K - 1 more starts) by L-BFGS-B.

    Parameters
    ----------
    world : World
        The experimental forest (:func:`mothfit.world.make_world`): its trees, grid, reward,
        the weights and occupancy of Eq. (11).
    features : sequence of str
    theta0 : array_like of shape (p,)
        The moth policy: the first start, and the policy the result must beat to be kept.
    standardization : Standardization
        The fit's (:func:`mothfit.fit.theta.check_theta`).
    starts : int
        K, the number of starts (>= 1).
    ac_starts : sequence of (label, theta), optional
        The extra K - 1 starts (:func:`ac_run_starts`); default K - 1 perturbations of
        ``theta0`` (:func:`mothfit.refine.optimize.perturbed_starts` with ``seed``).
    config : OptimizeConfig
    seed : int
    max_memory : int or str, optional
        Limit on the feature table (default the memory available).
    log : callable, optional
        Receives progress lines; silent if None.

    Warns
    -----
    RuntimeWarning
        The best end point falls short of the moth policy's exact reward (the moth theta is
        kept; possible only when the box clips the moth theta).
    """
    if not (isinstance(starts, (int, np.integer)) and starts >= 1):
        raise InputError(f"--starts must be an int >= 1. Got {starts!r} instead.")
    say = log if log is not None else (lambda msg: None)
    features = tuple(str(n) for n in features)
    theta0 = np.asarray(theta0, dtype=float).ravel()
    if ac_starts is not None:
        if len(ac_starts) < starts - 1:
            raise InputError(f"{len(ac_starts)} actor-critic starts given, {starts - 1} needed")
        extra = [(str(lab), np.asarray(t, dtype=float).ravel()) for lab, t in list(ac_starts)[:starts - 1]]
    else:
        extra = [(f"perturbed {i + 1}", t) for i, t in enumerate(perturbed_starts(theta0, starts - 1, seed))]
    g, weights, occupancy, R = world.grid, world.weights, world.occupancy, world.reward
    say(f"data {world.data_dir} ({len(world.trees)} trees, grid {g.n_x} x {g.n_y}, {world.source.n_samples} samples)")
    t0 = time.perf_counter()
    say("building the state-space feature table (fog 6.6, the 8 headings of Eq. 11) ...")
    table = world.table(headings="eval", max_memory=max_memory)
    t_table = time.perf_counter() - t0
    say(f"table {table.nbytes / 2**30:.2f} GiB in {t_table:.1f} s")
    pf = world.policy_features(features, standardization, table=table)
    a0 = assess(pf, theta0, R, weights, occupancy)
    say(f"moth policy: exact {a0.evaluation.exact:.6f}, damped {a0.evaluation.damped:.6f}, "
        f"|gradient| {np.max(np.abs(a0.gradient)):.3e}")

    labelled = [("moth", theta0), *extra]
    t0 = time.perf_counter()
    results, floors, t_floor = [], [], 0.0
    for i, (label, s) in enumerate(labelled):
        say(f"start {i + 1}/{len(labelled)} ({label}): {config.to_dict()['method']}, at most {config.max_iter} iterations ...")
        one = optimize_exact(pf, [s], R, weights, config, log=None,
                             progress=lambda line, i=i: say(f"start {i + 1}/{len(labelled)}: {line}"))
        r = replace(one.starts[0], start=i)
        results.append(r)
        t1 = time.perf_counter()
        floors.append(certificate_floor(lambda t, r=r: average_reward_gradient(pf, t, R, weights, pin=r.pin),
                                        r.theta, r.multiplier, seed=seed))
        t_floor += time.perf_counter() - t1
        say(f"start {i + 1}/{len(labelled)} ({label}): J {r.value0:.6f} -> {r.value:.6f}, KKT "
            f"residual {r.pg_norm:.2e} (its rounding there {floors[-1]:.1e}), {r.n_iter} iterations ({r.n_newton} Newton, {r.n_restarts} restarts), {r.n_eval} evaluations ({describe_rejections(r.n_rejected, r.n_untrusted)}, "
            f"end condition {r.condition:.1e}, multiplier {r.multiplier:.2e}), {r.seconds:.1f} s "
            f"({r.message})")
    t_opt = time.perf_counter() - t0 - t_floor
    optimum = ExactOptimum(tuple(results), config)
    best = optimum.best
    a1 = assess(pf, best.theta, R, weights, occupancy, pin=best.pin)
    kept = "refined" if a1.evaluation.exact >= a0.evaluation.exact else "moth"
    if kept == "moth":
        warnings.warn(f"no exact optimum reaches the moth policy's exact reward (best start {best.start}: "
                      f"{a1.evaluation.exact:.6f} < moth {a0.evaluation.exact:.6f}); the moth theta is kept",
                      RuntimeWarning, stacklevel=2)
    return ExactRefinement(features=features, theta0=theta0, moth=a0, refined=a1, optimum=optimum,
                           origins=tuple(lab for lab, _ in labelled), reward=R, reward_config=world.reward_config,
                           seed=int(seed), n_samples=world.source.n_samples, table_nbytes=int(table.nbytes),
                           seconds={"table": t_table, "optimize": t_opt, "certificate_floor": t_floor}, kept=kept,
                           floors=tuple(floors))
