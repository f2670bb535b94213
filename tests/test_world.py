"""One world: every consumer takes its forest, reward, Eq. (11) weights and start from make_world."""

import json

import numpy as np
import pandas as pd
import pytest

from mothfit.core.errors import InputError
from mothfit.data.dataset import DEFAULT_DATA_DIR, load_dataset
from mothfit.data.samples import samples_from_dataset
from mothfit.world.builder import (
    DataSource,
    action_frequencies,
    empirical_occupancy,
    make_world,
    world_and_table,
    world_recipe,
)
from mothfit.world.reward import RewardConfig, reward_map


def test_the_weights_are_the_frequencies_of_every_samples_action():
    """The one rule of docs/conventions.md: (f + reverse(f)) / 2 over the actions of all samples."""
    ds = load_dataset(DEFAULT_DATA_DIR)
    s = samples_from_dataset(ds)
    f = np.bincount(s["action"].to_numpy(), minlength=19) / len(s)
    for forest in ("experimental", "paper:2", ("code", 3)):
        w = make_world(forest, DEFAULT_DATA_DIR)
        np.testing.assert_array_equal(w.weights, (f + f[::-1]) / 2)
        assert w.source.n_samples == len(s) and w.fingerprint == ds.fingerprint
    exp = make_world("experimental", DEFAULT_DATA_DIR)
    np.testing.assert_array_equal(exp.occupancy, empirical_occupancy(s["cell_x"], s["cell_y"], ds.grid))
    np.testing.assert_array_equal(exp.reward, reward_map(ds.forest, ds.grid, RewardConfig()))
    assert exp.start == "occupancy" and make_world("paper:2", DEFAULT_DATA_DIR).start == "uniform"
    assert np.isclose(exp.weights.sum(), 1.0) and np.array_equal(exp.weights, exp.weights[::-1])


def test_evaluate_and_forests_give_one_R_to_the_last_bit(theta_file, tmp_path):
    """The same theta in the same artificial forest: python -m mothfit.evaluate --forest and
    python -m mothfit.forests report the same exact and damped R, bit for bit."""
    from mothfit.cli.evaluate import main as evaluate
    from mothfit.cli.forests import main as forests

    path, _ = theta_file
    for layout, n in (("paper", 2), ("code", 2)):
        ev, fo = tmp_path / f"ev-{layout}", tmp_path / f"fo-{layout}"
        assert evaluate(["--theta", str(path), "--forest", f"{layout}:{n}", "--out", str(ev)]) == 0
        assert forests(["--policies", str(path), "--layout", layout, "--n", str(n), "--best", "none",
                        "--simulate", "none", "--out", str(fo)]) == 0
        pol = json.loads((ev / "evaluation.json").read_text())["policies"][0]
        row = pd.read_csv(fo / "forests.csv").iloc[0]
        assert float(row["R_moth"]) == pol["exact"] and float(row["R_moth_damped"]) == pol["damped"]


def test_a_worker_rebuilds_the_same_world_from_its_recipe():
    for forest in ("experimental", "paper:3"):
        w = make_world(forest, DEFAULT_DATA_DIR, RewardConfig(alpha=1.5))
        again, table = world_and_table(**world_recipe(w)["args"], headings="eval")
        assert again.kind == w.kind and again.source == w.source and again.grid == w.grid
        for name in ("reward", "weights", "occupancy"):
            a, b = getattr(w, name), getattr(again, name)
            assert (a is None and b is None) or np.array_equal(a, b), name
        assert table.osd.shape[2] == 8
    src = DataSource.load(DEFAULT_DATA_DIR)
    assert DataSource.from_dict(json.loads(json.dumps(src.to_dict()))) == src
    np.testing.assert_array_equal(make_world("paper:2", src).weights, make_world("paper:2", DEFAULT_DATA_DIR).weights)


def test_an_obstacle_map_is_a_world_of_its_own():
    trees = pd.DataFrame({"x": [0.0, 3.0], "y": [0.0, 2.0], "r": [0.1, 0.2]})
    w = make_world(trees, DEFAULT_DATA_DIR)
    assert w.kind == "obstacles" and w.start == "uniform" and len(w.trees) == 2
    np.testing.assert_array_equal(w.weights, DataSource.load(DEFAULT_DATA_DIR).weights)
    with pytest.raises(InputError, match="obstacle map is not rebuilt in other processes"):
        world_recipe(w)


def test_bad_worlds_are_one_line():
    with pytest.raises(InputError, match="experimental forest needs its data set"):
        make_world("experimental", DataSource.load(DEFAULT_DATA_DIR))
    with pytest.raises(InputError, match="--forest takes paper:N or code:K"):
        make_world("hex:3", DEFAULT_DATA_DIR)
    with pytest.raises(InputError, match="missing column 'r'"):
        make_world(pd.DataFrame({"x": [0.0], "y": [0.0]}), DEFAULT_DATA_DIR)
    with pytest.raises(InputError, match="no samples to count the actions"):
        action_frequencies([])
