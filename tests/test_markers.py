"""Every test that reads the published data says so with the ``realdata`` marker.

Without the marker a real-data test skips silently when the data is absent (and cannot be
selected with ``-m realdata``); the session summary's lines count only marked tests, and say
what became of them and where the data was sought (``tests/conftest.py``).

The checks look at the whole of ``tests/``, whatever the run: the session's own items when it
collected all of it (the deselected ones included), else a ``pytest --collect-only`` of
``tests/`` in a subprocess (about as long as the collection of the suite, 5-20 s).
"""

from __future__ import annotations

import ast
import json
import os
import subprocess
import sys
from pathlib import Path
from types import SimpleNamespace

import pytest
from conftest import CHECKOUT, COLLECTED, DESELECTED, REAL_FIXTURES, realdata_fates, realdata_summary

TESTS = Path(__file__).resolve().parent

#: A pytest plugin writing (node id, fixtures, marked) of every collected test to $MOTHFIT_ITEMS_JSON.
_DUMP_PLUGIN = '''
import json, os

def pytest_collection_finish(session):
    rows = [[it.nodeid, sorted(getattr(it, "fixturenames", ())), it.get_closest_marker("realdata") is not None]
            for it in session.items]
    with open(os.environ["MOTHFIT_ITEMS_JSON"], "w") as f:
        json.dump(rows, f)
'''


def _whole_suite(config) -> bool:
    """The session collected all of tests/ (then -k / -m only deselected some of it)."""
    here = config.invocation_params.dir
    return any((here / a.split("::")[0]).resolve() in (TESTS, TESTS.parent) for a in config.args)


def _pytest(args, env=None) -> subprocess.CompletedProcess:
    """``python -m pytest args`` from the checkout, no cache written; ``env`` added to the environment."""
    full = {k: v for k, v in os.environ.items() if k != "MOTHFIT_REAL_DATA"} | (env or {})
    return subprocess.run([sys.executable, "-m", "pytest", "-p", "no:cacheprovider", *args], cwd=TESTS.parent,
                          env=full, capture_output=True, text=True)


@pytest.fixture(scope="module")
def suite(request, tmp_path_factory) -> list[tuple[str, frozenset, bool]]:
    """(node id, fixtures, marked realdata) of every test of tests/."""
    config = request.config
    if _whole_suite(config):
        items = config.stash.get(COLLECTED, []) + config.stash.get(DESELECTED, [])
        return [(it.nodeid, frozenset(getattr(it, "fixturenames", ())), it.get_closest_marker("realdata") is not None)
                for it in items]
    tmp = tmp_path_factory.mktemp("collect")
    (tmp / "mothfit_items_dump.py").write_text(_DUMP_PLUGIN)
    out = tmp / "items.json"
    path = os.pathsep.join([str(tmp), os.environ.get("PYTHONPATH", "")])
    res = _pytest(["--collect-only", "-q", "-p", "mothfit_items_dump", "tests"],
                  env={"PYTHONPATH": path, "MOTHFIT_ITEMS_JSON": str(out)})
    assert res.returncode == 0, res.stdout[-2000:] + res.stderr[-2000:]
    return [(nodeid, frozenset(fx), marked) for nodeid, fx, marked in json.loads(out.read_text())]


def test_every_real_data_test_carries_the_marker(suite):
    """A test takes a real-data fixture (directly or through another fixture) exactly when it
    is marked ``realdata``: unmarked, it would skip unseen; marked without one, it would fail
    rather than skip where the data is absent."""
    uses_real = {nodeid for nodeid, fx, _ in suite if REAL_FIXTURES & fx}
    marked = {nodeid for nodeid, _, m in suite if m}
    unmarked, needless = sorted(uses_real - marked), sorted(marked - uses_real)
    assert not unmarked, f"real-data tests without @pytest.mark.realdata: {unmarked}"
    assert not needless, f"realdata tests that take no real-data fixture: {needless}"


def test_the_check_sees_the_real_data_tests(suite):
    """The check above looked at the whole suite: every test file of tests/ is in it (none
    skips at import here), real-data tests are among them in several files, and every fixture
    of ``REAL_FIXTURES`` is taken by one of them."""
    files = {nodeid.split("::")[0] for nodeid, _, _ in suite}
    assert files == {f"tests/{p.name}" for p in TESTS.glob("test_*.py")}
    real = [(nodeid, fx) for nodeid, fx, _ in suite if REAL_FIXTURES & fx]
    assert len({nodeid.split("::")[0] for nodeid, _ in real}) >= 5
    assert set().union(*(fx for _, fx in real)) >= REAL_FIXTURES


def test_real_fixtures_are_every_fixture_reading_the_data():
    """``REAL_FIXTURES`` is every fixture of conftest.py that takes ``real_data_dir``, directly
    or through another (a new one left out would let its tests go unmarked)."""
    tree = ast.parse((TESTS / "conftest.py").read_text())
    fixtures = {f.name: {a.arg for a in f.args.args} for f in tree.body if isinstance(f, ast.FunctionDef)
                and any("fixture" in ast.unparse(d) for d in f.decorator_list)}
    reading = {"real_data_dir"}
    while True:
        more = {name for name, args in fixtures.items() if args & reading} - reading
        if not more:
            break
        reading |= more
    assert reading == REAL_FIXTURES


def _reports(*rows):
    return [SimpleNamespace(nodeid=n, when=w, outcome=o, **({"wasxfail": ""} if x else {})) for n, w, o, x in rows]


def test_the_summary_counts_what_became_of_the_realdata_tests(tmp_path):
    """Each test's fate is read from its reports (a skip in setup or in the call, a setup
    error, a teardown failure, an xfail that ran, no report at all), and the line counts them;
    with the data found it names the folder and how it was found."""
    reports = _reports(("a", "setup", "passed", 0), ("a", "call", "passed", 0), ("a", "teardown", "passed", 0),
                       ("b", "setup", "skipped", 0), ("c", "setup", "passed", 0), ("c", "call", "failed", 0),
                       ("d", "setup", "failed", 0), ("e", "setup", "passed", 0), ("e", "call", "skipped", 0),
                       ("f", "setup", "passed", 0), ("f", "call", "passed", 0), ("f", "teardown", "failed", 0),
                       ("g", "setup", "passed", 0), ("g", "call", "skipped", 1), ("x", "call", "failed", 0))
    reports.append(SimpleNamespace(nodeid="a", message="a warning"))  # the stats hold warnings too
    fate = realdata_fates(["a", "b", "c", "d", "e", "f", "g", "h"], reports)
    assert fate == {"a": "passed", "b": "skipped", "c": "failed", "d": "error", "e": "skipped", "f": "failed",
                    "g": "passed", "h": "not run"}
    (tmp_path / "forest.mat").write_bytes(b"")
    assert realdata_summary(fate, False, tmp_path, True) == [
        f"real data: 4 of 8 realdata tests ran (2 passed, 2 failed), 2 skipped, 1 error, 1 not run; "
        f"the data in {tmp_path} ($MOTHFIT_REAL_DATA)"]
    assert realdata_summary({"a": "not run"}, True, tmp_path, False) == [
        f"real data: 1 realdata test collected, not run (--collect-only); the data in {tmp_path} (beside the checkout)"]


def test_the_summary_says_where_it_looked_for_missing_data(tmp_path):
    """Without the data: where it looked, and the variable to set; without $MOTHFIT_REAL_DATA,
    that the place beside the checkout is the only one looked in (a clone elsewhere needs the
    variable)."""
    fate = dict.fromkeys(["a", "b"], "skipped")
    head, where = realdata_summary(fate, False, tmp_path, True)
    assert head == "real data: 0 of 2 realdata tests ran (0 passed, 0 failed), 2 skipped; the data not found"
    assert where == (f"real data: no forest.mat in {tmp_path} (the folder $MOTHFIT_REAL_DATA names): "
                     "set MOTHFIT_REAL_DATA to the folder of the published data")
    _, where = realdata_summary(fate, False, tmp_path, False)
    assert where == (f"real data: no forest.mat in {tmp_path} (../shared/moth_navigation/raw beside the checkout "
                     f"{CHECKOUT}, the only place looked when $MOTHFIT_REAL_DATA is not set): "
                     "set MOTHFIT_REAL_DATA to the folder of the published data")


def test_the_session_summary_under_collect_only(tmp_path):
    """``pytest --collect-only`` on two realdata tests, $MOTHFIT_REAL_DATA an empty folder:
    the summary says they were collected, not run, and where the data was sought."""
    empty = tmp_path / "empty"
    empty.mkdir()
    res = _pytest(["--collect-only", "-q", "-m", "realdata", "tests/test_data.py"],
                  env={"MOTHFIT_REAL_DATA": str(empty)})
    assert res.returncode == 0, res.stdout + res.stderr
    lines = [line for line in res.stdout.splitlines() if line.startswith("real data:")]
    assert lines == ["real data: 2 realdata tests collected, not run (--collect-only); the data not found",
                     f"real data: no forest.mat in {empty} (the folder $MOTHFIT_REAL_DATA names): "
                     "set MOTHFIT_REAL_DATA to the folder of the published data"], res.stdout
