"""theta.json: round trip and validation errors naming file and field."""

import json

import numpy as np
import pytest

from mothfit.core.errors import InputError
from mothfit.fit.theta import SCHEMA_VERSION, ThetaFile, load_theta, save_theta


def _tf():
    return ThetaFile(features=("OSD", "OF"), theta=(0.0, 0.7644), lam=0.0053,
                     standardization={"rule": "x", "features": {"OF": {"shift": 1.0, "scale": 2.0}}},
                     solver="clarabel", certificates={"kkt": 1e-9, "gap": 1e-10},
                     data={"dir": "/d", "fingerprint": "abc"})


def test_round_trip(tmp_path):
    p = save_theta(_tf(), tmp_path / "theta.json")
    back = load_theta(p)
    assert back == _tf()
    assert back.schema_version == SCHEMA_VERSION
    np.testing.assert_array_equal(back.theta_array, [0.0, 0.7644])
    assert json.loads(p.read_text())["lambda"] == 0.0053


@pytest.mark.parametrize("field,value,match", [
    ("theta", [0.0], "field 'theta'"),
    ("theta", [0.0, float("nan")], "field 'theta'"),
    ("lambda", -1, "field 'lambda'"),
    ("features", ["OSD", "OSD"], "field 'features'"),
    ("schema_version", 99, "field 'schema_version'"),
    ("standardization", [], "field 'standardization'"),
])
def test_bad_fields_are_named(tmp_path, field, value, match):
    d = _tf().to_dict()
    d[field] = value
    p = tmp_path / "theta.json"
    p.write_text(json.dumps(d))
    with pytest.raises(InputError, match=match) as exc:
        load_theta(p)
    assert str(p) in str(exc.value) and "\n" not in str(exc.value)


def test_missing_field_and_file(tmp_path):
    d = _tf().to_dict()
    del d["solver"]
    p = tmp_path / "t.json"
    p.write_text(json.dumps(d))
    with pytest.raises(InputError, match="missing field 'solver'"):
        load_theta(p)
    with pytest.raises(InputError, match="no such file"):
        load_theta(tmp_path / "nope.json")
    p.write_text("{not json")
    with pytest.raises(InputError, match="not valid JSON"):
        load_theta(p)


def test_save_validates_and_writes_nothing_on_error(tmp_path):
    bad = ThetaFile(features=("a", "b"), theta=(1.0,), lam=0.1)
    with pytest.raises(InputError):
        save_theta(bad, tmp_path / "theta.json")
    assert not list(tmp_path.iterdir())
