"""Same-size edits of one obstacle value in a copy of the synthetic data set, the file's times kept.

:func:`data_copy` copies ``mothfit/data/synthetic`` as ``.mat`` files (``forest.mat`` rewritten without
compression, so that every value sits at a fixed place in the file) or as csv tables
(``mothfit.data.dataset.convert``).  :func:`edit_obstacle` then rewrites the x coordinate of
one tree in place: the same number of trees, the same file size, and the access and
modification times put back with ``os.utime``.  A fingerprint that hashes the obstacles' count
but not their values, or a cache keyed on the files' (size, modification time), cannot tell
the edited folder from the original.
"""

from __future__ import annotations

import os
import shutil
from pathlib import Path

import numpy as np
import scipy.io

from mothfit.data.dataset import DEFAULT_DATA_DIR, convert

#: The tree whose x coordinate :func:`edit_obstacle` changes (0-based row of the forest).
TREE = 2


def data_copy(dst: Path, fmt: str) -> Path:
    """The synthetic data set copied to ``dst`` as ``"mat"`` (uncompressed forest.mat) or ``"csv"``."""
    if fmt == "csv":
        convert(DEFAULT_DATA_DIR, dst, "csv")
        return dst
    shutil.copytree(DEFAULT_DATA_DIR, dst)
    path = dst / "forest.mat"
    m = scipy.io.loadmat(path)
    forest = {c: np.asarray(m["forest"][c][0, 0], dtype=float).reshape(-1, 1) for c in ("x", "y", "r")}
    scipy.io.savemat(path, {"forest": forest}, do_compression=False, oned_as="column")
    return dst


def edit_obstacle(folder: Path, fmt: str) -> float:
    """Rewrite the x of tree :data:`TREE` in place, same size and times; return its new value.

    ``"mat"``: the value's 8 bytes (float64, little-endian, found once in the file) replaced by
    those of x + 0.125.  ``"csv"``: the first digit of x in ``obstacles.csv`` replaced by the
    next digit (mod 10).
    """
    path = folder / ("forest.mat" if fmt == "mat" else "obstacles.csv")
    st = path.stat()
    data = path.read_bytes()
    if fmt == "mat":
        x = float(np.asarray(scipy.io.loadmat(path)["forest"]["x"][0, 0], dtype=float).ravel()[TREE])
        old, new = np.float64(x).astype("<f8").tobytes(), np.float64(x + 0.125).astype("<f8").tobytes()
        assert data.count(old) == 1, "the value must sit once in the uncompressed file"
        data, value = data.replace(old, new), x + 0.125
    else:
        lines = data.decode().split("\n")
        row = lines[1 + TREE]  # after the header x,y,r
        assert row[0].isdigit(), row
        lines[1 + TREE] = str((int(row[0]) + 1) % 10) + row[1:]
        data, value = "\n".join(lines).encode(), float(lines[1 + TREE].split(",")[0])
    path.write_bytes(data)
    os.utime(path, ns=(st.st_atime_ns, st.st_mtime_ns))
    after = path.stat()
    assert (after.st_size, after.st_mtime_ns) == (st.st_size, st.st_mtime_ns)
    return value
