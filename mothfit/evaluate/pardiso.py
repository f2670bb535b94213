"""Sparse LU by MKL PARDISO, for the stationary solves of large chains (optional extra ``[pardiso]``).

The stationary solve of the experimental forest's 362,395-cell chain factorizes a sparse
matrix whose pattern never changes: four moves per cell, whatever theta. SuperLU (the
default, ``mothfit.evaluate.stationary``) redoes its symbolic work at every factorization and runs on
one core; PARDISO, from Intel's oneMKL (``pip install 'mothfit[pardiso]'``, which installs the
``mkl`` wheel), orders the unknowns once per pattern (METIS), keeps that analysis, and
factorizes the numbers on every core. On this project's benchmark machine that made the
factorization about five times faster (``docs/benchmarks.md``, section ``pardiso``).

This module is a thin ``ctypes`` binding of the one routine ``pardiso`` (real unsymmetric
matrices, ``mtype = 11``, zero-based CSR): :class:`PardisoLU` answers ``solve(b, trans)`` as
a SuperLU does, so :class:`mothfit.evaluate.stationary.StationarySolve` reuses it for the Poisson solves.
The library is looked for only when a factorization is asked for.

Notes
-----
One analysis (phase 11) serves every matrix of the same pattern: :func:`factorize` keeps the
last :data:`CACHE_SIZE` analyses, keyed by the pattern's hash. A handle holds one numeric
factorization at a time; a :class:`PardisoLU` whose numbers were replaced by a later
factorization of the same pattern factorizes its own matrix again before it solves, so a
solve never uses another matrix's factors; a lock per handle lets threads share the cache.
"""

from __future__ import annotations

import ctypes
import glob
import hashlib
import os
import sys
import threading
from collections import OrderedDict

import numpy as np
import scipy.sparse as sp

__all__ = ["CACHE_SIZE", "EXTRA_MESSAGE", "PardisoError", "PardisoLU", "available", "factorize"]

#: Analyses (one per sparsity pattern) kept for reuse.
CACHE_SIZE: int = 4
#: PARDISO's matrix type for a real unsymmetric matrix.
MTYPE_REAL_UNSYMMETRIC: int = 11

#: The one-line message when MKL is missing.
EXTRA_MESSAGE = "PARDISO needs MKL, the optional extra 'pardiso' (pip install 'mothfit[pardiso]')"
_ERRORS = {-1: "input inconsistent", -2: "not enough memory", -3: "reordering problem",
           -4: "zero pivot, numerical factorization or iterative refinement problem",
           -5: "unclassified (internal) error", -6: "reordering failed", -7: "diagonal matrix is singular",
           -8: "32-bit integer overflow problem", -9: "not enough memory for OOC", -10: "error opening OOC files",
           -11: "read/write error with OOC files", -12: "pardiso_64 called from 32-bit library"}


class PardisoError(RuntimeError):
    """PARDISO returned an error code, or MKL could not be loaded."""


#: The loaded ``mkl_rt``; False once it was looked for in vain (every stationary solve of a
#: large chain asks, so the search runs once).
_LIB = None


def _library():
    """The loaded ``mkl_rt`` (``$MOTHFIT_MKL_RT``, else searched in the environment's ``lib``
    folder, then by the loader), or :class:`PardisoError` naming the extra."""
    global _LIB
    if _LIB is None:
        override = os.environ.get("MOTHFIT_MKL_RT")
        paths = [override] if override else sorted(glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt.so*"))
                                                   + glob.glob(os.path.join(sys.prefix, "Library", "bin", "mkl_rt*.dll"))
                                                   + glob.glob(os.path.join(sys.prefix, "lib", "libmkl_rt*.dylib")),
                                                   key=len) + ["libmkl_rt.so.2", "libmkl_rt.so"]
        _LIB = False
        for path in paths:
            try:
                lib = ctypes.CDLL(path)
                lib.pardiso.restype = None  # raises AttributeError if absent
            except (OSError, AttributeError):
                continue
            _LIB = lib
            break
    if _LIB is False:
        raise PardisoError(EXTRA_MESSAGE)
    return _LIB


def available() -> bool:
    """Whether MKL's PARDISO can be loaded (the extra ``[pardiso]`` is installed)."""
    try:
        _library()
    except PardisoError:
        return False
    return True


class _Handle:
    """One PARDISO instance (its ``pt`` and ``iparm``) holding the analysis of one pattern."""

    def __init__(self, n: int):
        self.n = n
        self.pt = np.zeros(64, dtype=np.int64)
        self.iparm = np.zeros(64, dtype=np.int32)
        self.iparm[0] = 1    # iparm given, not defaults
        self.iparm[1] = 2    # fill-in reducing ordering: nested dissection (METIS)
        self.iparm[7] = 2    # at most two steps of iterative refinement
        self.iparm[9] = 13   # perturb pivots below 1e-13 (reported in iparm[13])
        self.iparm[10] = 1   # scaling and
        self.iparm[12] = 1   # weighted matching, the defaults for unsymmetric matrices
        self.iparm[34] = 1   # zero-based indices
        self.owner = None
        self.alive = True
        self.lock = threading.RLock()  # threads share the cached analyses: one factorization at a time

    def call(self, phase: int, M: sp.csr_matrix | None, b: np.ndarray | None = None, trans: int = 0) -> np.ndarray:
        """Run one PARDISO phase (11 analysis, 22 numeric factorization, 33 solve, -1 release)
        on M (None for the release, which reads no matrix)."""
        lib = _library()
        c_int = ctypes.c_int32
        if b is None:
            b = np.zeros(self.n)
        b = np.ascontiguousarray(b, dtype=np.float64)
        x = np.zeros_like(b)
        self.iparm[11] = trans
        err = c_int(0)
        arrays = (None, None, None) if M is None else (M.data, M.indptr, M.indices)
        matrix = [ctypes.c_void_p(None) if a is None else a.ctypes.data_as(ctypes.c_void_p) for a in arrays]
        lib.pardiso(self.pt.ctypes.data_as(ctypes.c_void_p), ctypes.byref(c_int(1)), ctypes.byref(c_int(1)),
                    ctypes.byref(c_int(MTYPE_REAL_UNSYMMETRIC)), ctypes.byref(c_int(phase)),
                    ctypes.byref(c_int(self.n)), *matrix,
                    ctypes.c_void_p(None), ctypes.byref(c_int(1)), self.iparm.ctypes.data_as(ctypes.c_void_p),
                    ctypes.byref(c_int(0)), b.ctypes.data_as(ctypes.c_void_p), x.ctypes.data_as(ctypes.c_void_p),
                    ctypes.byref(err))
        if err.value != 0:
            raise PardisoError(f"PARDISO phase {phase} failed: error {err.value} "
                               f"({_ERRORS.get(err.value, 'unknown')})")
        return x

    def release(self):
        if self.alive and _LIB:
            try:
                self.call(-1, None)
            except Exception:  # noqa: BLE001 (at interpreter exit nothing is left to report to)
                pass
        self.alive = False

    def __del__(self):
        self.release()


_CACHE: OrderedDict = OrderedDict()
_CACHE_LOCK = threading.Lock()


def _as_csr(A) -> sp.csr_matrix:
    M = sp.csr_matrix(A, dtype=np.float64, copy=True)
    M.sum_duplicates()
    M.sort_indices()
    M.indptr = M.indptr.astype(np.int32)
    M.indices = M.indices.astype(np.int32)
    return M


def _pattern_key(M: sp.csr_matrix) -> str:
    h = hashlib.blake2b(digest_size=16)
    h.update(np.int64(M.shape[0]).tobytes())
    h.update(M.indptr.tobytes())
    h.update(M.indices.tobytes())
    return h.hexdigest()


class PardisoLU:
    """The PARDISO LU of a square sparse matrix B: ``solve(b, trans)`` solves ``B x = b``
    (``trans="N"``) or ``B' x = b`` (``"T"``), with up to two steps of iterative refinement.

    Attributes
    ----------
    perturbed : int
        Pivots PARDISO perturbed (``iparm[13]``); a nonzero count means the factors are of a
        nearby matrix and only the refinement (and the caller's residual check) vouch for x.
    """

    def __init__(self, M: sp.csr_matrix, handle: _Handle):
        self._M, self._handle = M, handle
        self._factor()

    def _factor(self):
        with self._handle.lock:
            self._handle.call(22, self._M)
            self._handle.owner = self
            self.perturbed = int(self._handle.iparm[13])

    def solve(self, b: np.ndarray, trans: str = "N") -> np.ndarray:
        if trans not in ("N", "T"):
            raise ValueError(f"trans must be 'N' or 'T', not {trans!r}")
        b = np.asarray(b, dtype=np.float64).ravel()
        with self._handle.lock:
            if self._handle.owner is not self:  # a later factorization of the same pattern took the handle
                self._factor()
            # PARDISO reads the CSR arrays as rows; iparm[11] = 2 solves with the transpose.
            return self._handle.call(33, self._M, b, trans=0 if trans == "N" else 2)


def factorize(A) -> PardisoLU:
    """The PARDISO LU of a square sparse matrix A (any scipy.sparse format).

    The analysis of A's pattern is reused when the same pattern was factorized lately (the
    stationary solves of an optimizer: the same chain's pattern at every theta).

    Raises
    ------
    PardisoError
        MKL is not installed (the message names the extra), or PARDISO failed.
    """
    _library()
    if A.shape[0] != A.shape[1]:
        raise ValueError(f"PARDISO needs a square matrix, not {A.shape}")
    M = _as_csr(A)
    key = _pattern_key(M)
    with _CACHE_LOCK:
        handle = _CACHE.get(key)
        if handle is None:
            handle = _Handle(M.shape[0])
            handle.call(11, M)
            _CACHE[key] = handle
            while len(_CACHE) > CACHE_SIZE:
                _CACHE.popitem(last=False)
        _CACHE.move_to_end(key)
    return PardisoLU(M, handle)
