"""The synthetic default data set: re-read equals simulated, bit-for-bit regeneration."""

from __future__ import annotations

import json

import numpy as np
import pytest

from mothfit.cli.synthetic import main as synthetic_main
from mothfit.data.dataset import load_dataset
from mothfit.data.samples import SampleConfig, samples_from_dataset
from mothfit.features import states_features
from mothfit.fit import synthetic as sy
from mothfit.fit.design import load_design


@pytest.fixture(scope="module")
def generated():
    return sy.generate()


def test_default_dir():
    assert sy.DEFAULT_DATA_DIR == sy.Path(sy.__file__).resolve().parents[2] / "data" / "synthetic"
    assert (sy.DEFAULT_DATA_DIR / "forest.mat").is_file()
    assert sum(p.stat().st_size for p in sy.DEFAULT_DATA_DIR.iterdir()) < 2**20


def test_reread_samples_equal_simulated(generated):
    ds = load_dataset(sy.DEFAULT_DATA_DIR)
    assert ds.grid == generated["grid"]  # the corner trees pin the re-derived extent
    assert ds.n_dropped == 0
    s = samples_from_dataset(ds)
    st = generated["steps"]
    assert len(s) == len(st) == 3000 and (s["n_rows"] == 1).all()
    for c in ("moth", "trial", "cell_x", "cell_y", "heading_bin", "action"):
        np.testing.assert_array_equal(s[c].to_numpy(), st[c].to_numpy(), err_msg=c)
    np.testing.assert_array_equal(s["prev_action"].to_numpy()[1:], st["prev_action"].to_numpy()[1:])
    np.testing.assert_array_equal(s["fog"].to_numpy(), st["fog_max"].to_numpy())
    assert sorted(set(np.round(st["fog_min"], 2))) == [0.83, 3.33, 6.67, 13.33, 26.67]
    per_trial = samples_from_dataset(ds, SampleConfig(cross_trials=False))
    assert len(per_trial) == 3000 and (per_trial["prev_action"] < 0).sum() == 30


def test_design_features_equal_simulation_features(generated):
    d = load_design()
    st = generated["steps"].iloc[1:]
    raw = states_features(generated["forest"], generated["grid"], st["cell_x"], st["cell_y"], st["heading_bin"],
                          st["prev_action"], st["fog_max"].to_numpy(), d.names)
    np.testing.assert_array_equal(d.raw, raw)


def test_theta_true_json(generated):
    doc = json.loads((sy.DEFAULT_DATA_DIR / "theta_true.json").read_text())
    assert doc["names"] == list(sy.THETA_TRUE) and doc["theta"] == sy.THETA_TRUE
    assert doc["standardization"] == generated["standardization"].to_dict()
    d = load_design()
    assert doc["design_standardization"] == d.standardization.to_dict()
    gen, fit = generated["standardization"], d.standardization
    for i, n in enumerate(doc["names"]):
        assert doc["theta_design"][n] == pytest.approx(doc["theta"][n] * fit.scale[i] / gen.scale[i], rel=1e-12)
    # same policy on both scales: the scores differ by a per-sample constant only
    th_g = np.array([doc["theta"][n] for n in doc["names"]])
    th_d = np.array([doc["theta_design"][n] for n in doc["names"]])
    diff = gen.apply(d.raw) @ th_g - d.F @ th_d
    np.testing.assert_allclose(diff - diff[:, :1], 0.0, atol=1e-10)


# recovery of the generating theta: tests/test_recovery.py (4 standard errors and a Wald bound)


def test_regeneration_is_bit_for_bit(tmp_path):
    assert synthetic_main(["--out", str(tmp_path)]) == 0
    for p in sorted(sy.DEFAULT_DATA_DIR.iterdir()):
        if p.suffix in (".mat", ".json"):
            assert (tmp_path / p.name).read_bytes() == p.read_bytes(), p.name
