"""A cache of parsed data folders on disk, keyed by the content hash of their files.

Parsing the six published ``.mat`` files takes seconds in every process; this keeps the
parsed arrays in a cache folder so that the next process reads them in milliseconds:

* the folder is ``$MOTHFIT_CACHE``, or the platform's user cache folder
  (``$XDG_CACHE_HOME/mothfit`` or ``~/.cache/mothfit`` on Linux, ``~/Library/Caches/mothfit``
  on macOS, ``%LOCALAPPDATA%\\mothfit\\Cache`` on Windows); ``MOTHFIT_CACHE=off`` (or ``0``,
  ``no``, ``false``, ``none``) or :func:`set_enabled` (``False``; the tools' ``--no-cache``)
  turns it off;
* an entry is one uncompressed ``.npz`` (no pickles) named by the SHA-256 of what it was
  parsed from (the caller hashes the input files' names and bytes and a parser version), so
  a changed file gives another key and is never served stale;
* an entry also holds the SHA-256 of its own arrays, checked on every read: a corrupt or
  truncated entry is ignored (the caller parses again and rewrites it);
* entries are written to a temporary name and renamed; at most :data:`MAX_ENTRIES` are kept
  (the least recently used go first); a cache folder that cannot be written is skipped with
  one warning, never an error.
"""

from __future__ import annotations

import hashlib
import json
import os
import sys
import warnings
from pathlib import Path

import numpy as np

from ..core.files import atomic_path

__all__ = [
    "MAX_ENTRIES", "cache_dir", "enabled", "set_enabled", "file_digest", "load", "store",
    "add_cache_option", "apply_cache_option",
]

#: Entries kept in the cache folder (least recently used removed first).
MAX_ENTRIES: int = 32
_OFF = {"off", "0", "no", "false", "none"}
_enabled = True
_warned: set[str] = set()


def set_enabled(flag: bool) -> None:
    """Turn the cache on or off for this process (``--no-cache``); the environment still rules
    when it says ``MOTHFIT_CACHE=off``."""
    global _enabled
    _enabled = bool(flag)


def _default_dir() -> Path:
    home = Path.home()
    if sys.platform == "darwin":
        return home / "Library" / "Caches" / "mothfit"
    if os.name == "nt":
        base = os.environ.get("LOCALAPPDATA") or str(home / "AppData" / "Local")
        return Path(base) / "mothfit" / "Cache"
    xdg = os.environ.get("XDG_CACHE_HOME")
    return (Path(xdg) if xdg and Path(xdg).is_absolute() else home / ".cache") / "mothfit"


def cache_dir() -> Path | None:
    """The cache folder, or None when the cache is off (``MOTHFIT_CACHE=off``, ``--no-cache``)."""
    env = os.environ.get("MOTHFIT_CACHE", "").strip()
    if not _enabled or env.lower() in _OFF:
        return None
    return Path(env).expanduser() if env else _default_dir()


def enabled() -> bool:
    return cache_dir() is not None


def file_digest(paths, tag: str) -> str:
    """SHA-256 (hex) of ``tag`` and each file's name and bytes, in order."""
    h = hashlib.sha256(tag.encode())
    for p in paths:
        p = Path(p)
        h.update(p.name.encode())
        h.update(p.read_bytes())
    return h.hexdigest()


def _checksum(arrays: dict[str, np.ndarray], meta: str) -> str:
    h = hashlib.sha256(meta.encode())
    for k in sorted(arrays):
        a = np.ascontiguousarray(arrays[k])
        h.update(f"{k}:{a.dtype.str}:{a.shape}".encode())
        h.update(a.tobytes())
    return h.hexdigest()


def _entry(kind: str, key: str) -> Path | None:
    d = cache_dir()
    return None if d is None else d / f"{kind}-{key}.npz"


def load(kind: str, key: str) -> tuple[dict[str, np.ndarray], dict] | None:
    """The arrays and metadata stored under ``(kind, key)``, or None (absent, off or corrupt)."""
    path = _entry(kind, key)
    if path is None or not path.is_file():
        return None
    try:
        with np.load(path, allow_pickle=False) as z:
            arrays = {k: z[k] for k in z.files}
        meta = str(arrays.pop("__meta__"))
        checksum = str(arrays.pop("__sha256__"))
        if checksum != _checksum(arrays, meta):
            return None
        doc = json.loads(meta)
        if doc.get("key") != key:
            return None
    except Exception:  # a truncated or foreign file: ignored, parsed again, rewritten
        return None
    try:
        os.utime(path)  # recently used
    except OSError:
        pass
    return arrays, doc


def store(kind: str, key: str, arrays: dict[str, np.ndarray], meta: dict | None = None) -> Path | None:
    """Write an entry atomically; None when the cache is off or its folder not writable."""
    path = _entry(kind, key)
    if path is None:
        return None
    doc = json.dumps({**(meta or {}), "key": key, "kind": kind}, sort_keys=True)
    arrays = {k: np.ascontiguousarray(v) for k, v in arrays.items()}
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(path) as tmp:
            with open(tmp, "wb") as fh:
                np.savez(fh, __meta__=np.array(doc), __sha256__=np.array(_checksum(arrays, doc)), **arrays)
        _prune(path.parent)
    except OSError as exc:
        where = str(path.parent)
        if where not in _warned:
            _warned.add(where)
            warnings.warn(f"mothfit cache {where}: not writable ({exc.strerror or exc}); "
                          "parsed data is not cached (set MOTHFIT_CACHE to another folder, or off)",
                          stacklevel=2)
        return None
    return path


def _prune(folder: Path) -> None:
    entries = []
    for p in folder.glob("*-*.npz"):
        try:
            entries.append((p.stat().st_mtime_ns, p))
        except OSError:
            continue
    for _, p in sorted(entries, reverse=True)[MAX_ENTRIES:]:
        try:
            p.unlink()
        except OSError:
            pass


def add_cache_option(parser) -> None:
    """Add ``--no-cache`` to an argparse parser (see :func:`apply_cache_option`)."""
    parser.add_argument("--no-cache", action="store_true",
                        help="parse the data files again instead of reading the parsed-data cache "
                             "($MOTHFIT_CACHE, default the user cache folder; MOTHFIT_CACHE=off does the same)")


def apply_cache_option(args) -> None:
    """Turn the cache off for this process when ``args.no_cache`` is set."""
    if getattr(args, "no_cache", False):
        set_enabled(False)
