"""The fit recovers the theta that generated the embedded synthetic data set."""

import json

import numpy as np
from scipy.stats import chi2

from mothfit.audit import standard_errors
from mothfit.datafit import ConditionalLogit
from mothfit.design import load_design
from mothfit.path import fit_lambda
from mothfit.synthetic import DEFAULT_DATA_DIR


def test_unpenalized_fit_recovers_generating_theta_within_sampling_error():
    d = load_design()
    doc = json.loads((DEFAULT_DATA_DIR / "theta_true.json").read_text())
    truth = np.array([doc["theta_design"][n] for n in d.names])
    theta, se = standard_errors(d.F, d.y)
    # each coordinate within 4 standard errors, and jointly: the Wald statistic
    # (theta - truth)' I (theta - truth), I = n H the observed information, is chi-square(6)
    assert np.all(np.abs(theta - truth) < 4 * se)
    H = ConditionalLogit(d.F, d.y).hessian(theta)
    wald = d.n_samples * (theta - truth) @ H @ (theta - truth)
    assert wald < chi2.ppf(0.999, len(truth))


def test_penalized_fit_at_small_lambda_is_close_to_the_unpenalized_one():
    d = load_design()
    theta0, se = standard_errors(d.F, d.y)
    res = fit_lambda(d.F, d.y, lam=1e-4)
    assert np.all(np.abs(res.theta - theta0) < se)
