"""Nothing a user made is lost (issue 28): every command's ``--out`` folder is checked first.

* a command refuses, in one line before any work, a folder holding another command's
  results or one of its own inputs (naming the file and ``--overwrite``); ``--resume``
  continues only a store of its own command (items 1 and 2);
* the folder's lock stops a second command of any kind while one is writing it (item 3);
* a ``--scheduler`` that cannot be reached is one line before any table is built, and leaves
  no folder, store or lock behind (item 12); so does any failure before the work (item 15);
* a Ctrl-C is one line saying how far the run got and the ``--resume`` command that
  continues it, exit status 130 (item 13; a real ``python -m mothfit.refine`` and SIGINT).

The folders are made by the commands themselves on the embedded synthetic data set, with
the tiny settings of ``tests/test_refine.py``.
"""

from __future__ import annotations

import json
import os
import re
import shlex
import shutil
import signal
import socket
import subprocess
import sys
import time

import pytest

from mothfit.cli import data, evaluate, forests, path, refine, samples
from mothfit.core.errors import InputError, run_cli
from mothfit.core.files import LOCK, MARKER
from mothfit.sweep import SweepStore, run_sweep

TINY = ["--runs", "2", "--steps", "10", "--top", "1"]


def _run(main, argv, capsys) -> tuple[int, list[str]]:
    """Exit status and the lines on stderr of ``main`` run as a command line."""
    capsys.readouterr()
    code = run_cli(main, [str(a) for a in argv])
    err = capsys.readouterr().err
    assert "Traceback" not in err, err
    return code, err.strip().splitlines()


def _one_line(main, argv, capsys) -> tuple[int, str]:
    """Exit status and the one line on stderr of ``main`` run as a command line."""
    code, err = _run(main, argv, capsys)
    assert len(err) == 1, err
    return code, err[0]


def _snapshot(folder, bookkeeping: bool = True) -> dict:
    """Every file below ``folder`` (without the record and the lock: ``bookkeeping=False``):
    its bytes and modification time."""
    return {p.relative_to(folder): (p.read_bytes(), p.stat().st_mtime_ns) for p in sorted(folder.rglob("*"))
            if p.is_file() and (bookkeeping or p.name not in (MARKER, LOCK))}


@pytest.fixture(scope="module")
def refined(theta_file, tmp_path_factory):
    """A folder written by ``python -m mothfit.refine`` (theta.json, runs.csv, its store, ...)."""
    theta, _ = theta_file
    out = tmp_path_factory.mktemp("refined") / "r"
    assert run_cli(refine.main, ["--theta", str(theta), *TINY, "--out", str(out)]) == 0
    return out


def test_refine_refuses_to_replace_its_own_input(refined, theta_file, tmp_path, capsys):
    """Item 1: ``--theta D/theta.json --out D`` would replace the moth policy by the refined one."""
    before = _snapshot(refined)
    code, line = _one_line(refine.main, ["--theta", refined / "theta.json", *TINY, "--out", refined], capsys)
    assert code == 2
    assert f"--out {refined}: would replace --theta {refined / 'theta.json'}, an input of this run" in line
    assert "--overwrite" in line
    assert _snapshot(refined) == before
    mine = tmp_path / "mine"  # a folder holding only the user's theta.json: the same refusal
    mine.mkdir()
    shutil.copy(theta_file[0], mine / "theta.json")
    code, line = _one_line(refine.main, ["--theta", mine / "theta.json", *TINY, "--out", mine], capsys)
    assert code == 2 and "would replace --theta" in line
    assert sorted(p.name for p in mine.iterdir()) == ["theta.json"]


@pytest.mark.parametrize("resume", [False, True])
def test_another_command_refuses_a_refinement_folder(refined, resume, capsys):
    """Item 2: ``python -m mothfit.path`` (or evaluate, forests) into a refinement's folder,
    with or without --resume, is one line naming the refinement and a file; nothing changes."""
    before = _snapshot(refined)
    extra = ["--resume"] if resume else []
    code, line = _one_line(path.main, ["--lambdas", "--out", refined, *extra], capsys)
    assert code == 2 and "python -m mothfit.refine" in line
    if resume:  # its store: no --overwrite continues another command's
        assert line.endswith(f"--resume: --out {refined} holds a store of python -m mothfit.refine (sweep.json), "
                             "not of python -m mothfit.path: --resume continues only a store of its own command; "
                             "choose another folder")
    else:
        assert f"--out {refined}: holds the results of python -m mothfit.refine (" in line
        assert line.endswith("choose another folder, or pass --overwrite to replace theta.json")
    theta = refined / "theta.json"
    code, line = _one_line(evaluate.main, ["--theta", theta, "--simulate", "--out", refined, *extra], capsys)
    assert code == 2 and "python -m mothfit.refine" in line
    code, line = _one_line(forests.main, ["--policies", theta, "--out", refined, *extra], capsys)
    assert code == 2 and "python -m mothfit.refine" in line
    code, line = _one_line(samples.main, ["--out", refined / "runs.csv"], capsys)
    assert code == 2 and f"--out {refined / 'runs.csv'}: a result of python -m mothfit.refine" in line
    assert _snapshot(refined) == before


def test_a_folder_of_an_earlier_version_is_known_by_its_files(refined, tmp_path, capsys):
    """Without the record (:data:`MARKER`) of the commands, the files tell (the store's name,
    or the command's own files): the same refusals."""
    whole, stopped = tmp_path / "whole", tmp_path / "stopped"
    shutil.copytree(refined, whole)
    (whole / MARKER).unlink()
    stopped.mkdir()  # a refinement stopped during its runs: its store only
    for name in ("sweep.json", "sweep.jsonl"):
        shutil.copy(whole / name, stopped / name)
    for folder in (whole, stopped, whole):
        code, line = _one_line(path.main, ["--lambdas", "--out", folder], capsys)
        assert code == 2 and "holds the results of python -m mothfit.refine" in line and "--overwrite" in line
        for name in ("sweep.json", "sweep.jsonl"):  # last, a refinement without a store (--method exact)
            (whole / name).unlink(missing_ok=True)


def test_overwrite_writes_beside_and_never_removes(refined, tmp_path, capsys):
    """``--overwrite`` lets a command write into another's folder: its own files are added,
    every file it does not write is left as it was; the record names both commands."""
    folder = tmp_path / "both"
    shutil.copytree(refined, folder)
    before = _snapshot(folder, bookkeeping=False)
    code, line = _one_line(data.main, ["convert", "--data", tmp_path / "none", "--out", folder], capsys)
    assert code == 2 and "holds the results of python -m mothfit.refine" in line
    from mothfit.data.dataset import DEFAULT_DATA_DIR

    assert run_cli(data.main, ["convert", "--data", str(DEFAULT_DATA_DIR), "--out", str(folder), "--overwrite"]) == 0
    after = _snapshot(folder, bookkeeping=False)
    assert {k: v for k, v in after.items() if k in before} == before
    assert {k.name for k in after} - {k.name for k in before} == {"trajectories.csv", "obstacles.csv", "source.json"}
    assert json.loads((folder / MARKER).read_text())["commands"] == ["refine", "data convert"]


def _closed_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


@pytest.mark.parametrize("scheduler", ["nonsense:9", "closed"])
def test_an_unreachable_scheduler_is_one_line_and_leaves_nothing(scheduler, tmp_path, capsys):
    """Item 12: refused before any table is built, without a folder, a store or a lock (the
    input files do not exist: a command reading them first would name them instead)."""
    pytest.importorskip("distributed")
    address = f"tcp://127.0.0.1:{_closed_port()}" if scheduler == "closed" else scheduler
    theta = tmp_path / "missing" / "theta.json"
    runs = {refine.main: ["--theta", theta, *TINY], path.main: ["--lambdas", "1e-2", "--data", theta.parent],
            evaluate.main: ["--theta", theta, "--simulate"], forests.main: ["--policies", theta]}
    for i, (main, argv) in enumerate(runs.items()):
        code, line = _one_line(main, [*argv, "--out", tmp_path / f"out{i}", "--scheduler", address], capsys)
        assert code == 2 and f"--scheduler {address}: " in line, line
        assert ("unknown host 'nonsense'" if scheduler != "closed" else "no dask scheduler reached") in line
    assert list(tmp_path.iterdir()) == []
    with pytest.raises(InputError, match=re.escape(f"--scheduler {address}")):  # the library: the same, no store
        run_sweep(_draw, [{"i": 0}], seed=0, backend="dask", scheduler=address, store=tmp_path / "s", progress=False)
    assert list(tmp_path.iterdir()) == []


def _draw(unit, seed):
    return {"x": float(unit["i"])}


def _fail(unit, seed):
    raise RuntimeError("the unit fails")


def _sigint(unit, seed):
    return {"ignored": signal.getsignal(signal.SIGINT) == signal.SIG_IGN}


@pytest.mark.parametrize("backend", ["serial", "loky", "dask"])
def test_workers_leave_ctrl_c_to_the_client(backend):
    """A terminal's Ctrl-C reaches the worker processes too: loky's and a local:N cluster's
    ignore it (no tracebacks of theirs around the client's one line); the client keeps it."""
    if backend == "dask":
        pytest.importorskip("distributed")
    kw = {"scheduler": "local:2"} if backend == "dask" else {"n_jobs": 2}  # one worker: joblib runs them here
    # a session started in the background inherits SIGINT ignored: give this process Python's
    # own handler first, as a terminal's session has it, so the check sees what the sweep does
    inherited = signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        table = run_sweep(_sigint, [{"i": 0}, {"i": 1}], seed=0, backend=backend, progress=False, **kw)
        assert table["ignored"].tolist() == [backend != "serial"] * 2
        assert signal.getsignal(signal.SIGINT) is signal.default_int_handler
    finally:
        signal.signal(signal.SIGINT, inherited)


def test_a_sweep_failing_before_its_first_unit_leaves_no_store(tmp_path):
    with pytest.raises(RuntimeError, match="the unit fails"):
        run_sweep(_fail, [{"i": 0}], seed=0, backend="serial", store=tmp_path / "s", progress=False)
    assert list(tmp_path.iterdir()) == []
    kept = tmp_path / "kept"  # a folder that was there: left as it was, empty
    kept.mkdir()
    with pytest.raises(RuntimeError):
        run_sweep(_fail, [{"i": 0}], seed=0, backend="serial", store=kept, progress=False)
    assert list(kept.iterdir()) == []


def test_an_early_failure_leaves_no_empty_out_folder(tmp_path, capsys):
    """Item 15: a command failing before its work takes back the folders it made, its record
    and its lock; a folder that was there stays as it was."""
    missing = tmp_path / "missing"
    code, line = _one_line(refine.main, ["--theta", missing / "theta.json", "--out", tmp_path / "a" / "b"], capsys)
    assert code == 2 and "theta.json" in line
    code, err = _run(path.main, ["--data", missing, "--out", tmp_path / "p"], capsys)
    assert code == 2 and str(missing) in err[-1]
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    empty = tmp_path / "empty"
    empty.mkdir()
    code, _ = _run(path.main, ["--data", missing, "--out", empty], capsys)
    assert code == 2 and list(empty.iterdir()) == []


# ---- a real run, stopped: the lock (item 3) and Ctrl-C (item 13) ----------------------------

#: A refinement long enough to be caught at work: 200 runs, one at a time.
LONG = ["--runs", "200", "--steps", "100000", "--top", "1", "--n-jobs", "1"]


def _sigint_as_at_a_terminal() -> None:
    """In the child before it starts Python: SIGINT's default action, so that Python installs its
    KeyboardInterrupt handler even when this session was started with SIGINT ignored (a
    background job of a shell, as CI may start it)."""
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.fixture(scope="module")
def running(theta_file, tmp_path_factory):
    """``python -m mothfit.refine`` at work in a fresh process (its folder, its stderr file)."""
    tmp = tmp_path_factory.mktemp("running")
    out, err = tmp / "r", tmp / "stderr.txt"
    args = ["--theta", str(theta_file[0]), *LONG, "--out", str(out)]
    with open(err, "w") as fh:
        proc = subprocess.Popen([sys.executable, "-m", "mothfit.refine", *args], stdout=subprocess.PIPE,
                                stderr=fh, text=True, cwd=tmp, preexec_fn=_sigint_as_at_a_terminal)
    yield proc, out, err, args
    if proc.poll() is None:
        proc.send_signal(signal.SIGINT)
        proc.communicate()


def _wait(proc, ready) -> None:
    while not ready():
        assert proc.poll() is None, "the command ended before it was caught at work"
        time.sleep(0.1)


def test_no_command_writes_a_folder_another_is_writing(running, capsys):
    """Item 3: while a refinement writes its folder (its record is there, its lock held),
    any other command into it is one line naming the writer, even with --overwrite."""
    proc, out, _, _ = running
    _wait(proc, lambda: (out / MARKER).is_file())
    writer = f"another run of python -m mothfit.refine (pid {proc.pid}) is writing this folder"
    code, line = _one_line(path.main, ["--lambdas", "--out", out, "--overwrite"], capsys)
    assert code == 2 and f"--out {out}: {writer}" in line
    code, line = _one_line(refine.main, ["--theta", out.parent / "none.json", *TINY, "--out", out], capsys)
    assert code == 2 and writer in line
    with pytest.raises(InputError, match="another run of python -m mothfit.refine"):  # nor does a sweep
        SweepStore(out).open({"name": "x", "params": {}, "seed": 0, "seed_key": "params", "units": []}, False)


def test_ctrl_c_is_one_line_with_the_resume_command(running):
    """Item 13: SIGINT once the first run is stored: exit 130, no traceback, one line saying
    how far it got and the command that continues it, the finished runs kept."""
    proc, out, err, args = running
    _wait(proc, lambda: (out / "sweep.jsonl").is_file() and (out / "sweep.jsonl").stat().st_size > 0)
    proc.send_signal(signal.SIGINT)
    stdout, _ = proc.communicate()
    lines = err.read_text().strip().splitlines()
    assert proc.returncode == 130 and stdout == "" and "Traceback" not in err.read_text(), lines
    assert all(ln.startswith(("refine: ", "sweep actor-critic runs: ", "mothfit.refine: warning: "))
               for ln in lines[:-1]), lines
    m = re.fullmatch(r"mothfit\.refine: interrupted after (\d+) of 200 units of 'actor-critic runs'; "
                     r"continue with: python -m mothfit\.refine (.*)", lines[-1])
    assert m, lines[-1]
    assert shlex.split(m[2]) == [*args, "--resume"]
    done = len((out / "sweep.jsonl").read_text().splitlines())
    assert int(m[1]) == done >= 1
    assert not (out / "theta.json").exists() and (out / LOCK).is_file()
    assert os.listdir(out) and json.loads((out / MARKER).read_text())["commands"] == ["refine"]
