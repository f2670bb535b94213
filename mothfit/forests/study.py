"""A forest study (Figs 8-9) run as sweeps, on any backend, resumable, into csv tables.

:func:`study_forests` runs the units of a :class:`~mothfit.forests.units.ForestPlan`
(:mod:`mothfit.forests.units`) through :func:`mothfit.sweep.run_sweep`: first the policies'
rewards and simulations, the actor-critic searches and the exact optimizer's starts, then
the simulation of each forest's exact optimum. :func:`forest_tables` turns the units' rows
into the tables:

``forests``
    one row per forest and reward: layout, n, alpha, beta, block_m, density, cells,
    R_mean_cells, studied, then the columns of :meth:`mothfit.forests.measure.ForestStudy.row`
    (R_<policy>, R_<policy>_damped; R_best_AC_mean/sd/min/max and per seed; R_best_exact and
    per start, the optimum's theta; R_<policy>_sim and its ci95) and the ratios of the first
    policy's reward to the others' (``moth_over_AC``, ``moth_over_best_exact``, ...);
``searches``
    one row per actor-critic search: its seed, R_best_AC, whether a run was kept, its theta;
``optimizer``
    one row per start of the exact optimizer: J at the start and the end, the projected
    gradient, iterations, its end point.

``python -m mothfit.forests`` (:mod:`mothfit.cli.forests`) writes them as csv; the figure
script ``analysis/fig_artificial_forests.py`` draws Figs 8-9 from them.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np
import pandas as pd

from .. import __version__
from ..core.errors import InputError
from ..core.files import write_json, write_table
from ..core.memory import check_memory
from ..mdp.grid import CELL_SIDE, N_HEADINGS
from ..sweep import check_sweep, run_sweep
from ..world.builder import DataSource, eval_headings, make_world
from ..world.layouts import artificial_forest
from ..world.reward import RewardConfig
from .measure import ratio_ci95
from .units import BEST, ForestPlan, OptimumUnit, forest_unit, optimum_unit

__all__ = ["TABLES", "OPTIMUM_STORE", "ForestTables", "forest_tables", "plan_from_files", "study_forests",
           "check_study", "check_study_memory"]

#: The csv files :func:`study_forests` writes (``searches`` and ``optimizer`` when they ran).
TABLES = ("forests.csv", "searches.csv", "optimizer.csv")
#: Sub-folder of the output folder holding the second sweep (the exact optima simulated).
OPTIMUM_STORE = "optimum"
#: The name of the study's (first) sweep, in its manifest.
SWEEP_NAME = "mothfit.forests"


def _records(table: pd.DataFrame | None) -> list[dict]:
    """The rows of a sweep's table (a unit's task says which of its result columns are its own)."""
    return [] if table is None or not len(table) else table.to_dict("records")


def _best_start(starts: list[dict]) -> int:
    """Position of the first start of highest J (``ExactOptimum.best``: ``max`` by value)."""
    return max(range(len(starts)), key=lambda i: starts[i]["value"])


def _ratios(df: pd.DataFrame, names: tuple) -> pd.DataFrame:
    """``{first}_over_{k}`` (exact, best exact, best AC, simulated with its 95 % interval)."""
    first, others = names[0], names[1:]
    for k in others:
        df[f"{first}_over_{k}"] = df[f"R_{first}"] / df[f"R_{k}"]
    if "R_best_exact" in df:
        df[f"{first}_over_best_exact"] = df[f"R_{first}"] / df["R_best_exact"]
    if "R_best_AC_mean" in df:
        df[f"{first}_over_best_AC"] = df[f"R_{first}"] / df["R_best_AC_mean"]
    for k in others:
        if f"R_{first}_sim" in df and f"R_{k}_sim" in df:
            a, b = f"R_{first}_sim", f"R_{k}_sim"
            df[f"{first}_over_{k}_sim"] = df[a] / df[b]
            df[f"{first}_over_{k}_sim_ci95"] = [ratio_ci95(*v) for v in
                                               df[[a, f"{a}_ci95", b, f"{b}_ci95"]].to_numpy()]
    return df


@dataclass(frozen=True)
class ForestTables:
    """The tables of a forest study (DataFrames; empty when that part did not run)."""

    forests: pd.DataFrame
    searches: pd.DataFrame
    optimizer: pd.DataFrame
    seconds_by_part: dict

    def report(self, plan: ForestPlan, out, seconds: float) -> list[str]:
        """``python -m mothfit.forests``' stdout: one line per forest and reward, the files written."""
        var, lines = "k" if plan.layout == "code" else "n", []
        for r in self.forests.to_dict("records"):
            line = f"{plan.layout} {var} = {r['n']:2d}, alpha {r['alpha']:g}, beta {r['beta']:g}: " + "  ".join(
                f"R_{k} {r[f'R_{k}']:.4f}" for k in plan.names)
            if _has(r, "R_best_exact"):
                line += f"  R_best exact {r['R_best_exact']:.4f}"
            if _has(r, "R_best_AC_mean"):
                line += f"  AC search {r['R_best_AC_mean']:.4f} [{r['R_best_AC_min']:.4f}, {r['R_best_AC_max']:.4f}]"
            lines.append(line)
        written = ", ".join(t for t, df in (("forests.csv", self.forests), ("searches.csv", self.searches),
                                            ("optimizer.csv", self.optimizer)) if len(df))
        return lines + [f"wrote {out}/{written}, forests.json ({seconds:.0f} s)"]


def _has(row: dict, key: str) -> bool:
    return key in row and row[key] == row[key]  # present and not NaN


def plan_from_files(policies, data=None, **settings) -> tuple[ForestPlan, dict]:
    """The plan of a study of theta files and what forests.json records of them.

    Parameters
    ----------
    policies : sequence of (name, path)
        The policies' theta.json files (one feature set and standardization); the first
        starts the searches and names the data set.
    data : path, optional
        The data set of the Eq. (11) weights (default the first policy's, which it must be).
    **settings
        The other :class:`ForestPlan` fields.

    Raises
    ------
    InputError
        Policies of other features or standardizations, fitted on cells of another size
        than the artificial forests' 0.23 m, or another data set than the first policy's.
    """
    from ..features import Standardization
    from ..fit.theta import load_theta, recorded_data_dir

    tfs = [(name, Path(path), load_theta(path)) for name, path in policies]
    for _, path, tf in tfs:  # the features measure the cells: a theta fitted on other cells is refused
        cell = float((tf.grid or {}).get("cell_size", CELL_SIDE))
        if not math.isclose(cell, CELL_SIDE, rel_tol=1e-9):
            raise InputError(f"--policies {path}: fitted on {cell:.10g} m cells, but the artificial forests have "
                             f"{CELL_SIDE:g} m cells; evaluate it in the forest of its data "
                             "(python -m mothfit.evaluate --data)")
    _, first_path, first = tfs[0]
    std = Standardization.from_dict(first.standardization)
    for _, path, tf in tfs[1:]:
        if tuple(tf.features) != tuple(first.features):
            raise InputError(f"--policies {path}: features {list(tf.features)} differ from {first_path}'s "
                             f"{list(first.features)}")
        if Standardization.from_dict(tf.standardization) != std:
            raise InputError(f"--policies {path}: its standardization differs from {first_path}'s; the policies "
                             "of a study share one")
    data = data if data is not None else recorded_data_dir(first, first_path)
    source = DataSource.load(data)
    if source.fingerprint != first.data.get("fingerprint"):
        raise InputError(f"--data {data} is not the data set {first_path} was fitted on "
                         f"({source.fingerprint} vs {first.data.get('fingerprint')})")
    plan = ForestPlan(thetas={n: tuple(float(t) for t in tf.theta) for n, _, tf in tfs},
                      features=tuple(first.features), standardization=std.to_dict(), source=source.to_dict(),
                      **settings)
    info = {"policies": {n: {"path": str(p), "solver": tf.solver} for n, p, tf in tfs},
            "data": {"dir": source.data_dir, "fingerprint": source.fingerprint}, "mothfit_version": __version__}
    return plan, info


def forest_tables(plan: ForestPlan, units: pd.DataFrame, optima: pd.DataFrame | None = None) -> ForestTables:
    """The tables of a study from its sweeps' tables (:func:`mothfit.sweep.run_sweep`'s).

    ``forests``: one row per forest and reward: layout, n, alpha, beta, block_m, density,
    cells, R_mean_cells, studied, then the columns of ``ForestStudy.row`` (R_<policy>,
    R_<policy>_damped, R_best_AC_mean/sd/min/max and per seed, R_best_exact and per start,
    the optimum's theta, R_<policy>_sim and its ci95) and the ratios to the first policy.
    """
    names, feats = plan.names, plan.features
    recs = _records(units)
    opt_recs = {(r["n"], r["alpha"], r["beta"]): r for r in _records(optima)}
    secs = {"table": 0.0, "exact": 0.0, "search": 0.0, "optimize": 0.0, "simulate": 0.0}
    def sec(r, k) -> float:
        v = r.get(k)
        return 0.0 if v is None or v != v else float(v)

    for r in recs + list(opt_recs.values()):
        secs["table"] += sec(r, "seconds_table")
        secs["simulate"] += sec(r, "seconds_simulate")
        if "task" in r:
            secs[{"policy": "exact"}.get(r["task"], r["task"])] += sec(r, "seconds") - sec(r, "seconds_simulate")
    rows, searches, starts = [], [], []
    source = DataSource.from_dict(plan.source)
    for n in plan.ns:
        af = artificial_forest(n, layout=plan.layout)
        w, h = af.block_size
        for a, b in plan.rewards:
            mine = [r for r in recs if r["n"] == n and r["alpha"] == a and r["beta"] == b]
            pol = sorted((r for r in mine if r["task"] == "policy"), key=lambda r: r["index"])
            srch = sorted((r for r in mine if r["task"] == "search"), key=lambda r: r["index"])
            opt = sorted((r for r in mine if r["task"] == "optimize"), key=lambda r: r["index"])
            row = {"layout": plan.layout, "n": n, "alpha": a, "beta": b, "block_m": f"{w:.2f} x {h:.2f}",
                   "density": af.density, "cells": af.grid.n_cells,
                   "R_mean_cells": float(make_world((plan.layout, n), source, RewardConfig(alpha=a, beta=b)).reward.mean()),
                   "studied": n in plan.study_n}
            row.update({f"R_{k}": r["exact"] for k, r in zip(names, pol)})
            row.update({f"R_{k}_damped": r["damped"] for k, r in zip(names, pol)})
            if srch:
                v = np.array([s["value"] for s in srch], float)
                row.update({"R_best_AC_mean": float(v.mean()), "R_best_AC_sd": float(v.std(ddof=1)) if v.size > 1
                            else 0.0, "R_best_AC_min": float(v.min()), "R_best_AC_max": float(v.max())})
                row.update({f"R_best_AC_seed{j}": float(x) for j, x in enumerate(v)})
                row["search_runs_kept_start"] = int(sum(not s["from_runs"] for s in srch))
                row["search_diverged"] = int(sum(s["n_diverged"] for s in srch))
            if opt:
                b_i = _best_start(opt)
                row["R_best_exact"] = opt[b_i]["value"]
                for k, s in zip(names, opt):
                    row[f"R_best_exact_from_{k}"] = s["value"]
                    row[f"pg_from_{k}"] = s["pg_norm"]
                    row[f"iterations_from_{k}"] = int(s["n_iter"])
                    row[f"condition_from_{k}"] = s.get("condition", np.nan)
                row["best_exact_start"] = names[b_i]
                row["best_exact_converged"] = bool(opt[b_i]["converged"])
                row.update({f"best_exact_{f}": float(t) for f, t in zip(feats, opt[b_i]["theta"])})
            for k, r in zip(names, pol):
                if r["simulate"]:
                    row[f"R_{k}_sim"], row[f"R_{k}_sim_ci95"] = r["sim_mean"], r["sim_ci95"]
            if (n, a, b) in opt_recs:
                row["R_best_exact_sim"] = opt_recs[(n, a, b)]["sim_mean"]
                row["R_best_exact_sim_ci95"] = opt_recs[(n, a, b)]["sim_ci95"]
            rows.append(row)
            lead = {"layout": plan.layout, "n": n, "alpha": a, "beta": b}
            for s in srch:
                searches.append({**lead, "search": s["index"], "seed": int(s["seed"]), "R_best_AC": s["value"],
                                 "from_runs": bool(s["from_runs"]), "runs": int(s["n_runs"]),
                                 "diverged": int(s["n_diverged"]),
                                 **{f"theta_{f}": t for f, t in zip(feats, s["theta"])}})
            for k, s in zip(names, opt):
                starts.append({**lead, "start": k, "J_start": s["value0"], "J": s["value"], "pg_norm": s["pg_norm"],
                               "iterations": int(s["n_iter"]), "evaluations": int(s["n_eval"]),
                               "converged": bool(s["converged"]), "condition": s.get("condition", np.nan),
                               "multiplier": s.get("multiplier", np.nan), "rejected": s.get("n_rejected", np.nan),
                               "newton_steps": s.get("n_newton", np.nan),
                               "message": s["message"], **{f"theta_{f}": t for f, t in zip(feats, s["theta"])}})
    forests = _ratios(pd.DataFrame(rows), names)
    return ForestTables(forests, pd.DataFrame(searches), pd.DataFrame(starts), secs)


def check_study_memory(layout: str, ns, study_n=None, best=BEST, simulation=None, max_memory=None) -> None:
    """Refuse, before any data is read or table built, a study whose largest forest would not fit.

    A unit holds its forest's state-space table (all 72 headings in a studied forest with a
    search, the optimizer or a simulation; else the 8 of Eq. 11) and, when it simulates, the
    simulation's state scores; the largest of the ``ns`` must fit in ``max_memory``
    (``--max-memory``; default the memory available). Each worker process holds its own.

    Raises
    ------
    InputError
        ``the state-space table of paper n = 20 (...) needs ..., more than --max-memory (...)``.
    """
    from ..evaluate.simulation import simulation_nbytes
    from ..features import table_nbytes

    studied = set(ns if study_n is None else study_n)
    worst = None
    for n in ns:
        grid = artificial_forest(int(n), layout=layout).grid
        sim = n in studied and simulation is not None
        n_h = N_HEADINGS if n in studied and (bool(best) or sim) else eval_headings().size
        nbytes = table_nbytes(grid, n_h) + (simulation_nbytes(grid, simulation.agents) if sim else 0)
        if worst is None or nbytes > worst[0]:
            what = "the state-space table" + (" and the simulation's state scores" if sim else "")
            var = "k" if layout == "code" else "n"
            worst = (nbytes, f"{what} of {layout} {var} = {n} ({grid.n_x} x {grid.n_y} cells, {n_h} headings)")
    if worst is not None:
        check_memory(worst[0], worst[1], "study smaller forests (--n, --study-n)", max_memory)


def check_study(plan: ForestPlan, *, seed: int, out: str | Path, resume: bool) -> None:
    """Refuse now (one line, nothing written) a study that :func:`study_forests` would refuse
    at its start: ``out`` holding a study without ``resume``, or a resumed one with other
    settings (:func:`mothfit.sweep.check_sweep`)."""
    check_sweep(plan.units(), seed=seed, store=out, name=SWEEP_NAME, params=plan.params(), resume=resume)


def study_forests(plan: ForestPlan, *, seed: int = 0, out: str | Path | None = None, backend: str = "loky",
                  n_jobs: int | None = None, scheduler=None, resume: bool = False, progress: bool = True,
                  info: dict | None = None, max_memory: int | str | None = None) -> ForestTables:
    """Run the study's sweeps and return (and, with ``out``, write) its tables.

    Parameters
    ----------
    plan : ForestPlan
    seed : int
        The root seed (the searches' and simulations' seeds derive from it as in
        :mod:`mothfit.forests.measure`).
    out : path, optional
        The output folder: the sweep's store (``sweep.json``, ``sweep.jsonl``; the optima's
        simulations in ``optimum/``) and the tables ``forests.csv``, ``searches.csv``,
        ``optimizer.csv`` and ``forests.json`` (the settings, with ``info``), each written
        atomically once every unit is done.
    backend, n_jobs, scheduler, resume, progress
        Of :func:`mothfit.sweep.run_sweep`.
    max_memory : int or str, optional
        The largest arrays a unit may allocate (``--max-memory``: its table, simulation and
        runs; default the memory available). It does not change the numbers, and is not a
        parameter of the sweep.
    """
    params = plan.params()
    sweep = dict(backend=backend, n_jobs=n_jobs, scheduler=scheduler, resume=resume, progress=progress)
    t0 = time.perf_counter()
    units = run_sweep(partial(forest_unit, max_memory=max_memory), plan.units(), seed=seed, params=params,
                      name=SWEEP_NAME, store=out, **sweep)
    optima = None
    if plan.simulation is not None and plan.optimize_n:
        todo = []
        recs = _records(units)
        for n in plan.optimize_n:
            for a, b in plan.rewards:
                opt = sorted((r for r in recs if r["task"] == "optimize"
                              and (r["n"], r["alpha"], r["beta"]) == (n, a, b)), key=lambda r: r["index"])
                todo.append(OptimumUnit(plan.layout, n, a, b, tuple(opt[_best_start(opt)]["theta"])))
        optima = run_sweep(partial(optimum_unit, max_memory=max_memory), todo, seed=seed,
                           name="mothfit.forests.optimum",
                           params={k: params[k] for k in ("features", "standardization", "source", "simulation")}
                           | {"n_policies": len(plan.thetas)},
                           store=None if out is None else Path(out) / OPTIMUM_STORE, **sweep)
    tables = forest_tables(plan, units, optima)
    if out is not None:
        out = Path(out)
        write_table(tables.forests, out / "forests.csv")
        for name, df in (("searches.csv", tables.searches), ("optimizer.csv", tables.optimizer)):
            if len(df):
                write_table(df, out / name)
        write_json({**(info or {}), "layout": plan.layout, "n": list(plan.ns), "study_n": list(plan.study_n),
                    "optimize_n": list(plan.optimize_n), "rewards": [list(r) for r in plan.rewards],
                    "best": list(plan.best), "runs": plan.search[0], "steps": plan.search[1], "top": plan.search[2],
                    "seeds": plan.seeds, "seed": seed, "search_seeds": "seed + n + 1000 j",
                    **params, "seconds_by_part": tables.seconds_by_part,
                    "seconds": time.perf_counter() - t0}, out / "forests.json")
    return tables
