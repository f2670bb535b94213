"""Tables in, same pipeline: trajectories and obstacles tables, conversion, fingerprints."""

from __future__ import annotations

import importlib.util
import json
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

from mothfit.core.errors import InputError
from mothfit.data.dataset import (
    DEFAULT_DATA_DIR,
    ROW_COLUMNS,
    convert,
    data_format,
    fingerprint,
    load_dataset,
    load_raw,
)
from mothfit.data.samples import samples_from_dataset
from mothfit.data.tables import content_fingerprint
from mothfit.fit.design import load_design
from mothfit.fit.path import fit_lambda

HAS_PYARROW = importlib.util.find_spec("pyarrow") is not None
FORMATS = ["csv", pytest.param("parquet", marks=pytest.mark.skipif(not HAS_PYARROW, reason="pyarrow not installed"))]


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("MOTHFIT_CACHE", str(tmp_path_factory.getbasetemp() / "cache-tables"))


def _bits(df: pd.DataFrame) -> dict:
    """Every column's bytes (NaN and -0.0 distinguished as stored)."""
    return {c: (str(df[c].dtype), df[c].to_numpy().tobytes()) for c in df.columns}


def assert_same_bits(a: pd.DataFrame, b: pd.DataFrame) -> None:
    assert list(a.columns) == list(b.columns) and len(a) == len(b)
    assert _bits(a) == _bits(b)


def small_table(n_trials=3, n=12, seed=0) -> pd.DataFrame:
    rng = np.random.default_rng(seed)
    parts = []
    for k in range(n_trials):
        ang = rng.uniform(-np.pi, np.pi, n)
        parts.append(pd.DataFrame({
            "animal": 7 + k // 2, "trial": k % 2 + 1, "t": 100.0 * k + np.arange(n) / 60,
            "x": np.cumsum(rng.uniform(0, 0.3, n)), "y": np.cumsum(rng.normal(0, 0.2, n)),
            "heading": ang, "control": rng.normal(0, 0.05, n), "fog": 6.67, "torque": rng.normal(size=n)}))
    return pd.concat(parts, ignore_index=True)


OBSTACLES = pd.DataFrame({"x": [0.5, 1.0, 2.0], "y": [0.2, -0.3, 0.4], "r": [0.08, 0.1, 0.05]})


def write(folder, traj: pd.DataFrame, obst: pd.DataFrame = OBSTACLES, fmt: str = "csv"):
    folder.mkdir(parents=True, exist_ok=True)
    for name, df in (("trajectories", traj), ("obstacles", obst)):
        getattr(df, "to_csv" if fmt == "csv" else "to_parquet")(folder / f"{name}.{fmt}", index=False)
    return folder


# ------------------------------------------------------------------------- mapping
def test_tables_map_onto_the_rows_frame(tmp_path):
    traj = small_table()
    traj.loc[4, "heading"] = np.nan  # dropped and counted; its position still spans the grid
    traj.loc[20, "x"] = 50.0
    traj.loc[20, "control"] = np.nan
    ds = load_dataset(write(tmp_path / "d", traj))
    assert data_format(tmp_path / "d") == "tables"
    assert list(ds.rows.columns) == list(ROW_COLUMNS)
    assert ds.n_raw == 36 and ds.n_dropped == 2 and len(ds.rows) == 34
    assert ds.rows["trial"].drop_duplicates().tolist() == [0, 1, 2]  # global, in order of appearance
    assert ds.rows["moth"].drop_duplicates().tolist() == [7, 8]
    kept = traj.drop(index=[4, 20]).reset_index(drop=True)
    np.testing.assert_array_equal(ds.rows["control"], -kept["control"])  # the published sign
    np.testing.assert_array_equal(ds.rows["heading"], kept["heading"])
    np.testing.assert_array_equal(ds.rows["fog_max"], kept["fog"])
    np.testing.assert_array_equal(ds.rows["fog_min"], kept["fog"])  # default: fog
    assert ds.grid.x_max == 50.0
    assert len(ds.fingerprint) == 16 and ds.fingerprint == fingerprint(tmp_path / "d")


def test_head_vector_optional_columns_and_file_order(tmp_path):
    traj = small_table()
    vec = traj.drop(columns=["heading", "torque"]).assign(
        head_x=np.cos(traj["heading"]), head_y=np.sin(traj["heading"]), fog_min=3.33)
    ds = load_dataset(write(tmp_path / "v", vec))
    np.testing.assert_array_equal(ds.rows["heading"], np.arctan2(vec["head_y"], vec["head_x"]))
    assert (ds.rows["torque"] == 0).all() and (ds.rows["fog_min"] == 3.33).all()
    # rows of one trial may be interleaved with another's: trials in order of first appearance
    mixed = pd.concat([traj.iloc[:6], traj.iloc[12:18], traj.iloc[6:12], traj.iloc[18:]])
    ds2 = load_dataset(write(tmp_path / "m", mixed))
    assert_same_bits(ds2.rows, load_dataset(write(tmp_path / "o", traj)).rows)


def test_same_content_same_fingerprint_in_either_format(tmp_path):
    traj = small_table()
    csv = load_dataset(write(tmp_path / "c", traj))
    assert csv.fingerprint == content_fingerprint(load_raw(tmp_path / "c").rows, csv.forest)
    pytest.importorskip("pyarrow")
    pq = load_dataset(write(tmp_path / "p", traj, fmt="parquet"))
    assert pq.fingerprint == csv.fingerprint
    assert_same_bits(pq.rows, csv.rows)
    traj.loc[3, "x"] += 1e-12  # one value changed: another fingerprint
    assert load_dataset(write(tmp_path / "e", traj)).fingerprint != csv.fingerprint


# ------------------------------------------------------------------------- validation
def _error(tmp_path, traj=None, obst=OBSTACLES) -> str:
    folder = write(tmp_path / "bad", small_table() if traj is None else traj, obst)
    with pytest.raises(InputError) as exc:
        load_dataset(folder)
    msg = str(exc.value)
    assert "\n" not in msg
    return msg


def test_missing_and_wrongly_typed_columns(tmp_path):
    assert "trajectories.csv: missing column 'fog'" in _error(tmp_path, small_table().drop(columns="fog"))
    no_heading = small_table().drop(columns="heading")
    assert "missing column 'head_x'" in _error(tmp_path, no_heading)
    both = small_table().assign(head_x=1.0, head_y=0.0)
    assert "not both" in _error(tmp_path, both)
    t = small_table().astype({"x": object})
    t.loc[16, "x"] = "abc"
    assert "trajectories.csv: column 'x', row 17: 'abc' is not a number" in _error(tmp_path, t)
    t = small_table().astype({"animal": float})
    t.loc[2, "animal"] = 7.5
    assert "column 'animal', row 3: 7.5 is not an integer" in _error(tmp_path, t)
    assert "column 'fog' must hold numbers (dtype bool)" in _error(tmp_path, small_table().assign(fog=True))
    assert "obstacles.csv: missing column 'r'" in _error(tmp_path, obst=OBSTACLES.drop(columns="r"))


def test_time_trial_length_radius_and_non_finite(tmp_path):
    t = small_table()
    t.loc[5, "t"] = t.loc[3, "t"]
    msg = _error(tmp_path, t)
    assert "trajectories.csv: column 't', row 6: time does not increase within trial 1 of animal 7" in msg
    assert "'segment'" in msg
    # a second recording of the same trial, numbered in 'segment': accepted
    t2 = small_table()
    t2["segment"] = 0
    t2.loc[6:11, "t"] -= 50.0
    t2.loc[6:11, "segment"] = 1
    load_dataset(write(tmp_path / "seg", t2))
    short = pd.concat([small_table(), small_table(1, 1, seed=3).assign(trial=9)], ignore_index=True)
    assert "column 'trial', row 37: trial 9 of animal 7 has 1 row; a trial needs at least 2" in _error(tmp_path, short)
    obst = OBSTACLES.copy()
    obst.loc[1, "r"] = -0.1
    assert "obstacles.csv: column 'r', row 2: radius -0.1 must be > 0" in _error(tmp_path, obst=obst)
    t = small_table()
    t.loc[8, "y"] = np.inf
    assert "column 'y', row 9: inf is not finite" in _error(tmp_path, t)
    t = small_table()
    t.loc[8, "t"] = np.nan
    assert "column 't', row 9: missing value (NaN)" in _error(tmp_path, t)
    obst = OBSTACLES.copy()
    obst.loc[0, "x"] = np.nan
    assert "obstacles.csv: column 'x', row 1: missing value" in _error(tmp_path, obst=obst)


def test_folder_layout_errors(tmp_path):
    write(tmp_path / "a", small_table())
    (tmp_path / "a" / "obstacles.csv").unlink()
    with pytest.raises(InputError, match="holds trajectories.csv but no obstacles.csv"):
        load_dataset(tmp_path / "a")
    write(tmp_path / "b", small_table())
    (tmp_path / "b" / "trajectories.parquet").write_bytes(b"")
    with pytest.raises(InputError, match="holds both trajectories.csv and trajectories.parquet"):
        load_dataset(tmp_path / "b")
    write(tmp_path / "c", small_table())
    (tmp_path / "c" / "moth-4-speed-2.mat").write_bytes(b"")
    with pytest.raises(InputError, match="holds both moth-N-speed-2.mat files and trajectories.csv"):
        load_dataset(tmp_path / "c")
    (tmp_path / "e").mkdir()
    (tmp_path / "e" / "trajectories.csv").write_text("")
    (tmp_path / "e" / "obstacles.csv").write_text("x,y,r\n")
    with pytest.raises(InputError, match="trajectories.csv: empty file"):
        load_dataset(tmp_path / "e")


# ------------------------------------------------------------------------- conversion
@pytest.mark.parametrize("fmt", FORMATS)
def test_mat_to_tables_same_rows_samples_design_theta(tmp_path, fmt):
    out = tmp_path / fmt
    raw, paths = convert(DEFAULT_DATA_DIR, out, fmt)
    assert sorted(p.name for p in paths) == sorted([f"trajectories.{fmt}", f"obstacles.{fmt}", "source.json"])
    a, b = load_dataset(DEFAULT_DATA_DIR), load_dataset(out)
    assert b.fingerprint == a.fingerprint == fingerprint(out) == fingerprint(DEFAULT_DATA_DIR)
    assert_same_bits(load_raw(out).rows, load_raw(DEFAULT_DATA_DIR).rows)
    assert_same_bits(b.rows, a.rows)
    assert_same_bits(b.forest, a.forest)
    assert b.grid == a.grid and (b.n_raw, b.n_dropped) == (a.n_raw, a.n_dropped)
    assert_same_bits(samples_from_dataset(b), samples_from_dataset(a))
    da, db = load_design(DEFAULT_DATA_DIR), load_design(out)
    assert da.F.tobytes() == db.F.tobytes() and da.y.tobytes() == db.y.tobytes()
    assert db.fingerprint == da.fingerprint and db.standardization == da.standardization
    ta, tb = fit_lambda(da.F, da.y, 1e-3).theta, fit_lambda(db.F, db.y, 1e-3).theta
    assert ta.tobytes() == tb.tobytes()
    # tables -> tables keeps the fingerprint too
    convert(out, tmp_path / "again", "csv")
    assert load_dataset(tmp_path / "again").fingerprint == a.fingerprint


def test_edited_tables_lose_the_source_fingerprint(tmp_path):
    convert(DEFAULT_DATA_DIR, tmp_path / "t", "csv")
    path = tmp_path / "t" / "trajectories.csv"
    df = pd.read_csv(path)
    df.loc[0, "x"] += 0.01
    df.to_csv(path, index=False)
    with pytest.warns(UserWarning, match="records content"):
        ds = load_dataset(tmp_path / "t")
    assert ds.fingerprint != fingerprint(DEFAULT_DATA_DIR)
    assert ds.fingerprint == content_fingerprint(load_raw(tmp_path / "t").rows, ds.forest)
    doc = json.loads((tmp_path / "t" / "source.json").read_text())
    assert doc["fingerprint"] == fingerprint(DEFAULT_DATA_DIR) and doc["source"]["format"] == "mat"


def test_convert_refuses_its_source_and_mixed_folders(tmp_path):
    write(tmp_path / "d", small_table())
    with pytest.raises(InputError, match="is the source folder"):
        convert(tmp_path / "d", tmp_path / "d")
    (tmp_path / "o").mkdir()
    (tmp_path / "o" / "moth-1-speed-2.mat").write_bytes(b"")
    with pytest.raises(InputError, match="already holds moth-1-speed-2.mat"):
        convert(tmp_path / "d", tmp_path / "o")
    with pytest.raises(InputError, match="--format must be one of csv, parquet"):
        convert(tmp_path / "d", tmp_path / "x", "xlsx")


def test_command_line(tmp_path):
    out = tmp_path / "conv"
    r = subprocess.run([sys.executable, "-m", "mothfit.data", "convert", "--data", str(DEFAULT_DATA_DIR),
                        "--out", str(out), "--no-cache"], capture_output=True, text=True)
    assert r.returncode == 0, r.stderr
    assert f"fingerprint: {fingerprint(DEFAULT_DATA_DIR)}" in r.stdout and (out / "trajectories.csv").is_file()
    r = subprocess.run([sys.executable, "-m", "mothfit.data", "info", "--data", str(out)],
                       capture_output=True, text=True)
    assert r.returncode == 0 and "(tables)" in r.stdout, r.stderr
    r = subprocess.run([sys.executable, "-m", "mothfit.data", "convert", "--data", str(tmp_path / "none"),
                        "--out", str(tmp_path / "o2")], capture_output=True, text=True)
    assert r.returncode == 2 and r.stderr.count("\n") == 1 and "no such data folder" in r.stderr


@pytest.mark.realdata
def test_real_data_converted_is_the_same_data(real_data_dir, real_dataset, real_samples, tmp_path):
    fmt = "parquet" if HAS_PYARROW else "csv"
    convert(real_data_dir, tmp_path / "real", fmt)
    ds = load_dataset(tmp_path / "real")
    assert ds.fingerprint == real_dataset.fingerprint == "2541c84dd0571846"
    assert (ds.n_raw, ds.n_dropped, ds.n_trials) == (213_371, 148, 29)
    assert_same_bits(ds.rows, real_dataset.rows)
    assert_same_bits(ds.forest, real_dataset.forest)
    assert ds.grid == real_dataset.grid
    assert_same_bits(samples_from_dataset(ds), real_samples)
    segments = pd.read_parquet(tmp_path / "real" / "trajectories.parquet")["segment"] if fmt == "parquet" \
        else pd.read_csv(tmp_path / "real" / "trajectories.csv", usecols=["segment"])["segment"]
    assert segments.max() >= 1  # published fog trials hold several recordings (time restarts)
