"""Units of a sweep: their parameters as plain values, their key, their seed, their size.

A unit is a small record of plain parameters: a frozen dataclass, a named tuple or a dict
whose values are str, int, float, bool, None or (nested) tuples and lists of these. Its
*key* is the canonical JSON of those parameters (sorted names, tuples written as lists); the
key names the unit in the results store and, by default, derives its seed, so that a unit's
random numbers depend on what the unit is and on the root seed alone, never on where or in
which order the units run.
"""

from __future__ import annotations

import dataclasses
import hashlib
import json
import pickle
from typing import Any, Callable, Mapping, Sequence

import numpy as np

from ..core.errors import InputError

__all__ = ["plain", "unit_params", "unit_key", "canonical", "spawn_key", "unit_seed", "unit_nbytes"]

#: How a unit's seed is derived: from its parameters (the default) or its position.
SEED_KEYS = ("params", "index")


def plain(value: Any, where: str = "value") -> Any:
    """``value`` as plain JSON-able Python: numpy scalars and arrays, tuples -> int/float/list.

    Raises
    ------
    TypeError
        For anything else (an object, a frame): a unit or a result carries plain values only.
    """
    if value is None or isinstance(value, (bool, str)):
        return value
    if isinstance(value, (int, float)):
        return value
    if isinstance(value, np.generic):
        return value.item()
    if isinstance(value, np.ndarray):
        return [plain(v, where) for v in value.tolist()]
    if isinstance(value, (tuple, list)):
        return [plain(v, where) for v in value]
    if isinstance(value, Mapping):
        return {str(k): plain(v, where) for k, v in value.items()}
    raise TypeError(f"{where} must hold plain values (str, int, float, bool, None, lists of "
                    f"these); got a {type(value).__name__}")


def unit_params(unit: Any) -> dict[str, Any]:
    """The parameters of a unit (dataclass, named tuple or dict), by name, as given.

    Tuples stay tuples here (these become the key columns of the results table); use
    :func:`plain` or :func:`unit_key` for the JSON form.
    """
    if dataclasses.is_dataclass(unit) and not isinstance(unit, type):
        out = {f.name: getattr(unit, f.name) for f in dataclasses.fields(unit)}
    elif isinstance(unit, tuple) and hasattr(unit, "_asdict"):
        out = dict(unit._asdict())
    elif isinstance(unit, Mapping):
        out = dict(unit)
    else:
        raise TypeError(f"a sweep unit is a dataclass, a named tuple or a dict of plain values; "
                        f"got a {type(unit).__name__}")
    for name, value in out.items():
        if not isinstance(name, str):
            raise TypeError(f"a sweep unit's parameter names are str; got {name!r}")
        plain(value, where=f"the unit parameter {name!r}")
    return out


def canonical(value: Any) -> str:
    """Canonical JSON of plain values: sorted names, no spaces, floats written exactly."""
    return json.dumps(plain(value), sort_keys=True, separators=(",", ":"), allow_nan=True)


def unit_key(unit: Any) -> str:
    """The key of a unit: the canonical JSON of its parameters, e.g. ``{"n":3,"seed":0}``."""
    return canonical(unit_params(unit))


def spawn_key(unit: Any, index: int, seed_key: str | Callable[[Any], Sequence[int]] = "params") -> tuple[int, ...]:
    """The ``spawn_key`` of a unit's :class:`numpy.random.SeedSequence`.

    Parameters
    ----------
    unit : dataclass, named tuple or dict
    index : int
        The unit's position in the sweep.
    seed_key : {"params", "index"} or callable
        ``"params"``: four 32-bit words of the BLAKE2b hash of :func:`unit_key` (the seed
        follows the unit whatever its position); ``"index"``: ``(index,)`` (the seed follows
        the position, as ``SeedSequence(seed, spawn_key=(i,))``); a callable: ``seed_key(unit)``,
        a tuple of ints >= 0 (e.g. ``lambda u: (u.n, u.run)``).
    """
    if callable(seed_key):
        key = tuple(int(k) for k in seed_key(unit))
        if not key or any(k < 0 for k in key):
            raise ValueError(f"seed_key(unit) must give ints >= 0. Got {key!r} for {unit_key(unit)}.")
        return key
    if seed_key == "index":
        return (int(index),)
    if seed_key == "params":
        digest = hashlib.blake2b(unit_key(unit).encode(), digest_size=16).digest()
        return tuple(int.from_bytes(digest[i:i + 4], "little") for i in range(0, 16, 4))
    raise ValueError(f"seed_key must be 'params', 'index' or a callable. Got {seed_key!r} instead.")


def check_root_seed(seed: Any) -> int:
    """The root seed as an int >= 0 (a user's ``--seed``)."""
    if isinstance(seed, (bool, np.bool_)) or not isinstance(seed, (int, np.integer)) or seed < 0:
        raise InputError(f"--seed must be an int >= 0. Got {seed!r} instead.")
    return int(seed)


def unit_seed(seed: int, unit: Any, index: int = 0,
              seed_key: str | Callable[[Any], Sequence[int]] = "params") -> np.random.SeedSequence:
    """The seed a sweep gives ``unit``: ``SeedSequence(seed, spawn_key=spawn_key(unit, index))``.

    Run one unit by hand exactly as the sweep ran it: ``fn(unit, unit_seed(seed, unit))``
    (with ``index`` too when ``seed_key="index"``).
    """
    return np.random.SeedSequence(check_root_seed(seed), spawn_key=spawn_key(unit, index, seed_key))


def unit_nbytes(unit: Any, fn: Callable | None = None, params: Mapping | None = None) -> int:
    """Bytes of the pickle of one unit: what a worker receives for it.

    Parameters
    ----------
    unit : dataclass, named tuple or dict
    fn : callable, optional
        With ``fn`` (and ``params``), the size of the whole task the runner ships: the
        function (pickled by reference: its module and name), the unit, its
        :class:`~numpy.random.SeedSequence` and the common parameters.
    params : mapping, optional

    Returns
    -------
    int
        ``len(pickle.dumps(...))`` at the highest protocol (cloudpickle for the task when it
        is installed, as joblib and dask use it).
    """
    if fn is None and params is None:
        return len(pickle.dumps(unit, protocol=pickle.HIGHEST_PROTOCOL))
    task = (fn, unit, 0, unit_seed(0, unit), dict(params or {}))
    try:
        import cloudpickle
    except ImportError:  # pragma: no cover - joblib brings it
        return len(pickle.dumps(task, protocol=pickle.HIGHEST_PROTOCOL))
    return len(cloudpickle.dumps(task, protocol=pickle.HIGHEST_PROTOCOL))
