"""The commands' sweeps (issue 12): a Dask cluster gives loky's numbers bit for bit, a forest
study stopped and resumed gives the uninterrupted tables, a resumed sweep with other
parameters and a missing extra are one line and exit 2.

Everything runs in tiny forests (the code layout's 3k x 4k cells, k = 1, 2; the 6 x 5-cell
tile of ``forest_cases.varied_forest``), so each test takes seconds. The recipe builder
:func:`small_world` lives here: loky and dask workers import it by reference (pytest puts
``tests/`` on ``sys.path``, which the workers inherit).
"""

from __future__ import annotations

import dataclasses
import sys

import numpy as np
import pandas as pd
import pytest
from forest_cases import MOTH, STD, TOWARD, varied_forest

from mothfit.core.errors import InputError, run_cli
from mothfit.features import DEFAULT_FEATURES

W = np.full(19, 1 / 19)
RECIPE = {"builder": "test_sweep_commands:small_world", "args": {"nx": 6, "ny": 5}}


def small_world(nx: int, ny: int):
    """(pf, reward) of a varied periodic tile: a recipe's builder, run where the units go."""
    from mothfit.features import state_space_table
    from mothfit.mdp.grid import FOG_SIM
    from mothfit.policy.compiled import PolicyFeatures
    from mothfit.world.reward import reward_map

    grid, forest, _ = varied_forest(nx, ny)
    pf = PolicyFeatures.compile(state_space_table(forest, grid, fog=FOG_SIM), DEFAULT_FEATURES, STD)
    return pf, reward_map(forest, grid)


@pytest.fixture(scope="module")
def client():
    """A LocalCluster of 2 single-threaded worker processes, closed after the module."""
    distributed = pytest.importorskip("distributed")
    with distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                                  dashboard_address=":0") as cluster, distributed.Client(cluster) as c:
        yield c


def _same_runs(a, b):
    assert len(a) == len(b)
    for x, y in zip(a, b):
        for f in dataclasses.fields(x):
            u, v = getattr(x, f.name), getattr(y, f.name)
            if f.name == "seconds":
                continue
            if isinstance(u, np.ndarray):
                assert u.dtype == v.dtype and np.array_equal(u, v, equal_nan=True), f.name
            else:
                assert u == v or (u != u and v != v), f.name


def test_actor_critic_runs_on_a_local_cluster_equal_loky_and_threads(client):
    from mothfit.refine.actor_critic import ActorCriticConfig, run_many

    pf, R = small_world(6, 5)
    cfg = ActorCriticConfig(steps=300, record_every=10)
    kw = dict(seed=4, recipe=RECIPE, record_at=[100, 300])
    here = run_many(pf, MOTH, R, 0.2, 5, cfg, n_jobs=2, **kw)  # threads of this process
    dask = run_many(pf, MOTH, R, 0.2, 5, cfg, backend="dask", scheduler=client, **kw)
    loky = run_many(pf, MOTH, R, 0.2, 5, cfg, backend="loky", n_jobs=2, **kw)
    _same_runs(here, dask)
    _same_runs(here, loky)
    assert [r.run for r in dask] == list(range(5)) and len({float(r.estimate) for r in dask}) == 5


def _plan(**kw):
    from mothfit.evaluate.simulation import SimulationConfig
    from mothfit.forests.units import ForestPlan
    from mothfit.refine.optimize import OptimizeConfig

    base = dict(layout="code", ns=(1, 2), thetas={"moth": tuple(MOTH), "AC": tuple(TOWARD)},
                features=tuple(DEFAULT_FEATURES), standardization=STD.to_dict(),
                source={"data_dir": "tests", "fingerprint": "uniform weights", "weights": list(W), "n_samples": 0},
                search=(4, 200, 2), seeds=2, optimizer=OptimizeConfig(max_iter=2),
                simulation=SimulationConfig(agents=8, steps=200, burn_in=50, start="uniform"))
    return ForestPlan(**{**base, **kw})


def test_a_forest_study_on_a_local_cluster_equals_loky(client, tmp_path):
    from mothfit.forests.study import study_forests

    plan = _plan()
    dask = study_forests(plan, seed=3, backend="dask", scheduler=client, progress=False, out=tmp_path / "d")
    loky = study_forests(plan, seed=3, backend="loky", n_jobs=2, progress=False)
    for name in ("forests", "searches", "optimizer"):
        pd.testing.assert_frame_equal(getattr(dask, name), getattr(loky, name), check_exact=True)
    f = dask.forests
    assert list(f["n"]) == [1, 2] and f[["R_moth", "R_AC", "R_best_exact", "R_best_AC_mean", "R_best_exact_sim"]].notna().all().all()
    assert (tmp_path / "d" / "forests.csv").is_file() and (tmp_path / "d" / "optimum" / "sweep.jsonl").is_file()


def test_bootstrap_cv_and_simulation_chunks_agree_across_backends(client):
    from mothfit.data.dataset import DEFAULT_DATA_DIR
    from mothfit.evaluate.agents import simulate_policies
    from mothfit.evaluate.simulation import SimulationConfig
    from mothfit.fit.audit import bootstrap
    from mothfit.fit.cv import cross_validate
    from mothfit.fit.synthetic import make_logit_problem
    from mothfit.world.builder import make_world, world_recipe

    p = make_logit_problem(300, MOTH, seed=1, groups=6)
    boots = [bootstrap(p.F, p.y, groups=p.trial, lam=0.01, n_boot=5, seed=2, n_jobs=2, backend=b,
                       **({"scheduler": client} if b == "dask" else {})).thetas for b in ("loky", "threads", "dask")]
    one = bootstrap(p.F, p.y, groups=p.trial, lam=0.01, n_boot=5, seed=2, n_jobs=1).thetas
    assert all(np.array_equal(one, b) for b in boots)
    grid = np.logspace(-3, -1, 4)
    cvs = [cross_validate(p.F, p.y, grid, cv="kfold:3", seed=1, n_jobs=j, backend=b, scheduler=s)
           for j, b, s in ((1, "loky", None), (2, "loky", None), (2, "dask", client))]
    assert all(np.array_equal(cvs[0].val_nll, c.val_nll) and np.array_equal(cvs[0].fold_coefs, c.fold_coefs)
               for c in cvs[1:])

    world = make_world(("code", 2), DEFAULT_DATA_DIR)
    table = world.table()
    pols = [(DEFAULT_FEATURES, STD.to_dict(), MOTH), (DEFAULT_FEATURES, STD.to_dict(), TOWARD)]
    cfg = SimulationConfig(agents=20, steps=300, burn_in=50)
    whole = simulate_policies(world, table, pols, cfg, seed=5, progress=False)
    for kw in (dict(backend="threads", n_jobs=2, chunk_agents=7), dict(backend="dask", scheduler=client, chunk_agents=6)):
        parts = simulate_policies(world, table, pols, cfg, seed=5, recipe=world_recipe(world), progress=False, **kw)
        for a, b in zip(whole, parts):
            assert np.array_equal(a.agent_means, b.agent_means) and (a.mean, a.ci95) == (b.mean, b.ci95)


# ---- the forests command: stopped and resumed, refusals ---------------------------------------

@pytest.fixture(scope="module")
def policies(tmp_path_factory):
    """moth.json and toward.json, fitted (as far as the command can tell) on the synthetic data."""
    from mothfit.data.dataset import DEFAULT_DATA_DIR, fingerprint
    from mothfit.fit.theta import ThetaFile, save_theta

    d = tmp_path_factory.mktemp("policies")
    data = {"dir": str(DEFAULT_DATA_DIR), "fingerprint": fingerprint(DEFAULT_DATA_DIR)}
    for name, theta in (("moth", MOTH), ("toward", TOWARD)):
        save_theta(ThetaFile(tuple(DEFAULT_FEATURES), tuple(float(t) for t in theta), 0.0, STD.to_dict(),
                             "test", data=data), d / f"{name}.json")
    return [str(d / "moth.json"), f"AC={d / 'toward.json'}"]


ARGS = ["--layout", "code", "--n", "1:2", "--runs", "4", "--steps", "200", "--top", "2", "--seeds", "2",
        "--max-iter", "2", "--simulate", "8:200", "--burn-in", "50", "--seed", "1", "--backend", "threads"]


def _forests(policies, out, *extra):
    from mothfit.cli import forests

    return run_cli(forests.main, ["--policies", *policies, *ARGS, "--out", str(out), *extra])


def test_a_stopped_forest_study_resumes_to_the_uninterrupted_tables(policies, tmp_path, monkeypatch, capsys):
    import mothfit.forests.study as fs

    straight = tmp_path / "straight"
    assert _forests(policies, straight) == 0
    real, seen = fs.forest_unit, []

    def stop_after_five(unit, seed, **kw):
        if len(seen) == 5:
            raise KeyboardInterrupt  # the user's Ctrl-C, or the job killed
        seen.append(unit)
        return real(unit, seed, **kw)

    monkeypatch.setattr(fs, "forest_unit", stop_after_five)
    stopped = tmp_path / "stopped"
    assert _forests(policies, stopped, "--n-jobs", "1") == 130  # Ctrl-C: one line, exit 130 (issue 28)
    assert not (stopped / "forests.csv").exists()  # no half-written table
    assert len((stopped / "sweep.jsonl").read_text().splitlines()) == 5
    monkeypatch.setattr(fs, "forest_unit", real)
    capsys.readouterr()
    assert _forests(policies, stopped, "--resume") == 0
    assert "(5 from the store)" in capsys.readouterr().err
    for name in ("forests.csv", "searches.csv", "optimizer.csv"):
        assert (stopped / name).read_bytes() == (straight / name).read_bytes(), name


def _with(args, option, value):
    i = args.index(option)
    return [*args[:i + 1], value, *args[i + 2:]]


def test_a_resumed_study_with_other_parameters_is_refused_in_one_line(policies, tmp_path, capsys):
    from mothfit.cli import forests

    out = tmp_path / "o"
    assert _forests(policies, out) == 0
    table = (out / "forests.csv").read_bytes()
    capsys.readouterr()

    def refused(args, *extra) -> str:
        code = run_cli(forests.main, ["--policies", *policies, *args, "--out", str(out), *extra])
        err = capsys.readouterr().err.strip().splitlines()
        assert code == 2 and len(err) == 1, err
        return err[0]

    line = refused(_with(ARGS, "--steps", "300"), "--resume")
    assert f"error: --resume: --out {out} holds a sweep run with search.steps=200, not search.steps=300" in line
    assert "seed=1, not seed=2" in refused(_with(ARGS, "--seed", "2"), "--resume")
    assert "other units" in refused(_with(ARGS, "--n", "1:3"), "--resume")
    assert "already holds a sweep" in refused(ARGS) and "pass --resume" in refused(ARGS)
    assert (out / "forests.csv").read_bytes() == table  # nothing touched


@pytest.mark.parametrize("command, args", [
    ("forests", ["--policies", "{missing}/moth.json", "--out", "{tmp}/f"]),
    ("refine", ["--theta", "{missing}/theta.json", "--out", "{tmp}/r"]),
    ("path", ["--out", "{tmp}/p", "--bootstrap", "4"]),
    ("evaluate", ["--theta", "{missing}/theta.json", "--simulate", "--out", "{tmp}/e"]),
])
def test_the_missing_extra_is_one_line_before_any_work(command, args, tmp_path, monkeypatch, capsys):
    import importlib

    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    main = importlib.import_module(f"mothfit.cli.{command}").main
    argv = [a.format(missing=tmp_path / "missing", tmp=tmp_path) for a in args] + ["--scheduler", "local:2"]
    assert run_cli(main, argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "optional extra 'distributed'" in err[0] and "mothfit[distributed]" in err[0], err
    assert list(tmp_path.iterdir()) == []  # nothing written, nothing read


def test_bad_forest_options_are_one_line(policies, tmp_path):
    from mothfit.cli import forests

    for extra, words in ((["--n", "0:3"], "--n takes"), (["--best", "fast"], "--best takes"),
                         (["--top", "9"], "--top 9 exceeds --runs 4"), (["--alpha", "-1"], "--alpha must be a float > 0")):
        with pytest.raises(InputError, match=words.replace("(", r"\(").replace(")", r"\)")):
            forests.main(["--policies", *policies, *ARGS, "--out", str(tmp_path / "x"), *extra])
    assert not (tmp_path / "x").exists()
