"""The path, cross-validation, audit and the CLI (on the generator; real data when present)."""

from dataclasses import dataclass

import numpy as np
import pandas as pd
import pytest

import mothfit.cli.path as mpath
from mothfit._io import InputError, run_cli
from mothfit.audit import bootstrap, standard_errors
from mothfit.cv import cross_validate, make_folds
from mothfit.datafit import ConditionalLogit
from mothfit.path import PAPER_GRID, fit_lambda, fit_path, parse_lambdas
from mothfit.testing import make_logit_problem
from mothfit.theta import load_theta

THETA = np.array([0.0, -0.1, 0.12, 0.76, -1.13, 0.75])
SHORT_GRID = np.logspace(-4, 0, 8)


@pytest.fixture(scope="module")
def pr():
    return make_logit_problem(1500, THETA, seed=7, groups=12, n_moths=3)


def test_path_descending_warm_started_and_certified(pr):
    p = fit_path(pr.F, pr.y, PAPER_GRID)
    assert p.coefs.shape == (6, 40)
    assert np.all(np.diff(p.lambdas) < 0)
    assert p.kkt.max() <= 1e-10 and p.gaps.max() <= 1e-9
    above = p.lambdas >= p.lambda_max
    assert above.any() and np.all(p.coefs[:, above] == 0)
    # each fit is the exact solution: a cold fit at the same lambda agrees
    k = 30
    cold = fit_lambda(pr.F, pr.y, p.lambdas[k])
    np.testing.assert_allclose(cold.theta, p.coefs[:, k], atol=1e-9)


def test_clarabel_path_matches_fast_path(pr):
    sub = ConditionalLogit(pr.F[:400], pr.y[:400])
    lams = [0.05, 0.005]
    a = fit_path(sub, lambdas=lams)
    b = fit_path(sub, lambdas=lams, solver="clarabel")
    np.testing.assert_allclose(a.coefs, b.coefs, atol=1e-6)
    np.testing.assert_allclose(a.objectives, b.objectives, rtol=1e-8)


@pytest.mark.parametrize("bad", [[-1.0], [], [float("nan")], [0.1, float("inf")]])
def test_bad_lambdas(pr, bad):
    with pytest.raises(InputError, match="'lambdas' parameter of fit_path must be"):
        fit_path(pr.F, pr.y, bad)


def test_parse_lambdas():
    np.testing.assert_allclose(parse_lambdas(None), PAPER_GRID[::-1])
    np.testing.assert_allclose(parse_lambdas(["1e-4:10:40"]), PAPER_GRID[::-1])
    np.testing.assert_allclose(parse_lambdas(["1e-4", "0.1", "1e-2"]), [0.1, 1e-2, 1e-4])
    for bad in (["-1"], ["nan"], ["a"], ["1:0.1:3"], ["1e-4:10"]):
        with pytest.raises(InputError, match="--lambdas"):
            parse_lambdas(bad)


def test_empty_data(pr):
    with pytest.raises(InputError, match="no samples"):
        fit_path(pr.F[:0], pr.y[:0])


def test_folds(pr):
    n = pr.y.size
    (tr, va), = make_folds("split:0.8", n, seed=1)
    assert tr.size == 1200 and va.size == 300 and np.intersect1d(tr, va).size == 0
    again = make_folds("split:0.8", n, seed=1)
    np.testing.assert_array_equal(again[0][1], va)
    kf = make_folds("kfold:5", n)
    assert np.array_equal(np.sort(np.concatenate([v for _, v in kf])), np.arange(n))
    for kind, groups in (("moth", pr.moth), ("trial", pr.trial)):
        folds = make_folds(kind, n, moth=pr.moth, trial=pr.trial)
        assert len(folds) == np.unique(groups).size
        for tr, va in folds:
            assert np.unique(groups[va]).size == 1
            assert not np.isin(groups[tr], groups[va]).any()
    for bad in ("split:1.5", "kfold:1", "loo", "moth"):
        with pytest.raises(InputError, match="'cv' parameter"):
            make_folds(bad, n)


@pytest.mark.parametrize("cv", ["split:0.8", "kfold:3", "moth"])
def test_cross_validate(pr, cv):
    res = cross_validate(pr.F, pr.y, SHORT_GRID, cv=cv, moth=pr.moth, trial=pr.trial, n_jobs=1)
    n_folds = len(res.folds)
    assert res.val_nll.shape == (n_folds, 8) and res.train_nll.shape == (n_folds, 8)
    assert res.best_lambda == res.lambdas[np.argmin(res.mean_val_nll)]
    assert res.refit.kkt <= 1e-10
    direct = fit_lambda(pr.F, pr.y, res.best_lambda)
    np.testing.assert_allclose(res.refit.theta, direct.theta, atol=1e-9)


def test_standard_errors_and_bootstrap(pr):
    theta, se = standard_errors(pr.F, pr.y)
    assert np.all(se > 0) and np.all(np.abs(theta - THETA) < 5 * se)
    b = bootstrap(pr.F, pr.y, groups=pr.trial, lam=0.01, n_boot=6, seed=3, n_jobs=1)
    assert b.thetas.shape == (6, 6) and b.n_groups == 12
    assert np.all((b.frequency >= 0) & (b.frequency <= 1)) and np.all(b.lo <= b.hi)
    b2 = bootstrap(pr.F, pr.y, groups=pr.trial, lam=0.01, n_boot=6, seed=3, n_jobs=2)
    np.testing.assert_allclose(b.thetas, b2.thetas)  # same seeds whatever the split


@dataclass(frozen=True)
class _Std:
    def to_dict(self):
        return {"rule": "generator: none"}


@dataclass(frozen=True)
class _Design:
    F: np.ndarray
    y: np.ndarray
    names: tuple
    moth: np.ndarray
    trial: np.ndarray
    standardization: object
    fingerprint: str
    data_dir: str


@pytest.fixture
def fake_design(monkeypatch):
    p = make_logit_problem(500, THETA, seed=2, groups=10)
    d = _Design(p.F, p.y, ("OSD", "OSD(0)", "OSD(0.5)", "OF", "History", "Energy"), p.moth, p.trial,
                _Std(), "gen", "<generator>")
    monkeypatch.setattr(mpath, "_load", lambda data, features: d)
    return d


def test_cli_writes_all_outputs(tmp_path, fake_design, capsys):
    out = tmp_path / "o"
    rc = run_cli(mpath.main, ["--lambdas", "1e-3:1:6", "--out", str(out), "--bootstrap", "4",
                              "--n-jobs", "1"])
    assert rc == 0
    for name in ("path.csv", "theta.json", "selection.csv", "fig3.png", "fig3.pdf", "fig4.png", "fig4.pdf"):
        assert (out / name).is_file(), name
    tab = pd.read_csv(out / "path.csv")
    assert len(tab) == 6 and {"lambda", "theta_OF", "train_nll", "val_nll", "nonzeros", "gap"} <= set(tab)
    tf = load_theta(out / "theta.json")
    assert tf.features == fake_design.names and tf.solver == "clarabel"
    assert tf.certificates["agreement"]["ok"]
    text = capsys.readouterr().out
    assert "chosen lambda" in text and "percent" in text and "resampling whole trials" in text


def test_cli_bad_input_exits_2(tmp_path, fake_design, capsys):
    assert run_cli(mpath.main, ["--lambdas", "-1", "--out", str(tmp_path)]) == 2
    assert "--lambdas" in capsys.readouterr().err
    assert run_cli(mpath.main, ["--cv", "kfold:0", "--lambdas", "0.1", "--out", str(tmp_path)]) == 2
    assert not (tmp_path / "path.csv").exists()


def test_cli_unknown_feature_exits_2(tmp_path, capsys):
    # the feature library validates names before any data is read
    rc = run_cli(mpath.main, ["--features", "OSD", "NoSuchFeature", "--lambdas", "0.1",
                              "--out", str(tmp_path)])
    assert rc == 2
    assert "NoSuchFeature" in capsys.readouterr().err
