"""Shared fixtures: the published data beside the checkout (skipped when absent).

Every test that reads the published data takes one of the fixtures below and carries the
``realdata`` marker (``tests/test_markers.py`` checks both go together); when the data is
absent those tests skip, and the session's summary says how many and where it looked.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from mothfit.data.dataset import real_data_dir as _default_real_dir


def _real_dir() -> Path:
    """``../shared/moth_navigation/raw`` beside the checkout, or ``$MOTHFIT_REAL_DATA``."""
    return _default_real_dir()


#: The fixtures that read the published data.
REAL_FIXTURES = frozenset({"real_data_dir", "real_dataset", "real_samples", "real_design"})


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """One line on the real-data tests: how many ran or skipped, and where the data was sought."""
    items = getattr(terminalreporter, "_session", None)
    items = getattr(items, "items", []) if items is not None else []
    real = {it.nodeid for it in items if it.get_closest_marker("realdata") is not None}
    if not real:
        return
    skipped = {r.nodeid for r in terminalreporter.stats.get("skipped", []) if r.nodeid in real}
    where = _real_dir()
    if skipped and not (where / "forest.mat").is_file():
        terminalreporter.write_line(
            f"real data: {len(skipped)} of {len(real)} realdata tests SKIPPED: no forest.mat in {where} "
            "(set MOTHFIT_REAL_DATA to the folder of the published data)", yellow=True)
    else:
        terminalreporter.write_line(
            f"real data: {where}; {len(real) - len(skipped)} of {len(real)} realdata tests ran")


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
    from mothfit.data.dataset import load_dataset

    return load_dataset(real_data_dir)


@pytest.fixture(scope="session")
def real_samples(real_dataset):
    """State-action samples of the published data (reference conventions)."""
    from mothfit.data.samples import samples_from_dataset

    return samples_from_dataset(real_dataset)


@pytest.fixture(scope="session")
def real_design(real_data_dir):
    """The design matrix of the published data (Table 1's features, the defaults), built once.

    ``load_design`` memoizes in-process too, but its cache holds 8 entries and the tests in
    between load other designs; the arrays are read-only, so sharing them is safe.
    """
    from mothfit.fit.design import load_design

    return load_design(real_data_dir)


# Property-based tests: the same examples on every run (derandomized), no deadline (speed is
# measured by analysis/bench_*.py, never asserted in a test).
from hypothesis import settings  # noqa: E402

settings.register_profile("mothfit", derandomize=True, deadline=None, max_examples=60,
                          print_blob=True)
settings.load_profile("mothfit")


@pytest.fixture(scope="module")
def theta_file(tmp_path_factory):
    """A theta.json of Table 1's moth weights on the embedded synthetic data's standardization,
    as the refiners' command-line tests read it: (path, ThetaFile)."""
    from mothfit.data.dataset import DEFAULT_DATA_DIR, load_dataset
    from mothfit.fit.design import load_design
    from mothfit.fit.theta import ThetaFile, save_theta

    d = load_design(DEFAULT_DATA_DIR)
    ds = load_dataset(DEFAULT_DATA_DIR)
    tf = ThetaFile(features=tuple(d.standardization.names), theta=(0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546),
                   lam=0.0053, standardization=d.standardization.to_dict(), solver="test",
                   certificates={"kkt": 0.0}, data={"dir": ds.data_dir, "fingerprint": ds.fingerprint})
    path = tmp_path_factory.mktemp("theta") / "theta.json"
    save_theta(tf, path)
    return path, tf
