"""The optional PARDISO LU (extra ``[pardiso]``) answers as SuperLU does, and is chosen only as told.

``mothfit.evaluate.pardiso`` binds MKL's PARDISO for the stationary solves of large chains; it keeps one
analysis per sparsity pattern, so a factorization whose handle a later matrix of the same
pattern took must factorize its own numbers again before it solves. Without MKL every test
but the choice's errors is skipped.
"""

from __future__ import annotations

import numpy as np
import pytest
import scipy.sparse as sp
import scipy.sparse.linalg as sla
from test_stationary import drift_chain, torus_chain

from mothfit.core.errors import InputError
from mothfit.evaluate import pardiso
from mothfit.evaluate.stationary import PARDISO_MIN_CELLS, lu_backend, stationary_solve

needs_mkl = pytest.mark.skipif(not pardiso.available(), reason="the optional extra [pardiso] (MKL) is not installed")


def random_matrix(n: int, seed: int) -> sp.csr_matrix:
    """A sparse, diagonally dominant (so well conditioned) unsymmetric n x n matrix."""
    rng = np.random.default_rng(seed)
    A = sp.random(n, n, density=5.0 / n, random_state=rng, format="csr")
    return (A + sp.diags(np.abs(A).sum(axis=1).A1 + 1.0)).tocsr()


@needs_mkl
@pytest.mark.parametrize("trans", ["N", "T"])
def test_solves_equal_superlu(trans):
    A = random_matrix(300, seed=1)
    b = np.random.default_rng(2).normal(size=300)
    x = pardiso.factorize(A).solve(b, trans)
    ref = sla.splu(A.tocsc()).solve(b, trans=trans)
    np.testing.assert_allclose(x, ref, rtol=1e-12, atol=1e-14)
    np.testing.assert_allclose((A if trans == "N" else A.T) @ x, b, atol=1e-12)


@needs_mkl
def test_a_factorization_whose_handle_was_taken_factorizes_again():
    """Two matrices of one pattern share an analysis (and its handle); the first one's
    solves stay its own after the second was factorized."""
    A = random_matrix(200, seed=3)
    B = A.copy()
    B.data = B.data * np.random.default_rng(4).uniform(0.5, 2.0, B.nnz)
    b = np.ones(200)
    la, lb = pardiso.factorize(A), pardiso.factorize(B)
    assert la._handle is lb._handle
    np.testing.assert_allclose(A @ la.solve(b), b, atol=1e-12)
    np.testing.assert_allclose(B @ lb.solve(b), b, atol=1e-12)
    np.testing.assert_allclose(A.T @ la.solve(b, "T"), b, atol=1e-12)


@needs_mkl
@pytest.mark.parametrize("shape", [(8, 8), (40, 33)])
def test_stationary_solve_equals_superlu(shape):
    """Same pi (to rounding), residual at machine precision, and the same Poisson solution."""
    T = torus_chain(*shape, seed=sum(shape))
    sup = stationary_solve(T, shape, lu="superlu")
    par = stationary_solve(T, shape, lu="pardiso")
    assert par.backend == "pardiso" and sup.backend == "superlu"
    np.testing.assert_allclose(par.pi, sup.pi, rtol=1e-10, atol=1e-15)
    assert par.residual < 1e-13
    g = np.random.default_rng(5).normal(size=T.shape[0])
    g -= par.pi @ g
    np.testing.assert_allclose(par.poisson(g), sup.poisson(g), atol=1e-9 * np.abs(sup.poisson(g)).max())
    v = np.random.default_rng(6).normal(size=T.shape[0])
    v -= v.mean()
    np.testing.assert_allclose(par.left_poisson(v), sup.left_poisson(v),
                               atol=1e-9 * np.abs(sup.left_poisson(v)).max())


@needs_mkl
def test_a_badly_pinned_solve_is_redone_as_with_superlu():
    """The drift chain's cell 0 carries below 1e-17 of the largest pi: the PARDISO solve is
    redone fixing a heavy cell, trusted, and equals the SuperLU one on the visible mass."""
    shape = (30, 31)
    T = drift_chain(*shape, 3e-3, seed=0)
    par = stationary_solve(T, shape, lu="pardiso")
    sup = stationary_solve(T, shape, lu="superlu")
    assert par.trusted and par.pin != 0 and par.residual < 1e-15
    big = sup.pi > 1e-6 * sup.pi.max()
    np.testing.assert_allclose(par.pi[big], sup.pi[big], rtol=1e-9)


def test_the_choice(monkeypatch):
    monkeypatch.delenv("MOTHFIT_LU", raising=False)
    assert lu_backend(PARDISO_MIN_CELLS - 1) == "superlu"
    assert lu_backend(PARDISO_MIN_CELLS) == ("pardiso" if pardiso.available() else "superlu")
    assert lu_backend(10**6, "superlu") == "superlu"
    monkeypatch.setenv("MOTHFIT_LU", "superlu")
    assert lu_backend(10**6) == "superlu"
    monkeypatch.setenv("MOTHFIT_LU", "umfpack")
    with pytest.raises(InputError, match="MOTHFIT_LU='umfpack': expected one of auto, superlu, pardiso"):
        lu_backend(10)
    with pytest.raises(InputError, match="lu='cholmod'"):
        lu_backend(10, "cholmod")


def test_pardiso_without_mkl_names_the_extra(monkeypatch):
    monkeypatch.setattr(pardiso, "available", lambda: False)
    assert lu_backend(10**6, "auto") == "superlu"
    with pytest.raises(InputError, match=r"lu=pardiso: .*optional extra 'pardiso' \(pip install 'mothfit\[pardiso\]'\)"):
        lu_backend(10, "pardiso")


@needs_mkl
def test_threads_sharing_one_analysis_get_their_own_solutions():
    """Eight threads factorize and solve matrices of one pattern at once (the sweep runner's
    thread backend): every solution is its own matrix's."""
    from concurrent.futures import ThreadPoolExecutor

    A = random_matrix(400, seed=7)
    rng = np.random.default_rng(8)
    mats = []
    for _ in range(8):
        B = A.copy()
        B.data = B.data * rng.uniform(0.5, 2.0, B.nnz)
        mats.append(B)
    b = np.ones(400)

    def work(B):
        lu = pardiso.factorize(B)
        return [float(np.abs(B @ lu.solve(b) - b).max()) for _ in range(5)]

    with ThreadPoolExecutor(4) as ex:
        errors = list(ex.map(work, mats))
    assert max(max(e) for e in errors) < 1e-12


def test_a_bad_lu_choice_is_refused_before_any_work(monkeypatch, tmp_path, capsys):
    """``MOTHFIT_LU`` is checked with the other options: one line, exit 2, no output folder."""
    from mothfit.cli.evaluate import main
    from mothfit.core.errors import run_cli

    monkeypatch.setenv("MOTHFIT_LU", "umfpack")
    out = tmp_path / "o"
    assert run_cli(main, ["--theta", str(tmp_path / "theta.json"), "--out", str(out)]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "MOTHFIT_LU='umfpack': expected one of auto, superlu, pardiso" in err[0], err
    assert not out.exists()
