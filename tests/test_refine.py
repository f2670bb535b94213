"""The refine CLI on the embedded synthetic data set (small runs)."""

import json

import numpy as np
import pandas as pd
import pytest

from mothfit._io import run_cli
from mothfit.data import load_dataset
from mothfit.design import load_design
from mothfit.refine import main
from mothfit.synthetic import DEFAULT_DATA_DIR
from mothfit.theta import ThetaFile, load_theta, save_theta

MOTH = (0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546)


@pytest.fixture(scope="module")
def theta_file(tmp_path_factory):
    d = load_design(DEFAULT_DATA_DIR)
    ds = load_dataset(DEFAULT_DATA_DIR)
    tf = ThetaFile(features=tuple(d.standardization.names), theta=MOTH, lam=0.0053,
                   standardization=d.standardization.to_dict(), solver="test",
                   certificates={"kkt": 0.0}, data={"dir": ds.data_dir, "fingerprint": ds.fingerprint})
    path = tmp_path_factory.mktemp("theta") / "theta.json"
    save_theta(tf, path)
    return path, tf


def _variant(tf, path, **kw):
    d = tf.to_dict()
    d.update(kw)
    path.write_text(json.dumps(d))
    return path


def test_cli_writes_outputs(theta_file, tmp_path, capsys):
    path, tf = theta_file
    out = tmp_path / "out"
    assert run_cli(main, ["--theta", str(path), "--runs", "6", "--steps", "3000", "--top", "3",
                          "--out", str(out), "--seed", "4", "--n-jobs", "2"]) == 0
    refined = load_theta(out / "theta.json")
    assert refined.features == tf.features and refined.standardization == tf.standardization
    assert refined.solver == "lstd-actor-critic"
    prov = refined.certificates["refinement"]
    assert prov["runs"] == 6 and prov["seed"] == 4 and prov["source_theta_values"] == list(MOTH)
    runs = pd.read_csv(out / "runs.csv")
    assert len(runs) == 6 and runs["top"].sum() == 3 and runs["best"].sum() == 1
    assert {"run", "seed", "estimate", "seconds"} <= set(runs.columns)
    assert all(f"theta_{n}" in runs.columns for n in tf.features)
    best = runs[runs["best"]].iloc[0]
    np.testing.assert_allclose([best[f"theta_{n}"] for n in tf.features], refined.theta)
    ev = json.loads((out / "evaluation.json").read_text())
    for who in ("moth", "refined"):
        assert np.isfinite(ev[who]["exact"]) and np.isfinite(ev[who]["damped"])
        assert ev[who]["residual"] < 1e-10
    assert ev["refined"]["exact"] == pytest.approx(runs["exact"].max())
    assert ev["reward"]["alpha"] == 1.0 and ev["forest"]["fingerprint"] == tf.data["fingerprint"]
    assert (out / "estimates.png").stat().st_size > 0
    st = np.load(out / "stationary.npz")
    assert st["pi_moth"].sum() == pytest.approx(1.0)
    # the same seed gives the same runs
    out2 = tmp_path / "out2"
    assert run_cli(main, ["--theta", str(path), "--runs", "6", "--steps", "3000", "--top", "3",
                          "--out", str(out2), "--seed", "4", "--n-jobs", "1"]) == 0
    runs2 = pd.read_csv(out2 / "runs.csv")
    pd.testing.assert_frame_equal(runs.drop(columns="seconds"), runs2.drop(columns="seconds"))


def test_other_feature_names_refused(theta_file, tmp_path, capsys):
    path, tf = theta_file
    bad = _variant(tf, tmp_path / "t.json",
                   features=["OSD", "OSD(0)", "OSD(0.5)", "OF(Eq4)", "History", "Energy"])
    assert run_cli(main, ["--theta", str(bad), "--runs", "1", "--steps", "10", "--top", "1",
                          "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "feature 'OF(Eq4)' cannot be computed by the refiner" in err
    assert len(err.strip().splitlines()) == 1


def test_standardization_for_other_features_refused(theta_file, tmp_path, capsys):
    path, tf = theta_file
    std = json.loads(json.dumps(tf.standardization))
    std["features"]["Sparkle"] = std["features"].pop("Energy")
    bad = _variant(tf, tmp_path / "t.json", standardization=std)
    assert run_cli(main, ["--theta", str(bad), "--runs", "1", "--steps", "10", "--top", "1",
                          "--out", str(tmp_path / "o")]) == 2
    assert "standardization is for features" in capsys.readouterr().err


def test_different_standardization_refused(theta_file, tmp_path, capsys):
    path, tf = theta_file
    std = json.loads(json.dumps(tf.standardization))
    std["features"]["OF"]["scale"] *= 1.5
    bad = _variant(tf, tmp_path / "t.json", standardization=std)
    assert run_cli(main, ["--theta", str(bad), "--runs", "1", "--steps", "10", "--top", "1",
                          "--out", str(tmp_path / "o")]) == 2
    err = capsys.readouterr().err
    assert "standardization of 'OF'" in err and "differs from the one the feature library fits" in err
    assert not (tmp_path / "o" / "theta.json").exists()


def test_bad_arguments_refused(theta_file, tmp_path, capsys):
    path, tf = theta_file
    assert run_cli(main, ["--theta", str(path), "--runs", "2", "--top", "3", "--out", str(tmp_path)]) == 2
    assert "--top (3) exceeds --runs (2)" in capsys.readouterr().err
    assert run_cli(main, ["--theta", str(tmp_path / "none.json"), "--out", str(tmp_path)]) == 2
    assert "no such file" in capsys.readouterr().err


def test_recorded_data_folder_is_found_by_fingerprint(theta_file, tmp_path):
    """A theta fitted on the embedded data set in another checkout still finds its data."""
    from mothfit._io import InputError
    from mothfit.refine import _recorded_data_dir

    path, tf = theta_file
    moved = ThetaFile(**{**tf.__dict__, "data": {**tf.data, "dir": "/elsewhere/data/synthetic"}})
    assert _recorded_data_dir(moved, path) == DEFAULT_DATA_DIR
    lost = ThetaFile(**{**tf.__dict__, "data": {"dir": "/elsewhere/x", "fingerprint": "0" * 16}})
    with pytest.raises(InputError, match=r"/elsewhere/x\) is not here; pass --data DIR"):
        _recorded_data_dir(lost, path)
