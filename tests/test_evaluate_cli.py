"""``python -m mothfit.evaluate``: several theta files in one forest, three ways each.

The command's numbers must equal the library's called directly (exact and damped value of
Eq. 11, the exact gradient, the simulation with the same seed); a theta.json the evaluator
cannot compute is refused in one line before any table is built.
"""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest

from mothfit.cli.evaluate import main
from mothfit.data.dataset import DEFAULT_DATA_DIR, load_dataset
from mothfit.evaluate.evaluation import assess, evaluate_policy
from mothfit.evaluate.simulation import SimulationConfig
from mothfit.features import Standardization
from mothfit.fit.design import load_design
from mothfit.fit.theta import ThetaFile, save_theta
from mothfit.policy.compiled import PolicyFeatures
from mothfit.world.builder import make_world

MOTH = (0.0, -0.0817, 0.1234, 0.7644, -1.1349, 0.7546)
OTHER = (0.5, 1.0, -0.5, 2.0, -0.5, 0.3)


def _theta(path, theta, names=None, std=None):
    d = load_design(DEFAULT_DATA_DIR)
    ds = load_dataset(DEFAULT_DATA_DIR)
    tf = ThetaFile(features=tuple(names or d.standardization.names), theta=tuple(theta), lam=0.0,
                   standardization=(std or d.standardization).to_dict(), solver="test", certificates={},
                   data={"dir": ds.data_dir, "fingerprint": ds.fingerprint})
    save_theta(tf, path)
    return path


@pytest.fixture(scope="module")
def thetas(tmp_path_factory):
    d = tmp_path_factory.mktemp("thetas")
    return _theta(d / "moth.json", MOTH), _theta(d / "other.json", OTHER)


def test_outputs_equal_the_library(thetas, tmp_path, capsys):
    out = tmp_path / "ev"
    assert main(["--theta", *map(str, thetas), "--simulate", "64:2000", "--burn-in", "100", "--seed", "3",
                 "--out", str(out)]) == 0
    doc = json.loads((out / "evaluation.json").read_text())
    assert [p["theta_file"] for p in doc["policies"]] == list(map(str, thetas))
    world = make_world("experimental", DEFAULT_DATA_DIR)
    table = world.table()
    std = load_design(DEFAULT_DATA_DIR).standardization
    pf = PolicyFeatures.compile(table, std.names, std)
    for rec, theta in zip(doc["policies"], (MOTH, OTHER)):
        ev = evaluate_policy(pf, theta, world.reward, world.weights, start=world.occupancy)
        assert rec["exact"] == pytest.approx(ev.exact, abs=1e-12)
        assert rec["damped"] == pytest.approx(ev.damped, abs=1e-12)
        a = assess(pf, theta, world.reward, world.weights, world.occupancy,
                   SimulationConfig(agents=64, steps=2000, burn_in=100), seed=3)
        np.testing.assert_allclose(rec["gradient"], a.gradient, rtol=1e-12, atol=1e-15)
        assert rec["simulated"]["mean"] == a.simulated.mean  # same seed: bit for bit
        assert rec["simulated"]["ci95"] == a.simulated.ci95
        assert rec["simulated"]["agent_steps"] == 64 * 2100
    assert doc["policies"][0]["exact"] != doc["policies"][1]["exact"]
    with np.load(out / "stationary.npz") as st:
        assert st["pi_0"].shape == world.grid.shape and st["pi_0"].sum() == pytest.approx(1.0)
    assert (out / "stationary.png").stat().st_size > 0
    text = capsys.readouterr().out
    assert str(thetas[0]) in text and str(thetas[1]) in text and "simulated" in text


def test_artificial_forest_uses_the_data_weights(thetas, tmp_path):
    out = tmp_path / "ev"
    assert main(["--theta", str(thetas[0]), "--forest", "paper:2", "--out", str(out)]) == 0
    doc = json.loads((out / "evaluation.json").read_text())
    assert doc["forest"]["kind"] == "paper:2" and doc["forest"]["start"] == "uniform"
    world = make_world("paper:2", DEFAULT_DATA_DIR)
    std = load_design(DEFAULT_DATA_DIR).standardization
    pf = PolicyFeatures.compile(world.table(headings="eval"), std.names, std)
    ev = evaluate_policy(pf, MOTH, world.reward, world.weights)
    assert doc["policies"][0]["exact"] == pytest.approx(ev.exact, abs=1e-12)
    assert doc["policies"][0]["simulated"] is None


def _run(*args):
    return subprocess.run([sys.executable, "-m", "mothfit.evaluate", *args], capture_output=True, text=True)


def test_a_theta_of_another_feature_set_is_refused(tmp_path):
    names = ("OSD", "OF(Eq4)", "History")
    std = Standardization(names, (0.5, 0.0, 4.5), (1.0, 1.0, 3.5))
    bad = _theta(tmp_path / "eq4.json", (0.1, 0.2, -1.0), names=names, std=std)
    r = _run("--theta", str(bad), "--out", str(tmp_path / "out"))
    assert r.returncode == 2
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and "OF(Eq4)" in lines[0] and "cannot be computed" in lines[0], r.stderr
    assert not (tmp_path / "out" / "evaluation.json").exists()


@pytest.mark.parametrize("args,match", [
    (["--forest", "round:3"], "--forest takes paper:N or code:K"),
    (["--simulate", "12"], "--simulate takes AGENTS:STEPS"),
    (["--forest", "paper:0"], "--forest takes paper:N"),
])
def test_bad_options_give_one_line(thetas, tmp_path, args, match):
    r = _run("--theta", str(thetas[0]), "--out", str(tmp_path / "o"), *args)
    assert r.returncode == 2 and len(r.stderr.strip().splitlines()) == 1 and match in r.stderr, r.stderr
