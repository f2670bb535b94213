"""The refine CLI and library on the embedded synthetic data set (small runs)."""

import json

import numpy as np
import pandas as pd
import pytest

from mothfit._io import run_cli
from mothfit.data import load_dataset
from mothfit.design import load_design
from mothfit.cli.refine import main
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
    from mothfit.refine import recorded_data_dir

    path, tf = theta_file
    moved = ThetaFile(**{**tf.__dict__, "data": {**tf.data, "dir": "/elsewhere/data/synthetic"}})
    assert recorded_data_dir(moved, path) == DEFAULT_DATA_DIR
    lost = ThetaFile(**{**tf.__dict__, "data": {"dir": "/elsewhere/x", "fingerprint": "0" * 16}})
    with pytest.raises(InputError, match=r"/elsewhere/x\) is not here; pass --data DIR"):
        recorded_data_dir(lost, path)


def test_too_large_table_refused_before_any_work(theta_file, tmp_path, capsys):
    """--max-memory below the state-space table: one line, nothing written but the folder."""
    path, tf = theta_file
    out = tmp_path / "out"
    assert run_cli(main, ["--theta", str(path), "--runs", "2", "--steps", "10", "--top", "1",
                          "--out", str(out), "--max-memory", "1MB"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert "the state-space table (100 x 100 cells, 72 headings) needs" in err[0]
    assert "more than --max-memory (1 MB)" in err[0]
    assert out.is_dir() and list(out.iterdir()) == []


def test_out_under_a_file_refused_before_the_data_is_read(theta_file, tmp_path, capsys):
    path, tf = theta_file
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    # --data names no folder: reading the data first would fail with another message
    assert run_cli(main, ["--theta", str(path), "--runs", "2", "--steps", "10", "--top", "1",
                          "--data", str(tmp_path / "no_data"), "--out", str(blocker / "out")]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1, err
    assert f"--out {blocker / 'out'}" in err[0] and "no_data" not in err[0]


def test_refine_policy_is_the_work_of_the_command_line(theta_file):
    """The library function behind the CLI: its result holds what the CLI writes."""
    from mothfit.actor_critic import ActorCriticConfig
    from mothfit.features import Standardization
    from mothfit.refine import Refinement, refine_policy

    path, tf = theta_file
    ds = load_dataset(DEFAULT_DATA_DIR)
    std = Standardization.from_dict(tf.standardization)
    res = refine_policy(ds, tf.features, tf.theta_array, std, runs=4, top=2,
                        config=ActorCriticConfig(steps=2000, record_every=10), seed=4, n_jobs=1)
    assert isinstance(res, Refinement)
    assert len(res.runs) == 4 and len(res.top) == 2
    assert [r.run for r in res.runs] == [0, 1, 2, 3]
    estimates = [r.estimate for _, r in res.top]
    assert estimates == sorted(estimates, reverse=True)
    assert res.refined.exact == pytest.approx(max(e for e, _ in res.top), rel=1e-12)
    assert res.best.run in {r.run for _, r in res.top}
    np.testing.assert_array_equal(res.theta0, tf.theta_array)
    assert res.moth.residual < 1e-10 and res.reward.shape == ds.grid.shape
    assert res.n_samples > 0 and res.table_nbytes > 0 and set(res.seconds) == {"table", "runs"}
    rows = res.runs_frame()
    assert list(rows.columns) == (["run", "seed", "estimate", "seconds", "n_singular"]
                                  + [f"theta_{n}" for n in tf.features] + ["top", "exact", "best"])
    assert rows["top"].sum() == 2 and rows["best"].sum() == 1 and rows["exact"].notna().sum() == 2
    assert (rows["seed"] == 4).all()
