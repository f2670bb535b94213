"""Heavy data built where the units run: a per-process memo, keyed by what defines it.

A unit ships a small specification (a forest's layout and size, a data folder's name,
theta), never the heavy object computed from it (a state-space table of gigabytes). The unit
function asks :func:`worker_cache` for that object; the first unit of a worker process that
needs it builds it, the next units of the same process get the same object back::

    def evaluate_unit(unit, seed):
        table = worker_cache(("table", unit.layout, unit.n), lambda: build_table(unit.layout, unit.n))
        ...

The memo lives in the worker process: a loky worker keeps it for the next units and the
next sweeps of the session (until loky retires an idle worker, after 5 minutes), a dask
worker for its lifetime, the threads backend shares one memo between its threads (the
object is built once; the other threads wait for it). It keeps the ``MOTHFIT_WORKER_CACHE_ITEMS``
(default 2) most recently used objects and drops the oldest: give the units that share a
heavy object neighbouring places in the sweep (sort them by its key) so that each worker
builds it about once.

A *recipe* names the builder instead: ``{"builder": "module:function", "args": {...}}`` (plain
arguments); :func:`worker_build` imports the function where the unit runs and memoizes what
it returns under the recipe. A sweep's common parameters can carry a recipe, so a library
function can ship "how to build the world" without importing the module that builds it.
"""

from __future__ import annotations

import importlib
import os
import threading
from collections import OrderedDict
from typing import Any, Callable, Hashable, Mapping

__all__ = ["worker_cache", "worker_build", "call_recipe", "clear_worker_cache", "worker_cache_info", "cache_capacity"]

_ENV = "MOTHFIT_WORKER_CACHE_ITEMS"
_DEFAULT_ITEMS = 2

_lock = threading.Lock()
_items: "OrderedDict[Hashable, Any]" = OrderedDict()
_building: dict[Hashable, threading.Lock] = {}
_stats = {"hits": 0, "builds": 0, "dropped": 0}


def cache_capacity() -> int:
    """Objects a process keeps: ``$MOTHFIT_WORKER_CACHE_ITEMS`` (an int >= 1), default 2."""
    text = os.environ.get(_ENV, "")
    try:
        n = int(text) if text.strip() else _DEFAULT_ITEMS
    except ValueError:
        n = _DEFAULT_ITEMS
    return max(1, n)


def worker_cache(key: Hashable, builder: Callable[[], Any]) -> Any:
    """The object of ``key`` in this process, built by ``builder()`` on first use.

    Parameters
    ----------
    key : hashable
        What defines the object, e.g. ``("table", "paper", 8, 6.6)``: plain values only, so
        that equal specifications on any worker give equal keys.
    builder : callable
        Called with no argument, once per process and key (while the object stays in the memo).

    Returns
    -------
    object
        The same object for every later call with ``key`` in this process: treat it as
        read-only (units of the threads backend share it).

    Notes
    -----
    An exception in ``builder`` propagates and leaves nothing in the memo.
    """
    with _lock:
        if key in _items:
            _items.move_to_end(key)
            _stats["hits"] += 1
            return _items[key]
        gate = _building.setdefault(key, threading.Lock())
    with gate:  # one build per key; other threads asking for it wait here
        with _lock:
            if key in _items:
                _items.move_to_end(key)
                _stats["hits"] += 1
                return _items[key]
        value = builder()
        with _lock:
            _items[key] = value
            _stats["builds"] += 1
            while len(_items) > cache_capacity():
                _items.popitem(last=False)
                _stats["dropped"] += 1
            _building.pop(key, None)
    return value


def worker_build(recipe: Mapping[str, Any]) -> Any:
    """What ``recipe`` builds, once per process: :func:`worker_cache` keyed by the recipe.

    Parameters
    ----------
    recipe : mapping
        ``{"builder": "package.module:function", "args": {...}}``; ``function(**args)`` is
        called on first use (the args are plain values: they are the memo's key).
    """
    from .units import canonical

    args = dict(recipe.get("args") or {})
    return worker_cache(("recipe", str(recipe["builder"]), canonical(args)), lambda: call_recipe(recipe))


def call_recipe(recipe: Mapping[str, Any]) -> Any:
    """``function(**args)`` of a recipe, now (no memo): the function imported by its name."""
    module, _, name = str(recipe["builder"]).partition(":")
    return getattr(importlib.import_module(module), name)(**dict(recipe.get("args") or {}))


def clear_worker_cache() -> None:
    """Drop every object of this process's memo and reset its counters."""
    with _lock:
        _items.clear()
        _building.clear()
        for k in _stats:
            _stats[k] = 0


def worker_cache_info() -> dict[str, int]:
    """This process's memo: ``{"items", "hits", "builds", "dropped", "pid"}``."""
    with _lock:
        return {"items": len(_items), **_stats, "pid": os.getpid()}
