"""The data set's fingerprint follows every obstacle value, not the obstacles' count or the file's size.

The fingerprint is the identity theta.json files and figures record for the data they came
from: an edit of one tree's coordinate that keeps the number of trees, the file's size and its
modification time (``data_edits.edit_obstacle``) must change it, in a ``.mat`` folder (whose
fingerprint hashes the files' bytes) and in a tables folder (the hash of the parsed content,
or the source's fingerprint that ``source.json`` records for exactly that content).
"""

from __future__ import annotations

import os
import warnings

import pytest
from data_edits import TREE, data_copy, edit_obstacle

from mothfit.data.dataset import _loaded, fingerprint, load_dataset


@pytest.fixture
def no_cache(monkeypatch):
    """Neither the on-disk cache nor the in-process memo: the fingerprint from the files alone."""
    monkeypatch.setenv("MOTHFIT_CACHE", "off")
    _loaded.cache_clear()
    yield
    _loaded.cache_clear()


@pytest.mark.parametrize("fmt", ["mat", "csv"])
def test_fingerprint_changes_with_one_obstacle_value(no_cache, tmp_path, fmt):
    """One tree's x rewritten in place (same count, size and times): another fingerprint, from
    :func:`fingerprint` and from the loaded Dataset alike; a mere new modification time keeps it."""
    folder = data_copy(tmp_path / "data", fmt)
    before = load_dataset(folder)
    assert fingerprint(folder) == before.fingerprint
    os.utime(folder / ("forest.mat" if fmt == "mat" else "obstacles.csv"), ns=(10**18, 10**18))
    _loaded.cache_clear()
    assert fingerprint(folder) == before.fingerprint  # the bytes, not the file's times

    x = edit_obstacle(folder, fmt)
    _loaded.cache_clear()
    with warnings.catch_warnings():
        warnings.simplefilter("ignore")  # csv: source.json records the old content, no longer the source's
        after = load_dataset(folder)
        fp = fingerprint(folder)
    assert len(after.forest) == len(before.forest)
    assert after.forest["x"].iloc[TREE] == x != before.forest["x"].iloc[TREE]
    assert fp == after.fingerprint != before.fingerprint
