"""The results store of a sweep: one appended line per finished unit, a manifest, resume checks.

An output folder ``DIR`` of a sweep holds

``DIR/sweep.json``
    the manifest: the sweep's name, the parameters common to all units, the root seed, how
    unit seeds are derived and every unit's parameters (written atomically, before any unit).
``DIR/sweep.jsonl``
    one JSON line per finished unit, ``{"key": ..., "result": {...}, "s": ..., "worker": ...}``,
    each written by one ``os.write`` to a file opened with ``O_APPEND`` and flushed to disk
    (``fsync``) before the next: a kill at any point loses at most the line being written,
    which shows as a last line without its newline (a *torn* line). Reading skips it (and
    any line that is not a result) and resuming cuts it off before appending, so its unit
    simply runs again.
``DIR/.mothfit.lock``
    held (``flock``) while a sweep writes the folder: a second sweep into it is refused, and
    so is any command (:func:`mothfit.core.files.claim_output_dir`, which holds it for the
    whole run of a command writing ``DIR``; the sweep of that run writes under its lock).

A sweep failing before its first unit is stored (a scheduler that cannot be reached, a
refusal, a Ctrl-C) takes back what it made: the folder, the manifest, the results file, the
lock file (:meth:`SweepStore.close` with ``discard``).

Only the process that runs :func:`~mothfit.sweep.run_sweep` (the client) writes these files;
workers return results to it.
"""

from __future__ import annotations

import json
import os
import socket
import sys
from pathlib import Path
from typing import Any, Callable, Mapping, Sequence

from ..core.errors import CommandRun, InputError
from ..core.files import LOCK, held_by_this_run, lock_folder, prepare_output_dir, write_json
from .units import canonical

__all__ = ["SweepStore", "MANIFEST", "RESULTS", "FORMAT", "refuse_held_sweep", "fresh_store"]

MANIFEST = "sweep.json"
RESULTS = "sweep.jsonl"
FORMAT = "mothfit-sweep/2"
#: Formats of earlier mothfit versions, and why they cannot be resumed.
OLD_FORMATS = {"mothfit-sweep/1": "written by mothfit 0.1, whose units named its modules by the old layout"}


def _short(value: Any, width: int = 60) -> str:
    text = canonical(value) if value is not _ABSENT else "(absent)"
    return text if len(text) <= width else text[: width - 3] + "..."


_ABSENT = object()


def read_results(path: Path) -> tuple[dict[str, dict], int, int]:
    """Results of a store file by unit key, with the byte length of its whole lines and the
    number of lines skipped (torn or not a result). The first line of a key wins."""
    try:
        data = path.read_bytes()
    except FileNotFoundError:
        return {}, 0, 0
    end = data.rfind(b"\n") + 1
    skipped = int(end < len(data))  # a torn last line
    done: dict[str, dict] = {}
    for raw in data[:end].splitlines():
        try:
            line = json.loads(raw)
            key, result = line["key"], line["result"]
            if not (isinstance(key, str) and isinstance(result, dict)):
                raise ValueError
        except (ValueError, KeyError, TypeError):
            skipped += 1
            continue
        done.setdefault(key, result)
    return done, end, skipped


class SweepStore:
    """The files of one sweep in an output folder (see the module's docstring).

    Parameters
    ----------
    folder : path
        The output folder; created if needed.
    option : str
        How a user names the folder in messages (``--out``).
    """

    def __init__(self, folder: str | os.PathLike, option: str = "--out"):
        self.folder = Path(folder)
        self.option = option
        self.manifest_path = self.folder / MANIFEST
        self.results_path = self.folder / RESULTS
        self._fd: int | None = None
        self._lock_fd: int | None = None
        self._made: list[Path] = []  # what open() created: taken back by close(discard=True)
        self._appended = 0
        self._progress = None

    # -- opening: checks against what the folder holds --------------------------------
    def open(self, manifest: Mapping[str, Any], resume: bool) -> dict[str, dict]:
        """Check the folder against ``manifest``, lock it, and return the finished results.

        Parameters
        ----------
        manifest : mapping
            ``name``, ``params``, ``seed``, ``seed_key`` and ``units`` (a list of unit
            parameter dicts) of the sweep about to run.
        resume : bool
            Continue the sweep the folder holds (skip its finished units). Without it a
            folder holding finished units is refused; a folder without a sweep starts one.

        Returns
        -------
        dict
            Unit key -> result of every finished unit of this sweep (empty for a new one).

        Raises
        ------
        InputError
            One line: the folder holds results and ``resume`` is off (suggests ``--resume``);
            a resumed sweep differs from the folder's in its name, seed, a parameter or its
            units (names what differs); the results have no manifest; another sweep holds
            the folder.
        """
        paths = (self.folder, self.manifest_path, self.results_path, self.folder / LOCK)
        made = [q for q in paths if not q.exists()]
        prepare_output_dir(self.folder, self.option)
        self._made, self._appended = made, 0
        try:
            self._take_lock()
            done, end, skipped, old = self._checked(manifest, resume)
            if skipped:
                print(f"sweep: {self.results_path}: {skipped} torn or unreadable line(s) skipped; "
                      "their units run again", file=sys.stderr, flush=True)
            if not (resume and old is not None):
                write_json(dict(manifest, format=FORMAT), self.manifest_path)
            self._open_results(end if done else 0)
        except BaseException:
            self.close(discard=True)
            raise
        keys = {canonical(u) for u in manifest["units"]}
        done = {k: v for k, v in done.items() if k in keys}
        run = CommandRun.current()  # a Ctrl-C of a command says how far its sweep got
        self._progress = run.track(manifest["name"], len(keys), len(done), self.folder) if run else None
        return done

    def check(self, manifest: Mapping[str, Any], resume: bool) -> None:
        """The checks of :meth:`open`, now, without taking or writing anything (a command
        calls it before its heavy work, so that a refusal costs nothing)."""
        if self.folder.is_dir():
            self._checked(manifest, resume)

    def _checked(self, manifest: Mapping[str, Any], resume: bool):
        done, end, skipped = read_results(self.results_path)
        old = self._read_manifest()
        where = f"{self.option} {self.folder}"
        if old is None and done:
            raise InputError(f"{where}: {RESULTS} holds results but {MANIFEST} is missing, so what they were "
                             "run with cannot be checked; move them away or choose another folder")
        if old is not None and done and not resume:
            n = sum(canonical(u) in done for u in old.get("units", []))
            raise InputError(f"{where} already holds a sweep ({n} of {len(old.get('units', []))} units done); "
                             "pass --resume to continue it, or choose another folder")
        if resume and old is not None:
            self._check_same(old, manifest, where)
        else:
            done = {}
        return done, end, skipped, old

    def _read_manifest(self) -> dict | None:
        try:
            text = self.manifest_path.read_text()
        except FileNotFoundError:
            return None
        try:
            old = json.loads(text)
            if not isinstance(old, dict):
                raise ValueError
        except ValueError:
            old = {}
        fmt = old.get("format")
        if fmt in OLD_FORMATS:
            raise InputError(f"{self.manifest_path}: a sweep of format {fmt} ({OLD_FORMATS[fmt]}); this mothfit "
                             f"continues only {FORMAT} sweeps: run again into another folder (or move it away)")
        if fmt != FORMAT:
            raise InputError(f"{self.manifest_path}: not a {FORMAT} manifest; move it away or choose "
                             "another folder")
        return old

    def _check_same(self, old: Mapping, new: Mapping, where: str) -> None:
        def refuse(what: str) -> None:
            raise InputError(f"--resume: {where} holds a sweep {what}; a resumed sweep keeps its parameters "
                             "(choose another folder for new ones)")

        if old.get("name") != new["name"]:
            refuse(f"named {old.get('name')!r}, not {new['name']!r}")
        if old.get("seed") != new["seed"]:
            refuse(f"run with seed={old.get('seed')}, not seed={new['seed']}")
        if old.get("seed_key") != new["seed_key"]:
            refuse(f"whose unit seeds come from {old.get('seed_key')!r}, not {new['seed_key']!r}")
        po, pn = old.get("params") or {}, new["params"] or {}
        for name in sorted(set(po) | set(pn)):
            a, b = po.get(name, _ABSENT), pn.get(name, _ABSENT)
            if a is _ABSENT or b is _ABSENT or canonical(a) != canonical(b):
                diff = _differences(name, a, b)[:3]
                refuse("run with " + " and ".join(f"{n}={_short(x)}" for n, x, _ in diff) + ", not "
                       + " and ".join(f"{n}={_short(y)}" for n, _, y in diff))
        ko = [canonical(u) for u in old.get("units", [])]
        kn = [canonical(u) for u in new["units"]]
        if set(ko) != set(kn):
            added, missing = [k for k in kn if k not in set(ko)], [k for k in ko if k not in set(kn)]
            example = (f"new {_cut(added[0])}" if added else f"missing {_cut(missing[0])}")
            refuse(f"of other units ({len(added)} new, {len(missing)} missing, e.g. {example})")
        if new["seed_key"] == "index" and ko != kn:
            refuse("of the same units in another order (their seeds follow their positions)")

    # -- writing ------------------------------------------------------------------------
    def _take_lock(self) -> None:
        if not held_by_this_run(self.folder):  # else the command writing the folder holds it for this sweep
            self._lock_fd = lock_folder(self.folder, "sweep", self.option)

    def _open_results(self, keep: int) -> None:
        """Open the results file for appending, cut to its first ``keep`` bytes (whole lines)."""
        fd = os.open(self.results_path, os.O_WRONLY | os.O_APPEND | os.O_CREAT, 0o666 & ~_umask())
        try:
            if os.fstat(fd).st_size != keep:
                os.ftruncate(fd, keep)
                os.fsync(fd)
        except BaseException:
            os.close(fd)
            raise
        self._fd = fd
        _fsync_dir(self.folder)

    def append(self, key: str, result: Mapping[str, Any], seconds: float | None = None,
               worker: str | None = None) -> None:
        """Append one finished unit (one ``os.write``, then ``fsync``)."""
        if self._fd is None:
            raise RuntimeError("the store is not open")
        line = {"key": key, "result": dict(result)}
        if seconds is not None:
            line["s"] = round(float(seconds), 6)
        if worker is not None:
            line["worker"] = worker
        data = (json.dumps(line, separators=(",", ":"), allow_nan=True) + "\n").encode()
        view = memoryview(data)
        while view:  # a regular file takes it in one write; loop all the same
            view = view[os.write(self._fd, view):]
        os.fsync(self._fd)
        self._appended += 1
        if self._progress is not None:
            self._progress.done += 1

    def close(self, discard: bool = False) -> None:
        """Close the results file and release the folder's lock.

        With ``discard`` (the sweep failed) and no unit stored since :meth:`open`, first
        remove what :meth:`open` created: the results file, the manifest, the lock file and
        the folder (if left empty).
        """
        if self._fd is not None:
            os.close(self._fd)
            self._fd = None
        if discard and not self._appended:
            for q in reversed(self._made):
                try:
                    if q == self.folder:
                        q.rmdir()
                    else:
                        q.unlink()
                except OSError:  # gone, or a folder holding other files: leave it
                    pass
            self._made = []
        if self._lock_fd is not None:
            os.close(self._lock_fd)
            self._lock_fd = None

    def __enter__(self) -> "SweepStore":
        return self

    def __exit__(self, *exc) -> None:
        self.close()


def _differences(name: str, a: Any, b: Any) -> list[tuple[str, Any, Any]]:
    """Where two parameter values differ, down nested mappings: ``[("config.steps", 2000, 1000)]``."""
    if not (isinstance(a, dict) and isinstance(b, dict)):
        return [(name, a, b)]
    out = []
    for k in sorted(set(a) | set(b)):
        if (k in a) != (k in b) or canonical(a[k]) != canonical(b[k]):
            out += _differences(f"{name}.{k}", a.get(k, _ABSENT), b.get(k, _ABSENT))
    return out or [(name, a, b)]


def _cut(key: str, width: int = 60) -> str:
    return key if len(key) <= width else key[: width - 3] + "..."


def _umask() -> int:
    mask = os.umask(0)
    os.umask(mask)
    return mask


def _fsync_dir(folder: Path) -> None:
    try:
        fd = os.open(folder, os.O_RDONLY)
    except OSError:  # pragma: no cover - e.g. not allowed on this platform
        return
    try:
        os.fsync(fd)
    except OSError:  # pragma: no cover
        pass
    finally:
        os.close(fd)


def worker_name() -> str:
    """``host:pid`` of this process (recorded with each unit it ran)."""
    return f"{socket.gethostname()}:{os.getpid()}"


def manifest_of(name: str, params: Mapping | None, seed: int, seed_key: str,
                units: Sequence[Mapping[str, Any]]) -> dict:
    """The manifest dict of a sweep (plain JSON values)."""
    from .units import plain

    return {"name": name, "params": plain(dict(params or {})), "seed": int(seed), "seed_key": seed_key,
            "n_units": len(units), "units": [plain(u) for u in units]}


def refuse_held_sweep(folder: str | Path, resume: bool, option: str = "--out") -> None:
    """Refuse a folder whose store holds finished units, unless ``resume``.

    The store (:class:`mothfit.sweep.SweepStore`) refuses it too, with the same words, but
    only once the sweep starts; a command calls this first, before it reads any data.
    """
    folder = Path(folder)
    if resume or not (folder / MANIFEST).is_file():
        return
    done, _, _ = read_results(folder / RESULTS)
    if done:
        raise InputError(f"{option} {folder} already holds a sweep ({len(done)} units done); pass --resume "
                         "to continue it, or choose another folder")


def fresh_store(folder: str | Path, resume: bool, log: Callable[[str], None], what: str = "units") -> None:
    """Without ``resume``, remove the store of an earlier run from ``folder`` (saying so if it
    held finished units): the command starts over, as it replaces its other outputs."""
    folder = Path(folder)
    if resume:
        return
    done, _, _ = read_results(folder / RESULTS)
    if done:
        log(f"{folder} held {len(done)} finished {what} of an earlier run; starting over (--resume continues one)")
    for name in (RESULTS, MANIFEST):
        (folder / name).unlink(missing_ok=True)
