"""The fit recovers the theta that generated the embedded synthetic data set."""

import json

import numpy as np
from scipy.stats import chi2

from mothfit.data.dataset import DEFAULT_DATA_DIR
from mothfit.fit.audit import standard_errors
from mothfit.fit.datafit import ConditionalLogit
from mothfit.fit.design import load_design
from mothfit.fit.path import fit_lambda


def _truth(names):
    doc = json.loads((DEFAULT_DATA_DIR / "theta_true.json").read_text())
    return np.array([doc["theta_design"][n] for n in names])


def _wald(d, theta, point):
    """(theta - point)' I (theta - point), I = n H(theta) the observed information."""
    H = ConditionalLogit(d.F, d.y).hessian(theta)
    return d.n_samples * (theta - point) @ H @ (theta - point)


def test_unpenalized_fit_recovers_generating_theta_within_sampling_error():
    d = load_design()
    truth = _truth(d.names)
    theta, se = standard_errors(d.F, d.y)
    # each coordinate within 4 standard errors, and jointly: the Wald statistic is chi-square(6)
    assert np.all(np.abs(theta - truth) < 4 * se)
    assert _wald(d, theta, truth) < chi2.ppf(0.999, len(truth))


def test_recovery_check_has_power():
    """The two checks above would reject a wrong theta: they are not vacuous on 2,999 samples."""
    d = load_design()
    truth = _truth(d.names)
    theta, se = standard_errors(d.F, d.y)
    bound = chi2.ppf(0.999, len(truth))
    # the strong features (OF, History, Energy) are many standard errors away from 0 ...
    strong = np.isin(d.names, ("OF", "History", "Energy"))
    assert np.all(np.abs(truth[strong]) > 10 * se[strong])
    # ... so theta = 0, the truth with one strong sign flipped, or shifted by 0.3 (inside the
    # 0.35 absolute tolerance once used here) on History, all fail the Wald bound
    flipped, shifted = truth.copy(), truth.copy()
    flipped[d.names.index("OF")] *= -1
    shifted[d.names.index("History")] += 0.3
    for wrong in (np.zeros_like(truth), flipped, shifted):
        assert _wald(d, theta, wrong) > bound
        assert np.any(np.abs(theta - wrong) >= 4 * se)


def test_penalized_fit_at_small_lambda_is_close_to_the_unpenalized_one():
    d = load_design()
    theta0, se = standard_errors(d.F, d.y)
    res = fit_lambda(d.F, d.y, lam=1e-4)
    assert np.all(np.abs(res.theta - theta0) < se)
