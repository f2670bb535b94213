"""Theta files measured in one world: the work of ``python -m mothfit.evaluate``.

:func:`evaluate_theta_files` takes an :class:`EvaluateJob` and, once for all the files:

1. reads and checks every theta.json (the features the evaluator computes, a
   standardization for them; the fit's grid, and for the data set it was fitted on its
   standardization: :func:`mothfit.fit.theta.check_theta`, :func:`mothfit.fit.theta.check_grid`);
2. builds the world (:func:`mothfit.world.make_world`: the experimental forest of the data
   set, or an artificial one with the data set's Eq. (11) weights) and its state-space table
   (the 8 headings of Eq. 11, or all 72 when simulating), the memory checked first;
3. assesses each policy: exact value and gradient, damped value
   (:func:`mothfit.evaluate.evaluation.assess`), and with a simulation budget the full MDP
   simulated as one sweep of chunks of agents (:func:`mothfit.evaluate.agents.simulate_policies`);
4. writes ``evaluation.json``, ``stationary.npz`` (reward, pi_i, damped_i) and
   ``stationary.png`` (Fig 6 style).

It returns an :class:`EvaluateOutcome` whose :meth:`~EvaluateOutcome.report` is the command's stdout.
"""

from __future__ import annotations

import time
import warnings
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Callable

import numpy as np

from .. import __version__
from ..core.errors import InputError
from ..core.files import atomic_path, write_json
from ..core.memory import check_memory
from ..features import table_nbytes
from ..fit.theta import check_grid, check_theta, load_theta, recorded_data_dir
from ..mdp.grid import CELL_SIDE, N_HEADINGS, GridSpec
from ..sweep.store import fresh_store
from ..world.builder import FOG_EVAL, make_world, parse_forest, world_recipe
from ..world.reward import RewardConfig
from .agents import simulate_policies
from .evaluation import assess_policy
from .gradient import MAX_CONDITION
from .simulation import SimulationConfig, simulation_nbytes

__all__ = ["EvaluateJob", "EvaluateOutcome", "evaluate_theta_files"]

#: Rounding unit of float64: the relative error of each entry of the chain.
EPS = float(np.finfo(float).eps)


@dataclass(frozen=True)
class EvaluateJob:
    """The settings of one evaluation (the options of ``python -m mothfit.evaluate``).

    ``forest`` is None (the experimental forest of ``data``, default the data set the first
    theta was fitted on) or ``"paper:N"`` / ``"code:K"``; ``simulation`` the full-MDP budget
    (None: no simulation), spread over chunks of ``chunk_agents`` agents on ``backend``.
    """

    thetas: tuple
    data: str | None = None
    forest: str | None = None
    grid: GridSpec = GridSpec()
    reward: RewardConfig = RewardConfig()
    simulation: SimulationConfig | None = None
    seed: int = 0
    n_jobs: int | None = None
    chunk_agents: int | None = None
    max_memory: int | None = None
    backend: str = "serial"
    scheduler: object = None
    resume: bool = False

    def __post_init__(self) -> None:
        if self.forest is not None:
            parse_forest(self.forest)  # a bad spec is one line now
            if not self.grid.is_default:
                raise InputError(f"--cell-size and --extent set the grid of the experimental forest (--data); "
                                 f"--forest {self.forest} has its own grid of {CELL_SIDE:g} m cells")
        for name in ("n_jobs", "chunk_agents"):
            v = getattr(self, name)
            if v is not None and v < 1:
                raise InputError(f"--{name.replace('_', '-')} must be an int >= 1. Got {v} instead.")


@dataclass(frozen=True)
class EvaluateOutcome:
    """The policies' assessments in the world, and the record written (evaluation.json)."""

    job: EvaluateJob
    world: object = field(repr=False)
    files: tuple
    assessments: tuple = field(repr=False)
    record: dict = field(repr=False)
    out: Path

    def report(self) -> list[str]:
        """The command's stdout: one row per theta file (exact, damped, |gradient|, simulated)."""
        width = max(len(str(f)) for f in self.files)
        rc, sim = self.world.reward_config, self.job.simulation is not None
        head = f"{'theta':<{width}}  {'exact':>9}  {'damped':>9}  {'|gradient|':>10}"
        lines = [f"forest: {self.world.describe()}; reward alpha {rc.alpha}, beta {rc.beta}",
                 head + (f"  {'simulated':>9}  {'ci95':>8}" if sim else "")]
        for f, rep in zip(self.files, self.assessments):
            row = (f"{str(f):<{width}}  {rep.evaluation.exact:>9.5f}  {rep.evaluation.damped:>9.5f}  "
                   f"{np.max(np.abs(rep.gradient)):>10.3e}")
            if rep.simulated is not None:
                row += f"  {rep.simulated.mean:>9.5f}  {rep.simulated.ci95:>8.5f}"
            lines.append(row)
        lines.append(f"wrote {self.out / 'evaluation.json'}, stationary.npz, stationary.png "
                     f"({self.record['seconds']:.1f} s)")
        return lines


def evaluate_theta_files(job: EvaluateJob, out: str | Path, log: Callable[[str], None] | None = None
                         ) -> EvaluateOutcome:
    """Assess every theta file of ``job`` in its world and write the outputs (module docstring)."""
    from ..core import plotting

    say = log if log is not None else (lambda _msg: None)
    out, t_start = Path(out), time.perf_counter()
    files = [Path(t) for t in job.thetas]
    tfs = [load_theta(f) for f in files]
    for tf, f in zip(tfs, files):
        check_theta(tf, str(f))  # features the evaluator computes, a standardization for them
    data_dir = job.data if job.data is not None else recorded_data_dir(tfs[0], files[0])
    world = make_world("experimental" if job.forest is None else job.forest, data_dir, job.reward,
                       job.grid if job.forest is None else None)
    hint = None if job.forest is None else (f"an artificial forest (--forest) has {CELL_SIDE:g} m cells; "
                                            "evaluate this theta in the forest of its data (--data)")
    for tf, f in zip(tfs, files):  # the fit's grid (an artificial forest: its cell size), or refused
        check_grid(tf, str(f), world.grid, world.fingerprint if job.forest is None else None, world.data_dir, hint)
        if job.forest is None:
            check_theta(tf, str(f), Path(world.data_dir), world.fingerprint, grid=job.grid)
    budget, g = job.simulation, world.grid
    n_h = N_HEADINGS if budget is not None else 8
    check_memory(table_nbytes(g, n_h), f"the state-space table ({g.n_x} x {g.n_y} cells, {n_h} headings)",
                 "evaluate in a smaller forest", job.max_memory)
    if budget is not None:
        check_memory(simulation_nbytes(g, budget.agents) + table_nbytes(g, n_h),
                     "the state-space table and the simulation's state scores",
                     "simulate a smaller forest or drop --simulate", job.max_memory)
    say(f"{world.describe()}; building the state-space table ({n_h} headings) ...")
    t0 = time.perf_counter()
    table = world.table(headings=None if budget is not None else "eval", max_memory=job.max_memory)
    say(f"table {table.nbytes / 1e9:.2f} GB in {time.perf_counter() - t0:.1f} s")
    reports = []
    for i, (tf, f) in enumerate(zip(tfs, files)):
        rep = assess_policy(world, table, tf, max_memory=job.max_memory)
        reports.append(rep)
        say(f"{i + 1}/{len(files)} {f}: exact {rep.evaluation.exact:.5f}, damped {rep.evaluation.damped:.5f}")
        if not rep.condition <= MAX_CONDITION:
            warnings.warn(f"{f}: the reduced chain is ill-conditioned (condition {rep.condition:.1e} > "
                          f"{MAX_CONDITION:.0e}): its exact value is determined only to about "
                          f"{min(rep.condition * EPS, 1.0):.0e}; see docs/evaluate.md", RuntimeWarning, stacklevel=2)
    if budget is not None:
        chunk = job.chunk_agents
        if chunk is None and job.backend != "serial":
            chunk = max(1, -(-budget.agents // 8))
        fresh_store(out, job.resume, say, "chunks of agents")
        sims = simulate_policies(world, table, [(tf.features, tf.standardization, tf.theta) for tf in tfs], budget,
                                 job.seed, recipe=world_recipe(world), chunk_agents=chunk, n_jobs=job.n_jobs,
                                 backend=job.backend, scheduler=job.scheduler, store=out, resume=job.resume,
                                 max_memory=job.max_memory)
        for i, (rep, sim, f) in enumerate(zip(reports, sims, files)):
            rep.evaluation.seconds["simulated"] = sim.seconds
            reports[i] = replace(rep, simulated=sim)
            say(f"{i + 1}/{len(files)} {f}: simulated {sim.mean:.5f} +- {sim.ci95:.5f}")
    record = {"forest": world.to_dict(), "reward": job.reward.to_dict(), "fog": FOG_EVAL,
              "policies": [dict(theta_file=str(f), **rep.to_dict()) for f, rep in zip(files, reports)],
              "seconds": time.perf_counter() - t_start, "mothfit_version": __version__}
    write_json(record, out / "evaluation.json")
    with atomic_path(out / "stationary.npz") as tmp, open(tmp, "wb") as fh:
        arrays = {"reward": world.reward}
        for i, rep in enumerate(reports):
            arrays[f"pi_{i}"], arrays[f"damped_{i}"] = rep.evaluation.pi, rep.evaluation.p_damped
        np.savez_compressed(fh, **arrays)
    titles = [f"({chr(97 + i)}) {f.name}: exact R = {rep.evaluation.exact:.4f}" for i, (f, rep) in
              enumerate(zip(files, reports))]
    fig = plotting.stationary_maps([rep.evaluation.pi for rep in reports], titles, world.grid, world.trees,
                                   suptitle="Stationary distribution of the reduced chain (Eq. 11); trees in black")
    plotting.save(fig, out / "stationary.png")
    return EvaluateOutcome(job, world, tuple(files), tuple(reports), record, out)
