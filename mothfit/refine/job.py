"""One refinement from a theta.json to its outputs: the work of ``python -m mothfit.refine``.

:func:`refine_theta_file` takes a :class:`RefineJob` (the command's settings) and does the
whole job once, for either method:

1. :func:`load_source`: the theta.json, the data set it names (or ``job.data``) on
   ``job.grid``, the fit's grid and standardization checked
   (:func:`mothfit.fit.theta.check_grid`, :func:`mothfit.fit.theta.check_theta`), the memory
   of the state-space table checked before it is built, and the experimental forest's
   :class:`~mothfit.world.World` (:func:`mothfit.world.make_world`);
2. the refinement: the actor-critic (:func:`mothfit.refine.ac_refine.refine_policy`) or the
   exact optimizer (:func:`mothfit.refine.exact_refine.refine_exact`);
3. the outputs, written atomically: ``theta.json`` (the kept policy, its provenance in
   ``certificates.refinement``), ``runs.csv``, ``evaluation.json``, the figure
   (``estimates.png`` or ``traces.png``) and ``stationary.npz``. The records common to both
   methods (the forest, the reward, the solves) are built here once (:func:`_common`).

It returns a :class:`RefineOutcome`, whose :meth:`~RefineOutcome.report` is the command's stdout.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Callable

import numpy as np

from .. import __version__
from ..core import plotting
from ..core.errors import InputError
from ..core.files import atomic_path, read_table, write_json, write_table
from ..core.memory import check_memory
from ..data.dataset import load_dataset
from ..features import Standardization, table_nbytes
from ..fit.theta import ThetaFile, check_grid, check_theta, grid_record, load_theta, recorded_data_dir, save_theta
from ..mdp.grid import N_HEADINGS, GridSpec
from ..policy.compiled import PolicyFeatures
from ..sweep.store import fresh_store
from ..world.builder import FOG_EVAL, World, make_world
from ..world.reward import RewardConfig
from .actor_critic import ActorCriticConfig, run_nbytes
from .optimize import OptimizeConfig
from .protocols import diverged_runs

__all__ = ["RefineJob", "RefineSource", "RefineOutcome", "load_source", "refine_theta_file"]

#: The published damped iteration, as evaluation.json names it.
DAMPED_METHOD = "1000 steps of p <- 0.01 p + 0.99 T'p from 0.99 occupancy + 0.01 uniform"
#: The headings and previous actions of Eq. (11), as evaluation.json names them.
EQ11_SUMS = "every 9th bin (0, 9, ..., 63); previous actions by symmetrized empirical frequencies"


@dataclass(frozen=True)
class RefineJob:
    """The settings of one refinement (the options of ``python -m mothfit.refine``).

    ``method`` is ``"ac"`` (the actor-critic: ``runs``, ``top``, ``protocol``,
    ``actor_critic``, the sweep's ``backend`` / ``scheduler`` / ``resume``) or ``"exact"`` (the
    exact optimizer: ``starts``, ``ac_runs`` (a runs.csv whose best runs are the extra
    starts), ``optimizer``); ``seed`` seeds the runs or the perturbed starts.
    """

    theta: Path
    method: str = "ac"
    data: str | None = None
    grid: GridSpec = GridSpec()
    reward: RewardConfig = RewardConfig()
    seed: int = 0
    n_jobs: int = -1
    max_memory: int | None = None
    runs: int = 1000
    top: int = 10
    protocol: str = "paper"
    actor_critic: ActorCriticConfig = ActorCriticConfig()
    backend: str = "threads"
    scheduler: object = None
    resume: bool = False
    starts: int = 1
    ac_runs: Path | None = None
    optimizer: OptimizeConfig = field(default_factory=OptimizeConfig)

    def __post_init__(self) -> None:
        if self.method not in ("ac", "exact"):
            raise InputError(f"--method must be ac or exact. Got {self.method!r} instead.")
        if self.method == "ac" and self.top > self.runs:
            raise InputError(f"--top {self.top} exceeds --runs {self.runs}")
        if self.ac_runs is not None and self.starts < 2:
            raise InputError(f"--ac-runs gives the starts after the first: it needs --starts K >= 2. Got {self.starts}.")


@dataclass(frozen=True)
class RefineSource:
    """What a refinement starts from: the theta.json, its checked standardization, the world."""

    path: Path
    theta: ThetaFile = field(repr=False)
    standardization: Standardization = field(repr=False)
    world: World = field(repr=False)


def load_source(job: RefineJob) -> RefineSource:
    """The theta file, its data set and world, checked before any heavy work (module docstring)."""
    path = Path(job.theta)
    tf = load_theta(path)
    PolicyFeatures.check_names(tf.features, str(path))  # refused before any heavy work
    ds = load_dataset(job.data or recorded_data_dir(tf, path), job.grid)
    check_grid(tf, str(path), ds.grid, ds.fingerprint, ds.data_dir)  # the fit's grid, or refused
    g, n_h = ds.grid, N_HEADINGS if job.method == "ac" else 8
    check_memory(table_nbytes(g, n_h), f"the state-space table ({g.n_x} x {g.n_y} cells, {n_h} headings)",
                 "use a smaller forest (--data)", max_memory=job.max_memory)
    std = check_theta(tf, str(path), Path(ds.data_dir), ds.fingerprint, grid=job.grid)
    return RefineSource(path, tf, std, make_world("experimental", ds, job.reward, job.grid))


def _shares(t) -> list:
    """Table-1 shares |theta_j| / ||theta||_1."""
    t = np.abs(np.asarray(t, dtype=float))
    return list(t / t.sum() if t.sum() > 0 else np.zeros_like(t))


@dataclass(frozen=True)
class RefineOutcome:
    """A refinement and the records written from it (``provenance``: theta.json's
    ``certificates.refinement``; ``evaluation``: evaluation.json)."""

    job: RefineJob
    source: RefineSource = field(repr=False)
    result: object = field(repr=False)
    provenance: dict = field(repr=False)
    evaluation: dict = field(repr=False)
    out: Path

    @property
    def kept_moth(self) -> bool:
        return self.result.kept == "moth"

    def report(self) -> list[str]:
        """The command's stdout: both policies' rewards, the weights, which was kept."""
        res, tf = self.result, self.source.theta
        ev0, ev1 = res.moth, res.refined
        ev0, ev1 = getattr(ev0, "evaluation", ev0), getattr(ev1, "evaluation", ev1)
        best, exact, gain = res.best, self.job.method == "exact", 100 * (ev1.exact / ev0.exact - 1)
        what = ("best start:" if exact else "best run:") if self.kept_moth else ("exact optimum:" if exact
                                                                                else "refined policy:")
        lines = [f"moth policy:    exact {ev0.exact:.4f}  damped {ev0.damped:.4f}"]
        if exact:
            origin = res.origins[best.start]
            lines.append(f"{what:15s} exact {ev1.exact:.4f}  damped {ev1.damped:.4f}  (start {best.start}, {origin}, "
                         f"{gain:+.1f}% exact, certificate (KKT residual) {best.pg_norm:.1e}, "
                         f"{'converged' if best.converged else 'not converged'})")
            lines += [f"  start {r.start} ({o}): J {r.value0:.4f} -> {r.value:.4f} in {r.n_iter} iterations, "
                      f"{r.n_eval} evaluations, {r.seconds:.0f} s, certificate {r.pg_norm:.1e}"
                      for r, o in zip(res.optimum.starts, res.origins)]
        else:
            lines.append(f"{what:15s} exact {ev1.exact:.4f}  damped {ev1.damped:.4f}  (run {best.run}, {gain:+.1f}% exact)")
            if res.n_diverged:
                lines.append(f"{res.n_diverged} of {self.job.runs} runs diverged (non-finite theta); they are excluded")
        lines += [f"  {n:10s} {a:10.4f} {b:12.4f}" for n, a, b in zip(tf.features, res.theta0, best.theta)]
        if self.kept_moth:
            lines.append(f"kept the moth policy, not the {'exact optimum' if exact else 'refined one'}: "
                         f"{self.provenance['note'].rsplit('; the moth theta', 1)[0]}; theta.json holds the moth "
                         f"theta (solver {tf.solver!r} unchanged)")
        elif exact:
            lines.append("kept the exact optimum (exact reward >= the moth policy's)")
        elif res.protocol.evaluate:
            lines.append("kept the refined policy (exact reward >= the moth policy's)")
        else:
            lines.append(f"kept the run of largest final estimate (protocol {res.protocol.name!r}: no evaluation in "
                         f"the choice; exact reward {'>=' if ev1.exact >= ev0.exact else '<'} the moth policy's)")
        if not exact:
            cfg = self.job.actor_critic
            lines.append(f"actor-critic: variant {cfg.variant}, estimate from a0 = {cfg.a0} ({res.runs[0].a0:.6g}), "
                         f"protocol {res.protocol.name} ({self.job.runs} runs, top {self.job.top})")
        figure = "traces.png" if exact else "estimates.png"
        lines.append(f"wrote {self.out / 'theta.json'}, runs.csv, evaluation.json, {figure}, stationary.npz")
        return lines


def _common(source: RefineSource, res) -> dict:
    """The part of evaluation.json both methods share: the forest, its reward, the solves."""
    from ..evaluate.stationary import describe_solve

    w = source.world
    return {"stationary_method": describe_solve(w.grid.n_cells), "damped_method": DAMPED_METHOD,
            "headings": EQ11_SUMS,
            "forest": {"data_dir": w.data_dir, "fingerprint": w.fingerprint, "n_trees": len(w.trees),
                       "grid": w.grid.to_dict(), "fog": FOG_EVAL},
            "reward": w.reward_config.to_dict()}


def _ac_records(job: RefineJob, source: RefineSource, res, note) -> tuple[dict, dict]:
    ev0, ev1, best, cfg = res.moth, res.refined, res.best, job.actor_critic
    labels = {"variant": cfg.variant, "a0": cfg.a0, "a0_value": res.runs[0].a0 if res.runs else float("nan"),
              "protocol": res.protocol.to_dict()}
    prov = {"source_theta": str(source.path.resolve()), "source_solver": source.theta.solver,
            "source_theta_values": list(source.theta.theta),
            "method": f"LSTD actor-critic (paper Algorithm 1, {cfg.variant} variant), "
                      + ("best of the top runs by exact Eq. (11) reward" if res.protocol.evaluate else
                         "the run of largest final estimate (no evaluation in the choice)"),
            **labels, "runs": job.runs, "steps": cfg.steps, "top": job.top, "seed": job.seed, "best_run": best.run,
            "best_seed_sequence": {"entropy": job.seed, "spawn_key": [best.run]},
            "actor_critic": cfg.to_dict(), "reward": source.world.reward_config.to_dict(), "fog": FOG_EVAL,
            "reward_exact": {"moth": ev0.exact, "refined": ev1.exact},
            "reward_damped": {"moth": ev0.damped, "refined": ev1.damped},
            "kept": res.kept, "n_diverged": res.n_diverged, **({"note": note} if note else {})}
    rec = {"moth": {**ev0.to_dict(), "theta": list(res.theta0), "percentages": _shares(res.theta0)},
           "refined": {**ev1.to_dict(), "theta": list(best.theta), "percentages": _shares(best.theta),
                       "run": best.run, "estimate": best.estimate},
           "improvement_exact": ev1.exact / ev0.exact - 1.0 if ev0.exact != 0 else None,
           "kept": res.kept, "kept_theta": list(res.theta), "n_diverged": res.n_diverged,
           "diverged_runs": [res.runs[i].run for i in diverged_runs(res.runs)], **({"note": note} if note else {}),
           "features": list(source.theta.features),
           "top_runs": [{"run": r.run, "estimate": r.estimate, "exact": e if res.protocol.evaluate else None}
                        for e, r in res.top],
           **_common(source, res), "actor_critic": cfg.to_dict(), **labels, "runs": job.runs, "seed": job.seed,
           "seconds": {"table": res.seconds["table"], "runs": res.seconds["runs"],
                       "per_run_mean": float(np.mean([r.seconds for r in res.runs]))}}
    return prov, rec


def _exact_records(job: RefineJob, source: RefineSource, res, note) -> tuple[dict, dict]:
    ev0, ev1, best, cfg = res.moth.evaluation, res.refined.evaluation, res.best, job.optimizer
    origin = res.origins[best.start]
    ac_runs = None if job.ac_runs is None else str(Path(job.ac_runs).resolve())
    starts = [{"start": r.start, "origin": o, "J0": r.value0, "J": r.value, "pg_norm": r.pg_norm,
               "condition": r.condition, "multiplier": r.multiplier, "n_iter": r.n_iter, "n_eval": r.n_eval,
               "converged": r.converged, "seconds": r.seconds, "message": r.message}
              for r, o in zip(res.optimum.starts, res.origins)]
    prov = {"source_theta": str(source.path.resolve()), "source_solver": source.theta.solver,
            "source_theta_values": list(source.theta.theta),
            "method": f"exact: {cfg.to_dict()['method']} on the exact Eq. (11) reward with its exact "
                      "gradient (mothfit.evaluate.gradient), the best end point of the starts",
            "starts": job.starts, "start_origins": list(res.origins), "ac_runs": ac_runs,
            "seed": job.seed, "bound": cfg.bound, "optimizer": cfg.to_dict(),
            "best_start": best.start, "best_origin": origin, "pg_norm": best.pg_norm,
            "condition": best.condition, "multiplier": best.multiplier, "mu": best.mu,
            "converged": best.converged, "n_iter": best.n_iter,
            "reward": source.world.reward_config.to_dict(), "fog": FOG_EVAL,
            "reward_exact": {"moth": ev0.exact, "refined": ev1.exact},
            "reward_damped": {"moth": ev0.damped, "refined": ev1.damped},
            "kept": res.kept, **({"note": note} if note else {})}
    n_eval = sum(r.n_eval for r in res.optimum.starts)
    rec = {"method": "exact",
           "moth": {**ev0.to_dict(), "theta": list(res.theta0), "percentages": _shares(res.theta0),
                    "gradient": list(res.moth.gradient)},
           "refined": {**ev1.to_dict(), "theta": list(best.theta), "percentages": _shares(best.theta),
                       "gradient": list(res.refined.gradient), "start": best.start, "origin": origin,
                       "pg_norm": best.pg_norm, "certificate_floor": res.floors[best.start],
                       "converged": best.converged, "n_iter": best.n_iter},
           "improvement_exact": ev1.exact / ev0.exact - 1.0 if ev0.exact != 0 else None,
           "kept": res.kept, "kept_theta": list(res.theta), **({"note": note} if note else {}),
           "features": list(source.theta.features), "starts": starts, **_common(source, res),
           "optimizer": cfg.to_dict(), "ac_runs": ac_runs, "seed": job.seed,
           "seconds": {"table": res.seconds["table"], "optimize": res.seconds["optimize"],
                       "per_evaluation_mean": res.seconds["optimize"] / max(n_eval, 1),
                       "certificate_floor": res.seconds["certificate_floor"]}}
    return prov, rec


def _refined_theta(source: RefineSource, theta, solver: str, kept_moth: bool, provenance: dict) -> ThetaFile:
    """theta.json of the kept policy: the source's schema, provenance in certificates.refinement."""
    tf, w = source.theta, source.world
    data = {**tf.data, "refine_dir": w.data_dir, "refine_fingerprint": w.fingerprint}
    return ThetaFile(features=tuple(tf.features), theta=tuple(float(t) for t in theta), lam=tf.lam,
                     standardization=tf.standardization, solver=tf.solver if kept_moth else solver,
                     certificates={"refinement": provenance, "source_certificates": tf.certificates}, data=data,
                     mothfit_version=__version__, grid=grid_record(w.grid))


def refine_theta_file(job: RefineJob, out: str | Path, log: Callable[[str], None] | None = None) -> RefineOutcome:
    """Refine ``job.theta`` by ``job.method`` and write the outputs into ``out`` (module docstring).

    ``out`` must exist and be writable (``mothfit.core.files.prepare_output_dir``); for the
    actor-critic it also holds the runs' store (``sweep.json``, ``sweep.jsonl``).
    """
    from .ac_refine import refine_policy
    from .exact_refine import ac_run_starts, refine_exact

    out, t_start = Path(out), time.perf_counter()
    runs_csv = read_table(job.ac_runs) if job.ac_runs is not None else None
    source = load_source(job)
    tf, std, world = source.theta, source.standardization, source.world
    if job.method == "ac":
        fresh_store(out, job.resume, log or (lambda _msg: None), "runs")  # the command replaces its outputs
        check_memory(run_nbytes(job.actor_critic, len(tf.features), job.runs, _workers(job.n_jobs)),
                     f"the actor-critic buffers ({job.runs} runs of {job.actor_critic.steps} steps)",
                     "fewer --runs or fewer --steps", max_memory=job.max_memory)
        res = refine_policy(world, tf.features, tf.theta_array, std, job.runs, job.top, job.actor_critic,
                            seed=job.seed, n_jobs=job.n_jobs, max_memory=job.max_memory, log=log,
                            protocol=job.protocol, backend=job.backend, scheduler=job.scheduler, store=out,
                            resume=job.resume)
        ev0, ev1, where = res.moth, res.refined, f"run {res.best.run}"
    else:
        import numba

        numba.set_num_threads(max(1, min(_workers(job.n_jobs), numba.config.NUMBA_NUM_THREADS)))
        ac = None if runs_csv is None else ac_run_starts(runs_csv, tf.features, job.starts - 1, str(job.ac_runs))
        res = refine_exact(world, tf.features, tf.theta_array, std, job.starts, ac, job.optimizer, seed=job.seed,
                           max_memory=job.max_memory, log=log)
        ev0, ev1 = res.moth.evaluation, res.refined.evaluation
        where = f"start {res.best.start}, {res.origins[res.best.start]}"
    kept_moth = res.kept == "moth"
    note = None
    if kept_moth:
        what = "exact optimum" if job.method == "exact" else "refined run"
        note = (f"no {what} reached the moth policy's exact Eq. (11) reward (best {where}: {ev1.exact:.6g} < "
                f"{ev0.exact:.6g}); the moth theta is kept")
    prov, rec = (_ac_records if job.method == "ac" else _exact_records)(job, source, res, note)
    rec["seconds"]["total"] = time.perf_counter() - t_start
    rec["mothfit_version"] = __version__
    write_table(res.runs_frame(), out / "runs.csv")
    save_theta(_refined_theta(source, res.theta, "lstd-actor-critic" if job.method == "ac" else "exact-gradient",
                              kept_moth, prov), out / "theta.json")
    write_json(rec, out / "evaluation.json")
    if job.method == "ac":
        top = [r for _, r in res.top]
        fig = plotting.estimates([r.trace for r in top], [f"run {r.run}" for r in top], job.actor_critic.record_every,
                                 reference=ev0.exact)
        plotting.save(fig, out / "estimates.png")
    else:
        fig = plotting.traces([r.trace_value for r in res.optimum.starts],
                              [f"start {r.start} ({o})" for r, o in zip(res.optimum.starts, res.origins)],
                              reference=ev0.exact)
        plotting.save(fig, out / "traces.png")
    with atomic_path(out / "stationary.npz") as tmp, open(tmp, "wb") as fh:
        np.savez_compressed(fh, reward=res.reward, pi_moth=ev0.pi, pi_refined=ev1.pi, damped_moth=ev0.p_damped,
                            damped_refined=ev1.p_damped)
    return RefineOutcome(job, source, res, prov, rec, out)


def _workers(n_jobs: int) -> int:
    from joblib import effective_n_jobs

    return effective_n_jobs(n_jobs)
