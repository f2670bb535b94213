"""Data ingest: the published layout, NaN handling and clear errors on bad files."""

import numpy as np
import pandas as pd
import pytest
import scipy.io

from mothfit.core.errors import InputError
from mothfit.data.dataset import ROW_COLUMNS, fingerprint, load_dataset
from mothfit.data.mat import TRIAL_FIELDS, load_forest, load_moth

FIELDS = ("seq", "moth_id", "datetime") + TRIAL_FIELDS


def _trial_struct(cols: dict, layout: str = "published") -> np.ndarray:
    n = len(cols["pos_x"])
    if layout == "compact":
        s = np.empty((1, 1), dtype=[(f, "O") for f in cols])
        for f, v in cols.items():
            s[0, 0][f] = np.asarray(v, dtype=float).reshape(-1, 1)
        return s
    s = np.empty((n, 1), dtype=[(f, "O") for f in cols])
    for f, v in cols.items():
        for i in range(n):
            s[i, 0][f] = np.array([[v[i]]])
    return s


def _trial(n: int, fog: float, rng, x0: float = 0.0) -> dict:
    ang = rng.uniform(-np.pi, np.pi, n)
    return {
        "seq": np.arange(n, dtype=float), "moth_id": np.full(n, 4.0), "datetime": np.zeros(n),
        "fog_min": np.full(n, fog / 2), "fog_max": np.full(n, fog), "t": np.arange(n) / 60,
        "pos_x": x0 + np.cumsum(rng.uniform(0, 0.05, n)), "pos_y": np.cumsum(rng.normal(0, 0.02, n)),
        "head_x": np.cos(ang), "head_y": np.sin(ang),
        "yaw_torque": rng.normal(size=n), "yaw_control": rng.normal(0, 0.01, n),
    }


def write_folder(root, trials_by_moth: dict, layout: str = "published", forest=None):
    root.mkdir(parents=True, exist_ok=True)
    if forest is None:
        forest = {"x": np.array([[0.5], [1.0]]), "y": np.array([[0.2], [-0.3]]), "r": np.array([[0.08], [0.1]])}
    scipy.io.savemat(root / "forest.mat", {"forest": forest})
    for moth, trials in trials_by_moth.items():
        cell = np.empty((len(trials), 1), dtype=object)
        for k, tr in enumerate(trials):
            cell[k, 0] = _trial_struct(tr, layout)
        scipy.io.savemat(root / f"moth-{moth}-speed-2.mat", {"n_data": {
            "id": moth, "flight_speed": 2, "fog_level": np.zeros((len(trials), 2)), "data": cell}})
    return root


@pytest.fixture
def rng():
    return np.random.default_rng(1)


@pytest.mark.parametrize("layout", ["published", "compact"])
def test_roundtrip_small_folder(tmp_path, rng, layout):
    t1, t2, t3 = _trial(30, 1.67, rng), _trial(20, 6.67, rng), _trial(25, 13.3, rng, x0=2.0)
    t2["head_x"][0] = np.nan  # a NaN heading: the row is dropped, its position still spans the grid
    t3["yaw_control"][5] = np.nan
    write_folder(tmp_path, {5: [t3], 4: [t1, t2]}, layout)
    ds = load_dataset(tmp_path)
    assert list(ds.rows.columns) == list(ROW_COLUMNS)
    assert ds.n_raw == 75 and ds.n_dropped == 2 and len(ds.rows) == 73
    # file order: moth 4 (two trials) then moth 5; global trial ids
    assert ds.rows["moth"].tolist() == [4] * 49 + [5] * 24
    assert ds.rows["trial"].drop_duplicates().tolist() == [0, 1, 2]
    np.testing.assert_allclose(ds.rows["control"].iloc[:30], -t1["yaw_control"])
    np.testing.assert_allclose(ds.rows["heading"].iloc[:30], np.arctan2(t1["head_y"], t1["head_x"]))
    allx = np.concatenate([t1["pos_x"], t2["pos_x"], t3["pos_x"], [0.5, 1.0]])
    assert ds.grid.x_min == allx.min() and ds.grid.x_max == allx.max()
    assert ds.fingerprint == fingerprint(tmp_path) and len(ds.fingerprint) == 16


def test_mat_fingerprint_is_the_files_bytes(tmp_path, rng):
    # the .mat fingerprint hashes the files' names and bytes, as theta.json files record it
    import hashlib

    write_folder(tmp_path, {4: [_trial(10, 1.67, rng)], 5: [_trial(8, 6.67, rng)]})
    h = hashlib.sha256()
    for name in ("forest.mat", "moth-4-speed-2.mat", "moth-5-speed-2.mat"):
        h.update(name.encode())
        h.update((tmp_path / name).read_bytes())
    assert fingerprint(tmp_path) == load_dataset(tmp_path).fingerprint == h.hexdigest()[:16]


@pytest.mark.realdata
def test_real_data_counts(real_dataset):
    ds = real_dataset
    assert ds.fingerprint == "2541c84dd0571846"  # recorded in theta.json files and docs/figures
    assert ds.n_raw == 213_371
    assert ds.n_dropped == 148
    assert len(ds.rows) == ds.n_raw - ds.n_dropped
    assert not ds.rows.isna().any().any()
    assert sorted(ds.rows["moth"].unique()) == [4, 5, 6, 7, 8, 9]
    assert ds.n_trials == 29
    assert len(ds.forest) == 1000 and ds.forest["r"].mean() == pytest.approx(0.0811, abs=5e-4)


def test_missing_folder_and_files(tmp_path):
    with pytest.raises(InputError, match="no such data folder"):
        load_dataset(tmp_path / "nope")
    with pytest.raises(InputError, match="no moth-N-speed-2.mat files"):
        load_dataset(tmp_path)
    (tmp_path / "moth-4-speed-2.mat").write_bytes(b"")
    with pytest.raises(InputError, match=r"forest\.mat: no such file"):
        load_dataset(tmp_path)


def test_corrupt_file(tmp_path):
    p = tmp_path / "forest.mat"
    p.write_bytes(b"not a mat file at all")
    with pytest.raises(InputError, match=r"forest\.mat: not a readable MATLAB file"):
        load_forest(p)


def test_missing_variable_and_field(tmp_path, rng):
    scipy.io.savemat(tmp_path / "forest.mat", {"trees": np.zeros(3)})
    with pytest.raises(InputError, match=r"forest\.mat: missing variable 'forest' \(found: trees\)"):
        load_forest(tmp_path / "forest.mat")
    scipy.io.savemat(tmp_path / "forest.mat", {"forest": {"x": np.zeros(2), "y": np.zeros(2)}})
    with pytest.raises(InputError, match=r"forest\.mat: forest has no field 'r'"):
        load_forest(tmp_path / "forest.mat")
    tr = _trial(10, 1.67, rng)
    del tr["yaw_control"]
    write_folder(tmp_path / "d", {4: [tr]})
    with pytest.raises(InputError, match=r"moth-4-speed-2\.mat: n_data\.data\{1\} has no field 'yaw_control'"):
        load_moth(tmp_path / "d" / "moth-4-speed-2.mat")


def test_wrong_shape_and_non_numeric(tmp_path, rng):
    scipy.io.savemat(tmp_path / "forest.mat", {"forest": {"x": np.zeros(3), "y": np.zeros(2), "r": np.ones(3)}})
    with pytest.raises(InputError, match="differ in length"):
        load_forest(tmp_path / "forest.mat")
    scipy.io.savemat(tmp_path / "forest.mat", {"forest": {"x": np.zeros(2), "y": np.zeros(2), "r": np.array(["a", "b"])}})
    with pytest.raises(InputError, match=r"forest\.r is not numeric"):
        load_forest(tmp_path / "forest.mat")
    scipy.io.savemat(tmp_path / "forest.mat", {"forest": {"x": np.zeros(2), "y": np.zeros(2), "r": np.array([1.0, -1.0])}})
    with pytest.raises(InputError, match=r"forest\.r must be > 0"):
        load_forest(tmp_path / "forest.mat")
    # a trial whose sample holds two numbers in one field
    tr = _trial(4, 1.67, rng)
    s = _trial_struct(tr)
    s[2, 0]["pos_x"] = np.array([[1.0, 2.0]])
    cell = np.empty((1, 1), dtype=object)
    cell[0, 0] = s
    scipy.io.savemat(tmp_path / "moth-4-speed-2.mat", {"n_data": {"id": 4, "data": cell}})
    with pytest.raises(InputError, match=r"n_data\.data\{1\}\.pos_x must hold one number per sample"):
        load_moth(tmp_path / "moth-4-speed-2.mat")
    # a trial whose fields differ in length (compact layout)
    tr = _trial(6, 1.67, rng)
    tr["pos_y"] = tr["pos_y"][:4]
    cell[0, 0] = _trial_struct(tr, "compact")
    scipy.io.savemat(tmp_path / "moth-4-speed-2.mat", {"n_data": {"id": 4, "data": cell}})
    with pytest.raises(InputError, match=r"n_data\.data\{1\} fields differ in length"):
        load_moth(tmp_path / "moth-4-speed-2.mat")
    # a non-numeric trial field
    tr = _trial(3, 1.67, rng)
    s = _trial_struct(tr)
    for i in range(3):
        s[i, 0]["t"] = np.array(["x"])
    cell[0, 0] = s
    scipy.io.savemat(tmp_path / "moth-4-speed-2.mat", {"n_data": {"id": 4, "data": cell}})
    with pytest.raises(InputError, match=r"n_data\.data\{1\}\.t is not numeric"):
        load_moth(tmp_path / "moth-4-speed-2.mat")


@pytest.mark.realdata
def test_loaded_frames_are_copies(real_dataset, real_data_dir):
    again = load_dataset(real_data_dir)
    again.rows.loc[0, "x"] = 1e9
    assert load_dataset(real_data_dir).rows.loc[0, "x"] != 1e9
    assert isinstance(again.rows, pd.DataFrame)
