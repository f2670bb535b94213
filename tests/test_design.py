"""The design matrix: sample counts, labels, standardization, defaults and errors."""

from __future__ import annotations

import numpy as np
import pytest

from mothfit.core.errors import InputError
from mothfit.features import DEFAULT_FEATURES, Standardization
from mothfit.fit.design import load_design


@pytest.mark.realdata
def test_real_data_counts_and_layout(real_data_dir, real_design, real_samples):
    d = real_design
    assert d.n_samples == 38213 and d.n_samples_total == 38214
    assert d.F.shape == d.raw.shape == (38213, 19, 6) and d.F.dtype == np.float64
    assert d.names == DEFAULT_FEATURES
    assert (d.grid.n_x, d.grid.n_y) == (605, 599)
    used = real_samples.iloc[1:]
    np.testing.assert_array_equal(d.y, used["action"].to_numpy())
    np.testing.assert_array_equal(d.prev_action, used["prev_action"].to_numpy())
    np.testing.assert_array_equal(d.moth, used["moth"].to_numpy())
    np.testing.assert_array_equal(d.trial, used["trial"].to_numpy())
    np.testing.assert_array_equal(d.samples["sample"].to_numpy(), np.arange(1, 38214))
    assert (d.prev_action >= 0).all() and np.isfinite(d.F).all()
    np.testing.assert_array_equal(d.F, d.standardization.apply(d.raw))
    # the published rule: OSD family minus 0.5, the rest z-scored over nonzero values
    assert d.standardization.shift[:3] == (0.5, 0.5, 0.5)
    for p in (3, 4, 5):
        v = d.raw[..., p][d.raw[..., p] != 0]
        assert d.standardization.shift[p] == pytest.approx(v.mean(), rel=1e-12)
        assert d.standardization.scale[p] == pytest.approx(v.std(ddof=1), rel=1e-12)
    assert not d.F.flags.writeable and not d.raw.flags.writeable
    assert d.fingerprint and d.data_dir == str(real_data_dir.resolve())


@pytest.mark.realdata
def test_real_data_per_trial_counts(real_data_dir):
    d = load_design(real_data_dir, ["History"], cross_trials=False)
    assert d.n_samples == d.n_samples_total - 29  # every one of the 29 trials starts afresh


def test_default_is_the_synthetic_set_and_options():
    d = load_design()
    assert d.n_samples == 2999 and d.n_samples_total == 3000
    assert d.data_dir.endswith("data/synthetic")
    st = Standardization(("OF", "OSD"), (1.0, 0.5), (2.0, 1.0))
    d2 = load_design(features=["OSD", "OF"], standardization=st)
    assert d2.standardization.names == ("OSD", "OF") and d2.standardization.scale == (1.0, 2.0)
    np.testing.assert_array_equal(d2.F[..., 1], (d2.raw[..., 1] - 1.0) / 2.0)


def test_errors(tmp_path):
    with pytest.raises(InputError, match="valid names: OSD, OSD\\(0\\)"):
        load_design(features=["OSD", "Optic"])
    with pytest.raises(InputError, match="no such data folder"):
        load_design(tmp_path / "missing")
    with pytest.raises(InputError, match="no moth-N-speed-2.mat"):
        load_design(tmp_path)
