"""The parsed-data cache: hits across processes, never stale (a same-size edit included), off on request,
corrupt entries."""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import warnings

import numpy as np
import pandas as pd
import pytest
from data_edits import TREE, data_copy, edit_obstacle

from mothfit.data import cache
from mothfit.data.dataset import DEFAULT_DATA_DIR, _loaded, load_dataset, load_raw


@pytest.fixture
def cache_dir(tmp_path, monkeypatch):
    d = tmp_path / "cache"
    monkeypatch.setenv("MOTHFIT_CACHE", str(d))
    cache.set_enabled(True)  # whatever an earlier command run in this process chose (--no-cache)
    _loaded.cache_clear()  # the in-process memo would hide the on-disk cache
    yield d
    cache.set_enabled(True)
    _loaded.cache_clear()


@pytest.fixture
def folder(tmp_path):
    d = tmp_path / "data"
    shutil.copytree(DEFAULT_DATA_DIR, d)
    return d


def _entries(d):
    return sorted(d.glob("data-*.npz")) if d.is_dir() else []


def _fresh_process_load(folder, env_cache) -> str:
    code = ("from mothfit.data import load_raw; "
            f"r = load_raw({str(folder)!r}); print(r.from_cache, r.fingerprint, len(r.rows))")
    env = {**os.environ, "MOTHFIT_CACHE": str(env_cache)}
    return subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env,
                          check=True).stdout.split()


def test_hit_in_a_second_process(cache_dir, folder):
    first = load_raw(folder)
    assert not first.from_cache and len(_entries(cache_dir)) == 1
    ds = load_dataset(folder)
    hit, fp, n = _fresh_process_load(folder, cache_dir)
    assert hit == "True" and fp == ds.fingerprint and int(n) == ds.n_raw
    _loaded.cache_clear()
    again = load_raw(folder)
    assert again.from_cache
    for c in first.rows.columns:
        assert first.rows[c].to_numpy().tobytes() == again.rows[c].to_numpy().tobytes()
    pd.testing.assert_frame_equal(again.forest, first.forest, check_exact=True)
    assert load_dataset(folder).grid == ds.grid


@pytest.mark.parametrize("fmt", ["mat", "csv"])
@pytest.mark.parametrize("where", ["this process", "a new process"])
def test_a_same_size_edit_is_never_served_stale(cache_dir, tmp_path, fmt, where):
    """One tree's x rewritten in place, the file's size kept and its modification time put back
    with ``os.utime`` (``data_edits.edit_obstacle``), is read anew with its new value and a new
    fingerprint: by the in-process memo ("this process": the old folder still memoized) and by
    the on-disk cache ("a new process": the memo cleared, then a second process). A cache keyed
    on the files' (size, modification time) would serve the old data in both."""
    folder = data_copy(tmp_path / "data", fmt)
    _loaded.cache_clear()
    before = load_dataset(folder)
    n_entries = len(_entries(cache_dir))
    x = edit_obstacle(folder, fmt)
    if where == "a new process":
        _loaded.cache_clear()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # csv: source.json records the old content, no longer the source's
        raw = load_raw(folder)
        after = load_dataset(folder)
    assert not raw.from_cache
    assert after.forest["x"].iloc[TREE] == x != before.forest["x"].iloc[TREE]
    assert raw.fingerprint == after.fingerprint != before.fingerprint
    assert len(_entries(cache_dir)) == n_entries + 1
    if where == "a new process" and fmt == "mat":  # one format suffices: a second process takes seconds
        hit, fp, _ = _fresh_process_load(folder, cache_dir)
        assert hit == "True" and fp == after.fingerprint


def test_tables_folders_are_cached_too(cache_dir, tmp_path):
    from mothfit.data.dataset import convert

    convert(DEFAULT_DATA_DIR, tmp_path / "t", "csv")
    _loaded.cache_clear()
    assert load_raw(tmp_path / "t").from_cache
    (tmp_path / "t" / "obstacles.csv").write_text("x,y,r\n0,0,0.1\n1,1,0.2\n")
    _loaded.cache_clear()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # the source fingerprint no longer applies
        raw = load_raw(tmp_path / "t")
    assert not raw.from_cache and len(raw.forest) == 2


@pytest.mark.parametrize("how", ["env", "flag", "cli"])
def test_no_cache(cache_dir, folder, monkeypatch, how):
    if how == "env":
        monkeypatch.setenv("MOTHFIT_CACHE", "off")
        assert cache.cache_dir() is None
    elif how == "flag":
        cache.set_enabled(False)
    else:
        r = subprocess.run([sys.executable, "-m", "mothfit.data", "info", "--data", str(folder), "--no-cache"],
                           capture_output=True, text=True, env={**os.environ, "MOTHFIT_CACHE": str(cache_dir)})
        assert r.returncode == 0 and "(cache: off)" in r.stdout, r.stderr
        assert _entries(cache_dir) == []
        return
    assert not load_raw(folder).from_cache
    _loaded.cache_clear()
    assert not load_raw(folder).from_cache
    assert _entries(cache_dir) == []


@pytest.mark.parametrize("damage", ["garbage", "truncated", "flipped"])
def test_a_corrupt_entry_is_ignored_and_rewritten(cache_dir, folder, damage):
    good = load_dataset(folder)
    (entry,) = _entries(cache_dir)
    data = entry.read_bytes()
    if damage == "garbage":
        entry.write_bytes(b"not an npz file")
    elif damage == "truncated":
        entry.write_bytes(data[: len(data) // 2])
    else:  # one byte of the arrays' data changed: the entry's own checksum catches it
        b = bytearray(data)
        b[len(b) // 2] ^= 0xFF
        entry.write_bytes(bytes(b))
    _loaded.cache_clear()
    assert not load_raw(folder).from_cache
    assert load_dataset(folder).rows.equals(good.rows)
    _loaded.cache_clear()
    assert load_raw(folder).from_cache  # rewritten


def test_unwritable_cache_warns_once_and_still_loads(tmp_path, monkeypatch, folder):
    blocker = tmp_path / "a-file"
    blocker.write_text("")
    monkeypatch.setenv("MOTHFIT_CACHE", str(blocker / "cache"))
    _loaded.cache_clear()
    with pytest.warns(UserWarning, match="not writable"):
        ds = load_dataset(folder)
    assert ds.n_raw == 3000
    _loaded.cache_clear()


def test_store_load_prune_and_default_folder(cache_dir, monkeypatch):
    a = {"x": np.arange(5.0), "i": np.arange(3)}
    cache.store("t", "k0", a, {"note": 1})
    arrays, meta = cache.load("t", "k0")
    assert meta["note"] == 1 and np.array_equal(arrays["x"], a["x"]) and arrays["i"].dtype == a["i"].dtype
    assert cache.load("t", "other") is None
    monkeypatch.setattr(cache, "MAX_ENTRIES", 3)
    for k in range(5):
        cache.store("t", f"p{k}", a)
        os.utime(cache_dir / f"t-p{k}.npz", ns=(10**18 + k, 10**18 + k))
    cache.store("t", "last", a)
    assert len(list(cache_dir.glob("t-*.npz"))) == 3 and (cache_dir / "t-last.npz").is_file()
    monkeypatch.delenv("MOTHFIT_CACHE")
    monkeypatch.setenv("XDG_CACHE_HOME", str(cache_dir.parent / "xdg"))
    if sys.platform.startswith("linux"):
        assert cache.cache_dir() == cache_dir.parent / "xdg" / "mothfit"
    monkeypatch.setenv("MOTHFIT_CACHE", "OFF")
    assert not cache.enabled()


@pytest.mark.realdata
def test_real_data_from_the_cache_in_a_second_process(real_data_dir, tmp_path):
    """The published files are served from the cache in a second process, the same data; how
    fast is measured by analysis/bench_data.py, not here."""
    env = {**os.environ, "MOTHFIT_CACHE": str(tmp_path / "cache")}
    code = ("from mothfit.data import load_dataset, load_raw; "
            f"ds = load_dataset({str(real_data_dir)!r}); "
            f"print(load_raw({str(real_data_dir)!r}).from_cache, ds.fingerprint, ds.n_dropped)")
    cold = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    warm = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, env=env, check=True)
    c, w = cold.stdout.split(), warm.stdout.split()
    assert c[0] == "False" and w[0] == "True"
    assert c[1] == w[1] == "2541c84dd0571846" and c[2] == w[2] == "148"
