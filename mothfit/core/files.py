"""Outputs written whole or not at all, and checked before the work.

Every output goes to a temporary name beside it and is renamed when complete
(:func:`atomic_path`, :func:`write_table`, :func:`write_json`); every command checks its output
folder or file (:func:`prepare_output_dir`, :func:`prepare_output_file`) before it loads data
or computes, so that a mistake costs a second, not a run.

A command's output folder is claimed (:func:`claim_output_dir`) before any work: refused in
one line if it holds another command's results (:data:`MARKER` records which commands wrote
a folder; the files of :data:`COMMAND_OUTPUTS` tell those of earlier versions) or would
replace one of the run's inputs, unless ``--overwrite``; with ``--resume`` only a store of
the command's own is continued; and locked (:data:`LOCK`, ``flock``) while the command
writes it, against any other command or sweep. What a run of :func:`~mothfit.core.errors.run_cli`
made (folders, the marker, the lock file) is taken back if it fails before writing a result.
"""

from __future__ import annotations

import fnmatch
import json
import os
import sys
import tempfile
from contextlib import contextmanager
from pathlib import Path
from typing import Iterator, Sequence

import numpy as np
import pandas as pd

from .errors import CommandRun, InputError

__all__ = ["atomic_path", "write_table", "read_table", "write_json", "json_default", "prepare_output_dir",
           "prepare_output_file", "claim_output_dir", "check_output_dir", "add_overwrite_option", "folder_commands",
           "lock_folder", "held_by_this_run", "MARKER", "LOCK", "COMMAND_OUTPUTS", "SWEEP_COMMANDS"]


@contextmanager
def atomic_path(path: str | os.PathLike) -> Iterator[Path]:
    """Yield a temporary path beside ``path``; rename it onto ``path`` only on success.

    A failure leaves no half-written output: the temporary file is removed.
    """
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=f".{path.name}.", suffix=path.suffix + ".tmp", dir=path.parent)
    os.close(fd)
    tmp_path = Path(tmp)
    os.chmod(tmp_path, 0o666 & ~_umask())  # mkstemp makes 0600; outputs get the usual mode
    try:
        yield tmp_path
        os.replace(tmp_path, path)
    finally:
        if tmp_path.exists():
            tmp_path.unlink()


def prepare_output_dir(path: str | os.PathLike, option: str = "--out") -> Path:
    """Create the output folder ``path`` and prove it writable, before any work.

    Raises
    ------
    InputError
        One line naming ``option`` and the folder: it is a file, lies under a file, or
        cannot be created or written.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{option} {p}: exists and is not a folder")
    new = [q for q in (p, *p.parents) if not q.exists()][::-1]  # the folders made here, outermost first
    try:
        p.mkdir(parents=True, exist_ok=True)
    except (FileExistsError, NotADirectoryError):
        raise InputError(f"{option} {p}: cannot create the folder (a part of the path is a file)") from None
    except OSError as exc:
        raise InputError(f"{option} {p}: cannot create the folder ({exc.strerror or exc})") from None
    try:
        fd, probe = tempfile.mkstemp(prefix=".mothfit-write-check-", dir=p)
        os.close(fd)
        os.unlink(probe)
    except OSError as exc:
        raise InputError(f"{option} {p}: the folder is not writable ({exc.strerror or exc})") from None
    finally:
        run = CommandRun.current()
        for q in new if run is not None else ():  # a run failing before its work leaves none of them
            run.on_failure(lambda q=q: q.rmdir() if q.is_dir() and not any(q.iterdir()) else None)
    return p


def prepare_output_file(path: str | os.PathLike, option: str = "--out",
                        suffixes: Sequence[str] | None = None, overwrite: bool = True) -> Path:
    """Check an output file's suffix and that its folder can be created and written.

    The file itself is not created (it is written atomically when the work is done). Without
    ``overwrite``, a file that is a result of a command (:func:`folder_commands`) is refused.
    """
    p = Path(path)
    if suffixes is not None and p.suffix.lower() not in suffixes:
        raise InputError(f"{option} {p}: expected a {' or '.join(suffixes)} file name")
    if p.is_dir():
        raise InputError(f"{option} {p}: is a folder; expected a file name")
    if p.is_file() and not overwrite:
        for command, names in folder_commands(p.parent).items():
            if p.name in names:
                raise InputError(f"{option} {p}: a result of {_cli(command)}; choose another file name, or pass "
                                 "--overwrite to replace it")
    prepare_output_dir(p.parent if str(p.parent) else Path("."), option=f"{option} {p}: folder")
    return p




def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


_TABLE_SUFFIXES = (".csv", ".parquet")


def write_table(df: pd.DataFrame, path: str | os.PathLike) -> Path:
    """Write a frame as csv or parquet, chosen by the file's suffix, atomically."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in _TABLE_SUFFIXES:
        raise InputError(f"{path}: unknown table suffix {path.suffix!r}; expected .csv or .parquet")
    with atomic_path(path) as tmp:
        if suffix == ".csv":
            df.to_csv(tmp, index=False)
        else:
            try:
                df.to_parquet(tmp, index=False)
            except ImportError as exc:  # pyarrow is an optional extra
                raise InputError(
                    f"{path}: writing parquet needs pyarrow, the optional extra 'parquet' "
                    "(pip install 'mothfit[parquet]')"
                ) from exc
    return path


def read_table(path: str | os.PathLike) -> pd.DataFrame:
    """Read a csv or parquet table written by :func:`write_table`."""
    path = Path(path)
    if not path.is_file():
        raise InputError(f"{path}: no such file")
    suffix = path.suffix.lower()
    if suffix == ".csv":
        return pd.read_csv(path)
    if suffix == ".parquet":
        return pd.read_parquet(path)
    raise InputError(f"{path}: unknown table suffix {path.suffix!r}; expected .csv or .parquet")


def json_default(obj):
    """``json.dumps``' ``default``: numpy arrays and scalars as plain numbers and lists, paths as text."""
    if isinstance(obj, np.ndarray):
        return obj.tolist()
    if isinstance(obj, (np.integer,)):
        return int(obj)
    if isinstance(obj, (np.floating,)):
        return float(obj)
    if isinstance(obj, Path):
        return str(obj)
    raise TypeError(f"not JSON serializable: {type(obj).__name__}")


def write_json(obj, path: str | os.PathLike) -> Path:
    """Write JSON atomically (numpy scalars and arrays become plain numbers and lists)."""
    path = Path(path)
    with atomic_path(path) as tmp:
        tmp.write_text(json.dumps(obj, indent=2, default=json_default) + "\n")
    return path




# ---- a command's output folder: whose results it holds, its inputs, who writes it (issue 28) ----

#: The record of the commands that wrote a folder's results (JSON, written atomically).
MARKER = ".mothfit-out.json"
#: The file a command or a sweep holds locked (``flock``) while it writes a folder.
LOCK = ".mothfit.lock"
#: What each command writes in its output folder (``fnmatch`` patterns; ``NAME/``: a folder of its own).
COMMAND_OUTPUTS: dict[str, tuple[str, ...]] = {
    "path": ("path.csv", "theta.json", "selection.csv", "fig3.png", "fig3.pdf", "fig4.png", "fig4.pdf", "sweep_cv/",
             "sweep_bootstrap/"),
    "refine": ("theta.json", "runs.csv", "evaluation.json", "estimates.png", "traces.png", "stationary.npz",
               "sweep.json", "sweep.jsonl"),
    "evaluate": ("evaluation.json", "stationary.npz", "stationary.png", "sweep.json", "sweep.jsonl"),
    "forests": ("forests.csv", "searches.csv", "optimizer.csv", "forests.json", "sweep.json", "sweep.jsonl",
                "optimum/"),
    "data convert": ("trajectories.csv", "trajectories.parquet", "obstacles.csv", "obstacles.parquet", "source.json"),
    "synthetic": ("forest.mat", "moth-*-speed-2.mat", "theta_true.json"),
    "features": ("features_audit.csv", "features_correlation.csv", "features_distribution.png",
                 "features_by_action.png"),
}
#: The files that show which command wrote a folder without a :data:`MARKER` (earlier versions).
_SIGNS = {"path": ("path.csv", "sweep_cv/", "sweep_bootstrap/"), "refine": ("runs.csv", "estimates.png", "traces.png"),
          "evaluate": ("stationary.png",), "forests": ("forests.csv", "forests.json", "optimum/"),
          "data convert": ("source.json",), "synthetic": ("theta_true.json",), "features": ("features_audit.csv",)}
#: The command whose store (``sweep.json``) names each sweep.
SWEEP_COMMANDS = {"actor-critic runs": "refine", "simulation": "evaluate", "mothfit.forests": "forests",
                  "mothfit.forests.optimum": "forests", "cv folds": "path", "bootstrap": "path"}
#: This process's locks held for its command run: resolved folder -> file descriptor.
_HELD: dict[str, int] = {}


def _cli(command: str) -> str:
    return f"python -m mothfit.{command}"


def _bookkeeping(name: str) -> bool:
    """The marker, locks, write checks and temporary files: no command's results."""
    return (name in (MARKER, LOCK, ".sweep.lock") or name.startswith(".mothfit-write-check-")
            or (name.startswith(".") and name.endswith(".tmp")))


def _matches(entry: Path, pattern: str) -> bool:
    if pattern.endswith("/"):
        return entry.is_dir() and fnmatch.fnmatchcase(entry.name, pattern[:-1])
    return entry.is_file() and fnmatch.fnmatchcase(entry.name, pattern)


def _sweep_name(folder: Path) -> str | None:
    try:
        name = json.loads((folder / "sweep.json").read_text()).get("name")
    except (OSError, ValueError, AttributeError):
        return None
    return name if isinstance(name, str) else None


def folder_commands(folder: str | os.PathLike) -> dict[str, list[str]]:
    """The commands whose results ``folder`` holds, each with the names of its files there.

    The commands :data:`MARKER` names, and those whose files (``_SIGNS``) or store
    (:data:`SWEEP_COMMANDS`) show, for a folder an earlier version wrote; a command none of
    whose outputs is left is not named.
    """
    folder = Path(folder)
    try:
        results = sorted(e for e in folder.iterdir() if not _bookkeeping(e.name))
    except OSError:
        return {}
    try:
        marked = json.loads((folder / MARKER).read_text()).get("commands", [])
    except (OSError, ValueError, AttributeError):
        marked = []
    found = [c for c in marked if c in COMMAND_OUTPUTS]
    found += [c for c, signs in _SIGNS.items() if any(_matches(e, s) for e in results for s in signs)]
    found.append(SWEEP_COMMANDS.get(_sweep_name(folder)))
    out = {c: [e.name for e in results if any(_matches(e, m) for m in COMMAND_OUTPUTS[c])] for c in found if c}
    return {c: names for c, names in out.items() if names}


def _some(names: Sequence[str]) -> str:
    return ", ".join(names[:2]) + (f" and {len(names) - 2} more" if len(names) > 2 else "")


def check_output_dir(path: str | os.PathLike, command: str, *, inputs: Sequence[tuple[str, object]] = (),
                     overwrite: bool = False, resume: bool = False, option: str = "--out") -> None:
    """Refuse ``path`` as the output folder of ``command`` (a key of :data:`COMMAND_OUTPUTS`), now.

    Parameters
    ----------
    inputs : sequence of (flag, file)
        The run's input files (None: not given); one that the command would replace is refused.
    overwrite : bool
        Write over another command's results and the run's inputs (``--overwrite``): files of
        the command's names are replaced, no other is touched.
    resume : bool
        ``--resume``: a store (``sweep.json``) of another command is refused, even with ``overwrite``.

    Raises
    ------
    InputError
        One line naming the folder, a file and ``--overwrite`` (or, with ``resume``, the store's command).
    """
    p, mine = Path(path), COMMAND_OUTPUTS[command]
    for flag, f in inputs:
        if f is None or overwrite:
            continue
        r = Path(f).resolve()
        if (r.parent == p.resolve() and any(fnmatch.fnmatchcase(r.name, m) for m in mine if not m.endswith("/"))
                or any(r.is_relative_to(p.resolve() / m[:-1]) for m in mine if m.endswith("/"))):
            raise InputError(f"{option} {p}: would replace {flag} {f}, an input of this run; choose another folder, "
                             "or pass --overwrite to replace it")
    if not p.is_dir():
        return
    store = _sweep_name(p)
    if resume and store is not None and SWEEP_COMMANDS.get(store) != command:
        whose = _cli(SWEEP_COMMANDS[store]) if store in SWEEP_COMMANDS else f"the sweep {store!r}"
        raise InputError(f"--resume: {option} {p} holds a store of {whose} (sweep.json), not of {_cli(command)}: "
                         "--resume continues only a store of its own command; choose another folder")
    held = folder_commands(p)
    if overwrite:
        return
    for other, names in held.items():
        if other != command:
            clash = [n for n in names if any(_matches(p / n, m) for m in mine)]
            what = f"replace {_some(clash)}" if clash else "write beside them"
            raise InputError(f"{option} {p}: holds the results of {_cli(other)} ({_some(names)}); choose another "
                             f"folder, or pass --overwrite to {what}")
    if command not in held:
        clash = sorted(e.name for e in p.iterdir() if any(_matches(e, m) for m in mine))
        if clash:
            raise InputError(f"{option} {p}: holds {_some(clash)}, not written by {_cli(command)}; choose another "
                             f"folder, or pass --overwrite to replace {'it' if len(clash) == 1 else 'them'}")


def held_by_this_run(folder: str | os.PathLike) -> bool:
    """This process's command run holds the lock of ``folder`` (:func:`claim_output_dir`)."""
    return str(Path(folder).resolve()) in _HELD


def lock_folder(folder: str | os.PathLike, holder: str, option: str = "--out") -> int | None:
    """Lock ``folder`` (``flock`` on ``folder/.mothfit.lock``) for ``holder``; the descriptor to close.

    Raises
    ------
    InputError
        Another process holds it: one line naming that holder (as the lock file records it).
    """
    try:
        import fcntl
    except ImportError:  # pragma: no cover - not on POSIX: no lock
        return None
    path = Path(folder) / LOCK
    fd = os.open(path, os.O_RDWR | os.O_CREAT, 0o666 & ~_umask())
    try:
        fcntl.flock(fd, fcntl.LOCK_EX | fcntl.LOCK_NB)
    except OSError:
        os.close(fd)
        try:
            who = path.read_text().strip() or "command"
        except OSError:
            who = "command"
        raise InputError(f"{option} {folder}: another {who} is writing this folder; wait for it to end, or choose "
                         "another folder") from None
    os.ftruncate(fd, 0)
    os.write(fd, f"{holder} (pid {os.getpid()})\n".encode())
    return fd


def claim_output_dir(path: str | os.PathLike, command: str, *, inputs: Sequence[tuple[str, object]] = (),
                     overwrite: bool = False, resume: bool = False, option: str = "--out") -> Path:
    """The output folder of ``command``, checked, made, locked and recorded before any work.

    :func:`check_output_dir` (refusals), :func:`prepare_output_dir` (made and writable), the
    lock (:func:`lock_folder`; held until the command's run ends, only tried outside one) and
    ``command`` added to :data:`MARKER`. A run failing before it writes a result takes back
    the marker, the lock file and the folders made here.
    """
    p = Path(path)
    if p.exists() and not p.is_dir():
        raise InputError(f"{option} {p}: exists and is not a folder")
    check_output_dir(p, command, inputs=inputs, overwrite=overwrite, resume=resume, option=option)
    p = prepare_output_dir(p, option)
    run, key = CommandRun.current(), str(p.resolve())
    if key in _HELD:
        return p
    new_lock = not (p / LOCK).exists()
    fd = lock_folder(p, f"run of {_cli(command)}", option)
    if run is not None and fd is not None:
        _HELD[key] = fd
        run.on_exit(lambda: os.close(_HELD.pop(key)))
    elif fd is not None:  # outside a command's run: nobody else writes it now, that is all
        os.close(fd)
    _record(run, p, command, new_lock)
    if resume and run is not None:  # a Ctrl-C before the sweep starts still offers to continue the stores kept
        for store in [p, *(p / m[:-1] for m in COMMAND_OUTPUTS[command] if m.endswith("/"))]:
            _track_store(run, store)
    return p


def _record(run: CommandRun | None, p: Path, command: str, new_lock: bool) -> None:
    """``command`` added to ``p``'s :data:`MARKER`; taken back (and a new lock file) if the run
    fails before it writes a result (a file newer than the marker)."""
    marker = p / MARKER
    before = marker.read_bytes() if marker.is_file() else None
    try:
        commands = [c for c in json.loads(before or b"{}").get("commands", []) if c != command]
    except (ValueError, AttributeError):
        commands = []
    write_json({"format": "mothfit-out/1", "commands": [*commands, command],
                "last": {"command": command, "args": sys.argv[1:]}}, marker)
    t0 = marker.stat().st_mtime_ns
    if run is None:
        return

    def take_back() -> None:
        if _wrote_since(p, t0):
            return
        if before is None:
            marker.unlink(missing_ok=True)
        else:
            marker.write_bytes(before)
        if new_lock:
            (p / LOCK).unlink(missing_ok=True)

    run.on_failure(take_back)


def _wrote_since(folder: Path, t0: int, depth: int = 3) -> bool:
    """A result (no bookkeeping) in ``folder`` or below was written at or after ``t0``."""
    try:
        entries = list(os.scandir(folder))
    except OSError:
        return False
    for e in entries:
        try:
            if _bookkeeping(e.name):
                continue
            if e.is_dir(follow_symlinks=False):
                if depth > 1 and _wrote_since(Path(e.path), t0, depth - 1):
                    return True
            elif e.stat(follow_symlinks=False).st_mtime_ns >= t0:
                return True
        except OSError:
            continue
    return False


def _track_store(run: CommandRun, folder: Path) -> None:
    name = _sweep_name(folder)
    if name is None:
        return
    try:
        units = json.loads((folder / "sweep.json").read_text()).get("units", [])
        done = sum(1 for line in (folder / "sweep.jsonl").read_bytes().splitlines() if line.startswith(b'{"key"'))
    except (OSError, ValueError, AttributeError):
        return
    if done:
        run.track(name, len(units), min(done, len(units)), folder)


def add_overwrite_option(parser, what: str = "--out") -> None:
    """Add ``--overwrite`` (see :func:`check_output_dir`) to an argparse parser."""
    parser.add_argument("--overwrite", action="store_true",
                        help=f"write into {what} even where it holds another command's results or this run's "
                             "inputs: files of the same names are replaced, no other is removed")
