"""Shared fixtures: the published data beside the checkout (skipped when absent).

Every test that reads the published data takes one of the fixtures below and carries the
``realdata`` marker (``tests/test_markers.py`` checks both go together); when the data is
absent those tests skip, and the session's summary says what became of them (ran, skipped,
or only collected) and, when the data is not found, where it looked.
"""

from __future__ import annotations

import os
from collections import Counter
from pathlib import Path

import pytest

import mothfit.data.dataset as _dataset

#: The checkout ``real_data_dir`` looks beside (the one whose ``mothfit`` is imported).
CHECKOUT = Path(_dataset.__file__).resolve().parents[2]


def _real_dir() -> Path:
    """``../shared/moth_navigation/raw`` beside the checkout, or ``$MOTHFIT_REAL_DATA``."""
    return _dataset.real_data_dir()


#: The fixtures that read the published data.
REAL_FIXTURES = frozenset({"real_data_dir", "real_dataset", "real_samples", "real_design"})
#: The items the session collected (after ``-k`` / ``-m``) and those ``-k`` / ``-m`` deselected.
COLLECTED = pytest.StashKey[list]()
DESELECTED = pytest.StashKey[list]()


def pytest_deselected(items):
    if items:
        items[0].config.stash.setdefault(DESELECTED, []).extend(items)


def pytest_collection_finish(session):
    session.config.stash[COLLECTED] = list(session.items)


def realdata_fates(nodeids, reports) -> dict:
    """Each realdata test's fate from the session's reports: ``"passed"`` or ``"failed"`` (its
    call ran), ``"skipped"`` (in its setup, e.g. no data, or in its call), ``"error"`` (its
    setup failed) or ``"not run"`` (no report: ``--collect-only``, ``-x``, an interruption)."""
    fate = dict.fromkeys(nodeids, "not run")
    for rep in reports:
        nodeid, when = getattr(rep, "nodeid", None), getattr(rep, "when", None)
        if nodeid not in fate or when not in ("setup", "call", "teardown"):
            continue
        if when == "call" and fate[nodeid] != "failed":
            ran = rep.outcome != "skipped" or hasattr(rep, "wasxfail")  # an xfail ran
            fate[nodeid] = ("failed" if rep.outcome == "failed" else "passed") if ran else "skipped"
        elif when == "setup" and rep.outcome != "passed":
            fate[nodeid] = "skipped" if rep.outcome == "skipped" else "error"
        elif when == "teardown" and rep.outcome == "failed":
            fate[nodeid] = "failed"
    return fate


def realdata_summary(fate: dict, collect_only: bool, where: Path, from_env: bool) -> list[str]:
    """The session summary's lines on the realdata tests: what became of them, and where the
    data was sought when ``where`` holds no ``forest.mat``.

    Parameters
    ----------
    fate : dict
        :func:`realdata_fates` of the session's realdata tests.
    collect_only : bool
        ``--collect-only``: the tests were collected, none ran.
    where : Path
        The folder ``mothfit.data.dataset.real_data_dir`` gives.
    from_env : bool
        ``$MOTHFIT_REAL_DATA`` gave it; otherwise it is ``../shared/moth_navigation/raw`` beside
        :data:`CHECKOUT`, the only place looked without that variable (so a clone elsewhere
        finds the data only through it).
    """
    n = len(fate)
    tests = f"{n} realdata test{'' if n == 1 else 's'}"
    if collect_only:
        head = f"real data: {tests} collected, not run (--collect-only)"
    else:
        c = Counter(fate.values())
        head = (f"real data: {c['passed'] + c['failed']} of {tests} ran ({c['passed']} passed, {c['failed']} failed), "
                f"{c['skipped']} skipped" + "".join(f", {c[k]} {k}" for k in ("error", "not run") if c[k]))
    if (where / "forest.mat").is_file():
        return [f"{head}; the data in {where} ({'$MOTHFIT_REAL_DATA' if from_env else 'beside the checkout'})"]
    sought = ("the folder $MOTHFIT_REAL_DATA names" if from_env else
              f"../shared/moth_navigation/raw beside the checkout {CHECKOUT}, the only place looked when "
              "$MOTHFIT_REAL_DATA is not set")
    return [f"{head}; the data not found",
            f"real data: no forest.mat in {where} ({sought}): "
            "set MOTHFIT_REAL_DATA to the folder of the published data"]


def pytest_terminal_summary(terminalreporter, exitstatus, config):
    """The realdata tests' lines (:func:`realdata_summary`), from the session's reports."""
    items = config.stash.get(COLLECTED, [])
    real = [it.nodeid for it in items if it.get_closest_marker("realdata") is not None]
    if not real:
        return
    reports = [r for reps in terminalreporter.stats.values() for r in reps]
    lines = realdata_summary(realdata_fates(real, reports), bool(config.option.collectonly), _real_dir(),
                             bool(os.environ.get("MOTHFIT_REAL_DATA")))
    for line in lines:
        terminalreporter.write_line(line, yellow=len(lines) > 1)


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
