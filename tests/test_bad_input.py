"""Bad input costs one line (issue 28): wrong units, budgets without an interval, seeds, grids.

Each mistake is made as a user makes it, through the command line's ``run`` (what
``python -m mothfit.X`` calls): exit status 2, one line on stderr naming the flag, file or
value and what was expected, and nothing written. Beside each refused value its valid
neighbour passes. The wrong-answer cases (headings in degrees, times in milliseconds) are
refused from the data's own ranges; the Gymnasium environment's feature observation is what
``docs/own_experiment.md`` says it is.
"""

from __future__ import annotations

import re
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from mothfit.cli import data as data_cli
from mothfit.cli import evaluate as evaluate_cli
from mothfit.cli import forests as forests_cli
from mothfit.cli import path as path_cli
from mothfit.cli import refine as refine_cli
from mothfit.cli import synthetic as synthetic_cli
from mothfit.cli._options import root_seed
from mothfit.core.errors import InputError
from mothfit.data import cache
from mothfit.data.dataset import DEFAULT_DATA_DIR, load_dataset, load_raw
from mothfit.data.tables import read_trajectories, write_tables
from mothfit.evaluate.simulation import parse_budget
from mothfit.fit.design import load_design
from mothfit.fit.path import MAX_LAMBDAS, PAPER_GRID_N, parse_lambdas
from mothfit.fit.theta import ThetaFile, save_theta
from mothfit.mdp.grid import GridSpec
from mothfit.world.builder import make_world

DOCS = Path(__file__).resolve().parents[1] / "docs"


@pytest.fixture(autouse=True)
def _private_cache(tmp_path_factory, monkeypatch):
    monkeypatch.setenv("MOTHFIT_CACHE", str(tmp_path_factory.getbasetemp() / "cache-bad-input"))
    yield
    cache.set_enabled(True)  # --no-cache switches the cache off for the process: not for the next test


def refused(run, argv, capsys, *needles) -> str:
    """``run(argv)`` exits 2 with one error line on stderr (after any progress lines), the
    last, holding every needle; the line."""
    assert run([str(a) for a in argv]) == 2
    lines = capsys.readouterr().err.strip().splitlines()
    errors = [line for line in lines if ": error: " in line]
    assert len(errors) == 1 and lines[-1] == errors[0] and not any("Traceback" in line for line in lines), lines
    for needle in needles:
        assert needle in errors[0], errors[0]
    return errors[0]


@pytest.fixture(scope="module")
def tables(tmp_path_factory) -> Path:
    """The synthetic data set as tables (headings in radians, time in seconds)."""
    raw = load_raw(DEFAULT_DATA_DIR)
    folder = tmp_path_factory.mktemp("tables")
    write_tables(raw.rows, raw.forest, folder)
    (folder / "source.json").unlink()  # edited copies below hold other content anyway
    return folder


def edited(tables: Path, to: Path, edit) -> Path:
    to.mkdir()
    (to / "obstacles.csv").write_bytes((tables / "obstacles.csv").read_bytes())
    edit(pd.read_csv(tables / "trajectories.csv")).to_csv(to / "trajectories.csv", index=False)
    return to


@pytest.fixture(scope="module")
def theta_file(tmp_path_factory) -> Path:
    """A theta.json of the synthetic data set (the generating theta)."""
    d, ds = load_design(DEFAULT_DATA_DIR), load_dataset(DEFAULT_DATA_DIR)
    tf = ThetaFile(features=tuple(d.standardization.names), theta=(0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546),
                   lam=0.0, standardization=d.standardization.to_dict(), solver="test", certificates={},
                   data={"dir": ds.data_dir, "fingerprint": ds.fingerprint})
    path = tmp_path_factory.mktemp("theta") / "theta.json"
    save_theta(tf, path)
    return path


# ------------------------------------------------------------- 6. units the data contradict
def test_headings_in_degrees_are_refused_and_heading_deg_reads_them(tables, tmp_path, capsys):
    deg = edited(tables, tmp_path / "deg", lambda df: df.assign(heading=np.rad2deg(df["heading"])))
    out = tmp_path / "out"
    err = refused(path_cli.run, ["--data", deg, "--out", out, "--no-cache"], capsys,
                  "trajectories.csv: column 'heading' spans [-175, 180]", "2 pi", "'heading_deg'")
    assert not out.exists(), err
    # the neighbours: the radians pass, and the same degrees named heading_deg read as them
    assert data_cli.run(["info", "--data", str(tables), "--no-cache"]) == 0
    named = edited(tables, tmp_path / "named",
                   lambda df: df.drop(columns="heading").assign(heading_deg=np.rad2deg(df["heading"])))
    assert data_cli.run(["info", "--data", str(named), "--no-cache"]) == 0
    capsys.readouterr()
    rad = read_trajectories(tables / "trajectories.csv")["heading"].to_numpy()
    np.testing.assert_allclose(read_trajectories(named / "trajectories.csv")["heading"].to_numpy(), rad,
                               rtol=0, atol=1e-12)
    # headings in [0, 2 pi) are radians too
    wrapped = edited(tables, tmp_path / "wrapped", lambda df: df.assign(heading=np.mod(df["heading"], 2 * np.pi)))
    assert np.ptp(read_trajectories(wrapped / "trajectories.csv")["heading"].to_numpy()) > np.pi


def test_times_in_milliseconds_are_refused(tables, tmp_path, capsys):
    ms = edited(tables, tmp_path / "ms", lambda df: df.assign(t=1000.0 * df["t"]))
    out = tmp_path / "out"
    refused(path_cli.run, ["--data", ms, "--out", out, "--no-cache"], capsys,
            "trajectories.csv: column 't'", "median time step within a trial is 83.33 s", "divide t by 1000")
    assert not out.exists()
    assert data_cli.run(["info", "--data", str(tables), "--no-cache"]) == 0  # the seconds pass


# ------------------------------------------------------------- 7. a budget without an interval
@pytest.mark.parametrize("budget,extra", [("1:10", []), ("2:0", []), ("4:100", ["--burn-in", "-1"])])
def test_simulation_budget_without_an_interval(theta_file, tmp_path, capsys, budget, extra):
    out = tmp_path / "ev"
    err = refused(evaluate_cli.run, ["--theta", theta_file, "--simulate", budget, *extra, "--out", out], capsys)
    assert ("--burn-in must be an int >= 0" in err) if extra else ("AGENTS >= 2" in err and "STEPS >= 1" in err)
    assert not out.exists()
    assert parse_budget("2:1", burn_in=0).agents == 2  # the neighbour: two agents, one step


# ------------------------------------------------------------- 8. the environment's features
def test_feature_observation_is_what_the_doc_says(theta_file, monkeypatch):
    pytest.importorskip("gymnasium")
    from mothfit.env import ForestEnv
    from mothfit.features import Standardization
    from mothfit.fit.theta import load_theta
    from mothfit.world.builder import World

    world = make_world("experimental", DEFAULT_DATA_DIR)
    table = world.table()
    monkeypatch.setattr(World, "table", lambda self, headings=None, max_memory=None: table)  # built once
    tf = load_theta(theta_file)
    raw_env = ForestEnv(world=world, observation="features", features=tf.features)
    obs, _ = raw_env.reset(seed=1)
    raw = table.features(raw_env.features, *[np.array([v]) for v in raw_env.state])[0]
    np.testing.assert_array_equal(obs, raw)  # no theta, no standardization: the raw features
    std_env = ForestEnv(world=world, observation="features", theta=tf)
    obs, _ = std_env.reset(seed=1)
    std = Standardization.from_dict(tf.standardization)
    np.testing.assert_allclose(obs, std.apply(raw[None])[0], rtol=0, atol=1e-12)  # theta: standardized
    doc = " ".join((DOCS / "own_experiment.md").read_text().split())
    assert "standardized by a theta.json's standardization when `theta=`" in doc
    assert "the raw features phi(x, u) when neither is" in doc


# ------------------------------------------------------------- 9. an artificial forest too large
def test_artificial_forest_beyond_memory_is_one_line(theta_file, tmp_path, capsys):
    out = tmp_path / "ev"
    refused(evaluate_cli.run, ["--theta", theta_file, "--forest", "paper:100000", "--out", out], capsys,
            "the reward map of the paper:100000 forest (1,739,131 x 1,304,348 cells) needs 74.9 TB",
            "a smaller forest", "--max-memory")
    assert not out.exists()
    with pytest.raises(InputError, match=r"the reward map of the code:1 forest \(3 x 4 cells\) needs 396 B, more "
                                         r"than --max-memory \(100 B\)"):
        make_world("code:1", DEFAULT_DATA_DIR, max_memory=100)  # the library takes the limit too
    assert make_world("paper:2", DEFAULT_DATA_DIR).reward.shape == (35, 27)  # the neighbour


# ------------------------------------------------------------- 10. --seed
SEEDED = {
    "path": (path_cli.run, ["--data", "{tmp}/missing"]),
    "refine": (refine_cli.run, ["--theta", "{tmp}/missing.json"]),
    "evaluate": (evaluate_cli.run, ["--theta", "{tmp}/missing.json"]),
    "forests": (forests_cli.run, ["--policies", "{tmp}/missing.json"]),
    "synthetic": (synthetic_cli.run, []),
}


@pytest.mark.parametrize("command", sorted(SEEDED))
def test_negative_seed_is_one_line_before_any_work(command, tmp_path, capsys):
    run, args = SEEDED[command]
    args = [a.format(tmp=tmp_path) for a in args]
    refused(run, [*args, "--out", tmp_path / "out", "--seed", "-1"], capsys, "--seed must be an int >= 0",
            "Got -1 instead")
    assert sorted(p.name for p in tmp_path.iterdir()) == []
    # the neighbour: --seed 0 passes the check; what fails next is the missing input (synthetic,
    # which needs none: its output under a file)
    (tmp_path / "blocked").write_text("a file\n")
    err = refused(run, [*args, "--out", tmp_path / "blocked" / "out", "--seed", "0"], capsys)
    assert "--seed" not in err and ("missing" in err or "blocked" in err), err
    assert root_seed(0) == 0 and root_seed(2 ** 70) == 2 ** 70
    with pytest.raises(InputError, match="--seed"):
        root_seed(True)


# ------------------------------------------------------------- 11. a grid of a million lambdas
def test_a_huge_lambda_grid_is_refused(tmp_path, capsys):
    with pytest.raises(InputError, match="1,001 lambdas, more than the 1,000"):  # first: a grid one over, quick
        parse_lambdas([f"1e-4:10:{MAX_LAMBDAS + 1}"])                    # to build were it taken
    out = tmp_path / "out"
    refused(path_cli.run, ["--lambdas", "1e-4:10:1000000", "--out", out], capsys,
            "--lambdas 1e-4:10:1000000: 1,000,000 lambdas, more than the 1,000", f"the paper's grid has {PAPER_GRID_N}")
    assert not out.exists()
    assert parse_lambdas([f"1e-4:10:{MAX_LAMBDAS}"]).size == MAX_LAMBDAS  # the neighbour: the largest grid
    assert parse_lambdas(None).size == PAPER_GRID_N
    with pytest.raises(InputError, match="1,001 lambdas"):
        parse_lambdas(["0.1"] * (MAX_LAMBDAS + 1))


# ------------------------------------------------------------- 14. a cell as large as the flights
def test_a_cell_size_without_samples_says_which_sizes_work(tmp_path, capsys):
    out = tmp_path / "out"
    err = refused(path_cli.run, ["--cell-size", "1000", "--out", out], capsys,
                  "--cell-size 1000 leaves no sample with a previous action",
                  "a sample is a run of consecutive rows in one cell", "1 x 1 cells of 1000 m make 1 sample")
    assert not out.exists()
    bound = float(re.search(r"a cell size under ([0-9.]+) m", err).group(1))
    rows = load_dataset(DEFAULT_DATA_DIR).rows
    assert bound == pytest.approx(max(np.ptp(rows["x"]), np.ptp(rows["y"])), rel=1e-3)
    d = load_design(DEFAULT_DATA_DIR, grid=GridSpec(cell_size=0.99 * bound))  # the neighbour: just under works
    assert d.n_samples >= 1
