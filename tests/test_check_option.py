"""``python -m mothfit.path --check all|none`` and the support of the reported theta.

``--check none`` skips the Clarabel and BFGS refits at the chosen lambda and says so (stdout,
theta.json's ``solver`` and ``certificates.check``); ``--check all`` (the default) keeps them,
and reports Clarabel's theta with its support stated by the certificate
(:func:`mothfit.fit.estimation.certified_support`): a coordinate the fast solver puts at an
exact zero, whose subgradient condition holds, is reported as 0 and its raw value kept.
"""

import json
from dataclasses import replace

import numpy as np
import pytest
from design_stub import GeneratorDesign, GeneratorStandardization

import mothfit.cli.path as mpath
import mothfit.fit.estimation as estimate_module
from mothfit.core.errors import InputError, run_cli
from mothfit.fit.datafit import ConditionalLogit
from mothfit.fit.estimation import SUPPORT_TOL, EstimateConfig, certified_support
from mothfit.fit.path import fit_lambda
from mothfit.fit.solvers import BFGS, Clarabel
from mothfit.fit.synthetic import make_logit_problem
from mothfit.fit.theta import load_theta

THETA = np.array([0.0, -0.1, 0.12, 0.76, -1.13, 0.75])
NAMES = ("OSD", "OSD(0)", "OSD(0.5)", "OF", "History", "Energy")
#: At this lambda the fast solver puts OSD (coordinate 0) at an exact zero and Clarabel ~1e-11.
LAM = 0.063
ARGS = ["--lambdas", str(LAM), "--n-jobs", "1"]


@pytest.fixture(scope="module")
def problem():
    return make_logit_problem(500, THETA, seed=2, groups=10)


@pytest.fixture
def fake_design(monkeypatch, problem):
    p = problem
    d = GeneratorDesign(p.F, p.y, NAMES, p.moth, p.trial, GeneratorStandardization(), "gen", "<generator>")
    monkeypatch.setattr(estimate_module, "load_design", lambda data, features, grid=None: d)
    return d


@pytest.fixture(scope="module")
def refits(problem):
    """The fast and Clarabel fits at LAM on all samples."""
    df = ConditionalLogit(problem.F, problem.y)
    return df, fit_lambda(df, lam=LAM), fit_lambda(df, lam=LAM, solver="clarabel")


def _forbid(monkeypatch, *solvers):
    def refuse(self, *args, **kwargs):
        raise AssertionError(f"{self.name} must not run with --check none")

    for cls in solvers:
        monkeypatch.setattr(cls, "_solve", refuse)


def test_check_none_skips_clarabel_and_bfgs_and_says_so(tmp_path, fake_design, monkeypatch, capsys):
    _forbid(monkeypatch, Clarabel, BFGS)
    out = tmp_path / "o"
    assert run_cli(mpath.main, [*ARGS, "--check", "none", "--out", str(out)]) == 0
    cap = capsys.readouterr()
    assert "theta reported: the fast solver's; --check none: not refitted by Clarabel and BFGS" in cap.out
    assert "--check none" in cap.err and "DISAGREE" not in cap.out
    tf = load_theta(out / "theta.json")
    assert tf.solver == "fast"
    assert tf.certificates["check"] == "none"
    assert set(tf.certificates["solvers"]) == {"fast"} and "support" not in tf.certificates
    assert tf.certificates["agreement"]["ok"] is None  # not checked: neither true nor false
    # the fast solver's refit on all samples, exact zero included
    fast = fit_lambda(fake_design.F, fake_design.y, LAM)
    np.testing.assert_allclose(tf.theta, fast.theta, rtol=0, atol=1e-9)  # warm- vs cold-started
    assert tf.theta[0] == 0.0
    for name in ("path.csv", "fig3.png", "fig4.png"):
        assert (out / name).is_file(), name


def test_check_all_keeps_the_refits_and_states_the_support(tmp_path, fake_design, capsys, refits):
    _, fast, clarabel = refits
    out = tmp_path / "o"
    assert run_cli(mpath.main, [*ARGS, "--check", "all", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "theta reported: Clarabel's" in text and "fast-clarabel" in text and "bfgs-clarabel" in text
    assert "support: reported as 0" in text and "OSD (Clarabel" in text
    tf = load_theta(out / "theta.json")
    cert = tf.certificates
    assert tf.solver == "clarabel" and cert["check"] == "all"
    assert set(cert["solvers"]) == {"fast", "bfgs", "clarabel"} and cert["agreement"]["ok"] is True
    # the case: the fast solver's exact zero, Clarabel's ~1e-11 there
    raw = np.array(cert["solvers"]["clarabel"]["theta"])
    assert fast.theta[0] == 0.0 and 0 < abs(raw[0]) < 1e-8
    np.testing.assert_allclose(raw, clarabel.theta, rtol=0, atol=1e-10)
    # reported: exact 0 there, Clarabel's values elsewhere, the raw value in the record
    assert tf.theta[0] == 0.0
    assert list(tf.theta[1:]) == list(raw[1:])
    sup = cert["support"]
    assert list(sup["zeroed"]) == ["OSD"] and sup["not_zeroed"] == {}
    assert sup["zeroed"]["OSD"]["raw"] == raw[0] == sup["theta_raw"][0]
    assert sup["zeroed"]["OSD"]["abs_grad"] <= LAM + sup["tol"] and sup["tol"] == SUPPORT_TOL
    assert sup["theta_raw"] == list(raw)
    # the reported theta's own certificate: its kkt is no longer inflated by the ~1e-11
    assert cert["kkt"] < SUPPORT_TOL < cert["solvers"]["clarabel"]["kkt"]
    assert json.loads((out / "theta.json").read_text())["theta"][0] == 0  # exact 0 on disk


def test_support_rule_zeroes_only_where_the_subgradient_condition_holds(refits):
    df, fast, clarabel = refits
    reported, rec = certified_support(df, fast, clarabel, NAMES)
    assert reported.theta[0] == 0.0 and clarabel.theta[0] != 0.0
    np.testing.assert_array_equal(reported.theta[1:], clarabel.theta[1:])
    assert rec["zeroed"]["OSD"]["raw"] == clarabel.theta[0]
    assert reported.solver == "clarabel" and reported.kkt < SUPPORT_TOL < clarabel.kkt
    # mutation: the fast solver "puts" History (-1.13) at an exact zero; at Clarabel's point with
    # History at 0 its subgradient condition fails, so it keeps Clarabel's value
    wrong = np.array(fast.theta)
    wrong[4] = 0.0
    reported, rec = certified_support(df, replace(fast, theta=wrong), clarabel, NAMES)
    assert reported.theta[4] == clarabel.theta[4] != 0.0 and reported.theta[0] == 0.0
    assert list(rec["not_zeroed"]) == ["History"] and rec["not_zeroed"]["History"]["abs_grad"] > LAM + SUPPORT_TOL


class _Gradient:
    """A datafit whose gradient of coordinate ``j`` is ``value`` (all else delegated)."""

    def __init__(self, df, j, value):
        self.df, self.j, self.value = df, j, value

    def gradient(self, theta):
        g = np.array(self.df.gradient(theta))
        g[self.j] = self.value
        return g

    def __getattr__(self, name):
        return getattr(self.df, name)


@pytest.mark.parametrize("excess, zeroed", [(0.5, True), (-0.5, True), (2.0, False)])
def test_support_rule_at_the_tolerance(refits, excess, zeroed):
    """|grad_0| = lambda + excess * tol: zeroed within the tolerance, Clarabel's value kept beyond it."""
    df, fast, clarabel = refits
    reported, rec = certified_support(_Gradient(df, 0, -(LAM + excess * SUPPORT_TOL)), fast, clarabel, NAMES)
    assert bool(reported.theta[0] == 0.0) is zeroed
    assert ("OSD" in rec["zeroed"]) is zeroed and ("OSD" in rec["not_zeroed"]) is not zeroed
    if not zeroed:
        assert reported.theta[0] == clarabel.theta[0] == rec["not_zeroed"]["OSD"]["raw"]


def test_bad_check_is_refused_before_anything_is_written(tmp_path, capsys):
    with pytest.raises(InputError, match=r"^--check must be one of all, none. Got 'some' instead.$"):
        EstimateConfig(check="some")
    out = tmp_path / "o"
    with pytest.raises(SystemExit) as exc:
        run_cli(mpath.main, ["--check", "some", "--out", str(out)])
    assert exc.value.code == 2 and not out.exists()
    assert "argument --check: invalid choice: 'some' (choose from 'all', 'none')" in capsys.readouterr().err
