"""The sweep runner: same results on every backend and in any order, resumable, refusals.

The unit functions live at the top of this module so that loky and dask workers import them
by reference (pytest puts ``tests/`` on ``sys.path``, which the workers inherit).
"""

from __future__ import annotations

import argparse
import json
import os
import random
import signal
import subprocess
import sys
import textwrap
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mothfit.core.errors import InputError, run_cli
from mothfit.sweep import (
    SweepConfig,
    SweepStore,
    add_backend_options,
    clear_worker_cache,
    read_sweep,
    run_sweep,
    sweep_config,
    unit_key,
    unit_nbytes,
    unit_seed,
    worker_cache,
    worker_cache_info,
)
from mothfit.sweep.store import RESULTS


@dataclass(frozen=True)
class Unit:
    n: int
    scale: float


@dataclass(frozen=True)
class ForestUnit:
    layout: str
    n: int
    theta: tuple[float, ...]


def draw(unit: Unit, seed: np.random.SeedSequence, offset: float = 0.0) -> dict:
    """Numbers drawn from the unit's seed: any change of seed shows in every bit."""
    rng = np.random.default_rng(seed)
    x = rng.standard_normal(500) * unit.scale + offset
    return {"mean": x.mean(), "ss": float(x @ x), "k": rng.integers(1 << 30), "pid": 0}


FAIL_AT: int | None = None


def draw_or_fail(unit: Unit, seed) -> dict:
    if FAIL_AT is not None and unit.n == FAIL_AT:
        raise RuntimeError("unit failed on purpose")
    return draw(unit, seed)


def slow_draw(unit: Unit, seed) -> dict:
    time.sleep(0.1)
    return draw(unit, seed)


#: The unit at which :func:`stuck_draw` stops (set in the child process of the kill test).
STUCK_AT: int | None = None


def stuck_draw(unit: Unit, seed) -> dict:
    """:func:`draw`, but the unit ``STUCK_AT`` never finishes: the process is killed there."""
    while STUCK_AT is not None and unit.n == STUCK_AT:
        time.sleep(0.01)
    return draw(unit, seed)


#: Units :func:`counted_draw` ran in this process (a resume must run only the missing ones).
RAN: list[int] = []


def counted_draw(unit: Unit, seed) -> dict:
    RAN.append(unit.n)
    return draw(unit, seed)


def forest_reward(unit: ForestUnit, seed) -> dict:
    """A small real unit: the artificial forest's reward map (built once per worker), sampled
    at cells drawn from the unit's seed and weighted by theta."""
    from mothfit.world.layouts import artificial_forest
    from mothfit.world.reward import reward_map

    def build():
        af = artificial_forest(unit.n, layout=unit.layout)
        return reward_map(af.forest, af.grid)

    R = worker_cache(("reward", unit.layout, unit.n), build)
    rng = np.random.default_rng(seed)
    cells = rng.integers(0, R.size, size=64)
    return {"reward": float(R.ravel()[cells].mean() * np.sum(unit.theta)), "cells": int(R.size)}


def built_here(unit: Unit, seed) -> dict:
    before = worker_cache_info()["builds"]
    worker_cache(("thing",), lambda: np.arange(10))
    info = worker_cache_info()
    return {"built": info["builds"] - before, "pid": info["pid"]}


def marked(unit: Unit, seed, folder: str) -> dict:
    """Leaves a file named by the unit when it starts, then takes 0.3 s."""
    (Path(folder) / str(unit.n)).write_text("")
    time.sleep(0.3)
    return draw(unit, seed)


def shared_seen(unit: Unit, seed, *, source) -> dict:
    """What a worker gets from a shared source: memory-mapped or not, and the digest of its bytes."""
    from mothfit.sweep.shared import digest, load_shared

    a = load_shared(source)
    return {"memmap": isinstance(a["F"], np.memmap), "digest": digest(a), "first": float(a["F"].flat[unit.n])}


UNITS = [Unit(n, 0.5 + n / 7) for n in range(12)]
THETA = (0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546)  # moth theta of Table 1


def _straight(units=UNITS, fn=draw, **kw) -> pd.DataFrame:
    return run_sweep(fn, units, seed=7, backend="serial", progress=False, **kw)


def test_loky_threads_and_serial_agree_bit_for_bit():
    serial = _straight()
    for backend in ("threads", "loky"):
        other = run_sweep(draw, UNITS, seed=7, backend=backend, n_jobs=2, progress=False)
        pd.testing.assert_frame_equal(other, serial, check_exact=True)
    assert list(serial.columns) == ["n", "scale", "mean", "ss", "k", "pid"]
    assert serial["n"].tolist() == list(range(12))
    assert serial["k"].dtype.kind == "i" and serial["mean"].dtype.kind == "f"
    # another root seed changes every unit
    assert not np.any(run_sweep(draw, UNITS, seed=8, backend="serial", progress=False)["ss"] == serial["ss"])


def test_units_in_another_order_give_the_same_rows():
    shuffled = UNITS.copy()
    random.Random(3).shuffle(shuffled)
    table = run_sweep(draw, shuffled, seed=7, backend="loky", n_jobs=2, progress=False)
    assert table["n"].tolist() == [u.n for u in shuffled]  # ordered as the units given
    pd.testing.assert_frame_equal(table.sort_values("n").reset_index(drop=True), _straight(), check_exact=True)


def test_a_unit_can_be_run_by_hand_with_its_seed():
    table = _straight()
    u = UNITS[5]
    assert draw(u, unit_seed(7, u))["ss"] == table.loc[5, "ss"]
    by_index = _straight(seed_key="index")
    assert by_index.loc[5, "ss"] == draw(u, np.random.SeedSequence(7, spawn_key=(5,)))["ss"]
    by_fn = _straight(seed_key=lambda v: (v.n, 1))
    assert by_fn.loc[5, "ss"] == draw(u, np.random.SeedSequence(7, spawn_key=(5, 1)))["ss"]


def test_params_reach_the_function_and_results_are_plain():
    table = _straight(params={"offset": 1.5})
    assert table.loc[0, "mean"] == draw(UNITS[0], unit_seed(7, UNITS[0]), offset=1.5)["mean"]
    dict_units = [{"a": i, "b": (i, 2.0)} for i in range(3)]
    t = run_sweep(lambda u, s: pd.Series({"x": np.float32(0.5), "y": np.int64(u["a"])}), dict_units,
                  seed=0, backend="serial", progress=False)
    assert t["b"].tolist() == [(0, 2.0), (1, 2.0), (2, 2.0)] and t["y"].tolist() == [0, 1, 2]
    with pytest.raises(ValueError, match="names its parameters"):
        run_sweep(lambda u, s: {"a": 1}, dict_units, seed=0, backend="serial", progress=False)
    with pytest.raises(InputError, match="are the same"):
        run_sweep(draw, [UNITS[0], UNITS[0]], seed=0, backend="serial", progress=False)
    assert run_sweep(draw, [], seed=0, progress=False).empty


def test_a_failed_sweep_resumed_gives_the_uninterrupted_table(tmp_path, monkeypatch):
    out = tmp_path / "sweep"
    monkeypatch.setattr(sys.modules[__name__], "FAIL_AT", 5)
    with pytest.raises(RuntimeError, match="on purpose") as err:
        run_sweep(draw_or_fail, UNITS, seed=7, backend="threads", n_jobs=1, store=out, progress=False)
    assert any('"n":5' in note for note in getattr(err.value, "__notes__", ['"n":5']))
    assert len((out / RESULTS).read_text().splitlines()) == 5
    with pytest.raises(InputError, match="--resume"):  # not without --resume
        run_sweep(draw_or_fail, UNITS, seed=7, backend="serial", store=out, progress=False)
    monkeypatch.setattr(sys.modules[__name__], "FAIL_AT", None)
    resumed = run_sweep(draw_or_fail, UNITS, seed=7, backend="loky", n_jobs=2, store=out, resume=True,
                        progress=False)
    pd.testing.assert_frame_equal(resumed, _straight(), check_exact=True)
    assert len((out / RESULTS).read_text().splitlines()) == len(UNITS)
    pd.testing.assert_frame_equal(read_sweep(out), _straight(), check_exact=True)


def test_a_torn_last_line_is_skipped_and_cut_off(tmp_path, capsys):
    out = tmp_path / "sweep"
    full = run_sweep(draw, UNITS, seed=7, backend="serial", store=out, progress=False)
    data = (out / RESULTS).read_bytes()
    lines = data.splitlines(keepends=True)
    (out / RESULTS).write_bytes(b"".join(lines[:-2]) + lines[-2][:17])  # killed while writing
    with pytest.raises(InputError, match="10 of 12 units finished"):
        read_sweep(out)
    again = run_sweep(draw, UNITS, seed=7, backend="serial", store=out, resume=True, progress=False)
    assert "torn" in capsys.readouterr().err
    pd.testing.assert_frame_equal(again, full, check_exact=True)
    rows = [json.loads(line) for line in (out / RESULTS).read_text().splitlines()]
    assert len(rows) == len(UNITS) and {r["key"] for r in rows} == {unit_key(u) for u in UNITS}


@pytest.mark.parametrize("stuck_at", [1, 4, 11])
def test_a_sweep_killed_at_any_point_resumes_to_the_same_table(tmp_path, stuck_at):
    """A sweep process killed (SIGKILL) while unit ``stuck_at`` runs keeps the units before it;
    the resume runs only the others and gives the uninterrupted table. The child stops at that
    unit by itself and waits to be killed, so no timing of this machine enters the test."""
    out = tmp_path / "sweep"
    script = textwrap.dedent(f"""
        import sys; sys.path.insert(0, {str(Path(__file__).parent)!r})
        import test_sweep
        test_sweep.STUCK_AT = {stuck_at}
        test_sweep.run_sweep(test_sweep.stuck_draw, test_sweep.UNITS, seed=7, backend="serial",
                             store={str(out)!r}, progress=False)
    """)
    proc = subprocess.Popen([sys.executable, "-c", script], stderr=subprocess.PIPE)
    try:
        store = out / RESULTS
        while not (store.exists() and store.read_bytes().count(b"\n") >= stuck_at):
            assert proc.poll() is None, f"the sweep ended before unit {stuck_at}: {proc.stderr.read().decode()}"
            time.sleep(0.01)
        os.kill(proc.pid, signal.SIGKILL)
    finally:
        proc.wait()
    assert (out / RESULTS).read_bytes().count(b"\n") == stuck_at
    RAN.clear()
    resumed = run_sweep(counted_draw, UNITS, seed=7, backend="threads", n_jobs=2, store=out, resume=True,
                        progress=False, name=f"{stuck_draw.__module__}.stuck_draw")
    assert sorted(RAN) == [u.n for u in UNITS[stuck_at:]]  # the finished units are not run again
    pd.testing.assert_frame_equal(resumed, _straight(), check_exact=True)


def test_a_resumed_sweep_with_other_parameters_is_refused(tmp_path):
    out = tmp_path / "sweep"
    run_sweep(draw, UNITS, seed=7, params={"offset": 0.0}, backend="serial", store=out, progress=False)
    cases = [
        (dict(seed=8, params={"offset": 0.0}), "seed=7, not seed=8"),
        (dict(seed=7, params={"offset": 1.0}), "offset=0.0, not offset=1.0"),
        (dict(seed=7, params={}), r"offset=0.0, not offset=\(absent\)"),
        (dict(seed=7, params={"offset": 0.0}, units=UNITS + [Unit(99, 1.0)]), "1 new, 0 missing"),
        (dict(seed=7, params={"offset": 0.0}, name="other"), "named"),
        (dict(seed=7, params={"offset": 0.0}, seed_key="index"), "unit seeds come from"),
    ]
    for kw, message in cases:
        units = kw.pop("units", UNITS)
        with pytest.raises(InputError, match=message) as err:
            run_sweep(draw, units, backend="serial", store=out, resume=True, progress=False,
                      **{"name": f"{draw.__module__}.draw", **kw})
        assert "\n" not in str(err.value) and "another folder" in str(err.value)
    # the store was not touched by the refusals
    assert len((out / RESULTS).read_text().splitlines()) == len(UNITS)


def test_fresh_folder_with_resume_runs_and_another_sweep_is_locked_out(tmp_path):
    out = tmp_path / "fresh"
    table = run_sweep(draw, UNITS[:3], seed=7, backend="serial", store=out, resume=True, progress=False)
    assert len(table) == 3
    with SweepStore(tmp_path / "busy") as store:
        store.open({"name": "a", "params": {}, "seed": 0, "seed_key": "params", "units": []}, resume=False)
        with pytest.raises(InputError, match="another sweep"):
            run_sweep(draw, UNITS[:2], seed=7, backend="serial", store=tmp_path / "busy", progress=False)


def test_missing_extra_is_one_line_naming_it(monkeypatch, capsys):
    monkeypatch.setitem(sys.modules, "distributed", None)  # import distributed -> ImportError
    with pytest.raises(InputError, match=r"mothfit\[distributed\]"):
        run_sweep(draw, UNITS[:2], seed=0, backend="dask", scheduler="local:2", progress=False)

    def main(argv):
        p = argparse.ArgumentParser()
        add_backend_options(p)
        sweep_config(p.parse_args(argv))

    assert run_cli(main, ["--backend", "dask", "--scheduler", "local:2"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "optional extra 'distributed'" in err[0] and "mothfit[distributed]" in err[0]


def test_backend_options_parse_into_a_config():
    p = argparse.ArgumentParser()
    add_backend_options(p, n_jobs=True)
    parse = lambda *a: sweep_config(p.parse_args(list(a)), check_extra=False)  # noqa: E731
    assert parse() == SweepConfig("loky", None, None, False)
    assert parse("--scheduler", "tcp://h:8786", "--resume") == SweepConfig("dask", "tcp://h:8786", None, True)
    assert parse("--backend", "threads", "--n-jobs", "2").kwargs() == {
        "backend": "threads", "scheduler": None, "n_jobs": 2, "resume": False}
    for args, message in [(("--backend", "loky", "--scheduler", "local:2"), "is for --backend dask"),
                          (("--scheduler", "local:0"), "local:N takes an int"),
                          (("--backend", "dask"), "needs --scheduler"),
                          (("--n-jobs", "0"), "--n-jobs must be")]:
        with pytest.raises(InputError, match=message):
            parse(*args)
    assert SweepConfig("dask", "local:2").describe() == "dask on a LocalCluster of 2 workers"


def test_worker_cache_builds_once_per_process():
    clear_worker_cache()
    t = run_sweep(built_here, UNITS, seed=0, backend="threads", n_jobs=4, progress=False)
    assert t["built"].sum() == 1
    t = run_sweep(built_here, UNITS, seed=0, backend="loky", n_jobs=2, progress=False)
    assert t.groupby("pid")["built"].sum().max() <= 1  # once per worker process at most
    built = []
    for i in range(3):
        worker_cache(("k", i % 2), lambda: built.append(i) or i)
    assert built == [0, 1] and worker_cache_info()["hits"] >= 1
    clear_worker_cache()


def test_a_unit_ships_a_few_hundred_bytes():
    unit = ForestUnit("paper", 8, THETA)
    assert unit_nbytes(unit) < 400
    assert unit_nbytes(unit) < unit_nbytes(unit, fn=forest_reward) < 1000


def test_a_real_unit_agrees_across_backends():
    units = [ForestUnit(layout, n, THETA) for layout in ("paper", "code") for n in (2, 3)]
    serial = run_sweep(forest_reward, units, seed=3, backend="serial", progress=False)
    loky = run_sweep(forest_reward, units, seed=3, backend="loky", n_jobs=2, progress=False)
    pd.testing.assert_frame_equal(loky, serial, check_exact=True)
    assert serial["reward"].notna().all()


def test_dask_local_2_equals_loky():
    pytest.importorskip("distributed")
    config = sweep_config(argparse.Namespace(backend=None, scheduler="local:2", resume=False))
    assert config.backend == "dask"
    table = run_sweep(draw, UNITS, seed=7, progress=False, **config.kwargs())
    loky = run_sweep(draw, UNITS, seed=7, backend="loky", n_jobs=2, progress=False)
    pd.testing.assert_frame_equal(table, loky, check_exact=True)


def test_a_local_dask_cluster_of_two_workers_runs_a_forest_sweep_as_loky_does():
    pytest.importorskip("distributed")
    from distributed import Client, LocalCluster

    units = [ForestUnit(layout, n, THETA) for layout in ("paper", "code") for n in (2, 3)]
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0") as cluster, \
            Client(cluster) as client:
        forest = run_sweep(forest_reward, units, seed=3, backend="dask", scheduler=client, progress=False)
        built = run_sweep(built_here, UNITS, seed=0, backend="dask", scheduler=client, progress=False)
        assert client.status == "running"  # the caller's client is left open
    loky = run_sweep(forest_reward, units, seed=3, backend="loky", n_jobs=2, progress=False)
    pd.testing.assert_frame_equal(forest, loky, check_exact=True)
    assert built.groupby("pid")["built"].sum().max() <= 1  # each worker built it at most once


@pytest.mark.parametrize("backend", ["threads", "loky", "dask"])
def test_results_stream_and_closing_early_cancels_the_pending_units(backend, tmp_path):
    from mothfit.sweep.backends import execute

    kw = {"n_jobs": 2}
    if backend == "dask":
        distributed = pytest.importorskip("distributed")
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
        kw = {"scheduler": distributed.Client(cluster)}
    units = [Unit(n, 1.0) for n in range(20)]
    try:
        gen = execute([(marked, u, i, unit_seed(7, u), {"folder": str(tmp_path)}) for i, u in enumerate(units)],
                      backend=backend, **kw)
        got = [next(gen), next(gen)]
        assert len(list(tmp_path.iterdir())) < len(units)  # the first results came before the last units ran
        gen.close()
        time.sleep(1.5)
        # the two results taken and at most one running unit per worker: nothing queued went on
        assert len(list(tmp_path.iterdir())) <= 4
        assert all(draw(units[i], unit_seed(7, units[i])) == r for i, r, _, _ in got)
    finally:
        if backend == "dask":
            kw["scheduler"].close()
            cluster.close()


@pytest.mark.parametrize("backend", ["loky", "dask"])
def test_workers_map_the_shared_arrays_with_the_same_bits(backend):
    """loky: joblib's memory-mapping of the arrays riding in the unit function; dask without a
    recipe: our .npy files. Either way each worker maps F (not a pickled copy) and sees its bits."""
    from functools import partial

    from mothfit.sweep.shared import digest, share

    rng = np.random.default_rng(0)
    arrays = {"F": rng.standard_normal((3000, 19, 6)), "y": rng.integers(0, 19, 3000)}  # F 2.7 MB
    kw = {"n_jobs": 2}
    if backend == "dask":
        distributed = pytest.importorskip("distributed")
        cluster = distributed.LocalCluster(n_workers=2, threads_per_worker=1, processes=True, dashboard_address=":0")
        kw = {"scheduler": distributed.Client(cluster)}
    try:
        with share(arrays, backend=backend, n_units=4, **{k: v for k, v in kw.items() if k == "n_jobs"}) as source:
            assert source[0] == ("arrays" if backend == "loky" else "files")
            table = run_sweep(partial(shared_seen, source=source), UNITS[:4], seed=0, backend=backend,
                              progress=False, **kw)
    finally:
        if backend == "dask":
            kw["scheduler"].close()
            cluster.close()
    assert table["memmap"].all()  # mapped in the workers: not pickled with each task
    assert (table["digest"] == digest(arrays)).all()
    assert table["first"].tolist() == arrays["F"].flat[:4].tolist()


def test_a_dask_scheduler_without_workers_is_one_line(monkeypatch):
    distributed = pytest.importorskip("distributed")
    import mothfit.sweep.backends as backends

    monkeypatch.setattr(backends, "WAIT_FOR_WORKERS", 2)
    with distributed.LocalCluster(n_workers=0, dashboard_address=":0") as cluster, distributed.Client(cluster) as c:
        with pytest.raises(InputError, match="no dask worker joined") as err:
            run_sweep(draw, UNITS[:2], seed=0, backend="dask", scheduler=c, progress=False)
    assert "\n" not in str(err.value)
