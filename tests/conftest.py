"""Shared fixtures: the published data beside the checkout (skipped when absent)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from mothfit.data import real_data_dir as _default_real_dir


def _real_dir() -> Path:
    env = os.environ.get("MOTHFIT_REAL_DATA")
    return Path(env) if env else _default_real_dir()


@pytest.fixture(scope="session")
def real_data_dir() -> Path:
    """``../shared/moth_navigation/raw`` (or ``$MOTHFIT_REAL_DATA``); skips when absent."""
    d = _real_dir()
    if not (d / "forest.mat").is_file():
        pytest.skip(f"real data not found at {d}")
    return d


@pytest.fixture(scope="session")
def real_dataset(real_data_dir):
    """The published data read once per test session."""
    from mothfit.data import load_dataset

    return load_dataset(real_data_dir)


@pytest.fixture(scope="session")
def real_samples(real_dataset):
    """State-action samples of the published data (reference conventions)."""
    from mothfit.samples import samples_from_dataset

    return samples_from_dataset(real_dataset)


# Property-based tests: the same examples on every run (derandomized), no deadline (speed is
# measured by analysis/bench_*.py, never asserted in a test).
from hypothesis import settings  # noqa: E402

settings.register_profile("mothfit", derandomize=True, deadline=None, max_examples=60,
                          print_blob=True)
settings.load_profile("mothfit")
