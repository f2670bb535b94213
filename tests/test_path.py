"""The path, cross-validation, audit and the CLI (on the generator; real data when present)."""

import warnings
from dataclasses import replace

import numpy as np
import pandas as pd
import pytest
from design_stub import GeneratorDesign, GeneratorStandardization

import mothfit.cli.path as mpath
import mothfit.fit.estimation as estimate_module
from mothfit.core.errors import InputError, run_cli
from mothfit.fit.audit import (
    OBJECTIVE_RTOL,
    THETA_TOL_BFGS,
    THETA_TOL_EXACT,
    SingularInformationWarning,
    bootstrap,
    solver_agreement,
    standard_errors,
)
from mothfit.fit.cv import cross_validate, make_folds
from mothfit.fit.datafit import ConditionalLogit
from mothfit.fit.path import PAPER_GRID, fit_lambda, fit_path, parse_lambdas
from mothfit.fit.penalty import L1
from mothfit.fit.solvers import BFGS, ProxNewton
from mothfit.fit.synthetic import make_logit_problem
from mothfit.fit.theta import load_theta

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
    # the lambdas as units of a sweep (two loky workers, one compilation each) solve the same problems
    c = fit_path(sub, lambdas=lams, solver="clarabel", n_jobs=2)
    np.testing.assert_allclose(c.coefs, a.coefs, atol=1e-6)
    np.testing.assert_allclose(c.objectives, b.objectives, rtol=1e-8)
    assert c.status == b.status and c.lambda_max == b.lambda_max


@pytest.mark.parametrize("bad", [[-1.0], [], [float("nan")], [0.1, float("inf")]])
def test_bad_lambdas(pr, bad):
    with pytest.raises(InputError, match="^lambdas must be a non-empty list of finite floats >= 0"):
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
        with pytest.raises(InputError, match="^--cv "):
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


@pytest.mark.slow  # joblib workers compile the datafit (~25 s on 2 shared cores)
def test_standard_errors_and_bootstrap(pr):
    theta, se = standard_errors(pr.F, pr.y)
    assert np.all(se > 0) and np.all(np.abs(theta - THETA) < 5 * se)
    b = bootstrap(pr.F, pr.y, groups=pr.trial, lam=0.01, n_boot=6, seed=3, n_jobs=1)
    assert b.thetas.shape == (6, 6) and b.n_groups == 12
    assert np.all((b.frequency >= 0) & (b.frequency <= 1)) and np.all(b.lo <= b.hi)
    b2 = bootstrap(pr.F, pr.y, groups=pr.trial, lam=0.01, n_boot=6, seed=3, n_jobs=2)
    np.testing.assert_allclose(b.thetas, b2.thetas)  # same seeds whatever the split


@pytest.fixture
def fake_design(monkeypatch):
    p = make_logit_problem(500, THETA, seed=2, groups=10)
    d = GeneratorDesign(p.F, p.y, ("OSD", "OSD(0)", "OSD(0.5)", "OF", "History", "Energy"), p.moth, p.trial,
                GeneratorStandardization(), "gen", "<generator>")
    monkeypatch.setattr(estimate_module, "load_design", lambda data, features, grid=None: d)
    return d


CLI_GRID = ["--lambdas", "1e-3:1:6"]
CLI_BOOT = 4


def test_cli_writes_all_outputs(tmp_path, fake_design, capsys):
    out = tmp_path / "o"
    rc = run_cli(mpath.main, [*CLI_GRID, "--out", str(out), "--bootstrap", str(CLI_BOOT), "--n-jobs", "1"])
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

    # the chosen row: one, of least validation NLL, the lambda cross_validate chooses itself
    d = fake_design
    cv = cross_validate(d.F, d.y, parse_lambdas(CLI_GRID[1:]), cv="split:0.8", seed=0,
                        moth=d.moth, trial=d.trial)
    assert tab["chosen"].dtype == bool and tab["chosen"].sum() == 1
    row = tab.loc[tab["chosen"]].iloc[0]
    assert tab.index[tab["chosen"]][0] == cv.best_index == tab["val_nll"].idxmin()
    assert row["val_nll"] == tab["val_nll"].min() == cv.mean_val_nll[cv.best_index]
    np.testing.assert_array_equal(tab["val_nll"], cv.mean_val_nll)
    assert row["lambda"] == cv.best_lambda == tf.lam
    # theta.json is Clarabel's refit on ALL samples at that lambda (not the training path's)
    lam = row["lambda"]
    cl = fit_lambda(d.F, d.y, lam, solver="clarabel")
    np.testing.assert_allclose(tf.theta, cl.theta, rtol=0, atol=1e-10)  # Clarabel's, not fast's (~1e-8 apart)
    fast = fit_lambda(d.F, d.y, lam)
    assert np.max(np.abs(np.array(tf.theta) - fast.theta)) <= THETA_TOL_EXACT
    assert tf.certificates["solvers"]["clarabel"]["objective"] == pytest.approx(cl.objective, rel=1e-12)
    assert tf.certificates["cv"]["best_val_nll"] == cv.mean_val_nll[cv.best_index]
    # selection.csv: the trial bootstrap at that lambda, same seed, replicate and trial counts
    sel = pd.read_csv(out / "selection.csv")
    boot = bootstrap(d.F, d.y, groups=d.trial, lam=lam, n_boot=CLI_BOOT, seed=0, theta0=np.array(cv.refit.theta))
    assert list(sel["feature"]) == list(d.names)
    np.testing.assert_array_equal(sel["frequency"], boot.frequency)
    np.testing.assert_allclose(sel["lo"], boot.lo, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sel["hi"], boot.hi, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sel["theta"], tf.theta, rtol=0, atol=0)
    assert np.unique(d.trial).size == 10
    assert (sel["n_boot"] == CLI_BOOT).all() and (sel["n_trials"] == 10).all()
    assert (sel["resampling"] == "trials").all()
    theta0, se = standard_errors(d.F, d.y)
    np.testing.assert_allclose(sel["theta_unpenalized"], theta0, rtol=0, atol=1e-12)
    np.testing.assert_allclose(sel["se"], se, rtol=1e-12)


def _perturbed_bfgs(monkeypatch, shift):
    """BFGS answers theta moved by ``shift`` on its first coordinate (certificates recomputed)."""
    original = BFGS._solve

    def moved(self, datafit, penalty, theta0):
        theta, n_iter, status, info = original(self, datafit, penalty, theta0)
        theta = np.array(theta)
        theta[0] += shift
        return theta, n_iter, status, info

    monkeypatch.setattr(BFGS, "_solve", moved)


def test_solver_agreement_names_the_disagreeing_pair(pr, monkeypatch):
    df = ConditionalLogit(pr.F[:400], pr.y[:400])
    lam = 0.01
    fast = ProxNewton().solve(df, L1(lam))
    res = {"fast": fast, "bfgs": BFGS().solve(df, L1(lam)), "clarabel": fit_lambda(df, lam=lam, solver="clarabel")}
    good = solver_agreement(res)
    assert good["ok"] and good["reference"] == "clarabel" and set(good["pairs"]) == {"fast-clarabel", "bfgs-clarabel"}
    # theta moved by 10x the tolerance: that pair, and only it, disagrees
    for name, tol in (("fast", THETA_TOL_EXACT), ("bfgs", THETA_TOL_BFGS)):
        theta = np.array(res[name].theta)
        theta[1] += 10 * tol
        bad = solver_agreement({**res, name: replace(res[name], theta=theta)})
        assert not bad["ok"]
        pair = bad["pairs"][f"{name}-clarabel"]
        assert not pair["ok"] and pair["theta_tol"] == tol
        assert pair["max_abs_theta_diff"] == pytest.approx(10 * tol, rel=1e-3)
        other = "bfgs" if name == "fast" else "fast"
        assert bad["pairs"][f"{other}-clarabel"]["ok"]
    # the objective alone off by 10x its tolerance
    off = replace(fast, objective=fast.objective * (1 + 10 * OBJECTIVE_RTOL))
    bad = solver_agreement({**res, "fast": off})
    assert not bad["ok"] and not bad["pairs"]["fast-clarabel"]["ok"]
    assert bad["pairs"]["fast-clarabel"]["objective_rel_diff"] == pytest.approx(10 * OBJECTIVE_RTOL, rel=1e-3)


def test_cli_exits_1_on_disagreement_and_still_writes_outputs(tmp_path, fake_design, capsys, monkeypatch):
    _perturbed_bfgs(monkeypatch, 10 * THETA_TOL_BFGS)
    out = tmp_path / "o"
    rc = run_cli(mpath.main, [*CLI_GRID, "--out", str(out), "--n-jobs", "1"])
    cap = capsys.readouterr()
    assert rc == 1
    assert "bfgs-clarabel" in cap.out and "DISAGREE" in cap.out
    assert cap.out.count("DISAGREE") == 1  # fast-clarabel still agrees
    err = [ln for ln in cap.err.splitlines() if ln.startswith("error:")]
    assert len(err) == 1 and "the solvers disagree beyond the stated tolerance" in err[0]
    assert "bfgs-clarabel" in err[0] and "fast-clarabel" not in err[0]
    # the outputs are written all the same, and theta.json records the disagreement
    for name in ("path.csv", "theta.json", "fig3.png", "fig4.png"):
        assert (out / name).is_file(), name
    agree = load_theta(out / "theta.json").certificates["agreement"]
    assert agree["ok"] is False and agree["pairs"]["bfgs-clarabel"]["ok"] is False
    assert agree["pairs"]["fast-clarabel"]["ok"] is True
    assert agree["pairs"]["bfgs-clarabel"]["max_abs_theta_diff"] == pytest.approx(10 * THETA_TOL_BFGS, rel=1e-2)


def _aliased_problem():
    """Feature 5 is a copy of feature 2: the information matrix has rank 5 of 6."""
    p = make_logit_problem(500, THETA[:5], seed=2, groups=10)
    F = np.concatenate([p.F, p.F[:, :, 2:3]], axis=2)
    return p, F


def _singular_case(case):
    """(F, y, aliased features, F of the same model without the redundant column, kept columns)."""
    p, F = _aliased_problem()
    if case == "copy":  # two identical columns
        return F, p.y, [2, 5], p.F, [0, 1, 2, 3, 4]
    if case == "linear combination":  # column 5 = 2 f2 - 0.5 f0
        G = np.concatenate([p.F, 2 * p.F[:, :, 2:3] - 0.5 * p.F[:, :, 0:1]], axis=2)
        return G, p.y, [0, 2, 5], p.F, [0, 1, 2, 3, 4]
    G = p.F.copy()  # a feature constant over the actions: it does not enter the policy
    G[:, :, 1] = G[:, :1, 1]
    return G, p.y, [1], p.F[:, :, [0, 2, 3, 4]], [0, 2, 3, 4]


@pytest.mark.parametrize("case", ["copy", "linear combination", "constant over actions"])
def test_singular_information_warns_and_gives_nan(case):
    F, y, aliased, F_reduced, kept = _singular_case(case)
    p = F.shape[2]
    names = tuple(f"x{j}" for j in range(p))
    with pytest.warns(SingularInformationWarning) as rec:
        theta, se = standard_errors(F, y, names=names)
    (w,) = rec
    assert f"rank {p - 1} of {p}" in str(w.message)
    assert f"features: {', '.join(names[j] for j in aliased)};" in str(w.message)
    assert np.isnan(se[aliased]).all()
    # the identifiable coefficients keep the standard errors of the model without the redundancy
    free = [j for j in range(p) if j not in aliased]
    _, se_red = standard_errors(F_reduced, y)
    np.testing.assert_allclose(se[free], se_red[[kept.index(j) for j in free]], rtol=1e-6)
    assert np.all(np.isfinite(theta))


def test_full_rank_information_does_not_warn():
    p, _ = _aliased_problem()
    with warnings.catch_warnings():
        warnings.simplefilter("error", SingularInformationWarning)
        theta, se = standard_errors(p.F, p.y)
    assert np.all(np.isfinite(se) & (se > 0))


def test_cli_prints_the_singular_information_warning(tmp_path, fake_design, capsys, monkeypatch):
    p, F = _aliased_problem()
    d = replace(fake_design, F=F, y=p.y)
    monkeypatch.setattr(estimate_module, "load_design", lambda data, features, grid=None: d)
    out = tmp_path / "o"
    rc = run_cli(mpath.main, ["--lambdas", "0.01", "--out", str(out), "--n-jobs", "1"])
    err = capsys.readouterr().err
    assert rc in (0, 1)  # with two equal columns the split of their weight need not agree
    line = [ln for ln in err.splitlines() if "SingularInformationWarning" in ln]
    assert len(line) == 1 and line[0].startswith("warning: SingularInformationWarning:")
    assert "rank 5 of 6" in line[0] and "OSD(0.5), Energy" in line[0]
    cert = load_theta(out / "theta.json").certificates["standard_errors"]
    assert np.isnan(cert["se"][2]) and np.isnan(cert["se"][5]) and cert["warnings"] == [line[0][len("warning: "):]]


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
