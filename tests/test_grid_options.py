"""The grid options (``--cell-size``, ``--extent``) and ``--no-cache`` of every data tool.

A grid set by options is recorded in theta.json and checked by the refiner and the
evaluator: a theta fitted on another grid is refused in one line naming both cell sizes.
The defaults build exactly the published grid. ``--no-cache`` bypasses the parsed-data cache
(``$MOTHFIT_CACHE`` points at a folder of the test's own).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from argparse import Namespace

import pytest

from mothfit.core.errors import InputError, run_cli
from mothfit.data import cache
from mothfit.data.dataset import DEFAULT_DATA_DIR, _loaded, load_dataset
from mothfit.fit.design import load_design
from mothfit.fit.theta import ThetaFile, check_grid, grid_record, load_theta, save_theta
from mothfit.mdp.grid import CELL_SIDE, Grid, GridSpec, grid_options

MOTH = (0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546)


@pytest.fixture
def cache_folder(tmp_path, monkeypatch):
    """An empty cache folder of this test; the cache is on again afterwards."""
    d = tmp_path / "cache"
    monkeypatch.setenv("MOTHFIT_CACHE", str(d))
    _loaded.cache_clear()
    yield d
    cache.set_enabled(True)
    _loaded.cache_clear()


def _copy(tmp_path, name="data"):
    d = tmp_path / name
    shutil.copytree(DEFAULT_DATA_DIR, d)
    return d


def _theta(path, spec: GridSpec | None = None, record: bool = True):
    """A theta.json fitted on the synthetic data with the grid ``spec`` (no record: as old files)."""
    d = load_design(DEFAULT_DATA_DIR, grid=spec)
    tf = ThetaFile(features=tuple(d.standardization.names), theta=MOTH, lam=0.0,
                   standardization=d.standardization.to_dict(), solver="test", certificates={},
                   data={"dir": d.data_dir, "fingerprint": d.fingerprint},
                   grid=grid_record(d.grid) if record else {})
    save_theta(tf, path)
    return path


@pytest.fixture(scope="module")
def thetas(tmp_path_factory):
    d = tmp_path_factory.mktemp("grid-thetas")
    return {"default": _theta(d / "default.json"), "old": _theta(d / "old.json", record=False),
            "0.3": _theta(d / "coarse.json", GridSpec(0.3))}


def _one_line(capsys) -> str:
    captured = capsys.readouterr()
    lines = captured.err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in captured.err, captured.err
    return lines[0]


# ---- the grid ---------------------------------------------------------------------------

def test_defaults_build_the_published_grid():
    ds = load_dataset(DEFAULT_DATA_DIR)
    assert GridSpec().is_default and GridSpec(0.23).is_default and ds.grid.cell_size == CELL_SIDE
    assert load_dataset(DEFAULT_DATA_DIR, GridSpec()).grid == ds.grid
    assert grid_options(Namespace()) == GridSpec() == grid_options(Namespace(cell_size=None, extent=None))
    g = GridSpec().build([ds.rows["x"], ds.forest["x"]], [ds.rows["y"], ds.forest["y"]])
    assert g == Grid.from_points([ds.rows["x"], ds.forest["x"]], [ds.rows["y"], ds.forest["y"]]) == ds.grid


def test_cell_size_and_extent_set_the_grid():
    ds = load_dataset(DEFAULT_DATA_DIR)
    coarse = load_dataset(DEFAULT_DATA_DIR, GridSpec(0.3)).grid
    assert coarse.cell_size == 0.3 and coarse.shape == (77, 77)
    assert (coarse.x_min, coarse.x_max) == (ds.grid.x_min, ds.grid.x_max) and coarse.width_x <= 0.3
    wide = load_dataset(DEFAULT_DATA_DIR, grid_options(Namespace(cell_size="0.5", extent="-5:30:-5:30"))).grid
    assert (wide.x_min, wide.x_max, wide.y_min, wide.y_max, wide.n_x, wide.n_y) == (-5, 30, -5, 30, 70, 70)
    assert load_dataset(DEFAULT_DATA_DIR).grid == ds.grid  # the default is not disturbed
    with pytest.raises(InputError, match=r"--extent 1:10:0:30: must contain every trajectory position"):
        load_dataset(DEFAULT_DATA_DIR, GridSpec(extent=(1, 10, 0, 30)))
    with pytest.raises(InputError, match="--cell-size 1e-05: gives a grid of"):
        load_dataset(DEFAULT_DATA_DIR, GridSpec(1e-5))


@pytest.mark.parametrize("size", ["0", "-0.5", "nan", "inf", "abc", ""])
def test_bad_cell_size(size):
    with pytest.raises(InputError, match=r"^--cell-size must be a finite number of metres > 0") as exc:
        grid_options(Namespace(cell_size=size, extent=None))
    assert "\n" not in str(exc.value)


@pytest.mark.parametrize("extent", ["0:1:0", "0:1:0:1:2", "1:0:0:1", "0:1:1:1", "a:1:0:1", "0:inf:0:1"])
def test_bad_extent(extent):
    with pytest.raises(InputError, match=r"^--extent must be XMIN:XMAX:YMIN:YMAX"):
        grid_options(Namespace(cell_size=None, extent=extent))


# ---- theta.json -------------------------------------------------------------------------

def test_theta_records_the_grid_and_old_files_mean_the_default(thetas, tmp_path):
    coarse = load_theta(thetas["0.3"])
    assert coarse.grid["cell_size"] == 0.3 and (coarse.grid["n_x"], coarse.grid["n_y"]) == (77, 77)
    old = load_theta(thetas["old"])
    assert old.grid == {} and "grid" not in json.loads(thetas["old"].read_text())
    ds = load_dataset(DEFAULT_DATA_DIR)
    check_grid(old, "old.json", ds.grid, ds.fingerprint, ds.data_dir)  # the default grid: accepted
    d = coarse.to_dict()
    d["grid"] = {**d["grid"], "cell_size": -1}
    (tmp_path / "bad.json").write_text(json.dumps(d))
    with pytest.raises(InputError, match=r"bad.json: field 'grid.cell_size' must be a finite number > 0"):
        load_theta(tmp_path / "bad.json")


def test_check_grid_names_both_cell_sizes(thetas):
    ds = load_dataset(DEFAULT_DATA_DIR)
    coarse = load_dataset(DEFAULT_DATA_DIR, GridSpec(0.3))
    for key, grid in (("0.3", ds.grid), ("default", coarse.grid), ("old", coarse.grid)):
        with pytest.raises(InputError) as exc:
            check_grid(load_theta(thetas[key]), "t.json", grid, ds.fingerprint, ds.data_dir)
        msg = str(exc.value)
        assert "0.3 m cells" in msg and "0.23 m cells" in msg and "pass --cell-size" in msg and "\n" not in msg
    check_grid(load_theta(thetas["0.3"]), "t.json", coarse.grid, ds.fingerprint, ds.data_dir)
    wide = load_dataset(DEFAULT_DATA_DIR, GridSpec(extent=(-1, 24, -1, 24))).grid
    for key in ("default", "old"):  # same cells, another extent on the same data
        with pytest.raises(InputError, match=r"109 x 109 over x \[-1, 24\].*pass the fit's --extent"):
            check_grid(load_theta(thetas[key]), "t.json", wide, ds.fingerprint, ds.data_dir)
    check_grid(load_theta(thetas["default"]), "t.json", wide)  # another forest: the cell size only


# ---- the command lines ------------------------------------------------------------------

def test_refiner_and_evaluator_refuse_another_grid(thetas, tmp_path, capsys):
    from mothfit.cli import evaluate, refine

    coarse = str(thetas["0.3"])
    assert run_cli(refine.main, ["--theta", coarse, "--runs", "2", "--steps", "10", "--top", "1",
                                 "--out", str(tmp_path / "r")]) == 2
    line = _one_line(capsys)
    assert "coarse.json: fitted on a grid of 0.3 m cells" in line and "builds 0.23 m cells" in line
    assert not (tmp_path / "r").exists()  # the folder made is taken back (issue 28)
    assert run_cli(refine.main, ["--theta", str(thetas["default"]), "--method", "exact", "--cell-size", "0.3",
                                 "--out", str(tmp_path / "r2")]) == 2
    line = _one_line(capsys)
    assert "0.23 m cells" in line and "builds 0.3 m cells" in line and "pass --cell-size 0.23" in line
    assert run_cli(evaluate.main, ["--theta", coarse, "--out", str(tmp_path / "e")]) == 2
    assert "0.3 m cells" in _one_line(capsys)
    assert run_cli(evaluate.main, ["--theta", coarse, "--forest", "paper:1", "--out", str(tmp_path / "e")]) == 2
    line = _one_line(capsys)
    assert "0.3 m cells" in line and "an artificial forest (--forest) has 0.23 m cells" in line
    assert run_cli(evaluate.main, ["--theta", str(thetas["default"]), "--forest", "paper:1", "--cell-size", "0.3",
                                   "--out", str(tmp_path / "e")]) == 2
    assert "--cell-size and --extent set the grid of the experimental forest" in _one_line(capsys)


def test_the_fit_grid_is_accepted(thetas, tmp_path, capsys):
    """With the fit's --cell-size the checks pass (standardization recomputed on that grid):
    the run stops only at --max-memory, the next check."""
    from mothfit.cli import evaluate, refine

    coarse = str(thetas["0.3"])
    assert run_cli(evaluate.main, ["--theta", coarse, "--cell-size", "0.3", "--max-memory", "1KB",
                                   "--out", str(tmp_path / "e")]) == 2
    assert "the state-space table (77 x 77 cells, 8 headings)" in _one_line(capsys)
    assert run_cli(refine.main, ["--theta", coarse, "--cell-size", "0.3", "--runs", "2", "--steps", "10",
                                 "--top", "1", "--max-memory", "1KB", "--out", str(tmp_path / "r")]) == 2
    assert "the state-space table (77 x 77 cells, 72 headings)" in _one_line(capsys)


TOOLS = ("path", "samples", "features", "refine", "evaluate", "data")


def _argv(tool, where, theta=None, data=None):
    out = where / f"out-{tool}"
    data = ["--data", str(data)] if data is not None else []
    return {"path": ["--lambdas", "0.01", "--n-jobs", "1", "--out", str(out), *data],
            "samples": ["--out", str(out) + ".csv", *data],
            "features": ["--features", "OSD,History", "--out", str(out) + ".csv", *data],
            "refine": ["--theta", str(theta), "--runs", "2", "--steps", "10", "--top", "1",
                       "--max-memory", "1KB", "--out", str(out), *data],
            "evaluate": ["--theta", str(theta), "--max-memory", "1KB", "--out", str(out), *data],
            "data": ["info", *data]}[tool]


def _main(tool):
    import importlib

    return importlib.import_module(f"mothfit.cli.{tool}").main


@pytest.mark.parametrize("tool", TOOLS)
def test_bad_cell_size_on_every_tool(tool, thetas, tmp_path, capsys):
    argv = _argv(tool, tmp_path, thetas["default"])
    assert run_cli(_main(tool), [*argv, "--cell-size", "0"]) == 2
    assert "--cell-size must be a finite number of metres > 0" in _one_line(capsys)
    assert not (tmp_path / f"out-{tool}").exists() and not (tmp_path / f"out-{tool}.csv").exists()


def test_data_info_takes_a_negative_extent(capsys):
    from mothfit.cli import data

    assert run_cli(data.main, ["info", "--cell-size", "0.5", "--extent", "-5:30:-5:30"]) == 0
    assert "grid: 70 x 70 cells of 0.5 m (x [-5, 30], y [-5, 30])" in capsys.readouterr().out


def test_bad_cell_size_in_a_fresh_process(tmp_path):
    r = subprocess.run([sys.executable, "-m", "mothfit.samples", "--out", str(tmp_path / "s.csv"),
                        "--cell-size", "-inf"], capture_output=True, text=True)
    assert r.returncode == 2 and r.stdout == ""
    assert r.stderr.strip().splitlines() == [
        "mothfit.samples: error: --cell-size must be a finite number of metres > 0 (default 0.23). "
        "Got '-inf' instead."]


@pytest.mark.parametrize("tool", TOOLS)
def test_no_cache_bypasses_the_cache(tool, thetas, tmp_path, cache_folder, monkeypatch, capsys):
    """Without --no-cache the run stores the parsed folder; with it, nothing is read or stored.
    (path stops right after reading its data, refine and evaluate at --max-memory.)"""
    if tool == "path":
        import mothfit.fit.estimation as estimate_module

        def stop(*a, **k):
            raise InputError("stopped after the data was read")

        monkeypatch.setattr(estimate_module, "cross_validate", stop)
    theta = thetas["default"]
    codes = {"path": 2, "refine": 2, "evaluate": 2}
    cached = _copy(tmp_path, "cached")
    assert run_cli(_main(tool), _argv(tool, tmp_path / "a", theta, cached)) == codes.get(tool, 0)
    entries = sorted(cache_folder.glob("data-*.npz"))
    assert len(entries) == 1
    fresh = _copy(tmp_path, "fresh")  # same content, another folder: no in-process memo
    shutil.rmtree(cache_folder)
    capsys.readouterr()
    assert run_cli(_main(tool), [*_argv(tool, tmp_path / "b", theta, fresh), "--no-cache"]) == codes.get(tool, 0)
    assert not cache_folder.exists() or not list(cache_folder.iterdir())
    if tool == "data":
        assert "parsed in" in capsys.readouterr().out


@pytest.mark.slow  # the fit compiles the datafit kernels (~20 s in a fresh process)
def test_a_fit_records_its_grid(tmp_path):
    from mothfit.cli import path

    out = tmp_path / "fit"
    assert path.main(["--lambdas", "0.01", "--n-jobs", "1", "--cell-size", "0.3", "--out", str(out)]) in (0, 1)
    tf = load_theta(out / "theta.json")
    assert tf.grid == grid_record(load_dataset(DEFAULT_DATA_DIR, GridSpec(0.3)).grid)
    assert tf.grid["cell_size"] == 0.3 and (tf.grid["n_x"], tf.grid["n_y"]) == (77, 77)
    assert tf.standardization == load_design(DEFAULT_DATA_DIR, grid=GridSpec(0.3)).standardization.to_dict()
