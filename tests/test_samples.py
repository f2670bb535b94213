"""State-action samples from trajectories (conventions section 3)."""

import numpy as np
import pandas as pd
import pytest

from mothfit.cli.samples import main
from mothfit.data.samples import SAMPLE_COLUMNS, SampleConfig, make_samples, samples_from_dataset
from mothfit.mdp.grid import Grid, heading_bin

# Action histogram of the 38,214 samples of the 6 available moths (published conventions),
# measured with this module; actions 0..18.
REAL_HISTOGRAM = [289, 1399, 3189, 4384, 4602, 3498, 2246, 1159, 581, 1058,
                  621, 1091, 1896, 2881, 3219, 2996, 2041, 853, 211]


def _rows(x, y, heading, control, trial=None, moth=None):
    n = len(x)
    return pd.DataFrame({
        "moth": np.full(n, 4) if moth is None else moth,
        "trial": np.zeros(n, int) if trial is None else trial,
        "fog_max": np.arange(n, dtype=float) + 1.0,
        "x": x, "y": y, "heading": heading, "control": control, "torque": np.arange(n, dtype=float),
    })


GRID = Grid.from_extent(0.0, 2.3, 0.0, 2.3)  # 10 x 10 cells of 0.23 m


def test_runs_merge_with_summed_control_and_circular_mean():
    x = np.array([0.05, 0.10, 0.15, 0.30, 0.35, 0.05])
    y = np.full(6, 0.1)
    h = np.deg2rad([350.0, 10.0, 20.0, 90.0, 100.0, 180.0])
    u = np.array([0.0004, 0.0004, 0.0004, 0.2, 0.3, -0.7])
    s = make_samples(_rows(x, y, h, u), GRID)
    assert list(s.columns) == list(SAMPLE_COLUMNS)
    assert s["n_rows"].tolist() == [3, 2, 1]
    assert s["cell_x"].tolist() == [0, 1, 0]
    np.testing.assert_allclose(s["control"], [0.0012, 0.5, -0.7])
    assert s["action"].tolist() == [10, 18, 0]  # 0.0012 > 0.001; 0.5 in [0.2946, 0.6)
    # circular mean of 350, 10 and 20 degrees is not their arithmetic mean (126.7)
    ang = np.rad2deg(np.arctan2(np.sin(h[:3]).sum(), np.cos(h[:3]).sum()))
    assert s["heading"].iloc[0] == pytest.approx(np.deg2rad(ang))
    assert s["heading_bin"].iloc[0] == heading_bin(np.deg2rad(ang))
    assert s["fog"].tolist() == [1.0, 4.0, 6.0]  # the first row's
    np.testing.assert_allclose(s["torque"], [1.0, 3.5, 5.0])
    np.testing.assert_allclose(s["x"], [0.10, 0.325, 0.05])
    assert s["prev_action"].tolist() == [-1, 10, 18]


def test_action_of_summed_control_bins():
    # the summed control 0.2 + 0.05 = 0.25 lies in [0.145, 0.295): action 17, although
    # each row's control alone (0.2, 0.05) would map to actions 17 and 15
    s = make_samples(_rows([0.3, 0.35], [0.1, 0.1], [0.0, 0.0], [0.2, 0.05]), GRID)
    assert s["action"].tolist() == [17]
    s = make_samples(_rows([0.3, 0.35], [0.1, 0.1], [0.0, 0.0], [0.2, 0.1]), GRID)
    assert s["action"].tolist() == [18]  # 0.3 >= 0.2946


def test_trial_boundaries_option():
    x = np.array([0.05, 0.10, 0.12, 0.30])
    trial = np.array([0, 0, 1, 1])
    rows = _rows(x, np.full(4, 0.1), np.zeros(4), np.full(4, 0.01), trial=trial)
    merged = make_samples(rows, GRID, SampleConfig(cross_trials=True))
    split = make_samples(rows, GRID, SampleConfig(cross_trials=False))
    assert merged["n_rows"].tolist() == [3, 1]  # the run crosses the trial boundary
    assert split["n_rows"].tolist() == [2, 1, 1]
    assert split["prev_action"].tolist()[0] == -1 and split["prev_action"].tolist()[1] == -1
    assert split["trial"].tolist() == [0, 1, 1]


def test_last_run_quirk():
    rows = _rows([0.05, 0.3, 0.35], [0.1] * 3, [0.0] * 3, [0.1, 0.2, 0.3])
    assert make_samples(rows, GRID)["control"].iloc[-1] == pytest.approx(0.5)
    assert make_samples(rows, GRID, SampleConfig(last_run_quirk=True))["control"].iloc[-1] == pytest.approx(0.25)


def test_rejects_bad_rows():
    from mothfit.core.errors import InputError

    with pytest.raises(InputError, match="lack columns"):
        make_samples(pd.DataFrame({"x": [1.0]}), GRID)
    with pytest.raises(InputError, match="no rows"):
        make_samples(_rows([], [], [], []), GRID)
    with pytest.raises(InputError, match="NaN"):
        make_samples(_rows([0.1], [np.nan], [0.0], [0.0]), GRID)


@pytest.mark.realdata
def test_real_counts_and_histogram(real_dataset, real_samples):
    s = real_samples
    assert len(s) == 38_214
    assert int((s["prev_action"] >= 0).sum()) == 38_213
    assert np.bincount(s["action"], minlength=19).tolist() == REAL_HISTOGRAM
    assert s["n_rows"].sum() == len(real_dataset.rows)
    assert s["n_rows"].mean() == pytest.approx(5.6, abs=0.05)  # the mean dwell of section 3
    # consecutive samples of one trial never share a cell
    same_trial = s["trial"].to_numpy()[1:] == s["trial"].to_numpy()[:-1]
    same_cell = (np.diff(s["cell_x"]) == 0) & (np.diff(s["cell_y"]) == 0)
    assert not (same_trial & same_cell).any()
    per_trial = samples_from_dataset(real_dataset, SampleConfig(cross_trials=False))
    assert len(per_trial) == 38_214  # no run of the real data spans a trial boundary
    assert int((per_trial["prev_action"] >= 0).sum()) == 38_214 - 29  # 29 trials


@pytest.mark.realdata
def test_cli_writes_table(real_data_dir, tmp_path, capsys):
    out = tmp_path / "samples.csv"
    assert main(["--data", str(real_data_dir), "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert "raw rows: 213371" in text and "NaN rows dropped: 148" in text
    assert "samples: 38214 (38213 with a previous action)" in text
    t = pd.read_csv(out)
    assert len(t) == 38_214 and list(t.columns) == list(SAMPLE_COLUMNS)
    assert not list(tmp_path.glob(".*tmp"))


def test_cli_bad_input_exits_2(tmp_path, capsys):
    import subprocess
    import sys

    r = subprocess.run([sys.executable, "-m", "mothfit.samples", "--data", str(tmp_path / "none"),
                        "--out", str(tmp_path / "s.csv")], capture_output=True, text=True)
    assert r.returncode == 2
    assert r.stderr.strip().count("\n") == 0 and "no such data folder" in r.stderr
    r = subprocess.run([sys.executable, "-m", "mothfit.samples", "--data", str(tmp_path),
                        "--out", str(tmp_path / "s.txt")], capture_output=True, text=True)
    assert r.returncode == 2 and "expected a .csv or .parquet" in r.stderr
    assert not (tmp_path / "s.csv").exists()
