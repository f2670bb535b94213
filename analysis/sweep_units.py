"""What one unit of each command's sweep ships to a worker, and what comes back (bytes).

Usage: ``python analysis/sweep_units.py [--data DIR]``.

For each sweep a command runs (``mothfit.forests``, ``mothfit.refine``, ``mothfit.path
--bootstrap`` / ``--cv``, ``mothfit.evaluate --simulate``) it builds the unit, the unit
function and the common parameters as the command does for a worker of another process
(``--backend loky`` or ``dask``: the world as a recipe or a mapped file, never the table),
and measures the pickle of the whole task (:func:`mothfit.sweep.unit_nbytes`: the function by
reference, the unit, its SeedSequence, the parameters; for the fits' units, which carry the
design, as joblib's loky backend pickles them: F as a reference to its memory-mapped dump) and
of a representative result as the runner sends it back. The data folder (default the embedded synthetic one) only enters the
recipes as its path and fingerprint. Writes the section ``sweep-commands`` of docs/cluster.md.
"""

from __future__ import annotations

import argparse
import pickle
import sys
import tempfile
from functools import partial
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parent))
from _benchdoc import write_section  # noqa: E402

from mothfit.core.memory import format_size
from mothfit.sweep import unit_nbytes, unit_seed
from mothfit.sweep.backends import result_dict

CLUSTER_DOC = Path(__file__).resolve().parent.parent / "docs" / "cluster.md"
THETA = (0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546)
REFINED = (1.259, 38.8491, -8.6711, 66.5153, -9.2061, 15.7742)


def loky_task_nbytes(unit, fn, params) -> int:
    """Bytes of the whole task as joblib's loky backend pickles it for a worker: arrays over 1 MB
    (``max_nbytes``) as a reference to their memory-mapped dump, smaller ones in full."""
    from joblib._memmapping_reducer import TemporaryResourcesManager, get_memmapping_reducers
    from joblib.externals.loky.backend.reduction import dumps

    task = (fn, unit, 0, unit_seed(0, unit), dict(params))
    with tempfile.TemporaryDirectory(prefix="sweep-units-") as tmp:
        manager = TemporaryResourcesManager(tmp)
        reducers, _ = get_memmapping_reducers(temp_folder_resolver=manager.resolve_temp_folder_name,
                                              max_nbytes=1e6, mmap_mode="r", unlink_on_gc_collect=False)
        try:
            return len(dumps(task, reducers=reducers))
        finally:
            manager._clean_temporary_resources(force=True)


def back(result: dict) -> int:
    """Bytes of what the runner sends back for a unit: (position, result, seconds, worker)."""
    return len(pickle.dumps((0, result_dict(result), 1.0, "host:12345"), protocol=pickle.HIGHEST_PROTOCOL))


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--data", default=None, help="the data folder the recipes name (default the synthetic one)")
    args = ap.parse_args(argv)
    from mothfit.data.dataset import DEFAULT_DATA_DIR
    from mothfit.evaluate.agents import AgentChunk, simulate_chunk
    from mothfit.evaluate.simulation import SimulationConfig
    from mothfit.features import DEFAULT_FEATURES, table_nbytes
    from mothfit.fit.audit import Replicate, _boot_unit
    from mothfit.fit.cv import Fold, _fold_unit
    from mothfit.fit.design import load_design
    from mothfit.fit.path import PAPER_GRID
    from mothfit.forests.units import ForestPlan, ForestUnit, OptimumUnit, forest_unit, optimum_unit
    from mothfit.refine.ac_refine import runs_recipe
    from mothfit.refine.actor_critic import ACRun, ActorCriticConfig, ac_run
    from mothfit.sweep.shared import digest
    from mothfit.world.builder import make_world, world_recipe
    from mothfit.world.layouts import artificial_forest

    data = Path(args.data) if args.data else DEFAULT_DATA_DIR
    world = make_world("experimental", data)
    design = load_design(data)
    std = design.standardization
    rows = []

    plan = ForestPlan(layout="paper", ns=tuple(range(2, 21)), thetas={"moth": THETA, "AC": REFINED},
                      features=tuple(DEFAULT_FEATURES), standardization=std.to_dict(), source=world.source.to_dict(),
                      simulation=SimulationConfig(256, 40_000, 20_000, "uniform"))
    params = plan.params()
    unit = ForestUnit("search", "paper", 8, 1.0, 1.0, 0, "all", False)
    rows.append(("`mothfit.forests`", "a forest, a reward, a task (policy i, search j, optimizer start i)",
                 unit_nbytes(unit), unit_nbytes(unit, forest_unit, params),
                 back({"value": 0.1, "from_runs": True, "n_runs": 400, "n_diverged": 0, "seed": 8,
                       "theta": list(REFINED), "seconds_table": 12.0, "seconds": 30.0}),
                 f"state-space table {format_size(table_nbytes(artificial_forest(8).grid))} (paper:8), "
                 f"{format_size(table_nbytes(artificial_forest(20).grid))} (paper:20)"))
    opt = OptimumUnit("paper", 8, 1.0, 1.0, REFINED)
    opt_params = {k: params[k] for k in ("features", "standardization", "source", "simulation")} | {"n_policies": 2}
    rows.append(("`mothfit.forests` (2nd sweep)", "a forest's exact optimum (its theta) to simulate",
                 unit_nbytes(opt), unit_nbytes(opt, optimum_unit, opt_params), back({"sim_mean": 0.1, "sim_ci95": 0.01,
                                                                                     "seconds_table": 1.0,
                                                                                     "seconds_simulate": 9.0}),
                 "the same table"))

    cfg = ActorCriticConfig()
    ac_params = {"theta0": list(THETA), "a0": 0.1, "config": cfg.to_dict(), "record_at": None,
                 "recipe": runs_recipe(world, DEFAULT_FEATURES, std)}
    p = len(THETA)
    rows.append(("`mothfit.refine`", "one actor-critic run (its index)", unit_nbytes(ACRun(17)),
                 unit_nbytes(ACRun(17), ac_run, ac_params),
                 back({"theta": np.zeros(p), "estimate": 0.1, "trace": np.zeros(cfg.steps // cfg.record_every),
                       "seconds": 1.0, "n_singular": 0, "critic": np.zeros(p), "A": np.zeros((p, p)), "b": np.zeros(p),
                       "a0": 0.1}),
                 f"the experimental forest's table ({format_size(table_nbytes(world.grid))} here; 3.7 GB for the "
                 "published data), built by each worker from the recipe"))

    arrays = {"F": design.F, "y": design.y, "group_index": np.unique(design.trial, return_inverse=True)[1]}
    source = ("arrays", arrays)  # what mothfit.sweep.shared.share gives loky: joblib maps F in the workers
    b_params = {"lam": 0.005, "theta0": list(THETA), "n_groups": int(arrays["group_index"].max() + 1),
                "data": digest(arrays)}
    small = ", ".join(f"{k} {format_size(a.nbytes)}" for k, a in arrays.items() if a.nbytes <= 1e6)
    rows.append(("`mothfit.path --bootstrap`", "one replicate (its index)", unit_nbytes(Replicate(3)),
                 loky_task_nbytes(Replicate(3), partial(_boot_unit, source=source), b_params),
                 back({"theta": np.zeros(p)}),
                 f"the design F ({format_size(design.F.nbytes)} here), dumped once per sweep by joblib and "
                 f"mapped by the workers ({small or 'nothing'} pickled with each task)"))
    c_params = {"lambdas": list(PAPER_GRID[::-1]), "solver": "fast", "data": digest(arrays)}
    L = PAPER_GRID.size
    fold_arrays = {"F": design.F, "y": design.y, "fold": np.zeros(design.y.size, dtype=np.int64)}
    rows.append(("`mothfit.path --cv`", "one fold (its index)", unit_nbytes(Fold(1)),
                 loky_task_nbytes(Fold(1), partial(_fold_unit, source=("arrays", fold_arrays)), c_params),
                 back({"train_nll": np.zeros(L), "val_nll": np.zeros(L), "coefs": np.zeros((p, L))}), "the same design"))

    sim = SimulationConfig()
    e_params = {"world": world_recipe(world), "config": {"agents": sim.agents, "steps": sim.steps,
                                                         "burn_in": sim.burn_in, "start": world.start},
                "policies": [{"features": list(DEFAULT_FEATURES), "standardization": std.to_dict(), "theta": list(t)}
                             for t in (THETA, REFINED)]}
    chunk = AgentChunk(1, 512, 512)
    rows.append(("`mothfit.evaluate --simulate`", "a chunk of agents of one policy (policy, first agent, count)",
                 unit_nbytes(chunk), unit_nbytes(chunk, partial(simulate_chunk, max_memory=None), e_params),
                 back({"agent_means": np.zeros(512), "seconds": 1.0}),
                 "the world's table (as refine's) and the policy's state scores"))

    table = "\n".join(f"| {c} | {what} | {u} B | {t:,} B | {r:,} B | {heavy} |" for c, what, u, t, r, heavy in rows)
    body = (f"""Measured by `analysis/sweep_units.py` (`mothfit.sweep.unit_nbytes`; the recipes name a data folder
by a path of {len(str(Path(data).resolve()))} characters and its fingerprint). "Task": everything a worker
receives for the unit (the unit function by reference, the unit, its `SeedSequence`, the sweep's common
parameters: thetas, features and standardization, settings, the recipe of the world; for the fits, the
design as joblib's loky backend pickles it, its arrays over 1 MB as references to their memory-mapped dump);
"back": the result as the runner returns it (with the unit's position, time and worker).

| command | one unit is | unit | task | back | what the worker builds or maps instead |
| --- | --- | ---: | ---: | ---: | --- |
{table}
""")
    write_section(CLUSTER_DOC, "bench", "sweep-commands", body)
    print(body)
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
